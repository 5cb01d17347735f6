"""What motion needs from kinematics, in cable space: FK, IK, arcs -> cables, limits, per-segment slices.

The only module of tdcr.motion that imports tdcr.kinematics, so the planner and streamer see
a robot as cable-length vectors (actuator order: segments base to tip, tendons in file order).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from tdcr.errors import MotionError
from tdcr.kinematics import Arc, IKSolver, arc_to_bend, bends_from_cables, cable_lengths, forward, home_bends
from tdcr.robot import Robot

# A position this close to the target counts as reached (the IK's own tolerance is 1 um; the
# robot's encoders resolve far less, so asking for more only makes IK slower).
REACH_TOLERANCE = 1e-4  # m


@dataclass(frozen=True)
class IKOutcome:
    cables: np.ndarray  # cable lengths, m, always within the limits
    position: np.ndarray  # tip position these cables give, m
    error: float  # distance from the target, m
    reachable: bool

    def reason(self, target: Sequence[float]) -> str:
        """Why a target is not reached, in words a user at the robot can act on."""
        if self.reachable:
            return ""
        def xyz(p):  # rounded first so that -1e-17 prints as 0.0000, not -0.0000
            return ", ".join(f"{round(float(v), 4) + 0.0:.4f}" for v in p)

        return (f"target ({xyz(target)}) m is outside the reachable workspace (curvature, stroke or "
                f"cable-slack limits): the nearest reachable tip is ({xyz(self.position)}) m, "
                f"{self.error * 1000:.1f} mm away")


class KinematicModel:
    """A robot in cable space, with limits narrowed to what its controllers report (if given)."""

    def __init__(self, robot: Robot, segment_infos: dict | None = None):
        self.robot = robot
        self._ik = IKSolver(robot)
        self.actuator_count = robot.actuator_count
        self.slices: list[slice] = []
        start = 0
        for seg in robot.segments:
            self.slices.append(slice(start, start + seg.tendon_count))
            start += seg.tendon_count
        self.cable_min = np.array(self._ik.limits.cable_min, dtype=float)
        self.cable_max = np.array(self._ik.limits.cable_max, dtype=float)
        self.speed_max = np.full(self.actuator_count, robot.actuator.max_speed)
        self.acceleration_max = np.full(self.actuator_count, robot.actuator.acceleration_limit)
        for index, info in (segment_infos or {}).items():
            if index >= len(self.slices):
                continue
            part = self.slices[index]
            count = part.stop - part.start
            # The controller enforces its limits; planning within both never provokes a rejection.
            if math.isfinite(info.speed_max) and info.speed_max > 0:
                self.speed_max[part] = np.minimum(self.speed_max[part], info.speed_max)
            self.cable_min[part] = np.maximum(self.cable_min[part], np.asarray(info.length_min[:count]))
            self.cable_max[part] = np.minimum(self.cable_max[part], np.asarray(info.length_max[:count]))

    @property
    def segment_count(self) -> int:
        return len(self.robot.segments)

    def home_cables(self) -> np.ndarray:
        return np.array(cable_lengths(self.robot, home_bends(self.robot)))

    def cables_from_arcs(self, arcs: Sequence[Arc]) -> np.ndarray:
        if len(arcs) != self.segment_count:
            raise MotionError(f"{len(arcs)} arcs given, the robot has {self.segment_count} segments")
        return np.array(cable_lengths(self.robot, [arc_to_bend(a) for a in arcs]))

    def tip_from_cables(self, cables: Sequence[float]) -> np.ndarray:
        """Tip position, m, of the shape these cable lengths give."""
        return self.tip_frame_from_cables(cables)[:3, 3].copy()

    def tip_frame_from_cables(self, cables: Sequence[float]) -> np.ndarray:
        """4x4 tip frame (position; rotation, whose z column is the tip direction) of the shape
        these cable lengths give."""
        try:
            bends = bends_from_cables(self.robot, list(map(float, cables)))
        except ValueError as exc:
            raise MotionError(f"cable lengths {list(cables)} give no shape: {exc}") from None
        return forward(bends)

    @property
    def solver(self) -> IKSolver:
        """The IK solver behind solve() (its limits, seed table, pose and local solves)."""
        return self._ik

    def prepare_ik(self) -> None:
        """Build the IK seed table now (about 0.5 s for 3 segments). A solve builds it the first time
        its warm start misses, e.g. a target on the workspace's boundary: an interactive session
        would otherwise stall at its first such key press."""
        self._ik.prepare()

    def solve(self, target: Sequence[float], near_cables: Sequence[float] | None = None) -> IKOutcome:
        """Cables placing the tip at target, the shape nearest near_cables (the present one) first."""
        initial = None
        if near_cables is not None:
            try:
                initial = bends_from_cables(self.robot, list(map(float, near_cables)))
            except ValueError:
                initial = None  # a bad warm start only costs time
        result = self._ik.solve(target, initial=initial)
        cables = np.array(result.cables)
        position = np.array(result.position)
        return IKOutcome(cables, position, result.error_m, result.error_m <= REACH_TOLERANCE)

    def within_limits(self, cables: np.ndarray, slack: float = 1e-9) -> bool:
        return bool(np.all(cables >= self.cable_min - slack) and np.all(cables <= self.cable_max + slack))

    def limit_problem(self, cables: np.ndarray) -> str:
        """The first cable outside its limits, as a sentence ('' when all are inside)."""
        for i, value in enumerate(cables):
            if not self.cable_min[i] - 1e-9 <= value <= self.cable_max[i] + 1e-9:
                return (f"cable {i} would be {value * 1000:.2f} mm, outside "
                        f"[{self.cable_min[i] * 1000:.2f}, {self.cable_max[i] * 1000:.2f}] mm")
        return ""
