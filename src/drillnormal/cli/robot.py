"""``drillnormal robot simulate rsi|egm``: a protocol-true controller of a cell, streaming to
the PC's address every cycle, with faults; with ``--surface`` also four live sensors whose panel
stays fixed while the simulated arm moves the head."""

from __future__ import annotations

import argparse
import signal
import sys
import threading
import time
from typing import Any

from ..errors import InputError
from ._common import add_json_flag, check_int_flags, default_head_path, load_cell_flag, print_json
from .catalog import COMMANDS
from .sensors import SURFACE_HELP, optional_non_negative


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``robot simulate``."""
    r = sub.add_parser("robot", help=COMMANDS["robot"][1])
    rsub = r.add_subparsers(dest="robot_command", metavar="SUBCOMMAND")
    r.set_defaults(func=lambda args: (r.print_help(), 2)[1])
    sim = rsub.add_parser(
        "simulate", help="a KUKA RSI controller or an ABB EGM robot of a cell, until Ctrl-C"
    )
    sim.add_argument("protocol", choices=("rsi", "egm"), help="the interface simulated")
    sim.add_argument("--cell", required=True, help="bundled cell name or cell TOML (6 axes)")
    sim.add_argument(
        "--pc",
        required=True,
        metavar="HOST:PORT",
        help="where the PC side listens (the address given to align --robot)",
    )
    sim.add_argument("--rsi-config", help="rsi: the Ethernet configuration file (XML)")
    sim.add_argument(
        "--egm-mode",
        choices=("joint", "pose"),
        help="egm: take only planned joints (EGMActJoint) or only planned poses (default either)",
    )
    sim.add_argument("--cycle-ms", type=float, default=4.0, help="the cycle [ms] (default 4)")
    sim.add_argument("--q-deg", help="start axes A1..A6 [deg], comma-separated (default home)")
    sim.add_argument(
        "--fault",
        action="append",
        default=[],
        metavar="KIND=P,...",
        help="random faults per cycle: lost, late, duplicate, malformed, reorder, silent",
    )
    sim.add_argument("--seed", type=int, default=0, help="seed of the faults (default 0)")
    sim.add_argument("--head", help="head file of the live sensors (default: the cell's head)")
    sim.add_argument(
        "--surface",
        help=SURFACE_HELP + ": serve four live sensors reading it (tool frame at start)",
    )
    sim.add_argument(
        "--sensors",
        default="127.0.0.1:0",
        metavar="HOST:PORT",
        help="with --surface: the sensors' TCP ports PORT..PORT+3 (default 127.0.0.1, free ports)",
    )
    sim.add_argument("--duration", type=float, help="stop after this many seconds")
    add_json_flag(sim)
    sim.set_defaults(func=run_simulate)
    check_int_flags(r)


def _address(text: str, flag: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise InputError("expected HOST:PORT", column=flag, value=text)
    return host.strip("[]"), int(port)


def _start_q(args: argparse.Namespace, robot: Any) -> Any:
    import numpy as np

    if args.q_deg is None:
        return robot.q_home
    from ._common import parse_vector

    q = np.deg2rad(parse_vector(args.q_deg, robot.nq, "--q-deg"))
    if np.any(q < robot.lower) or np.any(q > robot.upper):
        raise InputError("outside the cell's axis limits", column="--q-deg", value=args.q_deg)
    return q


def run_simulate(args: argparse.Namespace) -> int:
    """Start the controller (and the sensors), print where, run until stopped."""
    from ..drivers.connect import start_simulator
    from ..drivers.simulator import RobotFaults

    pc = _address(args.pc, "--pc")
    if not (args.cycle_ms > 0 and args.cycle_ms < 1e4):
        raise InputError("must be a positive time [ms]", column="--cycle-ms", value=args.cycle_ms)
    duration = optional_non_negative(args.duration, "--duration")
    head = None
    if args.head:
        from ..io.headfile import load_head

        head = load_head(default_head_path(args.head))
    robot = load_cell_flag(args.cell, head=head)
    q0 = _start_q(args, robot)
    faults = RobotFaults.parse(args.fault)
    scene = sensors = None
    if args.surface is not None:
        scene, sensors = _start_sensors(args, robot, q0, head)
    try:
        sim = start_simulator(
            args.protocol,
            robot,
            q0,
            pc,
            rsi_config=args.rsi_config,
            cycle=args.cycle_ms * 1e-3,
            faults=faults,
            seed=args.seed,
            on_pose=None if scene is None else scene.set_pose,
            egm_mode=args.egm_mode,
        )
    except BaseException:
        if sensors is not None:
            sensors.close()
        raise
    stop = threading.Event()
    previous = {
        sig: signal.signal(sig, lambda *_: stop.set())
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
    }
    try:
        _announce(args, pc, sensors)
        end = None if duration is None else time.monotonic() + duration
        while not stop.wait(0.05) and sim.stopped is None:
            if end is not None and time.monotonic() >= end:
                break
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        sim.close()
        if sensors is not None:
            sensors.close()
    stats = {
        "sent": sim.sent,
        "answered_in_cycle": sim.answered_in_cycle,
        "late": sim.late,
        "wrong_counter": sim.wrong_counter,
        "max_joint_step_deg": float(sim.max_joint_step) * 180.0 / 3.141592653589793,
        "stopped": sim.stopped,
    }
    print(", ".join(f"{k} {v}" for k, v in stats.items()), file=sys.stderr)
    return 1 if sim.stopped else 0


def _start_sensors(args: argparse.Namespace, robot: Any, q0: Any, head: Any) -> tuple[Any, Any]:
    from ..sensors.simulator import SensorSimulator
    from ..workpiece import Scene

    if head is None:
        head = robot.head
    if head is None:
        from ..io.headfile import load_head

        head = load_head(default_head_path(None))
    host, port = _address(args.sensors, "--sensors")
    scene = Scene.from_tool_spec(head, args.surface, robot.fk_tool(q0))
    return scene, SensorSimulator.tcp(scene, host, port, baudrate=None, seed=args.seed)


def _announce(args: argparse.Namespace, pc: tuple[str, int], sensors: Any) -> None:
    urls = list(sensors.urls) if sensors is not None else []
    if args.json:
        print_json(
            {
                "protocol": args.protocol,
                "pc": f"{pc[0]}:{pc[1]}",
                "cycle_ms": args.cycle_ms,
                "sensor_urls": {f"h{i + 1}": u for i, u in enumerate(urls)},
            }
        )
    else:
        print(f"{args.protocol} controller streaming to {pc[0]}:{pc[1]} every {args.cycle_ms:g} ms")
        for i, url in enumerate(urls):
            print(f"h{i + 1} {url}")
        print("stop with Ctrl-C", flush=True)
    sys.stdout.flush()
