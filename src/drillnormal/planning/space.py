"""The postures of one target: the tool pose :math:`T(\\varphi) = T\\,R_z(\\varphi)` for a free
spin :math:`\\varphi` about the drill axis (relative to the programmed pose) and, on a track cell,
a free track position :math:`e`; each posture evaluated (:class:`Point`) for the objective and
its constraints.

For each value the arm's posture is the IK solution in the target's branch (the closed form's
branch, i.e. KUKA Status / ABB cfx), its 2π representatives following the nearest solution;
other arms continue the local IK from a neighbouring spin. A posture is admissible when its joint
margins are >= ``margin``, its elbow and wrist >= ``singularity_margin`` from their singular
values (:mod:`drillnormal.planning.singularity`) and its clearance >= ``clearance``
(:mod:`drillnormal.planning.collision`, the expensive test, made last and cached).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from scipy.optimize import minimize_scalar

from ..errors import InputError
from ..ik import IKOptions, IKSolver
from ..robots import Robot
from .collision import Clearance, CollisionScene
from .options import PostureOptions
from .singularity import SingularityModel
from .stiffness import StiffnessModel

__all__ = [
    "TIE",
    "Found",
    "Point",
    "PostureSpace",
    "Window",
    "best_of",
    "falling_ends",
    "flat",
    "manipulability",
    "ranked",
    "track_of",
]

_TWO_PI = 2.0 * math.pi
TIE = 1e-9  #: objective values this close (relative) are a tie: the smallest move wins
Window = tuple[float, float]


@dataclass
class Point:
    """One evaluated posture (spin, track) of a target."""

    spin: float
    track: float | None
    q: np.ndarray | None
    value: float = math.inf  # the objective (inf: no admissible posture)
    deflection: float = math.nan
    tilt: float = math.nan
    margin: float = math.nan
    manipulability: float = math.nan
    singularity: float = math.nan
    clearance: Clearance | None = None


Found = tuple[Point, Clearance]


class PostureSpace:
    """The postures of one robot's targets, evaluated (one per thread); the searches
    (:class:`~drillnormal.planning.spin.SpinSearch`,
    :class:`~drillnormal.planning.track.TrackSearch`) and the planner build on it.

    Args:
        robot: the arm (its ``[joint_stiffness]`` for ``stiffness``, its obstacles).
        options: the plan's settings.
        solver: the IK solver to use (default: a new global one).
    """

    def __init__(
        self, robot: Robot, options: PostureOptions | None = None, solver: IKSolver | None = None
    ) -> None:
        self.robot = robot
        self.options = options or PostureOptions()
        self.solver = solver or IKSolver(robot)
        self._local = IKSolver(robot, IKOptions(mode="local", local_restarts=0, max_iterations=30))
        self.stiffness = StiffnessModel(robot) if robot.joint_stiffness else None
        if self.options.objective == "stiffness" and self.stiffness is None:
            raise InputError(
                f"cell {robot.name!r} has no [joint_stiffness]: the stiffness objective needs one",
                column="--posture",
                value="stiffness",
            )
        self.scene = CollisionScene(robot)
        structure = self.solver.structure if self.solver.analytic is not None else None
        self.singular = SingularityModel(robot, structure)
        self._data = robot.create_data()
        self._revolute = np.zeros(robot.nq, dtype=bool)
        for j, kind in zip(robot.joint_ids, robot.joint_kinds):  # mimic joints left out
            self._revolute[robot.model.idx_qs[j]] = kind == "revolute"
        self.track_coordinate = self._track_coordinate()
        self.evaluations = 0
        self._why: set[str] = set()
        self._flat = False  # a spin-invariant objective (found by the spin search)

    def _track_coordinate(self) -> int | None:
        prismatic = [
            int(self.robot.model.idx_qs[j])
            for j, k in zip(self.robot.joint_ids, self.robot.joint_kinds)
            if k == "prismatic"
        ]
        structure = self.solver.structure
        if len(prismatic) == 1 and structure.prefix and self.solver.analytic is not None:
            return prismatic[0]
        return None

    # --- one posture ---------------------------------------------------------------------------
    def posture(
        self, T: pin.SE3, spin: float, q_ref: np.ndarray, track: float | None = None
    ) -> np.ndarray | None:
        """The configuration of the target ``T`` spun by ``spin`` [rad] (track at ``track``),
        in the branch of ``q_ref`` and nearest it; ``None`` when that branch cannot reach it."""
        return self.family(T, q_ref, track)(spin, q_ref)

    def family(
        self, T: pin.SE3, q_branch: np.ndarray, track: float | None = None
    ) -> Callable[[float, np.ndarray], np.ndarray | None]:
        """``(spin, q_ref) -> q`` for one target and track position, in ``q_branch``'s branch
        (the branch and the arm base are worked out once)."""
        q_branch = q_branch.copy()
        if track is not None and self.track_coordinate is not None:
            q_branch[self.track_coordinate] = track
        analytic = self.solver.analytic
        if analytic is None:

            def numeric(spin: float, q_ref: np.ndarray) -> np.ndarray | None:
                res = self._local.solve(T * _spin(spin), q_ref)
                return res.q.copy() if res.converged else None

            return numeric
        label = analytic.label_of(q_branch)
        T_arm = analytic.arm_base(q_branch).actInv(T)

        def closed(spin: float, q_ref: np.ndarray) -> np.ndarray | None:
            ref = analytic.arm_angles(q_ref)
            branches = analytic.branches(T_arm * _spin(spin), ref, want=label)
            if not branches:
                return None
            q_arm = _nearest_turn(branches[0].q_arm, ref, analytic)
            return None if q_arm is None else analytic.with_arm_angles(q_branch, q_arm)

        return closed

    def brent(
        self, best: Point, low: float, high: float, point_at: Callable[[float], Point]
    ) -> Point:
        """The objective's minimum over one coordinate in ``[low, high]`` (Brent's bounded
        method, to ``tolerance``), ``point_at(x)`` giving the posture at ``x``; ``best`` if
        nothing there is better."""
        seen: list[Point] = []

        def value(x: float) -> float:
            point = self.measure(point_at(float(x)))
            seen.append(point)
            return point.value if math.isfinite(point.value) else 1e300

        if high - low > self.options.tolerance:
            minimize_scalar(value, bounds=(low, high), method="bounded",
                            options={"xatol": self.options.tolerance})  # fmt: skip
        return best_of([best, *seen], best)

    def measure(self, point: Point) -> Point:
        """Fill in the figures of a posture (not its clearance) and its objective value
        (``inf`` when a joint margin or the singularity margin is not kept)."""
        self.evaluations += 1
        q = point.q
        if q is None:
            return point
        o, r = self.options, self.robot
        J = pin.computeFrameJacobian(r.model, self._data, q, r.tool_frame_id, pin.LOCAL)
        point.margin = self._margin(q)
        if o.objective == "manipulability":
            point.manipulability = manipulability(J)
        if self.stiffness is not None:
            d = self.stiffness.deflection(q, o.thrust, J)
            point.deflection, point.tilt = d.distance, d.tilt
        if self.singular.known:
            point.singularity = self.singular.distance(q).smallest
        if point.margin < o.margin:
            self._why.add("joint_limit")
            point.value = math.inf
        elif point.singularity < o.singularity_margin:
            self._why.add("singular")
            point.value = math.inf
        elif o.objective == "stiffness":
            point.value = point.deflection
        elif o.objective == "margin":
            point.value = -point.margin
        elif o.objective == "manipulability":
            point.value = -point.manipulability
        else:
            point.value = abs(point.spin)
        return point

    def _margin(self, q: np.ndarray) -> float:
        r = self.robot
        m = self._revolute & np.isfinite(r.lower)
        if not m.any():
            return math.inf
        return float(np.min(np.minimum(q[m] - r.lower[m], r.upper[m] - q[m])))

    def _clearance(self, point: Point, T: pin.SE3) -> Clearance:
        if point.clearance is None:
            assert point.q is not None
            point.clearance = self.scene.clearance(point.q, T)
        return point.clearance

    def _clears(self, point: Point, T: pin.SE3) -> bool:
        return (
            point.q is not None
            and math.isfinite(point.value)
            and self._clearance(point, T).distance >= self.options.clearance
        )

    def threshold(self, keep_value: float) -> float:
        """How much a move must gain over the programmed posture's objective ``keep_value``."""
        o = self.options
        absolute = o.min_gain_abs if o.objective == "stiffness" else 0.0
        return max(o.min_gain * abs(keep_value), absolute)

    def bounds(self, window: Window | None = None) -> Window:
        """The spins allowed [rad]: the spin range, inside ``window`` if given."""
        r = self.options.spin_range
        lo, hi = -r, r
        if window is not None:
            lo, hi = max(lo, window[0]), min(hi, window[1])
            if lo > hi:  # a window outside the range: its nearest end
                lo = hi = min(max(window[0], -r), r)
        return lo, hi


def _spin(angle: float) -> pin.SE3:
    """A rotation by ``angle`` [rad] about the tool's z axis (the drill axis)."""
    c, s = math.cos(angle), math.sin(angle)
    return pin.SE3(np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]), np.zeros(3))


def manipulability(J: np.ndarray) -> float:
    """Yoshikawa's :math:`\\sqrt{\\det(J J^T)}`."""
    return float(np.sqrt(max(np.linalg.det(J @ J.T), 0.0)))


def _move(p: Point, reference: Point | None = None) -> float:
    """How far a posture moves from the programmed one (spin [rad], track [m] from
    ``reference``'s)."""
    track = 0.0
    if reference is not None and p.track is not None and reference.track is not None:
        track = abs(p.track - reference.track)
    return abs(p.spin) + track


def track_of(p: Point) -> float:
    """A track point's track position [m]."""
    assert p.track is not None
    return p.track


def falling_ends(
    points: Sequence[Point], key: Callable[[Point], float]
) -> list[tuple[Point, Point]]:
    """The ends of a grid's admissible runs (ordered by ``key``) where the objective falls
    toward the end: ``(the admissible end, its inadmissible neighbour)``. An optimum on a
    joint-margin, singularity or reach limit lies between the two."""
    ordered = sorted(points, key=key)
    good = [p.q is not None and math.isfinite(p.value) for p in ordered]
    out = []
    for i, p in enumerate(ordered):
        if not good[i]:
            continue
        for j, k in ((i - 1, i + 1), (i + 1, i - 1)):
            if not 0 <= j < len(ordered) or good[j]:
                continue
            if 0 <= k < len(ordered) and good[k] and ordered[k].value <= p.value:
                continue  # rising toward the end: no optimum there
            out.append((p, ordered[j]))
    return out


def ranked(points: Sequence[Point]) -> list[Point]:
    """The admissible points by objective, ties (within :data:`TIE`) by the smallest spin."""
    finite = [p for p in points if p.q is not None and math.isfinite(p.value)]
    if not finite:
        return []
    scale = max(abs(p.value) for p in finite) or 1.0
    return sorted(finite, key=lambda p: (round(p.value / (scale * TIE)), abs(p.spin)))


def flat(points: Sequence[Point]) -> bool:
    """Whether every admissible grid point has the same objective (within :data:`TIE`): the
    objective does not depend on the spin, so no refinement can gain."""
    values = [p.value for p in points if p.q is not None and math.isfinite(p.value)]
    if len(values) < 3:
        return False
    return max(values) - min(values) <= TIE * max(max(abs(v) for v in values), 1e-300)


def best_of(points: Sequence[Point], reference: Point) -> Point:
    """The best of ``points`` (ties: the smallest move from the programmed posture)."""
    finite = [p for p in points if p.q is not None and math.isfinite(p.value)]
    if not finite:
        return reference
    v = min(p.value for p in finite)
    tie = TIE * max(abs(v), 1e-300)
    best = min((p for p in finite if p.value <= v + tie), key=lambda p: _move(p))
    if math.isfinite(reference.value) and reference.value <= best.value + tie:
        return reference
    return best


def _nearest_turn(q_arm: np.ndarray, ref: np.ndarray, analytic: object) -> np.ndarray | None:
    """Each joint's ``q + 2 pi k`` nearest ``ref`` inside its limits (``None``: none fits)."""
    lo, hi = analytic._lo_list, analytic._hi_list  # type: ignore[attr-defined]
    out = []
    for v, r, a, b in zip(q_arm.tolist(), ref.tolist(), lo, hi):
        k = round((r - v) / _TWO_PI)
        best = None
        for t in (v + _TWO_PI * k, v + _TWO_PI * (k - 1), v + _TWO_PI * (k + 1)):
            if a - 1e-9 <= t <= b + 1e-9 and (best is None or abs(t - r) < abs(best - r)):
                best = t
        if best is None:
            return None
        out.append(min(max(best, a), b))
    return np.array(out)
