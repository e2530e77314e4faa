"""The online loop end to end on one machine: a controller simulator (KUKA RSI or ABB EGM)
moving a cell, the project's driver answering it, four live sensors over TCP reading a tilted
panel that stays put while the simulated arm moves the head, and :func:`online_align`.

:func:`online_run` gives what the issue's figures need: rounds to θ < tol, the tool tip's
largest excursion from where it started (the correction turns about the tip), every answer's
latency against the cycle, the controller's count of answers in the cycle and with a wrong
counter, and the largest step between consecutive commands (no jump).

:func:`echo_latency` is the baseline measured in the same run: the same UDP exchange answered
by a bare echo (no parsing, no ramp), so the driver's own share of the cycle shows as a ratio.
"""

from __future__ import annotations

import socket
import threading
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin

from ..drivers.base import CorrectionLimits, latency_figures
from ..drivers.connect import DEFAULT_CYCLE, open_driver, start_simulator
from ..drivers.online import DriverMover, online_align
from ..drivers.simulator import RobotFaults

__all__ = ["OnlineRun", "echo_latency", "online_run"]


@dataclass
class _TipWatch:
    """Told the tool pose every cycle: moves the live sensors' scene, keeps the tip's excursion."""

    scene: Any
    p0: np.ndarray
    max_tip: float = 0.0
    poses: int = 0
    lock: threading.Lock = field(default_factory=threading.Lock)

    def __call__(self, T: pin.SE3) -> None:
        self.scene.set_pose(T)
        with self.lock:
            self.max_tip = max(self.max_tip, float(np.linalg.norm(T.translation - self.p0)))
            self.poses += 1


@dataclass(frozen=True)
class OnlineRun:
    """What one online alignment did (SI units).

    Attributes:
        protocol: ``"rsi"`` or ``"egm"``.
        mode: the driver's mode.
        result: the loop's :class:`~drillnormal.sensors.adaptive.AlignmentResult`.
        theta_true: the true misalignment at the end [rad].
        tip_excursion: the tip's largest distance from its start during the run [m].
        latency: :func:`~drillnormal.drivers.base.latency_figures` of the driver's answers.
        sent, answered_in_cycle, late, wrong_counter: the controller's counts.
        max_joint_step: the largest change of the axes the controller applied between cycles
            [rad] (a late answer is dropped, so the next one applies two steps).
        max_step_sent: the largest change between two answers the driver sent (an axis in joint
            mode, the turn in pose mode) [rad].
        stopped: why the driver held (None if it never did).
    """

    protocol: str
    mode: str
    result: Any
    theta_true: float
    tip_excursion: float
    latency: dict[str, float]
    sent: int
    answered_in_cycle: int
    late: int
    wrong_counter: int
    max_joint_step: float
    max_step_sent: float
    stopped: str | None


def online_run(
    protocol: str,
    cell: str = "kr210",
    *,
    surface: str = "plane:tilt_deg=2,azimuth_deg=30",
    mode: str = "joint",
    cycle: float = DEFAULT_CYCLE,
    faults: RobotFaults | None = None,
    limits: CorrectionLimits | None = None,
    samples: int = 16,
    tol: float = float(np.deg2rad(0.02)),
    rounds: int = 3,
    seed: int = 0,
    during: Any = None,
) -> OnlineRun:
    """One hole aligned online against the simulators.

    Args:
        protocol: ``"rsi"`` (axis corrections, or Cartesian with ``mode="pose"``) or ``"egm"``.
        cell: a bundled 6-axis cell.
        surface: the panel in the start pose's tool frame
            (:func:`~drillnormal.workpiece.parse_surface`).
        mode: ``"joint"`` or ``"pose"``.
        cycle: the controller's cycle [s].
        faults: link faults of the controller.
        limits: the driver's limits.
        samples: samples per reading set.
        tol: θ tolerance [rad].
        rounds: most corrections.
        seed: seeds of the sensor noise and the faults.
        during: ``during(sim, sensors)`` called once the loop runs its first move (a fault test
            injects there), from a thread.
    """
    from ..io.headfile import load_head
    from ..io.resources import nominal_head_path
    from ..robots import load_cell
    from ..sensors.bus import SensorBus
    from ..sensors.simulator import SensorSimulator
    from ..workpiece import Scene

    robot = load_cell(cell)
    head = robot.head if robot.head is not None else load_head(nominal_head_path())
    q0 = robot.q_home
    T0 = robot.fk_tool(q0)
    scene = Scene.from_tool_spec(head, surface, T0)
    watch = _TipWatch(scene, T0.translation.copy())
    rsi_config = None
    if protocol == "rsi":
        rsi_config = "axis" if mode == "joint" else "cartesian"
    kw: dict[str, Any] = {"rsi_config": rsi_config, "cycle": cycle, "limits": limits}
    if protocol == "egm":
        kw["egm_mode"] = mode
    with open_driver(f"{protocol}://127.0.0.1:0", **kw) as driver:
        sim = start_simulator(
            protocol,
            robot,
            q0,
            driver.address,
            rsi_config=rsi_config,
            cycle=cycle,
            faults=faults,
            seed=seed,
            on_pose=watch,
            egm_mode=mode if protocol == "egm" else None,
        )
        try:
            with (
                SensorSimulator.tcp(scene, baudrate=None, seed=seed) as sensors,
                SensorBus(sensors.urls, timeout=0.2) as bus,
            ):
                mover = DriverMover(driver, robot, settle_timeout=20.0)
                if during is not None:
                    threading.Timer(0.0, during, (sim, sensors)).start()
                result = online_align(
                    head,
                    lambda: bus.read(samples),
                    mover,
                    tol=tol,
                    max_rounds=rounds,
                    sigma_h=head.sensor.accuracy / np.sqrt(samples),
                )
        finally:
            sim.close()
        return OnlineRun(
            protocol,
            driver.mode,
            result,
            float(scene.theta()),
            watch.max_tip,
            latency_figures(np.asarray(driver.latencies), cycle),
            sim.sent,
            sim.answered_in_cycle,
            sim.late,
            sim.wrong_counter,
            sim.max_joint_step,
            driver.max_step_sent,
            driver.stopped,
        )


def echo_latency(
    cycles: int = 500, cycle: float = DEFAULT_CYCLE, size: int = 400
) -> dict[str, float]:
    """Latencies of a bare UDP echo thread answering a sender every ``cycle`` [s] with
    ``size``-byte datagrams: the floor any driver on this machine starts from."""
    server = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    server.bind(("127.0.0.1", 0))
    server.settimeout(0.5)
    client = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    client.bind(("127.0.0.1", 0))
    client.settimeout(cycle)
    lat: list[float] = []
    done = threading.Event()

    def serve() -> None:
        while not done.is_set():
            try:
                data, sender = server.recvfrom(65535)
            except OSError:
                continue
            t = time.monotonic()
            server.sendto(data, sender)
            lat.append(time.monotonic() - t)

    th = threading.Thread(target=serve, daemon=True)
    th.start()
    payload = b"x" * size
    t_next = time.monotonic()
    for _ in range(cycles):
        t_next += cycle
        client.sendto(payload, server.getsockname())
        try:
            client.recvfrom(65535)
        except OSError:
            pass
        pause = t_next - time.monotonic()
        if pause > 0:
            time.sleep(pause)
    done.set()
    th.join(1.0)
    server.close()
    client.close()
    return latency_figures(np.asarray(lat), cycle)
