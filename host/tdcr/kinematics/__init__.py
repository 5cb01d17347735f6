"""Constant-curvature kinematics of tendon-driven continuum robots (conventions: docs/kinematics.md).

common: one segment (arc <-> bending vector <-> tendon lengths, transform); chain: several
segments (FK, batch FK, Jacobian, coupled cables); limits: the feasible joint set; ik: inverse
kinematics; workspace: sampling; plot: figures.
"""

from tdcr.kinematics.chain import (
    ChainModel,
    batch_cable_lengths,
    batch_forward,
    bends_from_cables,
    cable_lengths,
    direction_jacobian,
    forward,
    home_bends,
    segment_frames,
    tendon_routing,
    tip_jacobian,
)
from tdcr.kinematics.common import (
    Arc,
    Bend,
    arc_from_cables,
    arc_to_bend,
    bend_from_cables,
    bend_to_arc,
    cables_from_arc,
    segment_transform,
)
from tdcr.kinematics.ik import IKResult, IKSolver, PoseTarget, solve_position
from tdcr.kinematics.limits import JointLimits
from tdcr.kinematics.workspace import Workspace, sample_workspace

__all__ = [
    "Arc", "Bend", "ChainModel", "IKResult", "IKSolver", "JointLimits", "PoseTarget", "Workspace",
    "arc_from_cables", "arc_to_bend", "batch_cable_lengths", "batch_forward", "bend_from_cables",
    "bend_to_arc", "bends_from_cables", "cable_lengths", "cables_from_arc", "direction_jacobian",
    "forward", "home_bends", "sample_workspace", "segment_frames", "segment_transform",
    "solve_position", "tendon_routing", "tip_jacobian",
]
