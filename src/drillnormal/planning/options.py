"""The settings of posture planning: the objective (:data:`OBJECTIVES`, minimized) and the
constraints, steps and tolerances of the spin and track searches (SI units)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, get_args

from ..errors import InputError
from .stiffness import DEFAULT_THRUST

__all__ = ["OBJECTIVES", "Objective", "PostureOptions"]

Objective = Literal["stiffness", "margin", "manipulability", "keep"]
OBJECTIVES: tuple[Objective, ...] = get_args(Objective)


@dataclass(frozen=True)
class PostureOptions:
    """How to plan (SI units).

    Attributes:
        objective: one of :data:`OBJECTIVES`.
        thrust: drilling thrust along the tool axis [N].
        margin: smallest admissible distance of a revolute joint to its limits [rad].
        clearance: smallest admissible clearance [m].
        spin_range: largest spin from the programmed one [rad] (0: the programmed spin).
        max_spin_step: largest spin change between neighbouring holes [rad] (``None``: free).
        grid_step: the coarse spin grid [rad].
        tolerance: refinement of the optimum [rad] (track: [m] as well).
        track_range: track positions tried around the programmed one [m] (track cells).
        track_step: the largest spacing of the track grid [m].
        min_gain: a move must improve the objective by more than this fraction of the
            programmed posture's value ...
        min_gain_abs: ... and (``stiffness``) by more than this deflection [m].
        singularity_margin: smallest admissible angle of the elbow from stretched / folded and
            of the wrist from A5 = 0 [rad] (closed-form arms).
    """

    objective: Objective = "keep"
    thrust: float = DEFAULT_THRUST
    margin: float = math.radians(5.0)
    clearance: float = 0.010
    spin_range: float = math.pi
    max_spin_step: float | None = math.radians(30.0)
    grid_step: float = math.radians(20.0)
    tolerance: float = math.radians(0.1)
    track_range: float = 1.0
    track_step: float = 0.3
    min_gain: float = 0.02
    min_gain_abs: float = 5e-6
    singularity_margin: float = math.radians(10.0)

    def __post_init__(self) -> None:
        if self.objective not in OBJECTIVES:
            raise InputError(
                f"unknown posture objective {self.objective!r}; "
                f"choose from {', '.join(OBJECTIVES)}",
                column="--posture",
                value=self.objective,
            )
        for name in ("thrust", "grid_step", "tolerance", "track_step"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise InputError(f"{name} must be finite and > 0", column=name, value=value)
        for name in ("margin", "clearance", "spin_range", "track_range", "min_gain"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise InputError(f"{name} must be finite and >= 0", column=name, value=value)
        if not (math.isfinite(self.min_gain_abs) and self.min_gain_abs >= 0.0):
            raise InputError("min_gain_abs must be >= 0", column="min_gain_abs")
        if not 0.0 <= self.singularity_margin < 0.5 * math.pi:
            raise InputError(
                "singularity_margin must lie in [0, 90) deg",
                column="singularity_margin",
                value=self.singularity_margin,
            )
        if self.spin_range > math.pi + 1e-12:
            raise InputError("spin_range must be <= pi", column="spin_range", value=self.spin_range)
        if self.max_spin_step is not None and not self.max_spin_step > 0.0:
            raise InputError("max_spin_step must be > 0", column="max_spin_step")
