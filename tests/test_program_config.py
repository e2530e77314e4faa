"""Programs keep their robot configuration through the correction: wrapping on the UR10 wrist,
KUKA S/T kept in the CSV and in the KRL, changes never silent. The corrected poses are checked by
an FK of their own and the configurations by the conventions' definitions (tests/test_ik_global)."""

from __future__ import annotations

import csv
import re

import numpy as np
import pytest

from drillnormal.cli import main
from drillnormal.ik import IKSolver
from drillnormal.io.programfile import POSE_COLUMNS, DrillProgram
from drillnormal.io.tables import write_table
from drillnormal.program.correct import correct_program
from drillnormal.robots import Robot, load_cell
from drillnormal.spatial import abc_from_rotation
from drillnormal.surfaces import Plane


def program_of(robot: Robot, qs: list[np.ndarray], extra: list[dict[str, str]] | None = None):
    poses = [robot.fk_tool(q) for q in qs]
    xyz = np.array([T.translation for T in poses])
    abc = np.array([abc_from_rotation(T.rotation) for T in poses])
    extra = extra or [{} for _ in qs]
    columns = tuple(sorted({k for e in extra for k in e}))
    ids = tuple(f"T{k:02d}" for k in range(len(qs)))
    return DrillProgram(ids, xyz, abc, tuple(extra), columns)


def write_program_csv(path, program: DrillProgram) -> None:
    """The program as the CSV users write: id, x_mm..c_deg."""
    rows = [
        {"id": i, **dict(zip(POSE_COLUMNS, [*(program.xyz[k] * 1e3), *np.rad2deg(program.abc[k])]))}
        for k, i in enumerate(program.ids)
    ]
    write_table(path, ["id", *POSE_COLUMNS], rows)


def write_program_files(folder, program: DrillProgram, h: np.ndarray) -> tuple:
    """``p.csv`` (the program) and ``m.csv`` (readings ``h`` (n, 4) [m], in mm) in ``folder``."""
    write_program_csv(folder / "p.csv", program)
    readings = [
        {"id": i, **{f"h{k + 1}_mm": h[j, k] * 1e3 for k in range(4)}}
        for j, i in enumerate(program.ids)
    ]
    write_table(folder / "m.csv", ["id", "h1_mm", "h2_mm", "h3_mm", "h4_mm"], readings)
    return folder / "p.csv", folder / "m.csv"


def tilted_readings(robot: Robot, n: int, tilt_deg: float, rng: np.random.Generator) -> np.ndarray:
    """Readings of a surface through every tip, tilted by ``tilt_deg`` in a random direction."""
    phi = rng.uniform(0, 2 * np.pi, n)
    t = np.tan(np.deg2rad(tilt_deg))
    normals = np.column_stack([t * np.cos(phi), t * np.sin(phi), -np.ones(n)])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    return robot.head.readings(Plane(np.zeros((n, 3)), normals))


def test_ur10_program_across_the_wrist_limit(rng: np.random.Generator) -> None:
    """wrist_3 sweeps through +-180 deg (limits +-180): every target is corrected, the wrist
    taking the same angle 2 pi round when the previous one left it at the other limit."""
    robot = load_cell("ur10")
    sweep = [-170.0, -175.0, -178.0, -179.5, 179.5, 178.0, 176.0, 179.0, -179.0, -176.0]
    qs = []
    for k, w3 in enumerate(sweep):
        q = robot.q_home.copy()
        q[0] = np.deg2rad(5.0 * k)
        q[5] = np.deg2rad(w3)
        qs.append(q)
    program = program_of(robot, qs)
    h = tilted_readings(robot, len(qs), 2.0, rng)
    run = correct_program(robot, robot.head, program, h)
    assert [t.status for t in run.targets] == ["ok"] * len(qs)
    for t in run.targets:
        assert robot.within_limits(t.q)
        assert (
            np.linalg.norm(robot.fk_tool(t.q).translation - t.T_base_tool_nominal.translation)
            < 1e-6
        )
    nominal = [np.rad2deg(t.q_nominal[5]) for t in run.targets]
    np.testing.assert_allclose(nominal, sweep, atol=1e-3)  # the wrist angle 2 pi round, in limits


def kuka_program(robot: Robot, rng: np.random.Generator, n: int = 12) -> tuple[list, list]:
    """Configurations near the KUKA home in several Status values, with their S/T."""
    solver = IKSolver(robot)
    qs, configs = [], []
    while len(qs) < n:
        q = robot.q_home + rng.uniform(-0.5, 0.5, 6)
        q[4] = rng.choice([-1.0, 1.0]) * rng.uniform(0.4, 1.2)  # both signs of A5: S bit 2
        if not robot.within_limits(q):
            continue
        qs.append(q)
        configs.append(solver.configuration(q))
    return qs, configs


def test_kr210_program_keeps_its_s_and_t_in_the_csv_and_the_krl(tmp_path, rng) -> None:
    robot = load_cell("kr210")
    qs, configs = kuka_program(robot, rng)
    assert len({c.s for c in configs}) >= 2
    program = program_of(robot, qs, [{"s": str(c.s), "t": str(c.t)} for c in configs])
    rows = [
        {
            "id": i,
            **dict(zip(POSE_COLUMNS, [*(program.xyz[k] * 1e3), *np.rad2deg(program.abc[k])])),
            **program.extra[k],
        }
        for k, i in enumerate(program.ids)
    ]
    write_table(tmp_path / "p.csv", ["id", *POSE_COLUMNS, "s", "t"], rows)
    h = tilted_readings(robot, len(qs), 1.5, rng) * 1e3
    readings = [
        {"id": i, **{f"h{k + 1}_mm": h[j, k] for k in range(4)}} for j, i in enumerate(program.ids)
    ]
    write_table(tmp_path / "m.csv", ["id", "h1_mm", "h2_mm", "h3_mm", "h4_mm"], readings)
    out, krl = tmp_path / "c.csv", tmp_path / "c.dat"
    code = main(
        [
            "correct",
            "--cell",
            "kr210",
            "--program",
            str(tmp_path / "p.csv"),
            "--readings",
            str(tmp_path / "m.csv"),
            "--out",
            str(out),
            "--krl",
            str(krl),
        ]
    )
    assert code == 0
    with open(out, newline="") as f:
        table = list(csv.DictReader(f))
    krl_text = krl.read_text()
    for row, config in zip(table, configs):
        assert row["status"] == "ok", row["reason"]
        assert (int(row["s"]), int(row["t"])) == (config.s, config.t)
        assert row["config_changed"] == "0"
        name = "XP" + row["id"]
        decl = re.search(rf"DECL E6POS {name}=\{{([^}}]*)\}}", krl_text)
        assert decl is not None
        fields = dict(f.strip().split(" ") for f in decl.group(1).split(","))
        assert (int(fields["S"]), int(fields["T"])) == (config.s, config.t)
        q = robot.q_from_joint_values(np.deg2rad([float(row[c]) for c in robot.joint_columns]))
        assert IKSolver(robot).configuration(q) == config  # the joints really are in it


def test_an_impossible_asked_turn_keeps_the_status_and_says_it_changed(rng) -> None:
    robot = load_cell("kr210")
    qs, configs = kuka_program(robot, rng, 4)
    extra = [{"s": str(c.s), "t": str(c.t)} for c in configs]
    extra[1] = {"s": str(configs[1].s), "t": str(configs[1].t ^ 0b111111)}  # every turn flipped
    program = program_of(robot, qs, extra)
    run = correct_program(robot, robot.head, program, tilted_readings(robot, 4, 1.0, rng))
    assert [t.status for t in run.targets] == ["ok"] * 4
    assert [t.config_changed for t in run.targets] == [False, True, False, False]
    t = run.targets[1]
    assert t.config.s == configs[1].s and t.config.t != configs[1].t ^ 0b111111
    values = np.rad2deg(robot.joint_values(t.q))  # the written Turn is the joints' own
    assert t.config_written.t == sum(1 << i for i in range(6) if values[i] < 0)


def test_an_impossible_asked_status_fails_alone(rng) -> None:
    """A Status no solution has (the elbow of a pose every solution of which has bit 1 clear):
    that target fails as config_unreachable, the others are corrected."""
    robot = load_cell("kr210")
    qs = [robot.q_home, np.deg2rad([0.0, -60.0, -100.0, 0.0, 60.0, 0.0]), robot.q_home]
    solver = IKSolver(robot)
    assert all(r.config.s & 2 == 0 for r in solver.solve_all(robot.fk_tool(qs[1])))  # by hand
    configs = [solver.configuration(q) for q in qs]
    extra = [{"s": str(c.s), "t": str(c.t)} for c in configs]
    extra[1] = {"s": str(configs[1].s | 2), "t": ""}
    run = correct_program(
        robot, robot.head, program_of(robot, qs, extra), tilted_readings(robot, 3, 1.0, rng)
    )
    assert [t.status for t in run.targets] == ["ok", "config_unreachable", "ok"]
    assert "solutions exist in" in run.targets[1].reason


def test_a_change_of_branch_is_flagged(rng) -> None:
    """No S/T given: the home's Status is kept while it can be (the Turn follows A1 through 0);
    a target that no solution in that Status reaches takes another, and says so."""
    robot = load_cell("kr210")
    qs = [
        robot.q_home + np.deg2rad([10.0, 0, 0, 0, 0, 0]),
        robot.q_home + np.deg2rad([-10.0, 0, 0, 0, 0, 0]),
        np.deg2rad([0.0, -60.0, -100.0, 0.0, 60.0, 0.0]),  # the wrist behind A1, elbow down
        np.deg2rad([3.0, -58.0, -100.0, 0.0, 60.0, 0.0]),
    ]
    solver = IKSolver(robot)
    assert all(r.config.s & 2 == 0 for r in solver.solve_all(robot.fk_tool(qs[2])))  # by hand
    program = program_of(robot, qs)
    run = correct_program(robot, robot.head, program, tilted_readings(robot, 4, 1.0, rng))
    assert [t.status for t in run.targets] == ["ok"] * 4
    s = [t.config.s for t in run.targets]
    assert s[:2] == [2, 2] and s[2] == s[3] and s[2] & 2 == 0
    assert [t.config_changed for t in run.targets] == [False, False, True, False]
    assert run.targets[1].config.t & 1  # A1 < 0: Turn bit 0, and no change reported for it


@pytest.mark.parametrize("cell", ["irb6700"])
def test_the_abb_cell_corrects_with_its_confdata(cell, rng) -> None:
    robot = load_cell(cell)
    solver = IKSolver(robot)
    qs = [robot.q_home + rng.uniform(-0.3, 0.3, 6) for _ in range(6)]
    configs = [solver.configuration(q) for q in qs]
    extra = [c.columns() for c in configs]
    run = correct_program(
        robot, robot.head, program_of(robot, qs, extra), tilted_readings(robot, 6, 1.0, rng)
    )
    assert [t.status for t in run.targets] == ["ok"] * 6
    assert [t.config for t in run.targets] == configs
