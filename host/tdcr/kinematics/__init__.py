"""Constant-curvature kinematics of tendon-driven continuum robots (conventions: docs/kinematics.md)."""
