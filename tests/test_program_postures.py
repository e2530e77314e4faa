"""Posture planning over a corrected program: the tip and the drill axis stay, the deflection
drops against the corrected pose's own posture, the configuration is kept, and what cannot be
planned fails alone."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest

from drillnormal.ik import IKSolver
from drillnormal.planning import PostureOptions, StiffnessModel
from drillnormal.program.correct import correct_program
from drillnormal.program.postures import plan_postures
from drillnormal.robots import Obstacle, Robot, load_cell
from test_program_config import program_of, tilted_readings, write_program_files


def test_planned_program_keeps_tips_axes_and_branch(rng) -> None:
    robot = load_cell("kr210_side")
    qs = [
        np.clip(robot.q_home + rng.uniform(-0.4, 0.4, 6), robot.lower, robot.upper)
        for _ in range(8)
    ]
    program = program_of(robot, qs)
    run = correct_program(robot, robot.head, program, tilted_readings(robot, 8, 1.5, rng))
    planned, figures = plan_postures(run, robot, PostureOptions(objective="stiffness"))
    solver = IKSolver(robot)
    stiffness = StiffnessModel(robot)
    for before, after, f in zip(run.targets, planned.targets, figures):
        assert after.status == "ok"
        T0, T1 = before.T_base_tool, robot.fk_tool(after.q)
        np.testing.assert_allclose(T1.translation, T0.translation, atol=1e-9)
        assert T1.rotation[:, 2] @ T0.rotation[:, 2] > 1 - 1e-12
        assert solver.configuration(after.q).s == solver.configuration(before.q).s
        # the figures are those of the joint values written (an FK/Jacobian of their own)
        assert stiffness.deflection(after.q).distance == f.deflection
        assert f.deflection <= f.keep_deflection + 1e-12
        spin = math.atan2(*reversed(_spin_of(T0, T1)))
        assert abs(math.remainder(spin - f.spin, 2 * math.pi)) < 1e-9
        assert f.min_clearance >= 0.010 - 1e-9


def _spin_of(T0: pin.SE3, T1: pin.SE3) -> tuple[float, float]:
    """(cos, sin) of the rotation about z taking T0's tool frame to T1's."""
    R = T0.rotation.T @ T1.rotation
    return float(R[0, 0]), float(R[1, 0])


def crated_program() -> tuple[Robot, list[np.ndarray], np.ndarray]:
    """``kr210_side`` with a 1.2 m crate round the circle the wrist sweeps when the middle of
    three targets (A1 at -60, 0, 60 deg) spins: the cell, the targets' joints, the crate centre."""
    robot = load_cell("kr210_side")
    qs = [robot.q_home + np.deg2rad([a1, 0, 0, 0, 0, 0]) for a1 in (-60.0, 0.0, 60.0)]
    T = robot.fk_tool(qs[1])
    wrist = robot.fk_frame(qs[1], "link_5").translation
    axis = T.rotation[:, 2]
    centre = T.translation + axis * (axis @ (wrist - T.translation))  # on the drill axis
    crate = Obstacle("crate", "box", (1.2, 1.2, 1.2), pin.SE3(np.eye(3), centre))
    return replace(robot, obstacles=(crate,)), qs, centre


def test_a_target_boxed_in_fails_as_collision_alone(rng) -> None:
    """A crate round the circle the wrist sweeps when the middle target spins: no spin clears."""
    boxed, qs, _ = crated_program()
    program = program_of(boxed, qs)
    run = correct_program(boxed, boxed.head, program, tilted_readings(boxed, 3, 1.0, rng))
    planned, _ = plan_postures(run, boxed, PostureOptions(objective="margin"))
    statuses = [t.status for t in planned.targets]
    assert statuses[1] == "collision" and "crate" in planned.targets[1].reason
    assert statuses[0] == statuses[2] == "ok"


def test_cli_correct_with_posture_planning(tmp_path, rng) -> None:
    import csv

    from drillnormal.cli import main

    robot = load_cell("kr210_side")
    qs = [
        np.clip(robot.q_home + rng.uniform(-0.4, 0.4, 6), robot.lower, robot.upper)
        for _ in range(6)
    ]
    program = program_of(robot, qs)
    write_program_files(tmp_path, program, tilted_readings(robot, len(qs), 1.0, rng))
    out = tmp_path / "c.csv"
    args = ["correct", "--cell", "kr210_side", "--program", str(tmp_path / "p.csv")]
    args += ["--readings", str(tmp_path / "m.csv"), "--out", str(out), "--json", "--quiet"]
    assert main([*args, "--posture", "stiffness", "--max-spin-step-deg", "40"]) == 0
    with open(out, newline="") as f:
        table = list(csv.DictReader(f))
    spins = []
    for row in table:
        assert row["status"] == "ok"
        assert float(row["deflection_um"]) <= float(row["keep_deflection_um"]) + 1e-6
        assert float(row["min_clearance_mm"]) >= 10.0 - 1e-6
        q = robot.q_from_joint_values(np.deg2rad([float(row[c]) for c in robot.joint_columns]))
        d = StiffnessModel(robot).deflection(q, 200.0).distance * 1e6  # of the joints written
        assert abs(d - float(row["deflection_um"])) < 1e-3
        spins.append(float(row["spin_deg"]))
    assert max(abs(a - b) for a, b in zip(spins, spins[1:])) <= 40.0 + 1e-6
    with pytest.raises(SystemExit):
        main([*args, "--posture", "sideways"])
    assert main([*args, "--posture", "stiffness", "--free-spin"]) == 2
    ur10 = ["correct", "--cell", "ur10", *args[3:], "--posture", "stiffness"]
    assert main(ur10) == 2  # the UR10 cell gives no joint stiffness


def test_the_view_colours_by_deflection_and_marks_the_colliding_pair(rng) -> None:
    from drillnormal.viz.program import targets_from_run
    from drillnormal.viz.scene import _deflection_ramp

    boxed, qs, centre = crated_program()
    run = correct_program(
        boxed, boxed.head, program_of(boxed, qs), tilted_readings(boxed, 3, 1.0, rng)
    )
    planned, figures = plan_postures(run, boxed, PostureOptions(objective="stiffness"))
    targets = targets_from_run(planned, figures)
    assert targets[1].status == "collision" and targets[1].collision is not None
    a, b = targets[1].collision
    assert np.linalg.norm(a - b) < 1e-6 or np.all(np.abs(b - centre) <= 0.6 + 1e-9)  # on the crate
    ok = [t for t in targets if t.status == "ok"]
    assert all(t.deflection is not None for t in ok)
    ramp = _deflection_ramp(targets)
    low, high = min(t.deflection for t in ok), max(t.deflection for t in ok)
    assert ramp(low)[1] > ramp(low)[0] and ramp(high)[0] > ramp(high)[1]  # green .. red


def test_study_maps_deflection_and_clearance(tmp_path) -> None:
    from drillnormal.cli import main

    args = ["study", "--cell", "kr210_side", "--program", "examples/data/drill_kr210.dat"]
    root = __import__("pathlib").Path(__file__).resolve().parent.parent
    args[4] = str(root / args[4])
    assert main([*args, "--workers", "1", "--plots", str(tmp_path / "p"), "--quiet"]) == 0
    for name in ("study_map.png", "study_loads.png"):
        assert (tmp_path / "p" / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
