"""The PC side of a cyclic UDP exchange, shared by the RSI and EGM drivers.

One thread receives the controller's messages on the address it was given (never all
interfaces by default), locks on to the first sender and ignores everyone else, and answers
each message at once with the next value of the ramp. It counts the cycles that pass without
a message; after ``limits.max_missed`` in a row it reports the robot lost. A malformed
message is not answered and makes the driver hold. Holding means answering with the value
sent last, so nothing ever sends a jump.

Subclasses give the wire format: :meth:`UdpDriver._parse` (bytes -> :class:`RobotState`) and
:meth:`UdpDriver._answer` (the state and the ramp's next value -> bytes).
"""

from __future__ import annotations

import socket
import threading
import time
from typing import Any

import numpy as np
import pinocchio as pin

from ..errors import InputError
from .base import CorrectionLimits, DriverStopped, JointRamp, PoseRamp, RobotState

__all__ = ["UdpDriver", "parse_address", "restore_switch_interval", "switch_interval_for"]

SETTLE_TOL = float(np.deg2rad(0.001))  #: axis motion per message of a robot standing still [rad]
FOLLOW_TOL = float(np.deg2rad(0.01))  #: a settled robot's largest distance to the target [rad]
MAX_LAG = float(np.deg2rad(1.0))  #: a moving robot's largest lag behind the value sent [rad]
#: faster than any industrial robot's axis: a message showing more is not the robot's motion
MAX_AXIS_SPEED = float(np.deg2rad(500.0))  # [rad/s]

_switching: list[float] = []  # the interpreter's switch interval before the first driver


def switch_interval_for(cycle: float) -> None:
    """Let the interpreter switch threads well within ``cycle`` [s].

    CPython hands the GIL to a waiting thread only every ``sys.getswitchinterval()`` (5 ms by
    default), longer than a 4 ms cycle: while another thread computes (the IK of the next
    correction, the sensors' bus), an answer would wait past its cycle. The interval is set to
    an eighth of the cycle (never raised) for as long as a driver or a simulator runs; call
    :func:`restore_switch_interval` when it stops.
    """
    import sys

    _switching.append(sys.getswitchinterval())
    sys.setswitchinterval(min(sys.getswitchinterval(), cycle / 8.0))


def restore_switch_interval() -> None:
    """Undo one :func:`switch_interval_for` (the first one's interval comes back last)."""
    import sys

    if _switching:
        sys.setswitchinterval(_switching.pop())


def parse_address(url: str, scheme: str) -> tuple[str, int]:
    """``scheme://HOST:PORT`` -> ``(HOST, PORT)``; a clear error naming the URL otherwise."""
    prefix = f"{scheme}://"
    if not url.startswith(prefix):
        raise InputError(
            f"a controller's address is {prefix}HOST:PORT", column="--robot", value=url
        )
    host, sep, port = url[len(prefix) :].rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise InputError(
            f"a controller's address is {prefix}HOST:PORT", column="--robot", value=url
        )
    return host.strip("[]"), int(port)


class UdpDriver:
    """The receive-answer thread of a streaming robot interface.

    Args:
        host, port: the address to listen on (port 0: one the OS picks, see :attr:`address`).
        mode: ``"joint"`` or ``"pose"``.
        cycle: the controller's cycle [s] (the missed-cycle watchdog counts in it).
        limits: ramp and watchdog limits.
        settle_cycles: messages in a row without motion that count as settled.
        settle_tol: axis motion per message under which the robot counts as still [rad]
            (0.001 deg: above an encoder's jitter, far below a ramp step).
        follow_tol: once settled, the robot must stand this close to the correction sent [rad]
            (0.01 deg; in pose mode 1 mm of tip counts as 1 deg), else the driver holds: the
            controller does not apply what it is sent (a wrong correction mode or frame).
        max_lag: the robot may lag this far behind the value sent while it moves [rad] (1 deg),
            else the driver holds.
    """

    scheme = "udp"

    def __init__(
        self,
        host: str,
        port: int,
        *,
        mode: str,
        cycle: float,
        limits: CorrectionLimits | None = None,
        settle_cycles: int = 10,
        settle_tol: float = SETTLE_TOL,
        follow_tol: float = FOLLOW_TOL,
        max_lag: float = MAX_LAG,
    ) -> None:
        if mode not in ("joint", "pose"):
            raise InputError("mode is 'joint' or 'pose'", column="mode", value=mode)
        if not (np.isfinite(cycle) and cycle > 0):
            raise InputError("the cycle must be a positive time [s]", column="cycle", value=cycle)
        self.mode, self.cycle = mode, float(cycle)
        self.limits = limits or CorrectionLimits()
        self.settle_cycles, self.settle_tol = int(settle_cycles), float(settle_tol)
        self.follow_tol, self.max_lag = float(follow_tol), float(max_lag)
        self._sock = socket.socket(
            socket.AF_INET6 if ":" in host else socket.AF_INET, socket.SOCK_DGRAM
        )
        try:
            self._sock.bind((host, port))
        except OSError as exc:
            self._sock.close()
            raise InputError(
                f"cannot listen on {host}:{port}: {exc.strerror}", column="--robot"
            ) from exc
        self._sock.settimeout(self.cycle)
        switch_interval_for(self.cycle)
        self._lock = threading.Condition()
        self._peer: Any = None
        self._state: RobotState | None = None
        self._still = 0
        self._fresh = True  # the message being answered is newer than every one before
        self._stopped: str | None = None
        self._lost = False
        self._closing = False
        self.joint_ramp: JointRamp | None = None
        self.pose_ramp: PoseRamp | None = None
        self.latencies: list[float] = []
        self.answered = 0
        self.ignored = 0
        self.malformed = 0
        self.max_step_sent = 0.0  #: largest change between two answers: axis or turn [rad]
        self.max_shift_sent = 0.0  #: largest tip shift between two pose answers [m]
        self._thread = threading.Thread(target=self._run, name=f"{self.scheme}-driver", daemon=True)
        self._thread.start()

    # -- what the loop uses -------------------------------------------------------------------
    @property
    def address(self) -> tuple[str, int]:
        """The address listened on (the OS's port when 0 was given)."""
        host, port = self._sock.getsockname()[:2]
        return str(host), int(port)

    @property
    def url(self) -> str:
        """``scheme://HOST:PORT`` of the address listened on."""
        host, port = self.address
        return f"{self.scheme}://{host}:{port}"

    @property
    def stopped(self) -> str | None:
        """Why the driver holds, or None while it corrects."""
        with self._lock:
            return self._stopped

    def state(self, timeout: float = 1.0) -> RobotState:
        """The latest message; waits up to ``timeout`` [s] for the first one."""
        deadline = time.monotonic() + timeout
        with self._lock:
            while self._state is None and not self._lost:
                left = deadline - time.monotonic()
                if left <= 0:
                    bad = (
                        f" ({self.malformed} datagrams that did not read)" if self.malformed else ""
                    )
                    raise DriverStopped(
                        f"no message from the robot on {self.url} in {timeout:g} s{bad}"
                    )
                self._lock.wait(left)
            if self._lost or self._state is None:
                raise DriverStopped(self._stopped or "robot lost")
            return self._state

    def command_joints(self, q_target: np.ndarray) -> None:
        """Ramp the axes toward ``q_target`` (6,) [rad]."""
        if self.mode != "joint":
            raise InputError("this driver takes poses (pose mode)", column="mode", value=self.mode)
        with self._lock:
            self._check_running()
            assert self.joint_ramp is not None
            self.joint_ramp.set_target(q_target)
            self._still = 0

    def command_pose(self, T_base_tcp: pin.SE3) -> None:
        """Ramp the TCP toward ``T_base_tcp`` (controller base frame)."""
        if self.mode != "pose":
            raise InputError(
                "this driver takes axis targets (joint mode)", column="mode", value=self.mode
            )
        with self._lock:
            self._check_running()
            assert self.pose_ramp is not None
            self.pose_ramp.set_target(T_base_tcp)
            self._still = 0

    def wait_settled(self, timeout: float = 10.0) -> RobotState:
        """Wait until the ramp is done and ``settle_cycles`` messages showed no motion."""
        deadline = time.monotonic() + timeout
        with self._lock:
            while True:
                self._check_running()
                ramp = self.joint_ramp if self.mode == "joint" else self.pose_ramp
                if ramp is not None and ramp.done and self._still >= self.settle_cycles:
                    assert self._state is not None
                    gap = self._gap(self._state, target=True)
                    if gap > self.follow_tol:
                        reason = (
                            f"the robot stands {np.rad2deg(gap):.4f} deg from the correction "
                            f"sent (at most {np.rad2deg(self.follow_tol):.4f} deg): it does not "
                            "follow (is the controller's correction mode the driver's?)"
                        )
                        self._hold(reason)
                        raise DriverStopped(reason)
                    return self._state
                left = deadline - time.monotonic()
                if left <= 0:
                    raise DriverStopped(f"the robot did not settle in {timeout:g} s")
                self._lock.wait(left)

    def hold(self, reason: str) -> None:
        """Stop correcting: answer with the value sent last from now on."""
        with self._lock:
            self._hold(reason)

    def close(self) -> None:
        """Stop the thread and release the socket."""
        if self._closing:
            return
        self._closing = True
        self._thread.join(timeout=5 * self.cycle + 1.0)
        self._sock.close()
        restore_switch_interval()

    def __enter__(self) -> UdpDriver:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- the thread ---------------------------------------------------------------------------
    def _check_running(self) -> None:
        if self._stopped is not None:
            raise DriverStopped(self._stopped)

    def _hold(self, reason: str) -> None:
        if self._stopped is None:
            self._stopped = reason
        for ramp in (self.joint_ramp, self.pose_ramp):
            if ramp is not None:
                ramp.hold()
        self._lock.notify_all()

    def _run(self) -> None:
        t_peer = 0.0  # when the controller's last message came
        while not self._closing:
            try:
                data, sender = self._sock.recvfrom(65535)
            except TimeoutError:
                self._watch(t_peer)
                continue
            except OSError:
                return
            t_rx = time.monotonic()
            if self._peer is not None and sender != self._peer:
                self.ignored += 1
                self._watch(t_peer)  # someone else's datagrams do not keep the robot alive
                continue
            try:
                state = self._parse(data, t_rx)
            except Exception as exc:  # anything that does not read is malformed
                self.malformed += 1
                with self._lock:
                    if self._peer is None:
                        continue  # not our controller yet: ignore
                    self._hold(f"malformed packet from the robot: {exc}")
                continue
            t_peer = t_rx
            with self._lock:
                if self._peer is None:
                    self._peer = sender
                    self._start(state)
                self._update(state)
                try:
                    reply = self._answer(state)
                except Exception as exc:  # a driver bug must not end the thread silently
                    self._lost = True
                    self._hold(f"cannot answer the robot: {exc!r}")
                    return
            try:
                self._sock.sendto(reply, sender)
            except OSError as exc:
                with self._lock:
                    self._hold(f"cannot send to the robot at {sender}: {exc.strerror}")
                continue
            self.latencies.append(time.monotonic() - t_rx)
            self.answered += 1

    def _watch(self, t_peer: float) -> None:
        """Report the robot lost once more than ``max_missed`` cycles passed since its last
        message."""
        if self._peer is None or self._lost:
            return
        missed = int((time.monotonic() - t_peer) / self.cycle)
        if missed > self.limits.max_missed:
            with self._lock:
                self._lost = True
                self._hold(f"robot lost: {missed} cycles without a message")

    def _start(self, state: RobotState) -> None:
        """The first message: the ramps start where the robot is."""
        self.joint_ramp = JointRamp(state.q, self.limits)
        if state.T_base_tcp is not None:
            self.pose_ramp = PoseRamp(state.T_base_tcp, self.limits)

    def _update(self, state: RobotState) -> None:
        old = self._state
        self._fresh = old is None or state.stamp > old.stamp
        if not self._fresh:
            return  # a duplicate or an older message: answered, not taken as the state
        if old is not None:
            moved = float(np.max(np.abs(state.q - old.q)))
            self._still = self._still + 1 if moved < self.settle_tol else 0
            bound = MAX_AXIS_SPEED * max(state.t - old.t, self.cycle)
            if moved > bound and self._stopped is None:
                self._hold(
                    f"implausible message from the robot: an axis moved {np.rad2deg(moved):.3f} "
                    f"deg since its last message (at {np.rad2deg(MAX_AXIS_SPEED):g} deg/s, at "
                    f"most {np.rad2deg(bound):.3f} deg)"
                )
        lag = self._gap(state)
        if lag > self.max_lag and self._stopped is None:
            self._hold(
                f"the robot does not follow the correction: it is {np.rad2deg(lag):.3f} deg "
                f"behind what was sent (at most {np.rad2deg(self.max_lag):.3f} deg)"
            )
        self._state = state
        self._lock.notify_all()

    def _gap(self, state: RobotState, target: bool = False) -> float:
        """How far the robot's message is from what was sent (or from the target) [rad]: the
        largest axis in joint mode; in pose mode the turn, with 1 mm of tip counted as 1 deg."""
        if self.mode == "joint":
            if self.joint_ramp is None:
                return 0.0
            q = self.joint_ramp.q_target if target else self.joint_ramp.q_sent
            return float(np.max(np.abs(state.q - q)))
        if self.pose_ramp is None or state.T_base_tcp is None:
            return 0.0
        T = self.pose_ramp.T_target if target else self.pose_ramp.T_sent
        turn = float(np.linalg.norm(pin.log3(T.rotation.T @ state.T_base_tcp.rotation)))
        shift = float(np.linalg.norm(T.translation - state.T_base_tcp.translation))
        return max(turn, float(np.deg2rad(shift * 1e3)))

    def _next(self) -> np.ndarray | pin.SE3:
        """The ramp's next value (the value sent last while holding, and again for a duplicate
        or an older message: the ramp steps once per new message, so a repeated message never
        makes the controller's next command jump two steps)."""
        if self.mode == "joint":
            assert self.joint_ramp is not None
            before = self.joint_ramp.q_sent.copy()
            q = self.joint_ramp.step() if self._fresh else before
            self.max_step_sent = max(self.max_step_sent, float(np.max(np.abs(q - before))))
            return q
        if self.pose_ramp is None:
            raise InputError("pose mode needs the robot's TCP pose in its messages", column="mode")
        T_before = pin.SE3(self.pose_ramp.T_sent)
        T = self.pose_ramp.step() if self._fresh else pin.SE3(T_before)
        turn = float(np.linalg.norm(pin.log3(T_before.rotation.T @ T.rotation)))
        self.max_step_sent = max(self.max_step_sent, turn)
        self.max_shift_sent = max(
            self.max_shift_sent, float(np.linalg.norm(T.translation - T_before.translation))
        )
        return T

    # -- the wire format (subclasses) ---------------------------------------------------------
    def _parse(self, data: bytes, t_rx: float) -> RobotState:
        raise NotImplementedError

    def _answer(self, state: RobotState) -> bytes:
        raise NotImplementedError
