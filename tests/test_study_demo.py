"""IK studies (processes, in-process and Dask give the same answers), the correction benchmark,
the demo."""

from __future__ import annotations

import json

import numpy as np
import pytest

from drillnormal.bench.correct import bench_correct, demo_panel
from drillnormal.cli import main
from drillnormal.io.programfile import DrillProgram
from drillnormal.program.panel import grid_program
from drillnormal.program.study import ArmSpec, run_study


@pytest.fixture(scope="module")
def program():
    grid = grid_program(demo_panel(), 2, 3, 0.05)
    # plus one target far out of reach
    xyz = np.vstack([grid.xyz, [[2.5, 0.0, 0.3]]])
    abc = np.vstack([grid.abc, grid.abc[:1]])
    return DrillProgram(
        (*grid.ids, "FAR"), xyz, abc, (*grid.extra, {"row": "", "col": ""}), grid.extra_columns
    )


def test_study_in_process_and_in_a_pool_agree(program):
    specs = [ArmSpec(cell="ur10")]
    placements = [(0.0, 0.0, 0.0, 0.0), (0.2, 0.0, 0.0, np.deg2rad(10.0))]
    one = run_study(specs, program, placements, workers=1, chunk_size=3, multi_start=5)
    pool = run_study(specs, program, placements, workers=2, chunk_size=3, multi_start=5)
    assert [r.reachable.tolist() for r in one] == [r.reachable.tolist() for r in pool]
    for a, b in zip(one, pool):
        np.testing.assert_allclose(a.margin, b.margin, equal_nan=True)
    first = one[0]
    assert first.reachable[:-1].all() and not first.reachable[-1]
    assert first.reason[-1] == "out_of_reach"
    assert np.all((first.margin[:-1] > 0) & (first.margin[:-1] <= 1))


def test_study_margin_is_the_distance_to_the_nearest_limit(program):
    from drillnormal.ik import IKOptions, IKSolver
    from drillnormal.robots import load_cell

    robot = load_cell("ur10")
    res = run_study([ArmSpec(cell="ur10")], program, workers=1, multi_start=5)[0]
    # recompute independently for target 0 from a fresh solve
    sol = IKSolver(robot, IKOptions(free_spin=True, multi_start=5)).solve(
        program.pose(0), robot.q_home
    )
    lo, hi = robot.lower[robot.bounded], robot.upper[robot.bounded]
    q = sol.q[robot.bounded]
    expected = np.min(np.minimum(q - lo, hi - q) / ((hi - lo) / 2))
    assert res.margin[0] == pytest.approx(expected, rel=1e-6)


def test_study_on_a_dask_local_cluster(program):
    from dask import distributed  # part of the test extra

    with (
        distributed.LocalCluster(
            n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        on_dask = run_study(
            [ArmSpec(cell="ur10")], program, scheduler=client, chunk_size=4, multi_start=5
        )
    local = run_study([ArmSpec(cell="ur10")], program, workers=1, chunk_size=4, multi_start=5)
    assert on_dask[0].reachable.tolist() == local[0].reachable.tolist()
    np.testing.assert_allclose(on_dask[0].margin, local[0].margin, equal_nan=True)


def test_study_cli_json_and_plots(tmp_path, capsys, program):
    from test_program_config import write_program_csv

    write_program_csv(tmp_path / "p.csv", program)
    code = main(
        [
            "study",
            "--cell",
            "ur10",
            "--cell",
            "kr210",
            "--program",
            str(tmp_path / "p.csv"),
            "--workers",
            "1",
            "--multi-start",
            "3",
            "--plots",
            str(tmp_path),
            "--json",
        ]
    )
    out = json.loads(capsys.readouterr().out)
    assert code == 0 and [s["arm"] for s in out["studies"]] == ["ur10", "kr210"]
    assert out["studies"][0]["rows"][-1]["reachable"] is False
    assert (tmp_path / "study_map.png").exists()
    code = main(
        [
            "study",
            "--urdf",
            str(tmp_path / "none.urdf"),
            "--flange",
            "x",
            "--program",
            str(tmp_path / "p.csv"),
        ]
    )
    assert code == 2


def test_bench_correct_reports_its_figures():
    res = bench_correct(n=60, baseline_n=10)
    assert res["ok_rate"] > 0.9
    assert res["per_target_ms"] > 0 and res["baseline"]["per_target_ms"] > 0
    assert set(res["linearity"]) >= {"per_target_ms_small", "ratio_per_target_full_to_small"}


def test_demo_end_to_end(tmp_path, capsys):
    code = main(["demo", "--out", str(tmp_path / "demo"), "--json"])
    res = json.loads(capsys.readouterr().out)
    assert code == 0
    counts = res["summary"]["counts"]
    assert counts["refused"] == 1 and counts["out_of_reach"] == 1 and counts["ok"] == 35
    truth = res["true_error_deg"]
    assert truth["calibrated_full"]["mean"] < 0.03 < truth["nominal_head"]["mean"]
    for key in ("corrected", "krl", "rapid", "head", "blocks", "report", "view"):
        assert (tmp_path / "demo" / res["files"][key].split("/demo/")[-1]).exists()


@pytest.mark.parametrize("flags", [["--n", "0"], ["--n", "-5"], ["--n", "50", "--baseline-n", "0"]])
def test_bench_correct_refuses_empty_workloads(capsys, flags):
    try:
        code = main(["bench", "correct", *flags])
    except SystemExit as exc:  # a count below 1 is refused by the flag's own type
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err
    assert ("need n >= 10" in err) or ("must be an integer >= 1" in err and "--n" in err)
