"""Joint limits of a robot: curvature disks, length ranges and actuator strokes; checks, projection.

The feasible joint set is: per segment |(u, v)| <= max_curvature * s (the curvature disk) and
length_min <= s <= length_max; per cable, an actuator position within 0..stroke. Actuator
position x is the extension from the retracted end stop (as the firmware and the end-stop homing
count it); at x = home_position the robot is straight at its nominal lengths. With cable_pull
"retract" (retracting shortens the cable) l = l_straight + (x - home_position); with "extend"
l = l_straight - (x - home_position) (docs/robot.md, "Actuator position"). The set
contains the straight pose and, for continuous backbones, is convex (disks, cones and
half-spaces); the n-section factor bends the cable constraints only slightly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

from tdcr.kinematics.chain import ChainModel, tendon_routing
from tdcr.robot import Robot

# Projections aim this far inside a bound so rounding cannot push a result outside it.
_INSIDE_M = 1e-12
_INSIDE_REL = 1e-12
_PROJECTION_SWEEPS = 12
# violations() reports limits for people; it forgives rounding, feasible() does not.
_REPORT_SLACK = 1e-12


@dataclass(frozen=True)
class Violation:
    """One limit a configuration breaks, with a sentence saying which and by how much."""

    kind: str  # "curvature", "length" or "stroke"
    index: int  # segment or actuator number, 0-based
    message: str


class JointLimits:
    """Limits of one robot, evaluated on flat joint vectors q = [u_1, v_1, s_1, ...]."""

    def __init__(self, robot: Robot, model: ChainModel | None = None):
        self.robot = robot
        self.model = model or ChainModel(robot)
        self.segments = robot.segments
        act = robot.actuator
        # Each cable's length at home_position: its straight path at the file's nominal lengths,
        # as the controllers count it (calibration or not: strokes are the actuators').
        routing = tendon_routing(robot)
        self.straight = [t.home_length for t in routing]
        # dl/dx per cable: +1 when retracting shortens it ("retract"), -1 when extending does.
        self.direction = [1.0 if robot.controller_of(t.segment).cable_pull == "retract" else -1.0
                          for t in routing]
        # x in [0, stroke] gives l between straight - sign * home and straight + sign * (stroke - home).
        ends = [(s - d * act.home_position, s + d * (act.stroke - act.home_position))
                for s, d in zip(self.straight, self.direction)]
        self.cable_min = [min(a, b) for a, b in ends]
        self.cable_max = [max(a, b) for a, b in ends]
        # Indices of q the solver may move: u, v always; s only for extensible segments.
        self.free = [
            i
            for k, seg in enumerate(robot.segments)
            for i in ((3 * k, 3 * k + 1, 3 * k + 2) if seg.extensible else (3 * k, 3 * k + 1))
        ]

    # --- conversions ------------------------------------------------------------------------

    def actuator_positions(self, lengths: Sequence[float]) -> list[float]:
        """Each actuator's extension from its retracted end stop, m, for these cable lengths."""
        home = self.robot.actuator.home_position
        return [home + d * (length - straight) for straight, d, length in zip(self.straight, self.direction, lengths)]

    # --- checks -----------------------------------------------------------------------------

    def violations(self, q: Sequence[float], lengths: Sequence[float] | None = None) -> list[Violation]:
        """Every limit q breaks, as sentences (empty when within limits, up to rounding)."""
        found = []
        for k, seg in enumerate(self.segments):
            u, v, s = q[3 * k], q[3 * k + 1], q[3 * k + 2]
            if not seg.length_min <= s <= seg.length_max:
                found.append(Violation(
                    "length", k,
                    f"segment {k}: s = {s:.6g} m outside [{seg.length_min:.6g}, {seg.length_max:.6g}] m",
                ))
            kappa = math.hypot(u, v) / s if s > 0 else math.inf
            # A kappa given as 1/0.14 comes back from (u, v) a few ulps larger: not a violation.
            if kappa > seg.max_curvature * (1.0 + _REPORT_SLACK):
                found.append(Violation(
                    "curvature", k,
                    f"segment {k}: curvature {kappa:.6g} 1/m above max_curvature {seg.max_curvature:.6g}",
                ))
        if lengths is None:
            lengths = self.model.cables(q)
        stroke = self.robot.actuator.stroke
        for j, x in enumerate(self.actuator_positions(lengths)):
            if not 0.0 <= x <= stroke:
                found.append(Violation(
                    "stroke", j,
                    f"actuator {j}: position {x:.6g} m outside its stroke [0, {stroke:.6g}] m",
                ))
        return found

    def feasible(self, q: Sequence[float]) -> bool:
        for k, seg in enumerate(self.segments):
            u, v, s = q[3 * k], q[3 * k + 1], q[3 * k + 2]
            if not seg.length_min <= s <= seg.length_max:
                return False
            if u * u + v * v > (seg.max_curvature * s) ** 2:
                return False
        for length, lo, hi in zip(self.model.cables(q), self.cable_min, self.cable_max):
            if not lo <= length <= hi:
                return False
        return True

    # --- projection -------------------------------------------------------------------------

    def clamp_segments(self, q: list[float]) -> None:
        """Clamp each s into its range, then each (u, v) into its curvature disk, in place."""
        for k, seg in enumerate(self.segments):
            i = 3 * k
            if seg.extensible:
                q[i + 2] = min(max(q[i + 2], seg.length_min), seg.length_max)
            else:
                q[i + 2] = seg.length
            radius = seg.max_curvature * q[i + 2] * (1.0 - _INSIDE_REL)
            theta = math.hypot(q[i], q[i + 1])
            if theta > radius:
                q[i] *= radius / theta
                q[i + 1] *= radius / theta

    def project(self, q: Sequence[float]) -> list[float] | None:
        """A feasible point near q (exact projection for disks; alternating projections onto
        the linearized cable bounds otherwise), or None if the sweeps did not reach one."""
        q = list(q)
        model, free = self.model, self.free
        for _ in range(_PROJECTION_SWEEPS):
            self.clamp_segments(q)
            lengths = model.cables(q)
            violated = [
                j for j, (length, lo, hi) in enumerate(zip(lengths, self.cable_min, self.cable_max))
                if not lo <= length <= hi
            ]
            if not violated:
                break
            for number, j in enumerate(violated):
                # Kaczmarz: each correction sees the previous ones (cables share joints).
                length = lengths[j] if number == 0 else model.cables(q)[j]
                if length > self.cable_max[j]:
                    excess = length - (self.cable_max[j] - _INSIDE_M)
                elif length < self.cable_min[j]:
                    excess = length - (self.cable_min[j] + _INSIDE_M)
                else:
                    continue
                grad = model.cable_gradient(q, j)
                norm2 = sum(grad[i] * grad[i] for i in free)
                for i in free:
                    q[i] -= excess * grad[i] / norm2
        self.clamp_segments(q)
        return q if self.feasible(q) else None

    def linearized_violations(
        self, q: Sequence[float], trial: Sequence[float]
    ) -> dict[tuple[str, int], tuple[list[float], float]]:
        """The limits `trial` breaks, linearized at q, keyed by (kind, index): a row n over the
        free joints and a gap g such that n . (x - q) = g puts x (to first order) just inside
        the broken bound."""
        free = self.free
        position = {i: col for col, i in enumerate(free)}
        broken: dict[tuple[str, int], tuple[list[float], float]] = {}
        for k, seg in enumerate(self.segments):
            i = 3 * k
            theta_trial = math.hypot(trial[i], trial[i + 1])
            if theta_trial * theta_trial > (seg.max_curvature * trial[i + 2]) ** 2:
                theta = math.hypot(q[i], q[i + 1])
                # Direction of the bound's outward normal; at straight, the trial's direction.
                ref_u, ref_v, ref_t = (q[i], q[i + 1], theta) if theta > 1e-9 else (
                    trial[i], trial[i + 1], theta_trial)
                row = [0.0] * len(free)
                row[position[i]] = ref_u / ref_t
                row[position[i + 1]] = ref_v / ref_t
                if seg.extensible:
                    row[position[i + 2]] = -seg.max_curvature
                gap = seg.max_curvature * q[i + 2] * (1.0 - 2 * _INSIDE_REL) - theta
                broken["curvature", k] = (row, gap)
            if seg.extensible and not seg.length_min <= trial[i + 2] <= seg.length_max:
                row = [0.0] * len(free)
                row[position[i + 2]] = 1.0
                bound = seg.length_min if trial[i + 2] < seg.length_min else seg.length_max
                broken["length", k] = (row, bound - q[i + 2])
        trial_lengths = self.model.cables(trial)
        lengths = None
        for j, (length, lo, hi) in enumerate(zip(trial_lengths, self.cable_min, self.cable_max)):
            if lo <= length <= hi:
                continue
            if lengths is None:
                lengths = self.model.cables(q)
            grad = self.model.cable_gradient(q, j)
            bound = hi - 2 * _INSIDE_M if length > hi else lo + 2 * _INSIDE_M
            broken["stroke", j] = ([grad[i] for i in free], bound - lengths[j])
        return broken

    def toward_feasible(self, feasible_q: Sequence[float], q: Sequence[float]) -> list[float]:
        """The point farthest along feasible_q -> q that is still feasible (bisection)."""
        lo, hi = 0.0, 1.0
        best = list(feasible_q)
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            trial = [a + mid * (b - a) for a, b in zip(feasible_q, q)]
            if self.feasible(trial):
                lo, best = mid, trial
            else:
                hi = mid
        return best
