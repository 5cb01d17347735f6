"""Pose IK: the pose kernel's Jacobians, rotations, and solves for direction, position + direction and
full orientation targets, with one part held when not both can be met; always within limits."""

from __future__ import annotations

import dataclasses
import math
import pathlib

import numpy as np
import pytest

from tdcr.kinematics.chain import ChainModel, batch_forward, flatten, forward, segment_frames, unflatten
from tdcr.kinematics.common import Arc, Bend, arc_to_bend
from tdcr.kinematics.ik import IKSolver
from tdcr.kinematics.ik.pose import PoseTarget, angle_between, rotation_from_vector, rotation_vector
from tdcr.kinematics.workspace import sample_feasible
from tdcr.robot import load_robot

THREE = pathlib.Path(__file__).parents[1] / "system" / "three_segments.toml"
EXTENDED = load_robot("extended")
SOLVERS = {"extended": IKSolver(EXTENDED), "three": IKSolver(load_robot(str(THREE))),
           "prototype": IKSolver(load_robot("prototype"))}


def _extensible(robot, low=0.8, high=1.2):
    segments = tuple(dataclasses.replace(seg, extensible=True, length_min=low * seg.length,
                                         length_max=high * seg.length) for seg in robot.segments)
    return dataclasses.replace(robot, segments=segments)


def _targets(solver, count, seed):
    q = sample_feasible(solver.limits, count, np.random.default_rng(seed))
    positions, rotations = batch_forward(q[:, 0::3], q[:, 1::3], q[:, 2::3])
    return q, positions, rotations


def _dense(solver, count=200_000):
    q = sample_feasible(solver.limits, count, np.random.default_rng(8))
    return batch_forward(q[:, 0::3], q[:, 1::3], q[:, 2::3])


def _within_limits(solver, result):
    assert solver.limits.feasible(flatten(result.bends))
    assert not solver.limits.violations(flatten(result.bends))


# --- the kernel ---------------------------------------------------------------------------------


@pytest.mark.parametrize("robot", [EXTENDED, _extensible(EXTENDED)], ids=["inextensible", "extensible"])
def test_pose_jacobians_match_finite_differences(robot):
    model = ChainModel(robot)
    q_all = sample_feasible(IKSolver(robot).limits, 50, np.random.default_rng(3)).tolist()
    q_all += [[0.0, 0.0, 0.22, 0.0, 0.0, 0.22], [1e-9, 0.0, 0.22, 0.0, -2e-9, 0.22], [0.03, -0.02, 0.22, 0.0, 0.0, 0.22]]
    for q in q_all:
        p, r, jp, jw = model.pose(q)
        rotation = np.array(r).reshape(3, 3)
        np.testing.assert_allclose(rotation @ rotation.T, np.eye(3), atol=1e-12)
        for i in range(len(q)):
            h = 1e-6
            up, down = list(q), list(q)
            up[i] += h
            down[i] -= h
            p_up, r_up, _, _ = model.pose(up, with_jacobian=False)
            p_down, r_down, _, _ = model.pose(down, with_jacobian=False)
            np.testing.assert_allclose(jp[i], (np.array(p_up) - p_down) / (2 * h), atol=1e-8)
            spin = (np.array(r_up).reshape(3, 3) - np.array(r_down).reshape(3, 3)) / (2 * h) @ rotation.T
            np.testing.assert_allclose(jw[i], [spin[2, 1], spin[0, 2], spin[1, 0]], atol=1e-8)


def test_forward_frames_and_kernel_agree():
    model = ChainModel(EXTENDED)
    for q in sample_feasible(SOLVERS["extended"].limits, 20, np.random.default_rng(4)).tolist():
        bends = unflatten(q)
        tip = forward(bends)
        p, r, _, _ = model.pose(q, with_jacobian=False)
        np.testing.assert_allclose(tip[:3, 3], p, atol=1e-15)
        np.testing.assert_allclose(tip[:3, :3].ravel(), r, atol=1e-15)
        np.testing.assert_allclose(segment_frames(bends)[-1], tip, atol=1e-15)
        # The first frame is segment 1 alone.
        np.testing.assert_allclose(segment_frames(bends)[0], forward(bends[:1]), atol=1e-15)


@pytest.mark.parametrize("vector", [(0, 0, 0), (1e-9, 0, 0), (0.3, -0.2, 0.1), (0, math.pi, 0),
                                    (math.pi - 1e-7, 0, 0), (1.0, 1.0, 1.0), (0, 0, -math.pi + 1e-5)])
def test_rotation_vector_round_trip(vector):
    r = rotation_from_vector(vector)
    back = rotation_vector(r)
    np.testing.assert_allclose(rotation_from_vector(back), r, atol=1e-9)
    assert np.linalg.norm(back) <= math.pi + 1e-12


# --- reachable targets ----------------------------------------------------------------------------


def test_position_and_direction_on_two_segments():
    solver = SOLVERS["extended"]
    _, positions, rotations = _targets(solver, 300, 21)
    solved = 0
    for p, r in zip(positions, rotations):
        result = solver.solve_pose(p, direction=r[:, 2])
        _within_limits(solver, result)
        if result.reachable:
            solved += 1
            assert result.error_m <= 1e-6 and result.angle_error_rad <= 1e-6
            assert angle_between(result.direction, r[:, 2]) <= 1e-6
            np.testing.assert_allclose(forward(result.bends)[:3, 3], p, atol=1e-6)
    assert solved >= 298


def test_full_orientation_on_three_segments():
    solver = SOLVERS["three"]
    _, positions, rotations = _targets(solver, 200, 22)
    solved = 0
    for p, r in zip(positions, rotations):
        result = solver.solve_pose(p, rotation=r)
        _within_limits(solver, result)
        if result.reachable:
            solved += 1
            reached = forward(result.bends)
            assert np.linalg.norm(reached[:3, 3] - p) <= 1e-6
            assert np.linalg.norm(rotation_vector((reached[:3, :3].T @ r).ravel())) <= 1e-6
    assert solved >= 197


def test_extensible_segments_meet_position_and_direction():
    solver = IKSolver(_extensible(EXTENDED))
    _, positions, rotations = _targets(solver, 100, 23)
    for p, r in zip(positions, rotations):
        result = solver.solve_pose(p, rotation=r)  # 6 DOF: a full orientation too
        assert result.reachable, (result.error_m, result.angle_error_rad)
        _within_limits(solver, result)


@pytest.mark.parametrize("name", ["prototype", "extended", "three"])
def test_direction_only(name):
    solver = SOLVERS[name]
    _, _, rotations = _targets(solver, 60, 24)
    for r in rotations:
        result = solver.solve_pose(direction=r[:, 2])
        assert result.reachable and result.angle_error_rad <= 1e-6
        _within_limits(solver, result)
        assert result.error_m == 0.0  # no position asked for


def test_one_segment_direction_fixes_the_bend():
    solver = SOLVERS["prototype"]
    bend = arc_to_bend(Arc(0.22, 4.0, 2.5))
    direction = forward([bend])[:3, 2]
    result = solver.solve_pose(direction=direction)
    assert result.iterations == 0  # the closed form is the answer
    np.testing.assert_allclose(result.bends[0], bend, atol=1e-12)


def test_warm_start_at_the_answer_needs_no_iterations():
    solver = SOLVERS["three"]
    q, positions, rotations = _targets(solver, 1, 25)
    result = solver.solve_pose(positions[0], direction=rotations[0][:, 2], initial=unflatten(q[0]))
    assert result.reachable and result.iterations == 0 and result.attempts == 1


# --- not both: the held part and the nearest other ---------------------------------------------------


def test_position_held_direction_as_close_as_the_robot_allows():
    solver = SOLVERS["extended"]
    rng = np.random.default_rng(26)
    _, targets, _ = _targets(solver, 6, 27)
    starts = sample_feasible(solver.limits, 150, np.random.default_rng(30)).tolist()
    for p in targets:
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        result = solver.solve_pose(p, direction=direction, exact="position")
        _within_limits(solver, result)
        assert result.error_m <= 1e-6  # held
        # Compare with configurations that meet the position exactly, found from many starts
        # (2 inextensible segments: a curve of them), pointing as close as they can.
        best = math.inf
        for start in starts:
            other = solver.solve(p, initial=unflatten(start))
            if other.reachable:
                best = min(best, angle_between(other.direction, direction))
        assert result.angle_error_rad <= best + 1e-6, (result.angle_error_rad, best)
        assert not result.reachable or result.angle_error_rad <= 1e-6


def test_direction_held_position_as_close_as_the_robot_allows():
    solver = SOLVERS["extended"]
    positions, rotations = _dense(solver)
    _, _, wanted = _targets(solver, 6, 28)
    rng = np.random.default_rng(29)
    for r in wanted:
        direction = r[:, 2]
        target = rng.uniform(-0.2, 0.2, 3) + [0, 0, 0.25]
        result = solver.solve_pose(target, direction=direction, exact="direction")
        _within_limits(solver, result)
        assert result.angle_error_rad <= 1e-6
        near = np.arccos(np.clip(rotations[:, :, 2] @ direction, -1, 1)) < 0.01
        best = np.linalg.norm(positions[near] - target, axis=1).min()
        assert result.error_m <= best + 1e-6, (result.error_m, best)


def test_unreachable_direction_gives_the_nearest_one():
    solver = SOLVERS["extended"]
    _, rotations = _dense(solver)
    for direction in ([0.0, 0.0, -1.0], [0.3, -0.2, -0.93], [0.1, 0.2, -0.97]):
        direction = np.array(direction) / np.linalg.norm(direction)
        result = solver.solve_pose(direction=direction)
        _within_limits(solver, result)
        best = np.arccos(np.clip(rotations[:, :, 2] @ direction, -1, 1)).min()
        assert best > 0.05 and not result.reachable  # beyond the bends the strokes allow
        assert result.angle_error_rad <= best + 1e-9


def test_position_beyond_reach_with_a_direction_gives_the_nearest_position():
    solver = SOLVERS["extended"]
    positions, _ = _dense(solver)
    target = np.array([0.2, 0.1, 0.45])
    result = solver.solve_pose(target, direction=[0, 0, 1], exact="position")
    _within_limits(solver, result)
    assert not result.reachable
    assert result.error_m <= np.linalg.norm(positions - target, axis=1).min() + 1e-9


# --- bad targets --------------------------------------------------------------------------------------


@pytest.mark.parametrize("kwargs,fragment", [
    ({}, "needs a position"),
    ({"direction": (0, 0, 0)}, "must not be zero"),
    ({"direction": (0, math.nan, 1)}, "finite"),
    ({"position": (0, 0), "direction": (0, 0, 1)}, "3 finite"),
    ({"rotation": np.eye(3) * 2}, "orthonormal"),
    ({"rotation": np.diag([1.0, 1.0, -1.0])}, "reflection"),
    ({"direction": (1, 0, 0), "rotation": np.eye(3)}, "disagree"),
    ({"direction": (0, 0, 1), "exact": "both"}, "exact"),
])
def test_bad_targets_raise(kwargs, fragment):
    with pytest.raises(ValueError, match=fragment):
        PoseTarget.make(**kwargs)
    with pytest.raises(ValueError, match=fragment):
        SOLVERS["extended"].solve_pose(**kwargs)


def test_position_only_solve_reports_the_direction_it_reached():
    solver = SOLVERS["extended"]
    bends = [Bend(0.3, -0.4, 0.22), Bend(-0.5, 0.2, 0.22)]
    tip = forward(bends)
    result = solver.solve(tip[:3, 3])
    np.testing.assert_allclose(result.direction, forward(result.bends)[:3, 2], atol=1e-12)
    assert result.angle_error_rad == 0.0


def test_local_solves_continue_the_given_shape_and_never_use_the_table(monkeypatch):
    solver = IKSolver(EXTENDED)
    monkeypatch.setattr(IKSolver, "seeds", property(lambda self: pytest.fail("the seed table was used")))
    bends = [Bend(0.4, -0.3, 0.22), Bend(-0.6, 0.5, 0.22)]
    tip = forward(bends)
    # A small step of position and direction from the present shape: met, close to it.
    nudged = [Bend(0.41, -0.3, 0.22), Bend(-0.6, 0.51, 0.22)]
    goal = forward(nudged)
    result = solver.solve_pose(goal[:3, 3], direction=goal[:3, 2], initial=bends, local=True)
    assert result.reachable
    assert max(abs(a - b) for a, b in zip(flatten(result.bends), flatten(nudged))) < 1e-5
    # Out of reach: the nearest pose from here, still without the table.
    far = solver.solve(tip[:3, 3] * 3, initial=bends, local=True)
    assert not far.reachable and solver.limits.feasible(flatten(far.bends))
    with pytest.raises(ValueError, match="initial"):
        solver.solve_pose(goal[:3, 3], direction=goal[:3, 2], local=True)
