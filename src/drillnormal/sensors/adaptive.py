"""The paper's adaptive alignment, online: measure -> normal -> corrected posture -> move ->
measure again.

Each round estimates the outward normal from a live reading set
(:func:`drillnormal.normal.estimate_normal`), turns the tool about its tip by the minimal
rotation bringing :math:`z_{tool}` onto :math:`-n` (:func:`drillnormal.posture.target_pose`),
and moves there; it stops when the measured θ is under ``tol`` or after ``max_rounds``
corrections.

On a curved panel a plane through the four spots is tilted against the tangent plane at
the tool-axis point (the chord bias), so one shot leaves a residual error; the iteration
removes it, because the spots become symmetric about the axis as the tool comes square,
and there the plane fit is exact. Passing the known shape (``shape=CylinderShape(...)``)
removes the bias in the first round already.

The loop knows nothing of ports or robots: it takes ``measure()`` (readings ``(4,)`` [m] or
anything with ``.h`` and ``.status``, e.g. a :class:`~drillnormal.sensors.bus.ReadingSet`) and
``move(T_base_tool_target) -> T_base_tool_reached``. :class:`IdealMover` reaches every target;
:class:`IkMover` runs the project's IK on a robot cell and reports the FK of the result.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from ..errors import DrillNormalError, InputError
from ..head import SensorHead
from ..normal import NormalMethod, NormalStatus, Shape, estimate_normal
from ..posture import target_pose

__all__ = [
    "AlignmentResult",
    "AlignmentStep",
    "IdealMover",
    "IkMover",
    "align",
    "simulated_alignment",
]

Measure = Callable[[], Any]
Move = Callable[[pin.SE3], pin.SE3]


@dataclass(frozen=True)
class AlignmentStep:
    """One measurement of the loop and the correction it led to.

    Attributes:
        T_base_tool: the pose the readings were taken at.
        h: readings ``(4,)`` [m], NaN where missing.
        reading_status: per-sensor status of the readings (``"ok"`` when not reported).
        normal_tool: estimated outward normal ``(3,)`` in the tool frame (NaN on failure).
        theta: measured misalignment [rad].
        normal_status: the estimate's status (its text: ``ok``, ``three_beam: ...``,
            ``failed: ...``).
        T_base_target: the corrected pose commanded after it (None if the loop stopped here).
        theta_true: misalignment from ground truth [rad] (simulation only; NaN otherwise).
        theta_sigma: 1-sigma uncertainty of ``theta`` from the reading noise [rad] (0 if not given).
    """

    T_base_tool: pin.SE3
    h: np.ndarray
    reading_status: tuple[str, ...]
    normal_tool: np.ndarray
    theta: float
    normal_status: NormalStatus
    T_base_target: pin.SE3 | None
    theta_true: float = float("nan")
    theta_sigma: float = 0.0


@dataclass(frozen=True)
class AlignmentResult:
    """The loop's record.

    Attributes:
        steps: every measurement, in order (``rounds + 1`` of them when it ran through).
        converged: the last measured θ is under the tolerance.
        rounds: corrections made (moves).
        tol: the tolerance [rad].
        reason: ``"converged"``, ``"max rounds"`` or why it stopped (a failed estimate).
    """

    steps: tuple[AlignmentStep, ...]
    converged: bool
    rounds: int
    tol: float
    reason: str

    @property
    def theta(self) -> float:
        """Last measured θ [rad]."""
        return self.steps[-1].theta if self.steps else float("nan")

    @property
    def T_base_tool(self) -> pin.SE3:
        """The pose reached last."""
        return self.steps[-1].T_base_tool

    @property
    def thetas(self) -> np.ndarray:
        """Measured θ of every step [rad]."""
        return np.array([s.theta for s in self.steps])

    @property
    def thetas_true(self) -> np.ndarray:
        """Ground-truth θ of every step [rad] (NaN outside simulation)."""
        return np.array([s.theta_true for s in self.steps])


def _readings(value: Any) -> tuple[np.ndarray, tuple[str, ...]]:
    h = np.asarray(getattr(value, "h", value), dtype=float).reshape(-1)
    if h.shape != (4,):
        raise InputError(f"measure() must give 4 readings, got shape {h.shape}", column="h")
    status = tuple(getattr(value, "status", ("ok",) * 4))
    return h, status


def align(
    head: SensorHead,
    measure: Measure,
    move: Move,
    T_base_tool: pin.SE3,
    *,
    tol: float = np.deg2rad(0.02),
    max_rounds: int = 3,
    shape: Shape | Callable[[pin.SE3], Shape | None] | None = None,
    method: NormalMethod = "plane",
    truth: Callable[[], float] | None = None,
    sigma_h: float | None = None,
    confidence: float = 2.0,
    max_theta: float | None = None,
    stops: tuple[type[BaseException], ...] = (),
) -> AlignmentResult:
    """Run the adaptive alignment loop.

    Args:
        head: the (calibrated) sensor head.
        measure: takes one reading set at the current pose.
        move: drives the tool to a target pose and returns the pose reached.
        T_base_tool: the pose the tool is at now.
        tol: stop when the measured θ is below this [rad].
        max_rounds: most corrections to make.
        shape: the panel's known shape (tool frame), or a function of the pose giving it;
            None fits a plane.
        method: ``"plane"`` or ``"paper"`` (see :func:`~drillnormal.normal.estimate_normal`).
        truth: optional ground-truth θ [rad] at the current pose (simulation), recorded per step.
        sigma_h: 1-sigma noise of each reading of a set [m] (e.g. accuracy / sqrt(samples)); when
            given, the loop stops only once :math:`\\theta + k\\,\\sigma_\\theta <` ``tol``, with
            :math:`\\sigma_\\theta` propagated from ``sigma_h`` through the estimate (finite
            differences), so noise cannot stop it early.
        confidence: ``k`` of that test.
        max_theta: a measured θ above this [rad] stops the loop before any move (a wrong
            frame, a bump, a sensor off the skin: nothing that a correction should follow).
        stops: errors of these types raised by ``measure`` or ``move`` end the loop with their
            text as the reason (e.g. a robot driver's ``DriverStopped``), keeping the steps.

    .. math:: T_{k+1} = \\operatorname{move}\\big(T_k\\,(R_{min}(e_z, -\\hat n_k), 0)\\big)
    """
    if not isinstance(max_rounds, int) or max_rounds < 0:
        raise InputError(
            "max_rounds must be an integer >= 0", column="max_rounds", value=max_rounds
        )
    if not tol > 0.0:
        raise InputError("tol must be > 0", column="tol", value=tol)
    T = pin.SE3(T_base_tool)
    steps: list[AlignmentStep] = []
    for k in range(max_rounds + 1):
        try:
            h, rstatus = _readings(measure())
        except stops as exc:
            return AlignmentResult(tuple(steps), False, k, tol, str(exc))
        shape_k = shape(T) if callable(shape) else shape
        # the loop measures again after every move: a curved skin's plane-fit residual and a
        # first standoff off the skin are what it works through, not faults
        est = estimate_normal(
            head, h, method=method, shape=shape_k, max_residual=None, standoff=None
        )
        n, theta, nstatus = est.normal_tool[0], float(est.theta[0]), est.statuses[0]
        theta_true = float(truth()) if truth is not None else float("nan")
        sigma = (
            _theta_sigma(head, h, est.beams_used[0], method, shape_k, sigma_h)
            if sigma_h and est.ok[0]
            else 0.0
        )
        good = theta + confidence * sigma < tol
        done = not est.ok[0] or good or k == max_rounds
        target = None if done else target_pose(T, n).T_base_tool
        steps.append(AlignmentStep(T, h, rstatus, n, theta, nstatus, target, theta_true, sigma))
        if not est.ok[0]:
            return AlignmentResult(
                tuple(steps),
                False,
                k,
                tol,
                f"no normal: {nstatus} (readings: {', '.join(rstatus)})",
            )
        if good:
            return AlignmentResult(tuple(steps), True, k, tol, "converged")
        if max_theta is not None and theta > max_theta:
            steps[-1] = AlignmentStep(T, h, rstatus, n, theta, nstatus, None, theta_true, sigma)
            reason = (
                f"theta {np.rad2deg(theta):.4f} deg is above the limit of "
                f"{np.rad2deg(max_theta):.4f} deg"
            )
            return AlignmentResult(tuple(steps), False, k, tol, reason)
        if target is None:
            break
        try:
            T = pin.SE3(move(target))
        except stops as exc:
            return AlignmentResult(tuple(steps), False, k, tol, str(exc))
    return AlignmentResult(tuple(steps), False, max_rounds, tol, "max rounds")


def _theta_sigma(
    head: SensorHead,
    h: np.ndarray,
    used: np.ndarray,
    method: NormalMethod,
    shape: Shape | None,
    sigma_h: float,
) -> float:
    """1-sigma of θ [rad] for independent reading noise ``sigma_h`` [m]: central differences of
    θ1, θ2 in each used reading:

    .. math::
        \\sigma_\\theta = \\sigma_h \\sqrt{\\|\\nabla\\theta_1\\|^2 + \\|\\nabla\\theta_2\\|^2}
    """
    step = 1e-6  # [m]
    rows = np.repeat(h[None, :], 8, axis=0)
    for i in range(4):
        rows[2 * i, i] += step
        rows[2 * i + 1, i] -= step
    est = estimate_normal(head, rows, method=method, shape=shape, max_residual=None, standoff=None)
    d1 = (est.theta1[0::2] - est.theta1[1::2]) / (2 * step)
    d2 = (est.theta2[0::2] - est.theta2[1::2]) / (2 * step)
    grad = np.where(used, np.hypot(d1, d2), 0.0)
    return float(sigma_h * np.sqrt(np.sum(np.nan_to_num(grad) ** 2)))


class IdealMover:
    """A robot that reaches every target exactly; ``on_reached(T)`` is told each pose
    (e.g. :meth:`~drillnormal.workpiece.Scene.set_pose`, which moves the virtual head)."""

    def __init__(self, on_reached: Callable[[pin.SE3], None] | None = None) -> None:
        self.on_reached = on_reached
        self.targets: list[pin.SE3] = []

    def __call__(self, T_base_target: pin.SE3) -> pin.SE3:
        """Reach ``T_base_target`` exactly (recorded in :attr:`targets`); returns it."""
        self.targets.append(pin.SE3(T_base_target))
        if self.on_reached is not None:
            self.on_reached(pin.SE3(T_base_target))
        return pin.SE3(T_base_target)


class IkMover:
    """A simulated arm: each target goes through the project's IK, the head moves with the FK
    of the joint solution (what a real controller would reach), ``on_reached`` is told that pose.

    Args:
        robot: a :class:`drillnormal.robots.Robot` (e.g. ``load_cell("ur10")``).
        q: the arm's current joint vector.
        on_reached: called with the reached tool pose.
        solve: ``solve(robot, T_base_target, q) -> q_new``; default: :func:`drillnormal.ik.solve_ik`
            (raises :class:`~drillnormal.errors.DrillNormalError` when it does not converge).
    """

    def __init__(
        self,
        robot: Any,
        q: np.ndarray,
        on_reached: Callable[[pin.SE3], None] | None = None,
        solve: Callable[[Any, pin.SE3, np.ndarray], np.ndarray] | None = None,
    ) -> None:
        self.robot, self.q, self.on_reached = robot, np.array(q, dtype=float), on_reached
        self._solve = solve or _default_ik
        self.history: list[np.ndarray] = [self.q.copy()]

    @property
    def T_base_tool(self) -> pin.SE3:
        """The tool pose at the arm's current joints (FK)."""
        return pin.SE3(self.robot.fk_tool(self.q))

    def __call__(self, T_base_target: pin.SE3) -> pin.SE3:
        """Solve the IK of ``T_base_target`` from the current joints, move there; returns the
        pose reached (FK of the solution)."""
        self.q = np.array(self._solve(self.robot, pin.SE3(T_base_target), self.q), dtype=float)
        self.history.append(self.q.copy())
        T = self.T_base_tool
        if self.on_reached is not None:
            self.on_reached(T)
        return T


def _default_ik(robot: Any, T_base_target: pin.SE3, q: np.ndarray) -> np.ndarray:
    """:func:`drillnormal.ik.solve_ik` from the current joints; a failed solve is not executed."""
    from ..ik import solve_ik

    result = solve_ik(robot, T_base_target, q)
    if not result.converged:
        raise DrillNormalError(
            f"IK found no solution for the corrected pose ({result.reason}; "
            f"{result.position_error * 1e3:.3g} mm, "
            f"{np.rad2deg(result.orientation_error):.3g} deg off)"
        )
    return result.q


def simulated_alignment(
    head: SensorHead,
    surface_spec: str,
    *,
    T_base_tool: pin.SE3 | None = None,
    mover: Callable[[Callable[[pin.SE3], None]], Move] | None = None,
    samples: int = 16,
    baudrate: int | None = 115200,
    transport: str = "tcp",
    noise: float | None = None,
    seed: int = 0,
    timeout: float = 0.2,
    known_shape: bool = False,
    **align_kwargs: Any,
) -> AlignmentResult:
    """The loop end to end against the simulator: four virtual sensors, the serial bus, a robot.

    The surface ``surface_spec`` (:func:`~drillnormal.workpiece.parse_surface`) is given in
    the tool frame of the start pose and then stays fixed in the base frame while the head moves.

    Args:
        head: the head (the simulated sensors and the estimate both use it).
        surface_spec: e.g. ``"cylinder:radius_mm=500,axis=1,0,0,tilt_deg=5,azimuth_deg=90"``.
        T_base_tool: start pose (default identity).
        mover: ``mover(on_reached) -> move``; default :class:`IdealMover`.
        samples: samples averaged per reading set.
        baudrate: emulated line speed [bit/s] (None: no pacing).
        transport: ``"tcp"`` (127.0.0.1) or ``"pty"``.
        noise: reading noise [m] (default: the head's sensor accuracy).
        seed: noise seed.
        timeout: bus reply timeout [s].
        known_shape: give the estimate the surface's true shape at each pose (a CAD model).
        **align_kwargs: passed to :func:`align`; ``sigma_h`` defaults to the simulated noise over
            the square root of ``samples``.
    """
    from ..workpiece import Scene
    from .bus import SensorBus
    from .simulator import SensorSimulator

    T0 = pin.SE3.Identity() if T_base_tool is None else pin.SE3(T_base_tool)
    scene = Scene.from_tool_spec(head, surface_spec, T0)
    if transport not in ("tcp", "pty"):
        raise InputError("transport is 'tcp' or 'pty'", column="transport", value=transport)
    start = SensorSimulator.tcp if transport == "tcp" else SensorSimulator.pty
    move = (mover or IdealMover)(scene.set_pose)
    with (
        start(scene, baudrate=baudrate, noise=noise, seed=seed) as sim,
        SensorBus(sim.urls, baudrate=baudrate or 115200, timeout=timeout) as bus,
    ):
        if known_shape:
            align_kwargs["shape"] = scene.shape_at
        align_kwargs.setdefault(
            "sigma_h", (head.sensor.accuracy if noise is None else noise) / np.sqrt(samples)
        )
        return align(head, lambda: bus.read(samples), move, T0, truth=scene.theta, **align_kwargs)
