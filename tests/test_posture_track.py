"""Posture planning on the track cell against a brute force made here: every track position
at 10 mm within the track range, the elbow interval of the closed form against the IK's own
joints along the whole rail, and the targets of ``bench posture --cell kr210_track`` (seed 0)
on which the planner once searched only part of the track: targets 0 and 8 (the track
interval cut short where the elbow point passes the A2 axis, |δ| 22x and 18x the sweep's),
1 and 12 (an optimum on the clearance limit along the track, 1.10x and 1.05x)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drillnormal.bench.posture import SPREAD
from drillnormal.planning import PostureOptions, PosturePlanner, StiffnessModel
from drillnormal.robots import load_cell

STEP = 0.010  #: the brute force's track step [m]
SPINS = np.radians(np.arange(0.0, 360.0, 10.0))  #: spins tried where spin 0 does not clear


@pytest.fixture(scope="module")
def track():
    return load_cell("kr210_track")


@pytest.fixture(scope="module")
def planner(track):
    return PosturePlanner(track, PostureOptions(objective="stiffness"))


def bench_targets(robot, n, seed=0, spread=SPREAD):
    """The targets of ``bench posture`` (FK of configurations around home)."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        q = np.clip(robot.q_home + rng.uniform(-spread, spread, robot.nq), robot.lower, robot.upper)
        out.append((robot.fk_tool(q), q))
    return out


def admissible(planner, robot, q, T, stiffness) -> float:
    """|δ| of configuration ``q`` when it keeps every constraint (joint margins, singularity
    margin, clearance), else ``inf``; computed from the joints and the models themselves."""
    o = planner.options
    revolute = np.array([k == "revolute" for k in robot.joint_kinds])
    iq = np.array([robot.model.idx_qs[j] for j in robot.joint_ids])
    lo, hi, v = robot.lower[iq], robot.upper[iq], q[iq]
    if np.min(np.minimum(v - lo, hi - v)[revolute]) < o.margin:
        return math.inf
    if planner.singular.distance(q).smallest < o.singularity_margin:
        return math.inf
    if planner.scene.clearance(q, T).distance < o.clearance:
        return math.inf
    return stiffness.deflection(q, o.thrust).distance


def brute_force(planner, robot, T, q) -> float:
    """The least admissible |δ| over every track position at :data:`STEP` within the track
    range, in the target's branch; the nominal head's drill axis is A6's, so a spin turns A6
    only and |δ| does not depend on it (checked): each position takes its first spin of
    :data:`SPINS` that keeps the constraints. The keep rule (the programmed posture unless the
    best gains more than the threshold) applied."""
    stiffness = StiffnessModel(robot)
    o = planner.options
    e0 = float(q[0])
    n = int(round(o.track_range / STEP))
    best = math.inf
    for e in e0 + STEP * np.arange(-n, n + 1):
        if not robot.lower[0] <= e <= robot.upper[0]:
            continue
        q0 = planner.posture(T, 0.0, q, float(e))
        if q0 is None:
            continue
        d0 = stiffness.deflection(q0, o.thrust).distance
        if d0 >= best:
            continue
        for s in SPINS:
            qs = planner.posture(T, float(s), q0, float(e))
            if qs is None:
                continue
            d = admissible(planner, robot, qs, T, stiffness)
            if math.isfinite(d):
                assert d == pytest.approx(d0, rel=1e-9)  # a spin turns A6 only
                best = d
                break
    keep = admissible(planner, robot, planner.posture(T, 0.0, q), T, stiffness)
    if math.isfinite(keep) and not keep - best > planner.threshold(keep):
        return keep
    return best


@pytest.mark.parametrize("target", [0, 1, 8, 12])
def test_planned_track_postures_are_the_brute_forces_optimum(track, planner, target) -> None:
    T, q = bench_targets(track, target + 1)[target]
    planned = planner.plan(T, q)
    assert planned.ok, planned.detail
    best = brute_force(planner, track, T, q)
    assert planned.deflection <= 1.01 * best, (planned.deflection, best)
    assert abs(planned.track - q[0]) <= planner.options.track_range + 1e-9
    assert planned.clearance.distance >= planner.options.clearance - 1e-12
    assert planned.margin >= planner.options.margin - 1e-12
    assert planned.singularity >= planner.options.singularity_margin - 1e-12
    T_q = track.fk_tool(planned.q)
    np.testing.assert_allclose(T_q.translation, T.translation, atol=1e-9)  # tip kept
    assert T_q.rotation[:, 2] @ T.rotation[:, 2] > 1 - 1e-12  # drill axis kept


def test_both_sides_of_the_shoulder_are_searched(track, planner) -> None:
    """A target near the shoulder: the elbow keeps its margin in two runs of the track, the
    programmed position at the start of one; the planner's posture is the brute force's, in
    the other run."""
    T, q = bench_targets(track, 50, spread=0.9)[49]
    margin = planner.options.singularity_margin
    runs = planner.singular.track_intervals(q, T, 0, margin, planner.options.track_range)
    assert len(runs) == 2
    planned = planner.plan(T, q)
    assert planned.ok
    assert planned.deflection <= 1.01 * brute_force(planner, track, T, q)
    assert runs[0][0] - 1e-9 <= planned.track <= runs[0][1] + 1e-9 < q[0]


@pytest.mark.parametrize("target", [0, 8, 13])
def test_the_track_intervals_against_the_ik_along_the_rail(track, planner, target) -> None:
    """Every run the closed form gives against the IK's own elbow at 10 mm along the whole
    rail: inside a run the elbow keeps its margin, outside it does not; the run through the
    programmed position holds every position the elbow reaches from there keeping its margin
    (the track interval once stopped where the elbow point passed the A2 axis)."""
    T, q = bench_targets(track, target + 1)[target]
    margin = planner.options.singularity_margin
    runs = planner.singular.track_intervals(q, T, 0, margin, 6.0)
    here = planner.singular.track_interval(q, T, 0, margin, 6.0)
    assert here in runs
    label = planner.solver.analytic.label_of(q)
    es = np.arange(float(track.lower[0]), float(track.upper[0]) + 1e-9, STEP)
    connected = {}
    for direction in (1, -1):
        keeps = True
        for e in sorted(
            (e for e in es if (e - q[0]) * direction >= 0), key=lambda e: abs(e - q[0])
        ):
            qe = planner.posture(T, 0.0, q, float(e))
            if qe is None:  # beyond the reach or a joint limit: the runs do not claim those
                keeps = False
                continue
            assert planner.solver.analytic.label_of(qe) == label
            elbow = planner.singular.distance(qe).elbow
            keeps = keeps and elbow >= margin
            connected[float(e)] = keeps
            if any(a + 0.002 <= e <= b - 0.002 for a, b in runs):
                assert elbow >= margin - 1e-6
            elif all(e < a - 0.002 or e > b + 0.002 for a, b in runs):
                assert elbow < margin + 1e-6
    reached = [e for e, keeps in connected.items() if keeps]
    assert here[0] <= min(reached) + 0.002 and max(reached) - 0.002 <= here[1]


SIDE_SPIN_STEP = math.radians(2.0)  #: the side-head brute force's spin step [rad]
SIDE_TRACK_STEP = 0.020  #: ... and its track step [m]


def brute_force_2d(planner, robot, T, q) -> float:
    """The least admissible |δ| over every track position at :data:`SIDE_TRACK_STEP` within
    the track range and every spin at :data:`SIDE_SPIN_STEP` in the spin range (continued
    outward from the programmed spin at each position), in the target's branch; the keep rule
    applied. For a head whose drill axis is not A6's, where |δ| depends on the spin."""
    stiffness = StiffnessModel(robot)
    o = planner.options
    e0 = float(q[0])
    n = int(round(o.track_range / SIDE_TRACK_STEP))
    spins = np.arange(SIDE_SPIN_STEP, o.spin_range + 1e-9, SIDE_SPIN_STEP)
    best = math.inf
    for e in e0 + SIDE_TRACK_STEP * np.arange(-n, n + 1):
        if not robot.lower[0] <= e <= robot.upper[0]:
            continue
        q0 = planner.posture(T, 0.0, q, float(e))
        if q0 is None:
            continue
        for direction in (1.0, -1.0):
            ref = q0
            for s in [0.0, *(direction * spins)]:
                qs = planner.posture(T, float(s), ref, float(e))
                if qs is None:
                    continue
                ref = qs
                if stiffness.deflection(qs, o.thrust).distance < best:
                    best = min(best, admissible(planner, robot, qs, T, stiffness))
    keep = admissible(planner, robot, planner.posture(T, 0.0, q), T, stiffness)
    if math.isfinite(keep) and not keep - best > planner.threshold(keep):
        return keep
    return best


@pytest.fixture(scope="module")
def side_track():
    from drillnormal.bench.posture import random_cell

    return random_cell("kr210_track", 1)


@pytest.mark.parametrize("target", [4, 5, 8, 18])
def test_a_spin_dependent_track_cell_is_searched_jointly(side_track, target) -> None:
    """A side-mounted head on the track arm (``random_cell("kr210_track", 1)``): |δ| depends
    on the spin, and the best spin at the best track position lies far from the programmed
    track's best spin (targets 4 and 5 once planned 1.138x and 1.136x a 1 deg x 20 mm sweep,
    alternating track and spin searches from there). Targets 8 and 18 (once 1.077x and 1.070x,
    the joint search's starts all clearing grid points): the optimum on a clearance limit that
    runs obliquely across spin and track, in a clear strip narrower than the 2-D grid, reached
    from a start on that limit. Planned within 1 % of a 2-D brute force."""
    planner = PosturePlanner(side_track, PostureOptions(objective="stiffness"))
    T, q = bench_targets(side_track, target + 1)[target]
    planned = planner.plan(T, q)
    assert planned.ok, planned.detail
    best = brute_force_2d(planner, side_track, T, q)
    assert math.isfinite(best)
    assert planned.deflection <= 1.01 * best, (planned.deflection, best)
    assert abs(planned.track - q[0]) <= planner.options.track_range + 1e-9
    assert planned.clearance.distance >= planner.options.clearance - 1e-12
    assert planned.margin >= planner.options.margin - 1e-12
    assert planned.singularity >= planner.options.singularity_margin - 1e-12
    T_q = side_track.fk_tool(planned.q)
    np.testing.assert_allclose(T_q.translation, T.translation, atol=1e-9)  # tip kept
    assert T_q.rotation[:, 2] @ T.rotation[:, 2] > 1 - 1e-12  # drill axis kept
