"""Moves by pose, shape, cables and one actuator (tdcr.motion.moves): they end where asked, stay within the
limits and speeds, and refuse what cannot be reached, saying how far off it is."""

from __future__ import annotations

import math
import pathlib

import numpy as np
import pytest

from tdcr.errors import MotionError
from tdcr.kinematics import Arc
from tdcr.kinematics.ik.pose import angle_between
from tdcr.motion import KinematicModel
from tdcr.motion import moves
from tdcr.motion.trajectory import SPEED_MARGIN
from tdcr.robot import load_robot

THREE = str(pathlib.Path(__file__).parents[1] / "system" / "three_segments.toml")


def _check(model, trajectory):
    for knot in trajectory.knots:
        assert model.within_limits(knot)
    assert np.all(trajectory.peak_speed() <= model.speed_max * SPEED_MARGIN * (1 + 1e-6))


def test_pose_line_to_a_position_and_direction_on_three_segments():
    model = KinematicModel(load_robot(THREE))
    start = model.cables_from_arcs([Arc(0.22, 1.0, 0.3)] * 3)
    goal = model.tip_frame_from_cables(model.cables_from_arcs([Arc(0.22, 2.0, 0.8), Arc(0.22, 1.5, -0.5),
                                                               Arc(0.22, 1.0, 2.0)]))
    trajectory = moves.pose_move(model, start, goal[:3, 3], goal[:3, 2])
    _check(model, trajectory)
    end = model.tip_frame_from_cables(trajectory.end)
    assert np.linalg.norm(end[:3, 3] - goal[:3, 3]) < 1e-5
    assert angle_between(end[:3, 2], goal[:3, 2]) < 1e-5
    assert len(trajectory.knots) > 10  # a path of IK points, not a jump
    # The tip goes (nearly) straight: every knot near the segment between the ends.
    p0, p1 = trajectory.tips[0], trajectory.tips[-1]
    along = p1 - p0
    for tip in trajectory.tips:
        f = np.clip(np.dot(tip - p0, along) / np.dot(along, along), 0, 1)
        assert np.linalg.norm(tip - (p0 + f * along)) < 2e-3


def test_two_segments_hold_what_exact_says_and_refuse_beyond_tolerance():
    model = KinematicModel(load_robot("extended"))
    start = model.cables_from_arcs([Arc(0.22, 2.0, 0.3), Arc(0.22, 2.5, 1.2)])
    with pytest.raises(MotionError, match="deg from the nearest one the robot can point.*--exact direction"):
        moves.pose_move(model, start, [0.05, 0.02, 0.4], [0, 1, 1])
    loose = moves.pose_move(model, start, [0.05, 0.02, 0.4], [0, 1, 1], angle_tolerance=math.pi)
    assert np.linalg.norm(model.tip_from_cables(loose.end) - [0.05, 0.02, 0.4]) < 1e-5
    with pytest.raises(MotionError, match="mm from the nearest reachable tip"):
        moves.pose_move(model, start, [0.05, 0.02, 0.4], [0, 1, 1], exact="direction")


def test_arc_cable_and_actuator_moves():
    model = KinematicModel(load_robot("extended"))
    start = model.home_cables()
    arcs = [Arc(0.22, 3.0, 0.5), Arc(0.22, 2.0, -1.0)]
    shape = moves.arc_move(model, start, arcs)
    np.testing.assert_allclose(shape.end, model.cables_from_arcs(arcs))
    _check(model, shape)
    with pytest.raises(MotionError, match="curvature|outside"):
        moves.arc_move(model, start, [Arc(0.22, 9.0, 0.0), Arc(0.22, 0.0, 0.0)])
    lengths = moves.cable_move(model, start, shape.end)
    np.testing.assert_allclose(lengths.end, shape.end)
    with pytest.raises(MotionError, match="outside"):
        moves.cable_move(model, start, [0.1] * 6)
    one = moves.actuator_move(model, start, 4, 0.100)
    moved = np.nonzero(np.abs(one.end - start) > 1e-12)[0]
    assert moved.tolist() == [4]
    assert model.solver.limits.actuator_positions(one.end)[4] == pytest.approx(0.100)
    with pytest.raises(MotionError, match="stroke"):
        moves.actuator_move(model, start, 0, 0.2)
    with pytest.raises(MotionError, match="does not exist"):
        moves.actuator_move(model, start, 6, 0.05)


def test_a_pose_move_on_a_calibrated_robot_ends_at_the_pose_in_its_calibrated_model():
    from calibration_synthetic import calibrated

    robot = calibrated(load_robot(THREE), seed=4, stretch=0.25, spec="stretch")[2]
    model = KinematicModel(robot)
    start = model.cables_from_arcs([Arc(seg.length, 1.0, 0.3) for seg in robot.segments])
    goal = model.tip_frame_from_cables(model.cables_from_arcs(
        [Arc(seg.length, kappa, phi) for seg, (kappa, phi) in zip(robot.segments, [(2.0, 0.8), (1.5, -0.5), (1.0, 2.0)])]))
    trajectory = moves.pose_move(model, start, goal[:3, 3], goal[:3, 2])
    _check(model, trajectory)
    end = model.tip_frame_from_cables(trajectory.end)
    assert np.linalg.norm(end[:3, 3] - goal[:3, 3]) < 1e-5
    assert angle_between(end[:3, 2], goal[:3, 2]) < 1e-5
