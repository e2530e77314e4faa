"""Virtual laser sensors that speak the serial protocol over a pty or a TCP port.

Each :class:`VirtualSensor` runs one thread: it decodes command frames (resynchronizing
on STX), answers them like the real sensor (:class:`SensorEngine`), paces its replies to
the line's baud rate (half duplex: request and reply each take ``6 x 10 / baud`` s), and
injects faults on request. Its distance comes from a callable, normally one beam of a
:class:`~drillnormal.workpiece.Scene` (head + surface through the forward model),
plus Gaussian noise and quantization to the sensor's resolution.

Fault kinds (:data:`FAULT_KINDS`), each applied to one reply:

- ``drop``: no reply; ``delay``: the reply ``delay_s`` late; ``nak``: a NAK;
- ``corrupt``: one bit flipped after STX; ``garbage``: 1-8 random bytes before the frame;
- ``partial``: only the first 1-5 bytes of the frame; ``alarm``: the out-of-range code;
- ``disconnect``: the port goes away for ``down_s`` (TCP: connection closed, port refused;
  pty: the pty is closed, a new one appears behind the same link path).

:class:`SensorSimulator` runs four of them; ``close()`` stops and joins every thread.
"""

from __future__ import annotations

import math
import os
import threading
import time
from collections import Counter, deque
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError
from ..workpiece import Scene
from .ports import PtyPort, TcpPort
from .protocol import (
    AVERAGING,
    AVERAGING_REGISTER,
    CMD_READ,
    CMD_REPLY,
    CMD_WRITE,
    DEFAULT_CODEC,
    FRAME_LEN,
    MODEL_REGISTER,
    SAMPLING_PERIOD,
    SAMPLING_PERIOD_REGISTER,
    Command,
    CommandDecoder,
    CountCodec,
    FrameFault,
    reply_frame,
)

__all__ = [
    "FAULT_KINDS",
    "FaultPlan",
    "SensorEngine",
    "SensorSimulator",
    "VirtualSensor",
    "line_time",
    "parse_faults",
]

FAULT_KINDS = ("drop", "delay", "nak", "corrupt", "garbage", "partial", "alarm", "disconnect")


def line_time(n_bytes: int, baudrate: float | None) -> float:
    """Time [s] ``n_bytes`` take on an 8N1 line (10 bits a byte); 0 without a baud rate."""
    return 0.0 if not baudrate else n_bytes * 10.0 / baudrate


@dataclass(frozen=True)
class FaultPlan:
    """Random faults: probability of each kind per reply, drawn with a seeded RNG.

    Attributes:
        rates: ``{kind: probability}``; kinds from :data:`FAULT_KINDS`, sum <= 1.
        delay_s: lateness of a ``delay`` fault [s].
        down_s: how long a ``disconnect`` keeps the port away [s].
    """

    rates: dict[str, float] = field(default_factory=dict)
    delay_s: float = 0.3
    down_s: float = 0.5

    def __post_init__(self) -> None:
        check_fault_rates(self.rates, FAULT_KINDS, "fault")
        if self.delay_s < 0.0 or self.down_s < 0.0:
            raise InputError("delay_s and down_s must be >= 0", column="fault")

    def draw(self, rng: np.random.Generator) -> str | None:
        """The fault of the next reply, or ``None`` for none (one uniform draw from ``rng``)."""
        return draw_fault(self.rates, rng)


def check_fault_rates(rates: dict[str, float], kinds: Sequence[str], column: str) -> None:
    """Refuse (naming ``column``) an unknown kind, a probability outside [0, 1], a sum above 1."""
    for kind, p in rates.items():
        if kind not in kinds:
            raise InputError(
                f"unknown fault {kind!r}; use one of {', '.join(kinds)}", column=column, value=kind
            )
        if not 0.0 <= p <= 1.0:
            raise InputError("a fault probability lies in [0, 1]", column=column, value=p)
    if sum(rates.values()) > 1.0 + 1e-12:
        raise InputError("fault probabilities sum to more than 1", column=column, value=rates)


def draw_fault(rates: dict[str, float], rng: np.random.Generator) -> str | None:
    """One kind drawn with its probability (one uniform draw from ``rng``), or ``None``."""
    u, acc = rng.random(), 0.0
    for kind, p in rates.items():
        acc += p
        if u < acc:
            return kind
    return None


def fault_items(body: str, column: str, spec: str | None = None) -> dict[str, float]:
    """``kind=probability[,kind=probability...]`` -> ``{kind: probability}``."""
    rates: dict[str, float] = {}
    for item in filter(None, (t.strip() for t in body.split(","))):
        kind, eq, value = item.partition("=")
        try:
            p = float(value) if eq else float("nan")
        except ValueError:
            p = float("nan")
        if not math.isfinite(p):
            raise InputError(
                f"expected kind=probability, got {item!r}", column=column, value=spec or body
            )
        rates[kind.strip()] = p
    return rates


def parse_faults(
    specs: Sequence[str], delay_s: float = 0.3, down_s: float = 0.5
) -> list[FaultPlan]:
    """Four fault plans (h1..h4) from specifications
    ``[hN:]kind=probability[,kind=probability...]``.

    A specification without ``hN:`` applies to all four; later ones add to earlier ones,
    e.g. ``["drop=0.01", "h2:disconnect=0.002,corrupt=0.05"]``.

    Args:
        specs: the specifications.
        delay_s: lateness of a ``delay`` fault [s].
        down_s: how long a ``disconnect`` keeps the port away [s].
    """
    rates: list[dict[str, float]] = [{} for _ in range(4)]
    for spec in specs:
        target, sep, body = spec.partition(":")
        if not sep:
            target, body = "", spec
        names = ("h1", "h2", "h3", "h4")
        if target and target.strip() not in names:
            raise InputError(
                f"fault target {target!r} is not one of h1..h4", column="fault", value=spec
            )
        which = [names.index(target.strip())] if target else range(4)
        for kind, p in fault_items(body, "fault", spec).items():
            for i in which:
                rates[i][kind] = p
    return [FaultPlan(r, delay_s, down_s) for r in rates]


class SensorEngine:
    """The sensor's side of the protocol, without I/O: command -> reply frame (or None).

    Args:
        distance: the true distance [m] at call time (NaN: no target).
        codec: the model's count codec.
        noise: 1-sigma reading noise [m] of one internal sample (divided by the square root
            of the averaging register's sample count).
        resolution: quantization step of the reading [m] (0: none).
        rng: noise generator.
    """

    def __init__(
        self,
        distance: Callable[[], float],
        codec: CountCodec,
        noise: float,
        resolution: float,
        rng: np.random.Generator,
    ) -> None:
        self.distance, self.codec, self.noise, self.resolution, self.rng = (
            distance,
            codec,
            noise,
            resolution,
            rng,
        )
        self.laser_on = True
        self.zero_shift = 0.0  # [m] subtracted after "set zero"
        self.registers = {SAMPLING_PERIOD_REGISTER: 1, AVERAGING_REGISTER: 0}
        self._pending_write: int | None = None
        self._valid: dict[int, Mapping[int, object]] = {
            SAMPLING_PERIOD_REGISTER: SAMPLING_PERIOD,
            AVERAGING_REGISTER: AVERAGING,
        }

    def measure(self) -> float | None:
        """One reading [m] as the sensor would report it, None when it has none."""
        d = float(self.distance())
        if not np.isfinite(d):
            return None
        n_avg = AVERAGING[self.registers[AVERAGING_REGISTER]]
        d += self.rng.normal(0.0, self.noise / np.sqrt(n_avg)) if self.noise > 0.0 else 0.0
        if self.resolution > 0.0:
            d = round(d / self.resolution) * self.resolution
        return d - self.zero_shift

    def handle(self, cmd: Command) -> bytes | None:
        """The reply frame to one command (``None``: the sensor does not answer it)."""
        c, d1, d2 = cmd.cmd, cmd.d1, cmd.d2
        if c == CMD_REPLY:
            if (d1, d2) == (0xB0, 0x01):
                return (
                    self.codec.measurement_reply(self.measure())
                    if self.laser_on
                    else reply_frame(0, 0, ack=False)
                )
            if d1 == 0xA0 and d2 in (0x02, 0x03):
                self.laser_on = d2 == 0x03
                return reply_frame(d1, d2)
            if d1 == 0xA1 and d2 in (0x00, 0x01):
                d = self.measure() if d2 == 0x00 else None
                self.zero_shift = 0.0 if d is None else d + self.zero_shift - self.codec.centre
                return reply_frame(d1, d2)
            return reply_frame(d1, d2, ack=False)
        address = (d1 << 8) | d2
        if c == CMD_READ:
            if address == MODEL_REGISTER:
                return reply_frame(0x00, self.codec.model_code)
            if address in self.registers:
                return reply_frame(0x00, self.registers[address])
            return reply_frame(d1, d2, ack=False)
        if c == CMD_WRITE:
            if self._pending_write is None:
                if address in self.registers:
                    self._pending_write = address
                    return reply_frame(d1, d2)
                return reply_frame(d1, d2, ack=False)
            reg, self._pending_write = self._pending_write, None
            if d1 == 0x00 and d2 in self._valid[reg]:
                self.registers[reg] = d2
                return reply_frame(d1, d2)
            return reply_frame(d1, d2, ack=False)
        return None  # pragma: no cover - the decoder only passes C, R, W


class VirtualSensor:
    """One virtual sensor on one port, in its own thread (``start()`` / ``close()``).

    Args:
        engine: the protocol engine answering the commands.
        port: the transport (made by :class:`SensorSimulator`).
        baudrate: line speed emulated by pacing the replies [bit/s]; None: as fast as possible.
        faults: random fault plan; :meth:`inject` queues deterministic ones.
        response_s: the sensor's own processing time per command [s].
        seed: seed of the fault RNG.
    """

    def __init__(
        self,
        engine: SensorEngine,
        port: TcpPort | PtyPort,
        *,
        baudrate: float | None = 9600,
        faults: FaultPlan | None = None,
        response_s: float = 0.0,
        seed: int = 0,
        name: str = "sensor",
    ) -> None:
        self.engine, self._port, self.baudrate, self.name = engine, port, baudrate, name
        self.faults = faults or FaultPlan()
        self.response_s = response_s
        self.stats: Counter[str] = Counter()  #: "requests", "replies" and one count per fault kind
        self._rng = np.random.default_rng(seed)
        self._queue: deque[str] = deque()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._wake_r, self._wake_w = os.pipe()
        self._thread: threading.Thread | None = None
        self._line_free = 0.0

    @property
    def url(self) -> str:
        """Where the bus finds the sensor (``socket://host:port`` or a tty path)."""
        return self._port.url

    def inject(self, kind: str, count: int = 1) -> None:
        """Apply fault ``kind`` to the next ``count`` replies (before any random ones)."""
        if kind not in FAULT_KINDS:
            raise InputError(
                f"unknown fault {kind!r}; use one of {', '.join(FAULT_KINDS)}",
                column="fault",
                value=kind,
            )
        with self._lock:
            self._queue.extend([kind] * count)

    def start(self) -> VirtualSensor:
        """Open the port and start serving; on failure the sensor's resources are freed."""
        try:
            self._port.up()
        except BaseException:
            self.close()
            raise
        self._thread = threading.Thread(
            target=self._run, name=f"drillnormal-sim-{self.name}", daemon=True
        )
        self._thread.start()
        return self

    def close(self, timeout: float = 5.0) -> None:
        """Stop the thread, join it, close the port and free the wake-up pipe."""
        self._stop.set()
        if self._wake_w >= 0:
            os.write(self._wake_w, b"x")
        if self._thread is not None:
            self._thread.join(timeout)
            self._thread = None
        self._port.down()
        for fd in (self._wake_r, self._wake_w):
            if fd >= 0:
                os.close(fd)
        self._wake_r = self._wake_w = -1

    def _next_fault(self) -> str | None:
        with self._lock:
            if self._queue:
                return self._queue.popleft()
        return self.faults.draw(self._rng)

    def _sleep_until(self, t: float) -> bool:
        """Wait until monotonic time ``t``; False if stopped meanwhile."""
        dt = t - time.monotonic()
        if dt > 0.005:
            return not self._stop.wait(dt)
        if dt > 0.0:
            time.sleep(dt)
        return not self._stop.is_set()

    def _run(self) -> None:
        decoder = CommandDecoder()
        while not self._stop.is_set():
            data = self._port.poll(self._wake_r, None)
            if data is None:
                return
            now = time.monotonic()
            for ev in decoder.feed(data):
                if isinstance(
                    ev, FrameFault
                ):  # a framed command with a bad BCC is refused, garbage ignored
                    reply = reply_frame(0, 0, ack=False) if ev.kind == "bcc" else None
                else:
                    reply = self.engine.handle(ev)
                if reply is not None:
                    self.stats["requests"] += 1
                if reply is not None and not self._answer(reply, now):
                    decoder = CommandDecoder()
                    break

    def _answer(self, reply: bytes, t_rx: float) -> bool:
        """Send one reply with line timing and faults; False when the port went down."""
        start = max(t_rx, self._line_free)
        t_out = (
            start
            + line_time(FRAME_LEN, self.baudrate)
            + self.response_s
            + line_time(FRAME_LEN, self.baudrate)
        )
        fault = self._next_fault()
        if fault is not None:
            self.stats[fault] += 1
        if fault == "disconnect":
            self._port.down()
            while not self._stop.wait(self.faults.down_s):
                try:
                    self._port.up()
                    break
                except InputError:  # the TCP port was taken meanwhile: keep trying
                    self.stats["port busy"] += 1
            return False
        if fault == "drop":
            return True
        if fault == "delay":
            t_out += self.faults.delay_s
        elif fault == "nak":
            reply = reply_frame(0, 0, ack=False)
        elif fault == "alarm":
            reply = self.engine.codec.measurement_reply(None)
        elif fault == "corrupt":
            b = bytearray(reply)
            b[1 + int(self._rng.integers(FRAME_LEN - 1))] ^= 1 << int(self._rng.integers(8))
            reply = bytes(b)
        elif fault == "garbage":
            reply = (
                self._rng.integers(0, 256, int(self._rng.integers(1, 9)), dtype=np.uint8).tobytes()
                + reply
            )
        elif fault == "partial":
            reply = reply[: int(self._rng.integers(1, FRAME_LEN))]
        if not self._sleep_until(t_out):
            return False
        self._port.write(reply)
        self._line_free = t_out
        self.stats["replies"] += 1
        return True


class SensorSimulator:
    """Four virtual sensors driven by a scene (beam ``i`` -> sensor ``h{i+1}``).

    Use :meth:`tcp` or :meth:`pty` to build and start one; ``close()`` (or ``with``) stops it.

    Args:
        scene: head + surface + pose; sensor ``i`` reads beam ``i``.
        codec: count codec of the sensor model.
        baudrate: emulated line speed [bit/s] (None: no pacing).
        noise: 1-sigma noise [m] (default: the head's sensor accuracy).
        resolution: quantization step [m] (default: the head's sensor resolution).
        faults: one fault plan for all four, or four.
        seed: base seed of the noise and fault generators (each sensor derives its own).
    """

    def __init__(
        self,
        scene: Scene,
        *,
        codec: CountCodec = DEFAULT_CODEC,
        baudrate: float | None = 9600,
        noise: float | None = None,
        resolution: float | None = None,
        faults: FaultPlan | Sequence[FaultPlan] | None = None,
        response_s: float = 0.0,
        seed: int = 0,
    ) -> None:
        self.scene, self.codec, self.baudrate, self.response_s, self.seed = (
            scene,
            codec,
            baudrate,
            response_s,
            seed,
        )
        self.noise = scene.head.sensor.accuracy if noise is None else noise
        self.resolution = scene.head.sensor.resolution if resolution is None else resolution
        plans = faults if isinstance(faults, Sequence) else [faults] * 4
        if len(plans) != 4:
            raise InputError("give one fault plan or four", column="fault", value=len(plans))
        self._plans = list(plans)
        self.sensors: tuple[VirtualSensor, ...] = ()

    @classmethod
    def tcp(
        cls, scene: Scene, host: str = "127.0.0.1", port: int = 0, **kwargs: Any
    ) -> SensorSimulator:
        """Start on TCP ports ``port .. port+3`` (``port=0``: four free ports the OS picks)."""
        sim = cls(scene, **kwargs)
        return sim._start([TcpPort(host, port + i if port else 0) for i in range(4)])

    @classmethod
    def pty(
        cls, scene: Scene, link_dir: str | os.PathLike[str] | None = None, **kwargs: Any
    ) -> SensorSimulator:
        """Start on four ptys; with ``link_dir``, symlinks ``h1..h4`` there survive a disconnect."""
        sim = cls(scene, **kwargs)
        links = [Path(link_dir) / f"h{i + 1}" if link_dir is not None else None for i in range(4)]
        return sim._start([PtyPort(link) for link in links])

    def _start(self, ports: list[TcpPort | PtyPort]) -> SensorSimulator:
        try:
            for i, port in enumerate(ports):
                rng = np.random.default_rng([self.seed, i, 0])
                engine = SensorEngine(self._beam(i), self.codec, self.noise, self.resolution, rng)
                sensor = VirtualSensor(
                    engine,
                    port,
                    baudrate=self.baudrate,
                    faults=self._plans[i],
                    response_s=self.response_s,
                    seed=self.seed * 4 + i + 1,
                    name=f"h{i + 1}",
                )
                self.sensors += (sensor.start(),)
        except BaseException:
            self.close()
            raise
        return self

    def _beam(self, i: int) -> Callable[[], float]:
        return lambda: self.scene.distance(i)

    @property
    def urls(self) -> tuple[str, ...]:
        """The four pyserial URLs or tty paths, ``h1`` first."""
        return tuple(s.url for s in self.sensors)

    def close(self) -> None:
        """Stop every sensor (threads joined, ports and links removed)."""
        for s in self.sensors:
            s.close()
        self.sensors = ()

    def __enter__(self) -> SensorSimulator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
