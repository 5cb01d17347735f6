"""Workspace sampling: random feasible joints, their tip positions, and the numeric extent."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tdcr.kinematics.chain import batch_cable_lengths, batch_forward
from tdcr.kinematics.limits import JointLimits
from tdcr.robot import Robot


def sample_feasible(limits: JointLimits, count: int, rng: np.random.Generator) -> np.ndarray:
    """`count` joint vectors (count, 3N), uniform over each curvature disk (by area) and length
    range, rejecting those outside actuator strokes. Raises if almost nothing is feasible."""
    robot = limits.robot
    batches = []
    have = 0
    attempts = 0
    while have < count:
        attempts += 1
        if attempts > 200:
            raise RuntimeError("fewer than 1 in 200 random configurations is within the limits")
        n = max(2 * (count - have), 256)
        cols = []
        for seg in robot.segments:
            s = rng.uniform(seg.length_min, seg.length_max, n)
            radius = seg.max_curvature * s * np.sqrt(rng.uniform(0.0, 1.0, n))
            angle = rng.uniform(-math.pi, math.pi, n)
            cols += [radius * np.cos(angle), radius * np.sin(angle), s]
        q = np.stack(cols, axis=1)
        lengths = batch_cable_lengths(robot, q[:, 0::3], q[:, 1::3], q[:, 2::3])
        ok = np.all((lengths >= limits.cable_min) & (lengths <= limits.cable_max), axis=1)
        batches.append(q[ok])
        have += int(ok.sum())
    return np.concatenate(batches)[:count]



@dataclass(frozen=True)
class Workspace:
    """Tip positions of random feasible configurations and their extent (m)."""

    tips: np.ndarray  # (M, 3)
    minimum: tuple[float, float, float]
    maximum: tuple[float, float, float]
    max_radius: float  # farthest tip from the base z axis
    max_distance: float  # farthest tip from the base origin

    def extent(self) -> dict:
        return {
            "samples": int(len(self.tips)),
            "min": list(self.minimum),
            "max": list(self.maximum),
            "max_radius": self.max_radius,
            "max_distance": self.max_distance,
        }


def sample_workspace(robot: Robot, count: int = 20000, seed: int = 0) -> Workspace:
    """Sample the reachable tip set within every limit (uniform in joint space, not task space)."""
    limits = JointLimits(robot)
    q = sample_feasible(limits, count, np.random.default_rng(seed))
    tips, _ = batch_forward(q[:, 0::3], q[:, 1::3], q[:, 2::3])
    return Workspace(
        tips=tips,
        minimum=tuple(float(x) for x in tips.min(axis=0)),
        maximum=tuple(float(x) for x in tips.max(axis=0)),
        max_radius=float(np.hypot(tips[:, 0], tips[:, 1]).max()),
        max_distance=float(np.linalg.norm(tips, axis=1).max()),
    )
