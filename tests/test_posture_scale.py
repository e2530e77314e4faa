"""Posture planning a process engineer can trust: the spin range enforced, the programmed
posture kept unless a move pays, the singularity margin, chunked runs that give the same bytes
on any number of workers, and the input checks."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from drillnormal.errors import InputError
from drillnormal.planning import PostureOptions, PosturePlanner
from drillnormal.robots import load_cell


def targets(robot, n, rng, spread=0.5):
    out = []
    for _ in range(n):
        q = np.clip(robot.q_home + rng.uniform(-spread, spread, robot.nq), robot.lower, robot.upper)
        out.append((robot.fk_tool(q), q))
    return out


def spin_of(T0: pin.SE3, T1: pin.SE3) -> float:
    """The rotation about z taking T0's tool frame to T1's [rad], from the poses alone."""
    R = T0.rotation.T @ T1.rotation
    return math.atan2(R[1, 0], R[0, 0])


@pytest.mark.parametrize("range_deg", [0.0, 7.0, 45.0])
def test_the_spin_range_is_enforced(range_deg, rng) -> None:
    robot = load_cell("kr210_side")
    options = PostureOptions(objective="stiffness", spin_range=math.radians(range_deg))
    planner = PosturePlanner(robot, options)
    plans = planner.plan_program(targets(robot, 6, rng))
    for p in plans:
        assert p.ok
        assert abs(p.spin) <= math.radians(range_deg) + 1e-12


def test_the_spin_range_on_the_poses_themselves(rng) -> None:
    """The spin measured between the programmed and the planned tool poses, not the
    planner's own number."""
    robot = load_cell("kr210_side")
    for range_deg in (0.0, 10.0):
        planner = PosturePlanner(
            robot, PostureOptions(objective="stiffness", spin_range=math.radians(range_deg))
        )
        for T, q in targets(robot, 5, rng):
            p = planner.plan(T, q)
            assert p.ok
            assert abs(spin_of(T, p.T_base_tool)) <= math.radians(range_deg) + 1e-9


def test_a_flat_objective_keeps_the_programmed_posture(rng) -> None:
    """kr210: the spindle on A6, a spin changes no deflection: every posture is the programmed
    one, joints and all."""
    robot = load_cell("kr210")
    planner = PosturePlanner(robot, PostureOptions(objective="stiffness"))
    jobs = targets(robot, 8, rng, 0.3)
    plans = planner.plan_program(jobs)
    for (T, q), p in zip(jobs, plans):
        assert p.ok and p.kept and p.spin == 0.0
        np.testing.assert_allclose(p.q, planner.posture(T, 0.0, q), atol=0.0)


def test_a_move_must_pay(rng) -> None:
    """With the threshold above every gain nothing moves; with none, the best spin is taken."""
    robot = load_cell("kr210_side")
    strict = PosturePlanner(robot, PostureOptions(objective="stiffness", min_gain=0.9))
    free = PosturePlanner(
        robot, PostureOptions(objective="stiffness", min_gain=0.0, min_gain_abs=0.0)
    )
    moved = 0
    for T, q in targets(robot, 5, rng):
        a, b = strict.plan(T, q), free.plan(T, q)
        assert a.kept and a.spin == 0.0
        assert b.deflection <= a.deflection + 1e-15
        moved += not b.kept
    assert moved >= 1


def test_postures_keep_the_singularity_margin(rng) -> None:
    """Checked on the joint values themselves: |A5| (folded to [0, 90] deg) >= the margin."""
    robot = load_cell("kr210_side")
    margin = math.radians(10.0)
    planner = PosturePlanner(robot, PostureOptions(objective="stiffness"))
    for T, q in targets(robot, 8, rng, 0.9):
        p = planner.plan(T, q)
        if not p.ok:
            continue
        a5 = abs(math.remainder(p.q[4], math.pi))
        assert a5 >= margin - 1e-9
        assert p.singularity >= margin - 1e-9 and p.condition >= 1.0


def test_the_smoothing_default_bounds_the_spin_step(rng) -> None:
    robot = load_cell("kr210_side")
    planner = PosturePlanner(robot, PostureOptions(objective="stiffness"))
    q = robot.q_home
    jobs = [
        (robot.fk_tool(q) * pin.SE3(np.eye(3), np.array([0.04 * k, 0, 0])), q) for k in range(8)
    ]
    spins = [p.spin for p in planner.plan_program(jobs)]
    assert max(abs(a - b) for a, b in zip(spins, spins[1:])) <= math.radians(30.0) + 1e-9


def test_the_track_interval_against_a_sweep_of_the_track() -> None:
    """The closed form's interval against a 10 mm sweep of the track: inside, the elbow keeps
    its margin (measured on the IK's own joints); outside, it does not."""
    robot = load_cell("kr210_track")
    planner = PosturePlanner(robot, PostureOptions(objective="stiffness"))
    q = robot.q_home.copy()
    T = robot.fk_tool(q)
    margin = math.radians(10.0)
    lo, hi = planner.singular.track_interval(q, T, 0, margin, 2.0)
    for e in np.arange(float(robot.lower[0]), float(robot.upper[0]), 0.010):
        qe = planner.posture(T, 0.0, q, float(e))
        if qe is None:  # a joint limit, not the elbow: the interval does not claim those
            continue
        elbow = planner.singular.distance(qe).elbow
        if lo + 0.002 <= e <= hi - 0.002 and abs(e - q[0]) <= 2.0:
            assert elbow >= margin - 1e-6
        elif (e < lo - 0.002 or e > hi + 0.002) and abs(e - q[0]) <= 2.0:
            assert elbow < margin + 1e-6


def program_rows(robot, n, rng):
    from test_program_config import program_of, tilted_readings

    qs = [
        np.clip(robot.q_home + rng.uniform(-0.3, 0.3, 6), robot.lower, robot.upper)
        for _ in range(n)
    ]
    return program_of(robot, qs), tilted_readings(robot, n, 1.0, rng)


def test_chunks_give_the_same_bytes_on_any_number_of_workers(rng) -> None:
    from drillnormal.io.tables import table_text
    from drillnormal.program.chunks import CellSpec, correct_in_chunks
    from drillnormal.program.correct import CorrectionOptions
    from drillnormal.program.postures import POSTURE_COLUMNS, posture_cells
    from drillnormal.program.records import correction_columns, correction_rows

    robot = load_cell("kr210_side")
    program, h = program_rows(robot, 12, rng)
    posture = PostureOptions(objective="stiffness")

    def text(workers, scheduler=None):
        run, figures = correct_in_chunks(
            CellSpec("kr210_side"), program, h, CorrectionOptions(), posture,
            workers=workers, scheduler=scheduler, chunk=5, overlap=2,
        )  # fmt: skip
        rows = correction_rows(run, robot, program)
        for row, f in zip(rows, figures):
            row.update(posture_cells(f))
        return table_text(correction_columns(robot, program, planned=POSTURE_COLUMNS), rows)

    one = text(1)
    assert one == text(2)
    distributed = pytest.importorskip("dask.distributed")
    with distributed.LocalCluster(n_workers=1, processes=False, dashboard_address=None) as c:
        with distributed.Client(c) as client:
            assert one == text(1, client)


def test_one_chunk_is_the_plain_run(rng) -> None:
    from drillnormal.program.chunks import CellSpec, correct_in_chunks
    from drillnormal.program.correct import CorrectionOptions, correct_program
    from drillnormal.program.postures import plan_postures

    robot = load_cell("kr210_side")
    program, h = program_rows(robot, 4, rng)
    posture = PostureOptions(objective="stiffness")
    plain, f_plain = plan_postures(correct_program(robot, robot.head, program, h), robot, posture)
    run, f = correct_in_chunks(CellSpec("kr210_side"), program, h, CorrectionOptions(), posture)
    for a, b in zip(plain.targets, run.targets):
        np.testing.assert_array_equal(a.q, b.q)
    assert [x.deflection for x in f_plain] == [x.deflection for x in f]


def test_huge_obstacles_and_stray_posture_flags_are_refused(tmp_path, capsys) -> None:
    from drillnormal.cli import main

    root = __import__("pathlib").Path(__file__).resolve().parent.parent
    cell = tmp_path / "cell.toml"
    cell.write_text(
        f'urdf = "{root / "robots" / "kuka_kr210" / "kr210.urdf"}"\nflange = "flange"\n'
        '[[obstacles]]\nname = "huge"\nshape = "box"\nsize_mm = [1e12, 1.0, 1.0]\n'
        "pose = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]\n"
    )
    with pytest.raises(InputError, match="size_mm"):
        load_cell(cell)
    cell.write_text(
        cell.read_text().replace("1e12", "100.0").replace("[0.0, 0.0, 0.0,", "[1e13, 0.0, 0.0,")
    )
    with pytest.raises(InputError, match="pose"):
        load_cell(cell)
    from test_program_config import write_program_files

    robot = load_cell("kr210_side")
    program, h = program_rows(robot, 2, np.random.default_rng(1))
    write_program_files(tmp_path, program, h)
    args = ["correct", "--cell", "kr210_side", "--program", str(tmp_path / "p.csv")]
    args += ["--readings", str(tmp_path / "m.csv"), "--out", str(tmp_path / "c.csv")]
    assert main([*args, "--spin-range-deg", "-3"]) == 2
    assert "--spin-range-deg" in capsys.readouterr().err
    assert main([*args, "--posture", "stiffness", "--min-gain", "lots"]) == 2
    assert "--min-gain" in capsys.readouterr().err


def test_min_gain_flag_parsing() -> None:
    from drillnormal.cli.program import _min_gain

    assert _min_gain("2%,5um") == pytest.approx((0.02, 5e-6))
    assert _min_gain("0") == (0.0, 0.0)
    assert _min_gain("10um") == pytest.approx((0.0, 1e-5))
    for bad in ("", "-1%", "100%", "5mm", "nan%"):
        with pytest.raises(InputError):
            _min_gain(bad)


def test_the_spin_step_bound_holds_across_chunk_edges(rng) -> None:
    """Chunks planned apart (no overlap, a tight 3 deg bound, chunks of 3): every neighbouring
    pair of planned holes, those across an edge too, ends at most the bound apart; and the
    bound is what needed the re-planning at the edges."""
    from drillnormal.program.chunks import CellSpec, correct_in_chunks
    from drillnormal.program.correct import CorrectionOptions

    robot = load_cell("kr210_side")
    program, h = program_rows(robot, 9, rng)
    step = math.radians(3.0)
    posture = PostureOptions(objective="stiffness", max_spin_step=step)
    free = PostureOptions(objective="stiffness", max_spin_step=None)

    def spins(options, chunk):
        _, figures = correct_in_chunks(
            CellSpec("kr210_side"), program, h, CorrectionOptions(), options, chunk=chunk,
            overlap=0,
        )  # fmt: skip
        return [f.spin for f in figures if math.isfinite(f.spin)]

    chunked = spins(posture, 3)
    assert len(chunked) >= 6
    assert max(abs(a - b) for a, b in zip(chunked, chunked[1:])) <= step + 1e-9
    unbounded = spins(free, 3)
    assert max(abs(a - b) for a, b in zip(unbounded, unbounded[1:])) > step  # a real test
