"""Posture planning for drilling: the spin about the drill axis (and the track) chosen for
stiffness, joint margins or manipulability, with the configuration, margins and clearance kept.

Drilling fixes the tip and the drill axis, so the tool pose is
:math:`T(\\varphi) = T\\,R_z(\\varphi)` for a free spin :math:`\\varphi` (relative to the
programmed pose), and on a track cell the track position :math:`e` is free too
(:mod:`drillnormal.planning.space`).

Objectives (:data:`OBJECTIVES`, minimized): ``stiffness`` -- the tip deflection :math:`|\\delta|`
under the thrust (:mod:`drillnormal.planning.stiffness`); ``margin`` -- minus the smallest
distance of a joint to its limits; ``manipulability`` -- minus Yoshikawa's measure; ``keep`` --
the programmed spin. Admissible: joint margins >= ``margin``, clearance >= ``clearance``
(:mod:`drillnormal.planning.collision`), elbow and wrist >= ``singularity_margin`` from their
singular values (:mod:`drillnormal.planning.singularity`), :math:`|\\varphi| \\le`
``spin_range`` (and inside a smoothing window).

**Keep unless it pays**: the programmed posture (spin 0, the programmed track position) is kept
when it is admissible and the best posture found improves the objective by no more than
``max(min_gain |f_keep|, min_gain_abs)`` (the absolute part for ``stiffness`` only, [m]); among
postures of equal objective the smallest move wins.

Search per target: the spin search (:mod:`drillnormal.planning.spin`), then on a track cell the
track search from the spin found (:mod:`drillnormal.planning.track`). Along a program with
``max_spin_step`` (default 30°), the grid choice is made jointly by dynamic programming
(:mod:`drillnormal.planning.smoothing`), then each spin is refined inside the window its
neighbours leave; on a track cell each target is planned inside the window its predecessor
leaves.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np
import pinocchio as pin

from .collision import Clearance
from .options import OBJECTIVES, Objective, PostureOptions
from .singularity import condition_number
from .smoothing import dynamic_programme
from .space import Found, Point, Window, manipulability
from .track import TrackSearch

__all__ = [
    "OBJECTIVES",
    "Objective",
    "PlannedPosture",
    "Point",
    "PostureOptions",
    "PosturePlanner",
]

PostureStatus = Literal["ok", "collision", "joint_limit", "singular", "unreachable"]


@dataclass(frozen=True)
class PlannedPosture:
    """The posture chosen for one target, with the figures it was chosen by.

    Attributes:
        status: ``ok``; ``collision`` / ``joint_limit`` / ``singular`` when no admissible
            posture exists; ``unreachable`` when no spin reaches the target in its branch.
        detail: what blocks (the colliding pair, the joint), or why the posture was kept.
        spin: spin relative to the programmed pose [rad].
        track: the track position [m] (``None``: no track).
        q: the configuration (``None`` unless reached).
        T_base_tool: the tool pose at ``q``.
        deflection: :math:`|\\delta_{lin}|` under the thrust [m] (NaN without stiffness).
        tilt_under_load: :math:`|\\delta_{ang}|` [rad].
        margin: smallest distance of a revolute joint to its limits [rad].
        manipulability: Yoshikawa's measure.
        clearance: the smallest distance and its pair.
        evaluations: postures evaluated for this target.
        singularity: the smaller angle of elbow and wrist from their singular values [rad].
        condition: the condition number of the tool Jacobian.
        kept: the programmed posture, kept because no move paid (keep unless it pays).
    """

    status: PostureStatus
    detail: str
    spin: float
    track: float | None
    q: np.ndarray | None
    T_base_tool: pin.SE3 | None
    deflection: float = math.nan
    tilt_under_load: float = math.nan
    margin: float = math.nan
    manipulability: float = math.nan
    clearance: Clearance = field(default_factory=lambda: Clearance(math.inf, ""))
    evaluations: int = 0
    singularity: float = math.nan
    condition: float = math.nan
    kept: bool = False

    @property
    def ok(self) -> bool:
        """Whether an admissible posture was found."""
        return self.status == "ok"


class PosturePlanner(TrackSearch):
    """Plans the drilling postures of one robot (one per thread).

    Args:
        robot: the arm (its ``[joint_stiffness]`` for ``stiffness``, its obstacles).
        options: the plan's settings.
        solver: the IK solver to use (default: a new global one).
    """

    # --- one target ----------------------------------------------------------------------------
    def plan(
        self,
        T: pin.SE3,
        q_start: np.ndarray,
        window: Window | None = None,
        grid: Sequence[Point] | None = None,
    ) -> PlannedPosture:
        """The best admissible posture of one target; ``q_start`` gives its branch and the
        programmed track position.

        Args:
            T: the programmed (corrected) tool pose.
            q_start: a configuration in the target's branch (its nominal solution).
            window: spins allowed [rad] (smoothing); default: the whole spin range.
            grid: the target's spin grid over the whole range, if already measured.
        """
        self.evaluations, self._why = 0, set()
        if self.options.objective == "keep":
            return self._keep(T, q_start)
        k = self.track_coordinate
        e0 = None if k is None else float(q_start[k])
        lo, hi = self.bounds(window)
        if grid is None:
            points = self.grid(T, q_start, e0, (lo, hi))
        else:
            points = [p for p in grid if lo - 1e-12 <= p.spin <= hi + 1e-12]
        keep = next((p for p in points if p.spin == 0.0), None)
        blocked: list[Found] = []
        points = [*points, *self._edges(T, points), *self._windows(T, points)]
        found = self._best_admissible(T, points, (lo, hi), blocked)
        if k is not None:
            if found is None:
                found = self._other_tracks(T, q_start, (lo, hi), blocked)
            if found is not None:
                found = self._search_track(T, found, (lo, hi), e0)  # type: ignore[arg-type]
                if not self._flat:
                    found = self._joint_search(T, q_start, found, (lo, hi), e0)  # type: ignore[arg-type]
        if keep is not None and self._clears(keep, T):
            if found is None or not keep.value - found[0].value > self.threshold(keep.value):
                return self._planned(keep, self._clearance(keep, T), T, kept=True)
        if found is None:
            return self._failure(T, q_start, blocked)
        return self._planned(found[0], found[1], T)

    def _keep(self, T: pin.SE3, q_start: np.ndarray) -> PlannedPosture:
        """The programmed spin, its figures reported (no constraint enforced)."""
        point = self.measure(Point(0.0, None, self.posture(T, 0.0, q_start)))
        if point.q is None:
            return PlannedPosture("unreachable", "the branch does not reach", 0.0, None, None, None)
        return self._planned(point, self._clearance(point, T), T, kept=True)

    def _planned(self, p: Point, c: Clearance, T: pin.SE3, kept: bool = False) -> PlannedPosture:
        assert p.q is not None
        r = self.robot
        J = pin.computeFrameJacobian(r.model, self._data, p.q, r.tool_frame_id, pin.LOCAL)
        if math.isnan(p.manipulability):
            p.manipulability = manipulability(J)
        if math.isnan(p.singularity) and self.singular.known:
            p.singularity = self.singular.distance(p.q).smallest
        track = None if self.track_coordinate is None else float(p.q[self.track_coordinate])
        return PlannedPosture(
            status="ok",
            detail="kept: no move pays" if kept else "",
            spin=p.spin,
            track=track,
            q=p.q,
            T_base_tool=self.robot.fk_tool(p.q),
            deflection=p.deflection,
            tilt_under_load=p.tilt,
            margin=p.margin,
            manipulability=p.manipulability,
            clearance=c,
            evaluations=self.evaluations,
            singularity=p.singularity,
            condition=condition_number(J),
            kept=kept,
        )

    def _failure(self, T: pin.SE3, q_start: np.ndarray, blocked: list[Found]) -> PlannedPosture:
        if blocked:
            p, c = min(blocked, key=lambda b: -b[1].distance)
            detail = f"{c.pair} at {c.distance * 1e3:.1f} mm (best clearance over the spins)"
            return PlannedPosture("collision", detail, p.spin, None, None, None, clearance=c)
        if "joint_limit" in self._why or "singular" not in self._why:
            return PlannedPosture(
                "joint_limit", self._limit_detail(T, q_start), 0.0, None, None, None
            )
        margin = math.degrees(self.options.singularity_margin)
        detail = (
            f"every spin leaves the elbow or the wrist within {margin:.1f} deg of a singularity"
        )
        return PlannedPosture("singular", detail, 0.0, None, None, None)

    def _limit_detail(self, T: pin.SE3, q_start: np.ndarray) -> str:
        q = self.posture(T, 0.0, q_start)
        if q is None:
            return "no spin of the target's branch within the limits"
        r = self.robot
        m = self._revolute & np.isfinite(r.lower)
        gaps = np.where(m, np.minimum(q - r.lower, r.upper - q), np.inf)
        k = int(np.argmin(gaps))
        i = next(i for i, j in enumerate(r.joint_ids) if r.model.idx_qs[j] == k)
        return (
            f"every spin leaves a joint within {math.degrees(self.options.margin):.1f} deg of a "
            f"limit ({r.joint_names[i]} at the programmed spin)"
        )

    # --- a program -----------------------------------------------------------------------------
    def plan_program(
        self,
        targets: Sequence[tuple[pin.SE3, np.ndarray]],
        progress: Callable[[int, int], None] | None = None,
    ) -> list[PlannedPosture]:
        """Every target's posture; with ``max_spin_step`` neighbouring spins stay that close
        (jointly on a 6-axis arm, each inside its predecessor's window on a track)."""
        step = self.options.max_spin_step
        out: list[PlannedPosture] = []
        if step is not None and self.options.objective != "keep" and self.track_coordinate is None:
            out = self._smoothed(targets, step)
            if progress is not None:
                progress(len(targets), len(targets))
            return out
        for i, (T, q) in enumerate(targets):
            window = None
            if step is not None and out and out[-1].ok and self.options.objective != "keep":
                window = (out[-1].spin - step, out[-1].spin + step)
            out.append(self.plan(T, q, window))
            if progress is not None:
                progress(i + 1, len(targets))
        return out

    def _smoothed(
        self, targets: Sequence[tuple[pin.SE3, np.ndarray]], step: float
    ) -> list[PlannedPosture]:
        """Dynamic programming over the spin grids (a move costs the target's ``min_gain``
        threshold), then refinement inside the neighbours' windows (every neighbouring pair
        ends at most ``step`` apart)."""
        grids, costs = [], []
        for T, q in targets:
            points = self.grid(T, q)
            keep = next((p for p in points if p.spin == 0.0), None)
            bonus = (
                self.threshold(keep.value) if keep is not None and self._clears(keep, T) else 0.0
            )
            cost = [
                (p.value + (bonus if p.spin != 0.0 else 0.0)) if self._clears(p, T) else math.inf
                for p in points
            ]
            grids.append(points)
            costs.append(np.array(cost))
        # the chain: targets with an admissible grid spin (one that has none must not cut it)
        chain = [i for i, c in enumerate(costs) if np.isfinite(c).any()]
        picked = dynamic_programme(
            [costs[i] for i in chain], [np.array([p.spin for p in grids[i]]) for i in chain], step
        )
        choice: list[int | None] = [None] * len(targets)
        for i, k in zip(chain, picked):
            choice[i] = k
        out: list[PlannedPosture] = []
        previous: float | None = None  # the last planned spin (a failed hole does not reset it)
        half = 0.5 * self.options.grid_step
        for i, ((T, q), k) in enumerate(zip(targets, choice)):
            if k is None:
                window = None if previous is None else (previous - step, previous + step)
                out.append(self.plan(T, q, window, grids[i] if window is None else None))
                previous = out[-1].spin if out[-1].ok else previous
                continue
            chosen = grids[i][k].spin
            low, high = chosen - half, chosen + half
            if previous is not None:
                low, high = max(low, previous - step), min(high, previous + step)
            nxt = next((j for j in range(i + 1, len(choice)) if choice[j] is not None), None)
            if nxt is not None:
                s_next = grids[nxt][choice[nxt]].spin  # type: ignore[index]
                low, high = max(low, s_next - step), min(high, s_next + step)
            planned = self.plan(T, q, (low, high), grids[i])
            if not planned.ok:
                p = grids[i][k]
                planned = self._planned(p, self._clearance(p, T), T, kept=p.spin == 0.0)
            out.append(planned)
            previous = planned.spin
        return out


def with_options(planner: PosturePlanner, **changes: object) -> PosturePlanner:
    """A planner for the same robot with some options changed (shares the IK solver)."""
    return PosturePlanner(planner.robot, replace(planner.options, **changes), planner.solver)  # type: ignore[arg-type]
