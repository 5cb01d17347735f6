"""Moves to a target given as a pose (position and/or tip direction), arcs, cable lengths or one actuator's position.

Each returns a speed-limited Trajectory from the present cable lengths (motion.trajectory), or
raises MotionError saying why the target cannot be reached. These are the library behind
`tdcr move`; the CLI only parses options and streams the result.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from tdcr.errors import MotionError
from tdcr.kinematics import Arc
from tdcr.kinematics.chain import bends_from_cables, flatten, unflatten
from tdcr.kinematics.ik.pose import angle_between
from tdcr.motion.model import KinematicModel
from tdcr.motion.trajectory import (JUMP_FACTOR, LINE_STEP, Profile, Trajectory, joint_move, line_move,
                                    time_scaled_path)

# A tip direction this close to the target counts as reached (cf. REACH_TOLERANCE for positions).
ANGLE_REACH_TOLERANCE = math.radians(0.01)
LINE_ANGLE_STEP = math.radians(1.0)  # rad between IK points along a direction's turn


@dataclass(frozen=True)
class PoseGoal:
    """Where a pose move ends: the cables, and how far from the asked pose that is."""

    cables: np.ndarray
    position: np.ndarray
    direction: np.ndarray
    position_error: float  # m
    angle_error: float  # rad


def _xyz(p) -> str:
    return ", ".join(f"{round(float(v), 4) + 0.0:.4f}" for v in p)


def solve_pose_goal(model: KinematicModel, start_cables: Sequence[float], position=None, direction=None,
                    exact: str = "position", tolerance: float = 1e-3,
                    angle_tolerance: float = math.radians(1.0)) -> PoseGoal:
    """The cables for a pose target, or MotionError when it is farther off than the tolerances allow
    (the message names the nearest pose within every limit and what to change)."""
    near = _bends(model, start_cables)
    result = model.solver.solve_pose(position, direction, exact=exact, initial=near)
    goal = PoseGoal(np.array(result.cables), np.array(result.position), np.array(result.direction),
                    result.error_m if position is not None else 0.0,
                    result.angle_error_rad if direction is not None else 0.0)
    problems = []
    if position is not None and goal.position_error > tolerance:
        problems.append(f"position ({_xyz(position)}) m is {goal.position_error * 1000:.1f} mm from the nearest "
                        f"reachable tip ({_xyz(goal.position)}) m")
    if direction is not None and goal.angle_error > angle_tolerance:
        problems.append(f"direction ({_xyz(direction)}) is {math.degrees(goal.angle_error):.2f} deg from the nearest "
                        f"one the robot can point ({_xyz(goal.direction)})")
    if problems:
        both = position is not None and direction is not None
        hint = (f" (with the {exact} held exactly: try --exact "
                f"{'direction' if exact == 'position' else 'position'}, or a larger tolerance)") if both else ""
        raise MotionError("; ".join(problems) + " within the curvature, stroke and cable-slack limits" + hint)
    return goal


def _bends(model, cables):
    try:
        return bends_from_cables(model.robot, list(map(float, cables)))
    except ValueError:
        return None


def pose_move(model: KinematicModel, start_cables: Sequence[float], position=None, direction=None,
              exact: str = "position", path: str = "line", speed_scale: float = 1.0,
              profile: Profile | None = None, tolerance: float = 1e-3,
              angle_tolerance: float = math.radians(1.0)) -> Trajectory:
    """A move to a tip position and/or direction. path "line": the tip goes straight and turns
    evenly (IK at points a few mm / 1 deg apart, each from the previous: no branch switch);
    "joint": straight in cable space."""
    start_cables = np.asarray(start_cables, dtype=float)
    if position is None and direction is None:
        raise MotionError("a pose move needs a position, a direction or both")
    if direction is None:
        if path == "line":
            return line_move(model, start_cables, np.asarray(position, dtype=float), speed_scale, profile,
                             goal_tolerance=tolerance)
    goal = solve_pose_goal(model, start_cables, position, direction, exact, tolerance, angle_tolerance)
    if path == "joint":
        return joint_move(model, start_cables, goal.cables, speed_scale, profile)
    return _pose_line(model, start_cables, goal, position is not None, direction is not None, exact,
                      speed_scale, profile)


def _pose_line(model, start_cables, goal: PoseGoal, with_position: bool, with_direction: bool, exact,
               speed_scale, profile) -> Trajectory:
    frame = model.tip_frame_from_cables(start_cables)
    p0, d0 = frame[:3, 3], frame[:3, 2]
    p1, d1 = goal.position, goal.direction
    turn = angle_between(d0, d1)
    count = max(1, int(math.ceil(max(np.linalg.norm(p1 - p0) / LINE_STEP, turn / LINE_ANGLE_STEP))))
    axis = np.cross(d0, d1)
    axis = axis / np.linalg.norm(axis) if np.linalg.norm(axis) > 1e-12 else np.zeros(3)
    solver = model.solver
    q = flatten(_bends(model, start_cables) or unflatten(solver._home))
    knots, tips = [start_cables], [p0]
    for i in range(1, count + 1):
        f = i / count
        position = p0 + (p1 - p0) * f if with_position else None
        angle = turn * f
        direction = (d0 * math.cos(angle) + np.cross(axis, d0) * math.sin(angle)
                     + axis * np.dot(axis, d0) * (1 - math.cos(angle))) if with_direction else None
        if i == count:
            cables = goal.cables
            q = flatten(bends_from_cables(model.robot, list(map(float, cables))))
        else:
            result = solver.solve_pose(position, direction, exact=exact, initial=unflatten(q), local=True)
            q = flatten(result.bends)
            cables = np.array(result.cables)
        jump = float(np.max(np.abs(cables - knots[-1])))
        if jump > JUMP_FACTOR * max(LINE_STEP, LINE_ANGLE_STEP * 0.1) + 1e-4:
            # The even path leaves what the robot can do smoothly: go straight in cable space.
            return joint_move(model, start_cables, goal.cables, speed_scale, profile)
        knots.append(cables)
        tips.append(model.tip_from_cables(cables))
    return time_scaled_path(model, np.array(knots), speed_scale, profile, tips=np.array(tips))


def arc_move(model: KinematicModel, start_cables: Sequence[float], arcs: Sequence[Arc], speed_scale: float = 1.0,
             profile: Profile | None = None) -> Trajectory:
    """Straight in cable space to the shape given as one arc (s, kappa, phi) per segment."""
    goal = model.cables_from_arcs(arcs)
    problem = model.limit_problem(goal)
    if problem:
        raise MotionError(f"those arcs are outside the limits: {problem}")
    for k, (arc, seg) in enumerate(zip(arcs, model.robot.segments)):
        if arc.kappa > seg.max_curvature * (1 + 1e-9):
            raise MotionError(f"segment {k + 1}: curvature {arc.kappa:g} 1/m above max_curvature "
                              f"{seg.max_curvature:g} 1/m")
    return joint_move(model, start_cables, goal, speed_scale, profile)


def cable_move(model: KinematicModel, start_cables: Sequence[float], cables: Sequence[float],
               speed_scale: float = 1.0, profile: Profile | None = None) -> Trajectory:
    """Straight in cable space to given cable path lengths (m, actuator order)."""
    goal = np.asarray(cables, dtype=float)
    if goal.shape != (model.actuator_count,) or not np.all(np.isfinite(goal)):
        raise MotionError(f"expected {model.actuator_count} finite cable lengths, got {list(cables)}")
    problem = model.limit_problem(goal)
    if problem:
        raise MotionError(problem)
    model.tip_from_cables(goal)  # MotionError if no shape has these lengths
    return joint_move(model, start_cables, goal, speed_scale, profile)


def actuator_move(model: KinematicModel, start_cables: Sequence[float], actuator: int, position: float,
                  speed_scale: float = 1.0, profile: Profile | None = None) -> Trajectory:
    """One actuator to a position along its stroke (m, 0..stroke), the others held (bring-up).

    Position and cable length are tied as in docs/robot.md ("Actuator position"): x is the
    extension from the retracted end stop, l = l_home + sign * (x - home_position) with the sign
    of the controller's cable_pull."""
    if not 0 <= actuator < model.actuator_count:
        raise MotionError(f"actuator {actuator + 1} does not exist: the robot has actuators 1..{model.actuator_count}")
    stroke = model.robot.actuator.stroke
    if not (math.isfinite(position) and 0.0 <= position <= stroke):
        raise MotionError(f"actuator position {position * 1000:g} mm is outside its stroke 0..{stroke * 1000:g} mm")
    limits = model.solver.limits
    goal = np.asarray(start_cables, dtype=float).copy()
    goal[actuator] = limits.straight[actuator] + limits.direction[actuator] * (position - model.robot.actuator.home_position)
    problem = model.limit_problem(goal)
    if problem:
        raise MotionError(problem)
    return joint_move(model, start_cables, goal, speed_scale, profile)
