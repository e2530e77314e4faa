"""Posture planning for drilling: the spin about the drill axis (and the track) chosen for
stiffness, joint margins or manipulability, with the configuration, margins and clearance kept.

Drilling fixes the tip and the drill axis, so the tool pose is
:math:`T(\\varphi) = T\\,R_z(\\varphi)` for a free spin :math:`\\varphi` (relative to the
programmed pose), and on a track cell the track position :math:`e` is free too. For each value
the arm's posture is the IK solution in the target's branch (the closed form's branch, i.e. KUKA
Status / ABB cfx), its 2π representatives following the nearest solution; other arms continue
the local IK from a neighbouring spin.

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

Search per target: a grid of ``grid_step`` over the spin range (continuation outward from the
programmed spin), then Brent's bounded minimization to ``tolerance`` around the best grid points
in turn, checking the clearance at the refined optimum (the expensive test) until one passes;
when the refined optimum does not clear but its grid point does, the optimum lies on the
clearance limit, found by bisection to ``tolerance``. On a track cell the closed form's reach
gives every run of track positions where the elbow keeps its margin
(:meth:`SingularityModel.track_intervals`; a target near the shoulder is reached from both sides
of it); a grid of at most ``track_step`` over each at the best spin, the admissible ends of the
grid's admissible runs (joint margins, reach) by bisection, Brent's method around the best
track point that clears, the clearance limit by bisection when the refined one does not clear,
then the spin refined again there (:data:`TRACK_ROUNDS` rounds). Along a program with
``max_spin_step`` (default 30°), the grid choice is made jointly by dynamic programming
(:mod:`drillnormal.planning.smoothing`), then each spin is refined inside the window its
neighbours leave; on a track cell each target is planned inside the window its predecessor
leaves.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Literal, get_args

import numpy as np
import pinocchio as pin
from scipy.optimize import minimize_scalar

from ..errors import InputError
from ..ik import IKOptions, IKSolver
from ..robots import Robot
from .collision import Clearance, CollisionScene
from .singularity import SingularityModel, condition_number
from .smoothing import dynamic_programme
from .stiffness import DEFAULT_THRUST, StiffnessModel

__all__ = [
    "OBJECTIVES",
    "Objective",
    "PlannedPosture",
    "PostureOptions",
    "PosturePlanner",
]

Objective = Literal["stiffness", "margin", "manipulability", "keep"]
OBJECTIVES: tuple[Objective, ...] = get_args(Objective)
PostureStatus = Literal["ok", "collision", "joint_limit", "singular", "unreachable"]
_TWO_PI = 2.0 * math.pi
TRACK_ROUNDS = 2  #: rounds of (track, then spin) on a track cell
WINDOW_SUBDIVISIONS = 4  #: sub-grid between grid points where the clearance blocks
WINDOW_ITERATIONS = 20  #: Brent's iterations on the clearance there
_TIE = 1e-9  #: objective values this close (relative) are a tie: the smallest move wins
Window = tuple[float, float]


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


_Found = tuple[Point, Clearance]


class PosturePlanner:
    """Plans the drilling postures of one robot (one per thread).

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
        self._flat = False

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
            point.manipulability = _manipulability(J)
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

    # --- one target ----------------------------------------------------------------------------
    def grid(
        self,
        T: pin.SE3,
        q_start: np.ndarray,
        track: float | None = None,
        bounds: Window | None = None,
    ) -> list[Point]:
        """The spin grid of a target inside ``bounds`` (default: the spin range; its ends and
        the programmed spin included), continued outward from the programmed spin."""
        o = self.options
        lo, hi = bounds if bounds is not None else self.bounds()
        n = int(math.floor(o.spin_range / o.grid_step + 1e-9))
        spins = {k * o.grid_step for k in range(-n, n + 1)} | {lo, hi, o.spin_range, -o.spin_range}
        if o.spin_range >= math.pi - 1e-9:  # the full circle: -pi and pi are one spin
            spins = {s for s in spins if s > -math.pi + 1e-9} | (
                {lo} if lo <= -math.pi + 1e-9 else set()
            )
        family = self.family(T, q_start, track)
        q0 = family(0.0, q_start)
        inside = lo - 1e-12 <= 0.0 <= hi + 1e-12
        points = {0.0: self.measure(Point(0.0, track, q0)) if inside else Point(0.0, track, q0)}
        for direction in (1, -1):
            ref = q0 if q0 is not None else q_start
            for s in sorted((s for s in spins if s * direction > 0), key=abs):
                q = family(s, ref)
                point = Point(s, track, q)
                if lo - 1e-12 <= s <= hi + 1e-12:
                    self.measure(point)
                points[s] = point
                ref = q if q is not None else ref
        return [points[s] for s in sorted(points) if lo - 1e-12 <= s <= hi + 1e-12]

    def refine(self, T: pin.SE3, best: Point, low: float, high: float) -> Point:
        """The objective's minimum over spins in ``[low, high]`` around ``best`` (Brent's
        bounded method, to ``tolerance``); ``best`` if nothing there is better."""
        assert best.q is not None
        ref = best.q
        family = self.family(T, ref, best.track)
        seen: list[Point] = []

        def value(s: float) -> float:
            point = self.measure(Point(float(s), best.track, family(float(s), ref)))
            seen.append(point)
            return point.value if math.isfinite(point.value) else 1e300

        if high - low > self.options.tolerance:
            minimize_scalar(value, bounds=(low, high), method="bounded",
                            options={"xatol": self.options.tolerance})  # fmt: skip
        return _best_of([best, *seen], best)

    def _boundary(self, T: pin.SE3, inside: Point, outside: Point) -> Point:
        """Bisection between an admissible posture and a better one that does not clear: the
        admissible posture nearest the clearance boundary (to ``tolerance``)."""
        assert inside.q is not None
        family = self.family(T, inside.q, inside.track)
        good, bad = inside, outside
        while abs(bad.spin - good.spin) > self.options.tolerance:
            s = 0.5 * (good.spin + bad.spin)
            assert good.q is not None
            point = self.measure(Point(s, good.track, family(s, good.q)))
            if self._clears(point, T):
                good = point
            else:
                bad = point
        return good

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
        blocked: list[_Found] = []
        points = [*points, *self._edges(T, points), *self._windows(T, points)]
        found = self._best_admissible(T, points, (lo, hi), blocked)
        if k is not None:
            if found is None:
                found = self._other_tracks(T, q_start, (lo, hi), blocked)
            if found is not None:
                found = self._search_track(T, found, (lo, hi), e0)  # type: ignore[arg-type]
        if keep is not None and self._clears(keep, T):
            if found is None or not keep.value - found[0].value > self.threshold(keep.value):
                return self._planned(keep, self._clearance(keep, T), T, kept=True)
        if found is None:
            return self._failure(T, q_start, blocked)
        return self._planned(found[0], found[1], T)

    def _edges(self, T: pin.SE3, points: Sequence[Point]) -> list[Point]:
        """The admissible ends (to ``tolerance``, by bisection) of the grid's admissible runs
        where the objective falls toward the end: an optimum on a joint-margin or singularity
        limit, which the grid and Brent's method inside the run would miss."""
        ordered = sorted(points, key=lambda p: p.spin)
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
                out.append(self._limit(T, p, ordered[j].spin))
        return out

    def _windows(self, T: pin.SE3, points: Sequence[Point]) -> list[Point]:
        """Spins that clear between neighbouring grid points where one does not clear: the
        admissible window may be narrower than the grid. Searched only where the grid's
        objective there beats every grid point that clears: :data:`WINDOW_SUBDIVISIONS`
        sub-grid points, then Brent's method on the clearance (at most
        :data:`WINDOW_ITERATIONS` evaluations) around the clearest one; the points that clear
        are returned."""
        o = self.options
        ordered = sorted(
            (p for p in points if p.q is not None and math.isfinite(p.value)),
            key=lambda p: p.spin,
        )
        if len(ordered) < 2:
            return []
        clears = [self._clearance(p, T).distance >= o.clearance for p in ordered]
        best = min((p.value for p, c in zip(ordered, clears) if c), default=math.inf)
        out: list[Point] = []
        for (a, ca), (b, cb) in zip(zip(ordered, clears), zip(ordered[1:], clears[1:])):
            if (ca and cb) or b.spin - a.spin > 1.5 * o.grid_step or b.spin - a.spin <= o.tolerance:
                continue
            if not min(a.value, b.value) < best - _TIE * abs(best):
                continue
            out.extend(self._window(T, a, b))
        return out

    def _window(self, T: pin.SE3, a: Point, b: Point) -> list[Point]:
        """The clearing postures found between grid points ``a`` and ``b`` (see
        :meth:`_windows`)."""
        o = self.options
        assert a.q is not None
        family = self.family(T, a.q, a.track)
        sub: list[Point] = [a]
        ref = a.q
        for k in range(1, WINDOW_SUBDIVISIONS):
            s = a.spin + (b.spin - a.spin) * k / WINDOW_SUBDIVISIONS
            p = self.measure(Point(s, a.track, family(s, ref)))
            ref = p.q if p.q is not None else ref
            sub.append(p)
        sub.append(b)

        def distance(p: Point) -> float:
            if p.q is None or not math.isfinite(p.value):
                return -math.inf
            return self._clearance(p, T).distance

        found = [p for p in sub[1:-1] if distance(p) >= o.clearance]
        if found:
            return found
        i = max(range(len(sub)), key=lambda k: distance(sub[k]))
        if not math.isfinite(distance(sub[i])):
            return []
        low, high = sub[max(i - 1, 0)].spin, sub[min(i + 1, len(sub) - 1)].spin
        start = sub[i]
        assert start.q is not None
        fam = self.family(T, start.q, start.track)
        seen: list[Point] = []

        def negative(s: float) -> float:
            p = self.measure(Point(float(s), start.track, fam(float(s), start.q)))  # type: ignore[arg-type]
            seen.append(p)
            d = distance(p)
            return -d if math.isfinite(d) else 1e300

        minimize_scalar(negative, bounds=(low, high), method="bounded",
                        options={"xatol": o.tolerance, "maxiter": WINDOW_ITERATIONS})  # fmt: skip
        return [p for p in seen if distance(p) >= o.clearance]

    def _limit(self, T: pin.SE3, inside: Point, spin_out: float) -> Point:
        """Bisection from an admissible posture toward an inadmissible spin: the last
        admissible posture (to ``tolerance``)."""
        assert inside.q is not None
        good, bad = inside, spin_out
        while abs(bad - good.spin) > self.options.tolerance:
            s = 0.5 * (good.spin + bad)
            assert good.q is not None
            point = self.measure(
                Point(s, good.track, self.family(T, good.q, good.track)(s, good.q))
            )
            if point.q is not None and math.isfinite(point.value):
                good = point
            else:
                bad = s
        return good

    def _best_admissible(
        self, T: pin.SE3, points: Sequence[Point], bounds: Window, blocked: list[_Found]
    ) -> _Found | None:
        """Grid points in order of objective (ties: the smallest move): the first that clears
        is refined around; the refined optimum is taken if it clears, else the clearance limit
        between the two."""
        step = self.options.grid_step
        self._flat = _flat(points)  # a spin-invariant objective (the spindle on the last axis)
        for p in _ranked(points):
            c = self._clearance(p, T)
            if c.distance < self.options.clearance:
                blocked.append((p, c))
                continue
            low, high = max(p.spin - step, bounds[0]), min(p.spin + step, bounds[1])
            fine = p if self._flat else self.refine(T, p, low, high)
            if fine is p or fine.q is None:
                return p, c
            if self._clears(fine, T):
                return fine, self._clearance(fine, T)
            edge = self._boundary(T, p, fine)  # the optimum lies on the clearance limit
            return edge, self._clearance(edge, T)
        return None

    def _other_tracks(
        self, T: pin.SE3, q_start: np.ndarray, bounds: Window, blocked: list[_Found]
    ) -> _Found | None:
        """The programmed track position admits no spin: the spin grids at other track
        positions (``track_step`` apart, nearest first), the first that admits one."""
        assert self.track_coordinate is not None
        for e in self._track_grid(float(q_start[self.track_coordinate]), None)[1:]:
            found = self._best_admissible(T, self.grid(T, q_start, e, bounds), bounds, blocked)
            if found is not None:
                return found
        return None

    def _track_grid(self, e0: float, runs: Sequence[Window] | None) -> list[float]:
        """Track positions at most ``track_step`` apart over each of ``runs`` (its ends
        included; default: the limits), within ``track_range`` of ``e0``; ``e0`` first, then
        outward."""
        o, k = self.options, self.track_coordinate
        assert k is not None
        lo = max(float(self.robot.lower[k]), e0 - o.track_range)
        hi = min(float(self.robot.upper[k]), e0 + o.track_range)
        values = {e0}
        for a, b in [(lo, hi)] if runs is None else runs:
            a, b = max(lo, a), min(hi, b)
            if b < a:
                continue
            n = max(1, int(math.ceil((b - a) / o.track_step - 1e-9)))
            values |= {float(v) for v in np.linspace(a, b, n + 1)}
        return sorted(values, key=lambda e: (abs(e - e0), e))

    def _search_track(self, T: pin.SE3, found: _Found, bounds: Window, e0: float) -> _Found:
        """Rounds of: the track over every run of it where the elbow keeps its margin (the
        closed form's reach, :meth:`SingularityModel.track_intervals`) at the spin found -- a
        grid, the admissible ends of its admissible runs (joint margins, reach), then Brent's
        method around the best grid point that clears, or the clearance limit when the refined
        optimum does not clear --, then the spin refined at that track."""
        o = self.options
        k = self.track_coordinate
        assert k is not None
        for _ in range(TRACK_ROUNDS):
            p, _c = found
            assert p.q is not None and p.track is not None
            span = 2.0 * o.track_range + abs(p.track - e0)
            runs = self.singular.track_intervals(p.q, T, k, o.singularity_margin, span)
            tracks = self._track_grid(e0, runs)
            points = self._track_points(T, p, tracks)
            points += self._track_edges(T, points)
            best = found
            ordered = sorted({_track_of(q) for q in points})
            for cand in _ranked(points):
                if cand.value >= best[0].value:
                    break
                if not self._clears(cand, T):
                    continue
                best = (cand, self._clearance(cand, T))
                i = ordered.index(_track_of(cand))
                low, high = ordered[max(i - 1, 0)], ordered[min(i + 1, len(ordered) - 1)]
                fine = self._refine_track(T, cand, low, high)
                if fine is not cand:
                    if not self._clears(fine, T):  # the optimum lies on the clearance limit
                        fine = self._track_boundary(T, cand, fine)
                    if fine is not cand and fine.value < cand.value:
                        best = (fine, self._clearance(fine, T))
                break
            p = best[0]
            low, high = max(p.spin - o.grid_step, bounds[0]), min(p.spin + o.grid_step, bounds[1])
            fine = p if self._flat else self.refine(T, p, low, high)
            if fine is not p and self._clears(fine, T):
                best = (fine, self._clearance(fine, T))
            if best[0] is found[0]:
                break
            found = best
        return found

    def _at_track(self, T: pin.SE3, ref: Point, e: float) -> Point:
        """The posture at ``ref``'s spin and track ``e``, continued from ``ref``'s."""
        assert ref.q is not None
        return self.measure(Point(ref.spin, e, self.family(T, ref.q, e)(ref.spin, ref.q)))

    def _track_edges(self, T: pin.SE3, points: Sequence[Point]) -> list[Point]:
        """The admissible ends (to ``tolerance``, by bisection) of the track grid's admissible
        runs where the objective falls toward the end: an optimum on a joint-margin limit or
        the reach, which the grid and Brent's method inside the run would miss."""
        ordered = sorted(points, key=_track_of)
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
                inside, outside = p, _track_of(ordered[j])
                while abs(outside - _track_of(inside)) > self.options.tolerance:
                    e = 0.5 * (_track_of(inside) + outside)
                    point = self._at_track(T, inside, e)
                    if point.q is not None and math.isfinite(point.value):
                        inside = point
                    else:
                        outside = e
                if inside is not p:
                    out.append(inside)
        return out

    def _track_boundary(self, T: pin.SE3, inside: Point, outside: Point) -> Point:
        """Bisection over the track between an admissible posture and a better one that does
        not clear: the admissible posture nearest the clearance limit (to ``tolerance``)."""
        good, bad = inside, outside
        while abs(_track_of(bad) - _track_of(good)) > self.options.tolerance:
            point = self._at_track(T, good, 0.5 * (_track_of(good) + _track_of(bad)))
            if self._clears(point, T):
                good = point
            else:
                bad = point
        return good

    def _track_points(self, T: pin.SE3, p: Point, tracks: Sequence[float]) -> list[Point]:
        """The postures at spin ``p.spin`` at every track position, continued outward from
        ``p``'s."""
        assert p.q is not None and p.track is not None
        out, e_p = [p], p.track
        for direction in (1, -1):
            ref = p.q
            ahead = [e for e in tracks if (e - e_p) * direction > 0]
            for e in sorted(ahead, key=lambda e: abs(e - e_p)):
                q = self.family(T, ref, e)(p.spin, ref)
                out.append(self.measure(Point(p.spin, e, q)))
                ref = q if q is not None else ref
        return out

    def _refine_track(self, T: pin.SE3, best: Point, low: float, high: float) -> Point:
        """Brent's method over the track in ``[low, high]`` at ``best``'s spin."""
        assert best.q is not None
        ref, spin = best.q, best.spin
        seen: list[Point] = []

        def value(e: float) -> float:
            point = self.measure(Point(spin, float(e), self.family(T, ref, float(e))(spin, ref)))
            seen.append(point)
            return point.value if math.isfinite(point.value) else 1e300

        if high - low > self.options.tolerance:
            minimize_scalar(value, bounds=(low, high), method="bounded",
                            options={"xatol": self.options.tolerance})  # fmt: skip
        return _best_of([best, *seen], best)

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
            p.manipulability = _manipulability(J)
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

    def _failure(self, T: pin.SE3, q_start: np.ndarray, blocked: list[_Found]) -> PlannedPosture:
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


def _spin(angle: float) -> pin.SE3:
    """A rotation by ``angle`` [rad] about the tool's z axis (the drill axis)."""
    c, s = math.cos(angle), math.sin(angle)
    return pin.SE3(np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]), np.zeros(3))


def _manipulability(J: np.ndarray) -> float:
    """Yoshikawa's :math:`\\sqrt{\\det(J J^T)}`."""
    return float(np.sqrt(max(np.linalg.det(J @ J.T), 0.0)))


def _move(p: Point, reference: Point | None = None) -> float:
    """How far a posture moves from the programmed one (spin [rad], track [m] from
    ``reference``'s)."""
    track = 0.0
    if reference is not None and p.track is not None and reference.track is not None:
        track = abs(p.track - reference.track)
    return abs(p.spin) + track


def _track_of(p: Point) -> float:
    """A track point's track position [m]."""
    assert p.track is not None
    return p.track


def _ranked(points: Sequence[Point]) -> list[Point]:
    """The admissible points by objective, ties (within :data:`_TIE`) by the smallest spin."""
    finite = [p for p in points if p.q is not None and math.isfinite(p.value)]
    if not finite:
        return []
    scale = max(abs(p.value) for p in finite) or 1.0
    return sorted(finite, key=lambda p: (round(p.value / (scale * _TIE)), abs(p.spin)))


def _flat(points: Sequence[Point]) -> bool:
    """Whether every admissible grid point has the same objective (within :data:`_TIE`): the
    objective does not depend on the spin, so no refinement can gain."""
    values = [p.value for p in points if p.q is not None and math.isfinite(p.value)]
    if len(values) < 3:
        return False
    return max(values) - min(values) <= _TIE * max(max(abs(v) for v in values), 1e-300)


def _best_of(points: Sequence[Point], reference: Point) -> Point:
    """The best of ``points`` (ties: the smallest move from the programmed posture)."""
    finite = [p for p in points if p.q is not None and math.isfinite(p.value)]
    if not finite:
        return reference
    v = min(p.value for p in finite)
    tie = _TIE * max(abs(v), 1e-300)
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


def with_options(planner: PosturePlanner, **changes: object) -> PosturePlanner:
    """A planner for the same robot with some options changed (shares the IK solver)."""
    return PosturePlanner(planner.robot, replace(planner.options, **changes), planner.solver)  # type: ignore[arg-type]
