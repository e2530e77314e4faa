"""The package layout: imports flow one way, the core never imports meshcat or serial,
``__all__`` lists resolve."""

from __future__ import annotations

import ast
import importlib
import pkgutil
from pathlib import Path

import pytest

import drillnormal

SRC = Path(drillnormal.__file__).parent

# A module may import only modules listed before it (a prefix "x." covers a subpackage).
ORDER = [
    "errors",
    "spatial",
    "surfaces",
    "head",
    "io.",
    "normal",
    "calibration",
    "posture",
    "robots_urdf",
    "robots",
    "ik_qp",
    "ik",
    "program.",
    "bench.",
    "sensors.",
    "viz",
    "demo",
    "cli.",
]
CORE_END = ORDER.index("program.")  # modules before this are the core
FORBIDDEN_IN_CORE = ("meshcat", "serial", "matplotlib")


def rank(module: str) -> int | None:
    """Position of ``module`` (relative to the package) in ORDER."""
    for i, name in enumerate(ORDER):
        if module == name or module.startswith(name) or (name.endswith(".") and module == name[:-1]):
            return i
    return None


def internal_modules() -> list[str]:
    out = []
    for path in SRC.rglob("*.py"):
        rel = path.relative_to(SRC).with_suffix("")
        parts = rel.parts if rel.name != "__init__" else rel.parts[:-1]
        if parts:
            out.append(".".join(parts))
    return sorted(out)


def imports_of(module: str) -> list[tuple[str, bool]]:
    """(imported name relative to the package or absolute external, is_internal)."""
    path = SRC / (module.replace(".", "/") + ".py")
    if not path.exists():
        path = SRC / module.replace(".", "/") / "__init__.py"
    tree = ast.parse(path.read_text())
    package = module.rsplit(".", 1)[0] if "." in module and path.name != "__init__.py" else (module if path.name == "__init__.py" else "")
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                name = alias.name
                if name.startswith("drillnormal."):
                    out.append((name[len("drillnormal.") :], True))
                else:
                    out.append((name, False))
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".") if package else []
                base = base[: len(base) - (node.level - 1)] if node.level > 1 else base
                target = ".".join([*base, node.module] if node.module else base)
                names = [f"{target}.{a.name}" if target else a.name for a in node.names] if not node.module else [target]
                for n in names:
                    out.append((n, True))
            elif node.module and node.module.startswith("drillnormal"):
                out.append((node.module[len("drillnormal.") :] if "." in node.module else "", True))
            elif node.module:
                out.append((node.module, False))
    return out


@pytest.mark.parametrize("module", internal_modules())
def test_imports_flow_one_way(module):
    me = rank(module)
    if me is None:
        return  # __init__ re-exports and packages' own __init__ are free
    for name, internal in imports_of(module):
        if internal:
            other = rank(name)
            if other is None or name == "":
                continue
            assert other <= me, f"{module} (layer {ORDER[me]}) imports {name} (layer {ORDER[other]}), a later layer"
        elif me < CORE_END:
            root = name.split(".")[0]
            assert root not in FORBIDDEN_IN_CORE, f"core module {module} imports {name}"


def test_the_layout_rule_can_fail():
    """The checker sees a backward import when there is one."""
    assert rank("normal") < rank("calibration") < rank("cli.main")
    assert ("head", True) in imports_of("normal")


def test_every_exported_name_resolves():
    for info in pkgutil.walk_packages(drillnormal.__path__, "drillnormal."):
        if info.name.startswith(("drillnormal.cli", "drillnormal.viz", "drillnormal.sensors")):
            continue
        module = importlib.import_module(info.name)
        for name in getattr(module, "__all__", ()):
            assert hasattr(module, name), f"{info.name}.__all__ lists {name!r}, which does not exist"
    assert drillnormal.__all__ == sorted(drillnormal.__all__)


def test_every_subpackage_ships_in_the_wheel():
    """pyproject lists packages explicitly: a new subpackage must be added there."""
    import sys

    if sys.version_info >= (3, 11):
        import tomllib
    else:  # pragma: no cover
        import tomli as tomllib
    root = SRC.parent.parent / "pyproject.toml"
    if not root.exists():  # installed from a wheel: nothing to compare
        return
    listed = set(tomllib.loads(root.read_text())["tool"]["setuptools"]["packages"])
    found = {".".join(p.parent.relative_to(SRC.parent).parts) for p in SRC.rglob("__init__.py")}
    assert found <= listed, f"packages missing from pyproject.toml: {sorted(found - listed)}"
