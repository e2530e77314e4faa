"""Arms as Pinocchio models with a ``tool`` frame, and the robot cells shipped in ``robots/``.

Any URDF loads the same way: URDF path + flange frame + sensor head -> :class:`Robot`, whose
model carries an extra frame ``tool`` at :math:`T_{flange,tool}` (the head's tool tip) on the
flange. A *cell* is a TOML file in ``robots/`` (package ``drillnormal.robots_data``)::

    name = "ur10"
    description = "Universal Robots UR10 ..."
    urdf = "example-robot-data:robots/ur_description/urdf/ur10_joint_limited_robot.urdf"
    flange = "tool0"
    head = "paper_nominal_head.toml"   # optional (default: the bundled nominal head); relative to the cell file
    [base]                             # optional: pose of the URDF root in the base frame
    xyz_mm = [0.0, 0.0, 0.0]
    abc_deg = [0.0, 0.0, 0.0]
    [joint_limits]                     # optional overrides, <joint>_deg or <joint>_mm
    joint_a2_deg = [-140.0, -5.0]
    [home]                             # optional default start, <joint>_deg or <joint>_mm
    joint_a2_deg = -90.0

``urdf`` is a path relative to the cell file, or ``example-robot-data:<path>`` inside the share
folder of the example-robot-data distribution (that folder is also passed as ``package_dirs``
so ``package://example-robot-data/...`` meshes resolve).
"""

from __future__ import annotations

import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from functools import cached_property, lru_cache
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from .errors import FrameNotFound, InputError
from .head import SensorHead
from .io.headfile import load_head
from .io.resources import nominal_head_path, robots_dir
from .spatial import pose_from_xyzabc

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = [
    "CellDescription",
    "Robot",
    "TOOL_FRAME",
    "cell_names",
    "example_robot_data_share",
    "joint_kind",
    "list_cells",
    "load_cell",
    "load_robot",
    "read_cell",
]

TOOL_FRAME = "tool"  #: name of the frame added at the tool tip
ERD_PREFIX = "example-robot-data:"
_CELL_KEYS = {"name", "description", "urdf", "flange", "head", "base", "joint_limits", "home"}


@lru_cache(maxsize=1)
def example_robot_data_share() -> Path:
    """The ``share`` folder of the installed example-robot-data (holds ``example-robot-data/robots``)."""
    from importlib.metadata import PackageNotFoundError, distribution

    try:
        dist = distribution("example-robot-data")
    except PackageNotFoundError:
        raise InputError("example-robot-data is not installed", column="urdf") from None
    for f in dist.files or ():
        parts = f.parts
        if "example-robot-data" in parts:
            i = parts.index("example-robot-data")
            if i > 0 and parts[i - 1] == "share":
                return Path(str(dist.locate_file(Path(*parts[:i]))))
    raise InputError("example-robot-data has no share/example-robot-data folder", column="urdf")


def joint_kind(joint: pin.JointModel) -> str:
    """``"revolute"``, ``"continuous"`` (two coordinates cos/sin) or ``"prismatic"``."""
    short = joint.shortname()
    if joint.nq == 1 and joint.nv == 1 and (short.startswith("JointModelP") or "Prismatic" in short):
        return "prismatic"
    if joint.nq == 1 and joint.nv == 1 and (short.startswith("JointModelR") or "Revolute" in short):
        return "revolute"
    if joint.nq == 2 and joint.nv == 1 and ("RUB" in short or "Unbounded" in short):
        return "continuous"
    raise InputError(f"unsupported joint type {short}; arms need revolute, continuous or prismatic joints", value=short)


@dataclass(frozen=True, eq=False)
class Robot:
    """A fixed-base arm with a tool frame. Poses in the base (universe) frame, SI units.

    Attributes:
        name: cell or robot name.
        model: the Pinocchio model, with the frame ``tool`` added.
        tool_frame_id: index of ``tool`` in ``model.frames``.
        flange_frame: name of the flange frame.
        T_flange_tool: tool tip in flange coordinates [m].
        head: the sensor head whose tool frame is used (or ``None``).
        urdf_path: the URDF file.
        package_dirs: folders where ``package://`` meshes are searched.
        base_placement: pose of the URDF root in the base frame (identity unless a cell sets it).
        joint_names: the moving joints, in model order.
        joint_kinds: ``"revolute"``, ``"continuous"`` or ``"prismatic"`` per joint.
        q_home: default configuration (nq,).
        description: one line for listings.
    """

    name: str
    model: pin.Model
    tool_frame_id: int
    flange_frame: str
    T_flange_tool: pin.SE3
    head: SensorHead | None
    urdf_path: Path
    package_dirs: tuple[str, ...]
    base_placement: pin.SE3
    joint_names: tuple[str, ...]
    joint_kinds: tuple[str, ...]
    q_home: np.ndarray
    description: str = ""
    _fk_data: pin.Data = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_fk_data", self.model.createData())
        self.q_home.setflags(write=False)

    @property
    def nq(self) -> int:
        return int(self.model.nq)

    @property
    def nv(self) -> int:
        return int(self.model.nv)

    @cached_property
    def bounded(self) -> np.ndarray:
        """(nq,) mask of the coordinates with position limits (revolute and prismatic joints)."""
        mask = np.zeros(self.nq, dtype=bool)
        for j, kind in zip(range(1, self.model.njoints), self.joint_kinds):
            if kind != "continuous":
                mask[self.model.idx_qs[j]] = True
        mask.setflags(write=False)
        return mask

    @cached_property
    def lower(self) -> np.ndarray:
        """(nq,) lower position limits [rad | m]; ``-inf`` for continuous coordinates."""
        return self._limits(self.model.lowerPositionLimit, -np.inf)

    @cached_property
    def upper(self) -> np.ndarray:
        """(nq,) upper position limits [rad | m]; ``+inf`` for continuous coordinates."""
        return self._limits(self.model.upperPositionLimit, np.inf)

    def _limits(self, values: np.ndarray, fill: float) -> np.ndarray:
        out = np.where(self.bounded, np.asarray(values, dtype=float), fill)
        out.setflags(write=False)
        return out

    @property
    def joint_columns(self) -> tuple[str, ...]:
        """Edge-unit column names: ``<joint>_deg`` (revolute, continuous) or ``<joint>_mm``."""
        return tuple(f"{n}_mm" if k == "prismatic" else f"{n}_deg" for n, k in zip(self.joint_names, self.joint_kinds))

    @property
    def frame_names(self) -> list[str]:
        return [f.name for f in self.model.frames]

    def create_data(self) -> pin.Data:
        """A fresh ``pin.Data`` for this model (one per thread / solver)."""
        return self.model.createData()

    def fk_tool(self, q: np.ndarray) -> pin.SE3:
        """``T_base_tool`` at configuration ``q`` (nq,), a copy."""
        return self.fk_frame(q, self.tool_frame_id)

    def fk_frame(self, q: np.ndarray, frame: int | str) -> pin.SE3:
        """Pose of a frame (index or name) in the base frame at ``q``, a copy."""
        fid = self.frame_id(frame) if isinstance(frame, str) else int(frame)
        pin.forwardKinematics(self.model, self._fk_data, np.asarray(q, dtype=float))
        return pin.updateFramePlacement(self.model, self._fk_data, fid).copy()

    def frame_id(self, name: str) -> int:
        """Index of a frame by name; :class:`FrameNotFound` lists the frames that exist."""
        if not self.model.existFrame(name):
            raise FrameNotFound(name, self.frame_names)
        return int(self.model.getFrameId(name))

    def joint_values(self, q: np.ndarray) -> np.ndarray:
        """One value per joint [rad | m] (continuous joints: their angle in (-pi, pi])."""
        q = np.asarray(q, dtype=float)
        out = np.empty(len(self.joint_names))
        for i, (j, kind) in enumerate(zip(range(1, self.model.njoints), self.joint_kinds)):
            iq = self.model.idx_qs[j]
            out[i] = np.arctan2(q[iq + 1], q[iq]) if kind == "continuous" else q[iq]
        return out

    def q_from_joint_values(self, values: Sequence[float] | np.ndarray) -> np.ndarray:
        """Configuration (nq,) from one value per joint [rad | m]."""
        values = np.asarray(values, dtype=float).reshape(-1)
        if values.shape != (len(self.joint_names),):
            raise InputError(f"expected {len(self.joint_names)} joint values ({', '.join(self.joint_names)}), got {values.size}", value=values.size)
        q = np.empty(self.nq)
        for v, j, kind in zip(values, range(1, self.model.njoints), self.joint_kinds):
            iq = self.model.idx_qs[j]
            if kind == "continuous":
                q[iq], q[iq + 1] = np.cos(v), np.sin(v)
            else:
                q[iq] = v
        return q

    def within_limits(self, q: np.ndarray, tolerance: float = 0.0) -> bool:
        """Whether every bounded coordinate of ``q`` lies within its limits (± ``tolerance``)."""
        q = np.asarray(q, dtype=float)
        return bool((q >= self.lower - tolerance).all() and (q <= self.upper + tolerance).all())

    def random_configuration(self, rng: np.random.Generator) -> np.ndarray:
        """A configuration drawn uniformly within the limits (continuous joints: uniform angle)."""
        values = np.empty(len(self.joint_names))
        for i, (j, kind) in enumerate(zip(range(1, self.model.njoints), self.joint_kinds)):
            iq = self.model.idx_qs[j]
            values[i] = rng.uniform(-np.pi, np.pi) if kind == "continuous" else rng.uniform(self.lower[iq], self.upper[iq])
        return self.q_from_joint_values(values)

    @cached_property
    def visual_model(self) -> pin.GeometryModel:
        """Visual geometry (meshes or primitives), loaded on first use."""
        return self._geometry(pin.GeometryType.VISUAL)

    @cached_property
    def collision_model(self) -> pin.GeometryModel:
        """Collision geometry, loaded on first use."""
        return self._geometry(pin.GeometryType.COLLISION)

    def _geometry(self, kind: pin.GeometryType) -> pin.GeometryModel:
        geom = pin.buildGeomFromUrdf(self.model, str(self.urdf_path), kind, package_dirs=list(self.package_dirs))
        for obj in geom.geometryObjects:
            if obj.parentJoint == 0:
                obj.placement = self.base_placement * obj.placement
        return geom


def _apply_base(model: pin.Model, base: pin.SE3) -> None:
    for j in range(1, model.njoints):
        if model.parents[j] == 0:
            model.jointPlacements[j] = base * model.jointPlacements[j]
    for i in range(1, len(model.frames)):
        frame = model.frames[i]
        if frame.parentJoint == 0:
            frame.placement = base * frame.placement
            model.frames[i] = frame


def load_robot(
    urdf_path: str | Path,
    flange_frame: str,
    head: SensorHead | None = None,
    *,
    package_dirs: Sequence[str | Path] = (),
    name: str | None = None,
    base_placement: pin.SE3 | None = None,
    joint_limits: Mapping[str, tuple[float, float]] | None = None,
    q_home: np.ndarray | Mapping[str, float] | None = None,
    description: str = "",
) -> Robot:
    """Load a URDF as a :class:`Robot` with the frame ``tool`` = flange * ``head.T_flange_tool``.

    Args:
        urdf_path: the URDF file.
        flange_frame: the frame the head is mounted on (e.g. ``tool0``).
        head: the sensor head; ``None`` loads the bundled nominal head.
        package_dirs: folders for ``package://`` mesh names (the URDF's folder is added).
        base_placement: pose of the URDF root in the base frame.
        joint_limits: joint name -> (lower, upper) [rad | m] overriding the URDF.
        q_home: default configuration, (nq,) or joint name -> value [rad | m] (others 0);
            ``pin.neutral`` if ``None``.
    """
    urdf_path = Path(urdf_path)
    if not urdf_path.is_file():
        raise InputError("URDF file not found", path=str(urdf_path))
    if head is None:
        head = load_head(nominal_head_path())
    try:
        model = pin.buildModelFromUrdf(str(urdf_path))
    except (RuntimeError, ValueError) as exc:
        raise InputError(f"cannot parse URDF: {exc}", path=str(urdf_path)) from None
    if model.nq == 0:
        raise InputError("the URDF has no moving joint", path=str(urdf_path))
    kinds = tuple(joint_kind(model.joints[j]) for j in range(1, model.njoints))
    names = tuple(model.names[j] for j in range(1, model.njoints))
    base = pin.SE3.Identity() if base_placement is None else base_placement.copy()
    _apply_base(model, base)
    for joint, (lo, hi) in (joint_limits or {}).items():
        if joint not in names:
            raise InputError(f"joint limit for unknown joint {joint!r}; joints: {', '.join(names)}", column=joint)
        j = model.getJointId(joint)
        if kinds[j - 1] == "continuous":
            raise InputError(f"joint {joint!r} is continuous and takes no position limits", column=joint)
        if not lo <= hi:
            raise InputError(f"joint limits need lower <= upper, got [{lo}, {hi}]", column=joint, value=(lo, hi))
        lower, upper = model.lowerPositionLimit.copy(), model.upperPositionLimit.copy()
        lower[model.idx_qs[j]], upper[model.idx_qs[j]] = lo, hi
        model.lowerPositionLimit, model.upperPositionLimit = lower, upper
    if not model.existFrame(flange_frame):
        raise FrameNotFound(flange_frame, [f.name for f in model.frames])
    if model.existFrame(TOOL_FRAME):
        raise InputError(f"the URDF already has a frame named {TOOL_FRAME!r}", path=str(urdf_path))
    fl = model.frames[model.getFrameId(flange_frame)]
    T_flange_tool = head.T_flange_tool.copy()
    tool = pin.Frame(TOOL_FRAME, fl.parentJoint, model.getFrameId(flange_frame), fl.placement * T_flange_tool, pin.FrameType.OP_FRAME)
    tool_id = int(model.addFrame(tool, False))
    dirs = tuple(dict.fromkeys([*(str(Path(p)) for p in package_dirs), str(urdf_path.parent)]))
    robot = Robot(
        name=name or urdf_path.stem,
        model=model,
        tool_frame_id=tool_id,
        flange_frame=flange_frame,
        T_flange_tool=T_flange_tool,
        head=head,
        urdf_path=urdf_path,
        package_dirs=dirs,
        base_placement=base,
        joint_names=names,
        joint_kinds=kinds,
        q_home=pin.neutral(model),
        description=description,
    )
    return robot if q_home is None else replace(robot, q_home=_home(robot, q_home))


def _home(robot: Robot, q_home: np.ndarray | Mapping[str, float]) -> np.ndarray:
    if isinstance(q_home, Mapping):
        values = robot.joint_values(robot.q_home)
        for joint, value in q_home.items():
            if joint not in robot.joint_names:
                raise InputError(f"home value for unknown joint {joint!r}; joints: {', '.join(robot.joint_names)}", column=f"home.{joint}")
            values[robot.joint_names.index(joint)] = value
        q = robot.q_from_joint_values(values)
    else:
        q = np.array(q_home, dtype=float)
        if q.shape != (robot.nq,):
            raise InputError(f"q_home needs {robot.nq} coordinates, got {q.shape}", value=q.shape)
    if not robot.within_limits(q, 1e-9):
        raise InputError("home configuration outside the joint limits", column="home", value=q.tolist())
    return q


@dataclass(frozen=True)
class CellDescription:
    """A cell file, parsed (edge units already converted to SI).

    Attributes:
        name: the cell's name (as the CLI takes it).
        description: one line.
        path: the TOML file.
        urdf_path: resolved URDF file.
        package_dirs: folders for ``package://`` meshes.
        flange: flange frame name.
        head_path: the head file.
        base_placement: URDF root in the base frame.
        joint_limits: joint -> (lower, upper) [rad | m].
        home: joint -> value [rad | m].
    """

    name: str
    description: str
    path: Path
    urdf_path: Path
    package_dirs: tuple[str, ...]
    flange: str
    head_path: Path
    base_placement: pin.SE3
    joint_limits: Mapping[str, tuple[float, float]]
    home: Mapping[str, float]


def _joint_key(key: str, path: str) -> tuple[str, float]:
    if key.endswith("_deg"):
        return key[:-4], np.pi / 180.0
    if key.endswith("_mm"):
        return key[:-3], 1e-3
    raise InputError("joint keys end in _deg or _mm", path=path, column=key)


def _numbers(value: Any, n: int, path: str, column: str) -> np.ndarray:
    try:
        arr = np.array(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise InputError(f"expected {n} numbers", path=path, column=column, value=value) from None
    if arr.shape != (n,) or not np.all(np.isfinite(arr)):
        raise InputError(f"expected {n} finite numbers", path=path, column=column, value=value)
    return arr


def _resolve_urdf(spec: str, folder: Path, path: str) -> tuple[Path, tuple[str, ...]]:
    if spec.startswith(ERD_PREFIX):
        share = example_robot_data_share()
        urdf = share / "example-robot-data" / spec[len(ERD_PREFIX) :]
        dirs: tuple[str, ...] = (str(share),)
    else:
        urdf = Path(spec) if Path(spec).is_absolute() else folder / spec
        dirs = (str(urdf.parent),)
    if not urdf.is_file():
        raise InputError(f"URDF not found: {urdf}", path=path, column="urdf", value=spec)
    return urdf, dirs


def read_cell(path: str | Path) -> CellDescription:
    """Parse a cell TOML file (see the module docstring)."""
    path = Path(path)
    p = str(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise InputError(f"cannot read cell file: {exc.strerror}", path=p) from None
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"invalid TOML: {exc}", path=p) from None
    for key in data:
        if key not in _CELL_KEYS:
            raise InputError(f"unknown key {key!r}; allowed: {', '.join(sorted(_CELL_KEYS))}", path=p, column=key)
    for key in ("urdf", "flange"):
        if not isinstance(data.get(key), str):
            raise InputError(f"missing or non-text key {key!r}", path=p, column=key)
    urdf, dirs = _resolve_urdf(data["urdf"], path.parent, p)
    if "head" in data:
        head = Path(str(data["head"]))
        head = head if head.is_absolute() else path.parent / head
    else:
        head = nominal_head_path()
    base_table = data.get("base", {})
    base = pose_from_xyzabc(
        _numbers(base_table.get("xyz_mm", [0, 0, 0]), 3, p, "base.xyz_mm") * 1e-3,
        np.deg2rad(_numbers(base_table.get("abc_deg", [0, 0, 0]), 3, p, "base.abc_deg")),
    )
    limits = {}
    for key, value in data.get("joint_limits", {}).items():
        joint, scale = _joint_key(key, p)
        lo, hi = _numbers(value, 2, p, f"joint_limits.{key}") * scale
        limits[joint] = (float(lo), float(hi))
    home = {}
    for key, value in data.get("home", {}).items():
        joint, scale = _joint_key(key, p)
        home[joint] = float(_numbers(value, 1, p, f"home.{key}")[0] * scale)
    return CellDescription(
        name=str(data.get("name", path.stem)),
        description=str(data.get("description", "")),
        path=path,
        urdf_path=urdf,
        package_dirs=dirs,
        flange=data["flange"],
        head_path=head,
        base_placement=base,
        joint_limits=limits,
        home=home,
    )


def list_cells() -> tuple[CellDescription, ...]:
    """Every cell bundled in ``robots/``, sorted by name."""
    cells = [read_cell(f) for f in sorted(robots_dir().glob("*.toml")) if _is_cell(f)]
    return tuple(sorted(cells, key=lambda c: c.name))


def _is_cell(path: Path) -> bool:
    """Cell files name a URDF; head files (``[paper]``/``[[beam]]``) do not."""
    try:
        return "urdf" in tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError):
        return False


def cell_names() -> tuple[str, ...]:
    """Names of the bundled cells."""
    return tuple(c.name for c in list_cells())


def load_cell(cell: str | Path | CellDescription) -> Robot:
    """A bundled cell by name, a cell TOML file by path, or a parsed description -> :class:`Robot`."""
    if isinstance(cell, CellDescription):
        desc = cell
    elif Path(cell).suffix == ".toml" and Path(cell).is_file():
        desc = read_cell(cell)
    else:
        cells = {c.name: c for c in list_cells()}
        if str(cell) not in cells:
            raise InputError(f"unknown cell {cell!r}; cells: {', '.join(cells)}", column="cell", value=str(cell))
        desc = cells[str(cell)]
    head = load_head(desc.head_path)
    return load_robot(
        desc.urdf_path,
        desc.flange,
        head,
        package_dirs=desc.package_dirs,
        name=desc.name,
        base_placement=desc.base_placement,
        joint_limits=desc.joint_limits,
        q_home=desc.home or None,
        description=desc.description,
    )
