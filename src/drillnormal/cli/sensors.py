"""``drillnormal sensors simulate|read``: the protocol-true simulator and the live reader."""

from __future__ import annotations

import argparse
import math
import signal
import sys
import threading
import time
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from ..errors import InputError
from ._common import add_json_flag, check_int_flags, default_head_path, flags_for, print_json
from .catalog import COMMANDS, SENSOR_MODEL
from .measure import add_samples_args, min_samples

if TYPE_CHECKING:
    from ..head import SensorHead

SURFACE_HELP = (
    "surface in tool coordinates, mm/deg: plane:tilt_deg=5,azimuth_deg=30,offset_mm=0 | "
    "cylinder:radius_mm=500,axis=1,0,0,tilt_deg=5,azimuth_deg=90[,concave=1] | "
    "sphere:radius_mm=800,tilt_deg=3"
)


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``sensors simulate`` and ``sensors read``."""
    s = sub.add_parser("sensors", help=COMMANDS["sensors"][1])
    ssub = s.add_subparsers(dest="sensors_command", metavar="SUBCOMMAND")
    s.set_defaults(func=lambda args: (s.print_help(), 2)[1])
    _add_simulate(ssub)
    _add_read(ssub)
    check_int_flags(s)


def _add_simulate(ssub: argparse._SubParsersAction) -> None:
    sim = ssub.add_parser(
        "simulate", help="four virtual sensors on TCP ports or ptys, until Ctrl-C / SIGTERM"
    )
    sim.add_argument("--head", help="head file (TOML); default: the bundled nominal paper head")
    sim.add_argument("--surface", required=True, help=SURFACE_HELP)
    where = sim.add_mutually_exclusive_group(required=True)
    where.add_argument(
        "--tcp", metavar="HOST:PORT", help="listen on PORT..PORT+3 (PORT 0: four free ports)"
    )
    where.add_argument("--pty", action="store_true", help="four ptys (paths printed)")
    sim.add_argument(
        "--link-dir", help="with --pty: keep symlinks h1..h4 here (they survive a disconnect fault)"
    )
    sim.add_argument(
        "--baud",
        type=int,
        default=9600,
        help="emulated line speed [bit/s] (default 9600; 0: no pacing)",
    )
    sim.add_argument(
        "--noise-mm", type=float, help="1-sigma reading noise (default: the head's sensor accuracy)"
    )
    sim.add_argument(
        "--seed", type=int, default=0, help="seed of the reading noise and faults (default 0)"
    )
    sim.add_argument(
        "--fault",
        action="append",
        default=[],
        metavar="[hN:]KIND=P,...",
        help="random faults per reply: "
        "drop, delay, nak, corrupt, garbage, partial, alarm, disconnect",
    )
    sim.add_argument("--delay-s", type=float, default=0.3, help="lateness of a delay fault [s]")
    sim.add_argument("--down-s", type=float, default=0.5, help="how long a disconnect lasts [s]")
    sim.add_argument(
        "--duration", type=float, help="stop after this many seconds (default: run until stopped)"
    )
    add_json_flag(sim)
    sim.set_defaults(func=run_simulate)


def _add_read(ssub: argparse._SubParsersAction) -> None:
    rd = ssub.add_parser("read", help="read one set from four sensors")
    rd.add_argument(
        "--url",
        action="append",
        required=True,
        help="four times, h1..h4: /dev/ttyUSB0, socket://host:port, rfc2217://...",
    )
    add_samples_args(rd)
    rd.add_argument(
        "--timeout", type=float, default=0.2, help="reply timeout per exchange [s] (default 0.2)"
    )
    rd.add_argument(
        "--baud", type=int, default=9600, help="line speed [bit/s] of serial ports (default 9600)"
    )
    rd.add_argument(
        "--model",
        default=SENSOR_MODEL,
        help=f"sensor model (count unit, sign, centre; default {SENSOR_MODEL})",
    )
    add_json_flag(rd)
    rd.set_defaults(func=run_read)


def _head(path: str | None) -> SensorHead:
    from ..io.headfile import load_head

    return load_head(default_head_path(path))


def _tcp(text: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    try:
        value = int(port)
    except ValueError:
        value = -1
    if not sep or not host or not 0 <= value <= 65532:
        raise InputError(
            f"expected HOST:PORT with PORT in 0..65532, got {text!r}", column="--tcp", value=text
        )
    return host, value


def _non_negative(value: float, flag: str) -> float:
    """``value`` if it is a finite number >= 0, else an InputError naming the flag."""
    if not (math.isfinite(value) and value >= 0.0):
        raise InputError("must be a finite number >= 0", column=flag, value=value)
    return value


def optional_non_negative(value: float | None, flag: str) -> float | None:
    """Like :func:`_non_negative`, ``None`` (not given) passing through."""
    return None if value is None else _non_negative(value, flag)


def run_simulate(args: argparse.Namespace) -> int:
    """Start four virtual sensors, print where they listen, serve until stopped."""
    from ..sensors.simulator import parse_faults
    from ..workpiece import Scene

    if args.link_dir is not None:
        _check_link_dir(args.link_dir, bool(args.pty))
    head = _head(args.head)
    scene = Scene.from_tool_spec(head, args.surface)
    noise = optional_non_negative(args.noise_mm, "--noise-mm")
    with flags_for(fault="--fault"):
        plans = parse_faults(
            args.fault,
            _non_negative(args.delay_s, "--delay-s"),
            _non_negative(args.down_s, "--down-s"),
        )
    duration = optional_non_negative(args.duration, "--duration")
    with flags_for(tcp="--tcp", fault="--fault"):
        sim = _start_simulator(args, scene, noise, plans)
    stop = threading.Event()
    previous = {
        sig: signal.signal(sig, lambda *_: stop.set()) for sig in (signal.SIGINT, signal.SIGTERM)
    }
    try:
        _announce(args, scene, sim.urls)
        end = None if duration is None else time.monotonic() + duration
        while not stop.wait(0.1):
            if end is not None and time.monotonic() >= end:
                break
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        stats = [dict(s.stats) for s in sim.sensors]
        sim.close()
    if not args.json:
        for i, st in enumerate(stats):
            counts = ", ".join(f"{k} {v}" for k, v in sorted(st.items())) or "no requests"
            print(f"h{i + 1}: {counts}", file=sys.stderr)
    return 0


def _check_link_dir(folder: str, pty: bool) -> None:
    """``--link-dir``: an existing folder whose ``h1`` .. ``h4`` are free or symlinks (a
    previous run's); a file there is never replaced."""
    import os
    from pathlib import Path

    if not pty:
        raise InputError("--link-dir goes with --pty", column="--link-dir", value=folder)
    d = Path(folder)
    if not d.is_dir():
        raise InputError("is not an existing folder", path=folder, column="--link-dir")
    if not os.access(d, os.W_OK | os.X_OK):
        raise InputError("cannot write into the folder", path=folder, column="--link-dir")
    for i in range(1, 5):
        link = d / f"h{i}"
        if (link.exists() or link.is_symlink()) and not link.is_symlink():
            raise InputError(
                f"{link} exists and is not a symlink; the simulator keeps symlinks h1..h4 there "
                "and never replaces a file: choose another folder",
                path=folder,
                column="--link-dir",
            )


def _start_simulator(
    args: argparse.Namespace, scene: Any, noise: float | None, plans: Sequence[Any]
) -> Any:
    """The four virtual sensors on TCP ports or ptys, with ``noise`` [mm] and fault ``plans``."""
    from ..sensors.simulator import SensorSimulator

    kw: dict[str, Any] = dict(
        baudrate=args.baud or None,
        noise=None if noise is None else noise * 1e-3,
        faults=plans,
        seed=args.seed,
    )
    if args.tcp:
        host, port = _tcp(args.tcp)
        return SensorSimulator.tcp(scene, host, port, **kw)
    return SensorSimulator.pty(scene, args.link_dir, **kw)


def _announce(args: argparse.Namespace, scene: Any, urls: tuple[str, ...]) -> None:
    """Where the sensors listen and what they read (JSON or text), flushed."""
    import numpy as np

    h = scene.readings()
    if args.json:
        print_json(
            {
                "urls": {f"h{i + 1}": u for i, u in enumerate(urls)},
                "baud": args.baud,
                "readings_mm": {f"h{i + 1}_mm": v * 1e3 for i, v in enumerate(h)},
                "theta_deg": np.rad2deg(scene.theta()),
            }
        )
    else:
        for i, url in enumerate(urls):
            true = f"true reading {h[i] * 1e3:.4f} mm" if np.isfinite(h[i]) else "no reading"
            print(f"h{i + 1} {url}  ({true})")
        print(
            f"theta {np.rad2deg(scene.theta()):.4f} deg, {args.baud} baud; stop with Ctrl-C",
            flush=True,
        )
    sys.stdout.flush()


def reading_record(reading: Any) -> dict[str, Any]:
    """The binding JSON of one reading set: h1_mm..h4_mm (null if missing), status, t_s, and
    per sensor the samples that gave a reading (``samples_ok``) of the ``samples`` asked."""
    rec: dict[str, Any] = {
        f"h{i + 1}_mm": float(v * 1e3) if math.isfinite(v) else None
        for i, v in enumerate(reading.h)
    }
    rec["status"] = {f"h{i + 1}": s for i, s in enumerate(reading.status)}
    rec["t_s"] = float(reading.t_s)
    rec["samples"] = int(reading.samples)
    rec["samples_ok"] = {f"h{i + 1}": int(n) for i, n in enumerate(reading.n_ok)}
    return rec


def run_read(args: argparse.Namespace) -> int:
    """Read one set; exit 0 when at least one sensor gave a reading (per-sensor statuses tell
    what is missing), 1 when none did (none answered, or none had a reading)."""
    from ..sensors.bus import read_set
    from ..sensors.protocol import MODELS

    if len(args.url) != 4:
        raise InputError(
            f"give --url four times (h1..h4), got {len(args.url)}", column="--url", value=args.url
        )
    if args.model not in MODELS:
        raise InputError(
            f"unknown sensor model {args.model!r}; models: {', '.join(MODELS)}",
            column="--model",
            value=args.model,
        )
    if not (math.isfinite(args.timeout) and args.timeout > 0.0):
        raise InputError("must be > 0", column="--timeout", value=args.timeout)
    if args.baud <= 0:
        raise InputError("must be > 0", column="--baud", value=args.baud)
    min_ok = min_samples(args)
    with flags_for(url="--url", timeout="--timeout", samples="--samples", min_ok="--min-samples"):
        reading = read_set(
            args.url,
            samples=args.samples,
            timeout=args.timeout,
            min_ok=min_ok,
            baudrate=args.baud,
            codecs=MODELS[args.model],
        )
    rec = reading_record(reading)
    if args.json:
        print_json(rec)
    else:
        for i in range(4):
            v = rec[f"h{i + 1}_mm"]
            value = f"{v:10.4f} mm" if v is not None else f"{'-':>10}   "
            got = f" ({reading.n_ok[i]}/{args.samples} samples)" if args.samples > 1 else ""
            print(f"h{i + 1} {value}  {reading.status[i]}{got}".rstrip())
        print(
            f"t {reading.t_s:.6f} s, {args.samples} sample(s) per sensor, a reading from at "
            f"least {min_ok}; spread {reading.spread_s * 1e3:.3f} ms"
        )
    if not any(math.isfinite(v) for v in reading.h):
        print("drillnormal sensors read: no sensor gave a reading", file=sys.stderr)
        return 1
    return 0
