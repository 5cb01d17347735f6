"""Trajectories: speed limits hold for every actuator, the slowest sets the pace, lines stay straight."""

import numpy as np
import pytest

from tdcr.errors import MotionError
from tdcr.kinematics import Arc
from tdcr.motion import KinematicModel, Trapezoid, concatenate, joint_move, line_move, waypoints
from tdcr.motion.trajectory import SPEED_MARGIN
from tdcr.robot import load_robot


@pytest.fixture(scope="module")
def proto():
    return KinematicModel(load_robot("prototype"))


@pytest.fixture(scope="module")
def extended():
    return KinematicModel(load_robot("extended"))


def test_joint_move_slowest_actuator_sets_the_pace_and_all_finish_together(proto):
    start = proto.home_cables()
    goal = proto.cables_from_arcs([Arc(0.22, 1 / 0.14, 0.0)])  # the seed's full bend
    traj = joint_move(proto, start, goal)
    limit = proto.speed_max * SPEED_MARGIN
    peak = traj.peak_speed()
    assert np.all(peak <= limit * (1 + 1e-6))
    biggest = np.argmax(np.abs(goal - start))
    assert peak[biggest] == pytest.approx(limit[biggest], rel=1e-3)
    # min-jerk peak rate 1.875: duration = 1.875 * largest change / speed
    assert traj.duration == pytest.approx(1.875 * np.abs(goal - start).max() / limit[0])
    assert np.allclose(traj.sample(traj.duration)[0], goal)
    assert np.allclose(traj.sample(0.0)[0], start)
    # Every actuator is at the same fraction of its way at any time: they finish together.
    mid, _ = traj.sample(traj.duration * 0.3)
    fractions = (mid - start) / (goal - start)
    assert np.allclose(fractions, fractions[0])
    assert np.allclose(traj.sample(traj.duration)[1], 0) and np.allclose(traj.sample(0.0)[1], 0)


def test_speed_scale_and_trapezoid(proto):
    start = proto.home_cables()
    goal = proto.cables_from_arcs([Arc(0.22, 3.0, 1.0)])
    full = joint_move(proto, start, goal)
    half = joint_move(proto, start, goal, speed_scale=0.5)
    assert half.duration == pytest.approx(2 * full.duration)
    trap = joint_move(proto, start, goal, profile=Trapezoid(0.25))
    assert np.all(trap.peak_speed() <= proto.speed_max * SPEED_MARGIN * (1 + 1e-6))
    assert trap.duration < full.duration  # a trapezoid cruises at the limit longer
    with pytest.raises(MotionError, match="speed scale"):
        joint_move(proto, start, goal, speed_scale=1.5)


def test_joint_move_outside_the_limits_is_refused(proto):
    start = proto.home_cables()
    with pytest.raises(MotionError, match="cable 0 would be"):
        joint_move(proto, start, start + np.array([0.2, 0, 0]))


def test_line_move_keeps_the_tip_on_the_straight_line(extended):
    start = extended.home_cables()
    start_tip = extended.tip_from_cables(start)
    goal = np.array([0.10, 0.09, 0.40])  # near FK of arcs (2, 0.3), (3, 1.8): inside
    traj = line_move(extended, start, goal, speed_scale=0.8)
    assert np.all(traj.peak_speed() <= extended.speed_max * 0.8 * SPEED_MARGIN * (1 + 1e-6))
    direction = (goal - start_tip) / np.linalg.norm(goal - start_tip)
    for t in np.linspace(0, traj.duration, 15):
        tip = extended.tip_from_cables(traj.sample(t)[0])
        off_line = (tip - start_tip) - np.dot(tip - start_tip, direction) * direction
        assert np.linalg.norm(off_line) < 5e-4
    assert np.linalg.norm(extended.tip_from_cables(traj.end) - goal) < 1e-4
    assert np.allclose(traj.tip_at(traj.duration), goal)


def test_line_on_a_two_dof_segment_follows_its_workspace_surface(proto):
    start = proto.home_cables()
    goal = proto.tip_from_cables(proto.cables_from_arcs([Arc(0.22, 4.0, 0.5)]))
    traj = line_move(proto, start, goal)
    assert 0 < traj.line_deviation < 0.01  # the dome bulges away from the chord
    assert np.linalg.norm(proto.tip_from_cables(traj.end) - goal) < 1e-4
    assert np.all(traj.peak_speed() <= proto.speed_max * SPEED_MARGIN * (1 + 1e-6))


def test_unreachable_target_says_how_far_and_where(proto):
    with pytest.raises(MotionError, match="outside the reachable workspace.*mm away"):
        line_move(proto, proto.home_cables(), [0.0, 0.0, 0.5])


def test_waypoints_refuse_or_stretch_steps_above_the_speed_limit(proto):
    a = proto.home_cables()
    b = proto.cables_from_arcs([Arc(0.22, 2.0, 0.0)])
    c = proto.cables_from_arcs([Arc(0.22, 4.0, 0.0)])
    slow = waypoints(proto, [0, 10, 20], [a, b, c])
    assert slow.duration == 20 and np.allclose(slow.sample(15)[0], (b + c) / 2)
    with pytest.raises(MotionError, match="rows 3 -> 4"):  # data rows of a file: its header is row 1
        waypoints(proto, [0, 10, 10.1], [a, b, c])
    stretched = waypoints(proto, [0, 10, 10.1], [a, b, c], stretch=True)
    assert stretched.duration > 11
    assert np.all(stretched.peak_speed() <= proto.speed_max * SPEED_MARGIN * (1 + 1e-6))
    with pytest.raises(MotionError, match="increasing"):
        waypoints(proto, [0, 0], [a, b])


def test_concatenate_runs_parts_back_to_back(proto):
    a = proto.home_cables()
    b = proto.cables_from_arcs([Arc(0.22, 2.0, 0.5)])
    first = joint_move(proto, a, b)
    second = waypoints(proto, [0, 30], [b, a])
    whole = concatenate([first, second])
    assert whole.duration == pytest.approx(first.duration + 30)
    assert np.allclose(whole.sample(first.duration)[0], b, atol=1e-9)
    assert np.allclose(whole.sample(first.duration + 15)[0], (a + b) / 2)
    assert np.all(whole.peak_speed() <= proto.speed_max * SPEED_MARGIN * (1 + 1e-6))
    with pytest.raises(MotionError, match="do not join"):
        concatenate([first, first])
