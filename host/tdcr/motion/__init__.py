"""Motion: cable-space model of a robot, speed-limited trajectories, and the timed setpoint streamer."""

from tdcr.motion.model import IKOutcome, KinematicModel
from tdcr.motion.streamer import Feed, Progress, Streamer, StreamResult, TrajectoryFeed
from tdcr.motion.trajectory import (MinimumJerk, Profile, Trajectory, Trapezoid, concatenate, joint_move,
                                    line_move, make_profile, time_scaled_path, waypoints)

__all__ = [
    "Feed", "IKOutcome", "KinematicModel", "TrajectoryFeed", "MinimumJerk", "Profile", "Progress", "StreamResult", "Streamer",
    "Trajectory", "Trapezoid", "concatenate", "joint_move", "line_move", "make_profile",
    "time_scaled_path", "waypoints",
]
