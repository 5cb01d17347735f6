"""Inverse kinematics: tip position, direction or full pose -> joints, within every limit."""

from tdcr.kinematics.ik.pose import PoseTarget
from tdcr.kinematics.ik.solver import (DEFAULT_ANGLE_TOLERANCE, DEFAULT_TOLERANCE, IKResult, IKSolver,
                                       solve_position)

__all__ = ["DEFAULT_ANGLE_TOLERANCE", "DEFAULT_TOLERANCE", "IKResult", "IKSolver", "PoseTarget", "solve_position"]
