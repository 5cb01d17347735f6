"""IK: FK -> IK -> FK round trips within limits, unreachable targets, warm starts; the limits."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tdcr.kinematics.chain import batch_forward, flatten, forward
from tdcr.kinematics.common import Arc, Bend, arc_to_bend
from tdcr.kinematics.ik import IKSolver
from tdcr.kinematics.limits import JointLimits
from tdcr.kinematics.workspace import sample_feasible
from tdcr.robot import load_robot

PROTOTYPE = load_robot("prototype")
EXTENDED = load_robot("extended")
SOLVERS = {name: IKSolver(load_robot(name)) for name in ("prototype", "extended")}
KAPPA_MAX = 1 / 0.14


def _extensible(robot, low=0.8, high=1.2):
    segments = tuple(
        dataclasses.replace(seg, extensible=True, length_min=low * seg.length, length_max=high * seg.length)
        for seg in robot.segments
    )
    return dataclasses.replace(robot, segments=segments)


def _assert_within_limits(solver, result):
    q = flatten(result.bends)
    assert solver.limits.feasible(q)
    assert not solver.limits.violations(q)
    stroke = solver.robot.actuator.stroke
    assert all(0.0 <= x <= stroke for x in result.actuator_positions)
    for length, lo, hi in zip(result.cables, solver.limits.cable_min, solver.limits.cable_max):
        assert lo <= length <= hi


def _check_round_trip(solver, bends, tolerance=1e-6):
    target = forward(bends)[:3, 3]
    result = solver.solve(target, tolerance=tolerance)
    assert result.reachable, (bends, result.error_m)
    assert result.error_m <= tolerance
    np.testing.assert_allclose(forward(result.bends)[:3, 3], target, atol=tolerance)
    np.testing.assert_allclose(result.position, target, atol=tolerance)
    _assert_within_limits(solver, result)
    return result


kappas = st.one_of(st.just(0.0), st.just(1e-9), st.floats(0.0, 1e-6), st.floats(0.0, KAPPA_MAX))
phis = st.one_of(st.floats(-math.pi, math.pi), st.sampled_from([math.pi, -math.pi, math.nextafter(math.pi, 0)]))


@settings(max_examples=1500, deadline=None)
@given(kappa=kappas, phi=phis)
def test_single_segment_round_trip(kappa, phi):
    result = _check_round_trip(SOLVERS["prototype"], [arc_to_bend(Arc(0.22, kappa, phi))], 1e-9)
    assert result.arcs[0].kappa == pytest.approx(kappa, abs=1e-6)


@settings(max_examples=400, deadline=None)
@given(kappa1=kappas, phi1=phis, kappa2=kappas, phi2=phis)
def test_two_segment_round_trip(kappa1, phi1, kappa2, phi2):
    solver = SOLVERS["extended"]
    bends = [arc_to_bend(Arc(0.22, kappa1, phi1)), arc_to_bend(Arc(0.22, kappa2, phi2))]
    if not solver.limits.feasible(flatten(bends)):
        # Beyond the strokes: the target may be unreachable, but the answer must be in limits.
        result = solver.solve(forward(bends)[:3, 3])
        _assert_within_limits(solver, result)
        return
    _check_round_trip(solver, bends)


def test_two_segment_success_rate_over_random_reachable_targets():
    solver = SOLVERS["extended"]
    q = sample_feasible(solver.limits, 2000, np.random.default_rng(77))
    targets, _ = batch_forward(q[:, 0::3], q[:, 1::3], q[:, 2::3])
    solved = 0
    for target in targets.tolist():
        result = solver.solve(target)
        solved += result.reachable
        _assert_within_limits(solver, result)
    assert solved / len(targets) >= 0.995


@pytest.mark.parametrize("name", ["prototype", "extended"])
def test_extensible_chains_round_trip(name):
    robot = _extensible(load_robot(name))
    solver = IKSolver(robot)
    q = sample_feasible(solver.limits, 300, np.random.default_rng(5))
    for row in q.tolist():
        bends = [Bend(*row[i:i + 3]) for i in range(0, len(row), 3)]
        _check_round_trip(solver, bends)


def test_three_segment_chain_round_trip():
    segs = EXTENDED.segments + (dataclasses.replace(EXTENDED.segments[0], tendon_angles=(0.0, 2.1, 4.2)),)
    solver = IKSolver(dataclasses.replace(EXTENDED, segments=segs))
    q = sample_feasible(solver.limits, 100, np.random.default_rng(6))
    solved = sum(
        solver.solve(forward([Bend(*row[i:i + 3]) for i in range(0, 9, 3)])[:3, 3]).reachable
        for row in q.tolist()
    )
    assert solved >= 98


@pytest.mark.parametrize(
    "name,target",
    [
        ("prototype", (1.0, 0.0, 0.0)),
        ("prototype", (0.05, 0.02, 0.2)),  # off the 2-DOF surface of one inextensible segment
        ("prototype", (0.0, 0.0, -0.3)),
        ("extended", (0.5, 0.1, 0.1)),
        ("extended", (0.0, 0.0, 0.6)),
        ("extended", (0.1, 0.1, 0.35)),
        ("extended", (0.0, 0.0, 0.0)),
    ],
)
def test_unreachable_targets_give_the_nearest_pose_within_limits(name, target):
    solver = SOLVERS[name]
    result = solver.solve(target)
    assert not result.reachable
    _assert_within_limits(solver, result)
    reached = forward(result.bends)[:3, 3]
    assert result.error_m == pytest.approx(np.linalg.norm(reached - target), abs=1e-12)
    # Nearest: no sampled feasible pose is closer (up to the samples' own spacing).
    q = sample_feasible(solver.limits, 100_000, np.random.default_rng(8))
    tips, _ = batch_forward(q[:, 0::3], q[:, 1::3], q[:, 2::3])
    best_sample = np.linalg.norm(tips - target, axis=1).min()
    assert result.error_m <= best_sample + 1e-9


def test_warm_start_at_the_answer_needs_no_iterations():
    solver = SOLVERS["extended"]
    bends = [arc_to_bend(Arc(0.22, 3.0, 0.2)), arc_to_bend(Arc(0.22, 5.0, 2.0))]
    result = solver.solve(forward(bends)[:3, 3], initial=bends)
    assert result.iterations == 0 and result.attempts == 1


def test_warm_start_along_a_path_converges_quickly():
    solver = SOLVERS["extended"]
    previous = None
    iterations = []
    for t in np.linspace(0, 1, 50):
        bends = [arc_to_bend(Arc(0.22, 2 + 3 * t, 0.5 * t)), arc_to_bend(Arc(0.22, 5 - 2 * t, 1 - t))]
        result = solver.solve(forward(bends)[:3, 3], initial=previous)
        assert result.reachable
        iterations.append(result.iterations)
        previous = result.bends
    assert max(iterations[1:]) <= 4


def test_infeasible_warm_start_is_brought_within_limits():
    solver = SOLVERS["extended"]
    wild = [Bend(5.0, -5.0, 0.22), Bend(-3.0, 4.0, 0.3)]
    target = forward([arc_to_bend(Arc(0.22, 2.0, 0.0))] * 2)[:3, 3]
    result = solver.solve(target, initial=wild)
    assert result.reachable
    _assert_within_limits(solver, result)


@pytest.mark.parametrize("bad", [(0.0, 0.0), (math.nan, 0.0, 0.2), (0.0, math.inf, 0.2)])
def test_bad_targets_raise(bad):
    with pytest.raises(ValueError):
        SOLVERS["prototype"].solve(bad)


# --- limits ---------------------------------------------------------------------------------


def test_cable_ranges_follow_stroke_and_home():
    limits = JointLimits(EXTENDED)
    assert limits.straight == pytest.approx([0.22] * 3 + [0.44] * 3)
    assert limits.cable_min == pytest.approx([0.22 - 0.075] * 3 + [0.44 - 0.075] * 3)
    assert limits.cable_max == pytest.approx([0.22 + 0.075] * 3 + [0.44 + 0.075] * 3)
    assert limits.actuator_positions(limits.straight) == pytest.approx([0.075] * 6)
    assert limits.free == [0, 1, 3, 4]


def test_violations_name_each_broken_limit():
    limits = JointLimits(EXTENDED)
    q = flatten([Bend(2.0, 0.0, 0.22), Bend(0.0, -1.5, 0.22)])
    kinds = {(v.kind, v.index) for v in limits.violations(q)}
    assert ("curvature", 0) in kinds and ("curvature", 1) not in kinds
    assert any(kind == "stroke" for kind, _ in kinds)
    assert not limits.feasible(q)
    assert limits.violations(flatten([Bend(0.0, 0.0, 0.22)] * 2)) == []


@settings(max_examples=500, deadline=None)
@given(st.lists(st.floats(-3.0, 3.0), min_size=4, max_size=4))
def test_projection_lands_within_limits(values):
    limits = JointLimits(EXTENDED)
    q = [values[0], values[1], 0.22, values[2], values[3], 0.22]
    projected = limits.project(q)
    if projected is None:  # alternating projections may give up; the bisection never does
        projected = limits.toward_feasible([0, 0, 0.22, 0, 0, 0.22], q)
    assert limits.feasible(projected)
    if limits.feasible(q):
        assert projected == q
