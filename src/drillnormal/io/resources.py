"""Where the bundled data (cells, heads, URDFs) live: the ``drillnormal.robots_data`` package."""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

__all__ = ["NOMINAL_HEAD_FILE", "robots_dir"]

NOMINAL_HEAD_FILE = "paper_nominal_head.toml"


def robots_dir() -> Path:
    """The folder of the bundled ``robots/`` data (inside the installed package)."""
    return Path(str(files("drillnormal.robots_data")))


def nominal_head_path() -> Path:
    """The bundled nominal paper head file."""
    return robots_dir() / NOMINAL_HEAD_FILE
