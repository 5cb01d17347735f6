"""Inverse kinematics: tip position -> joints, within curvature, length and stroke limits."""

from tdcr.kinematics.ik.solver import DEFAULT_TOLERANCE, IKResult, IKSolver, solve_position

__all__ = ["DEFAULT_TOLERANCE", "IKResult", "IKSolver", "solve_position"]
