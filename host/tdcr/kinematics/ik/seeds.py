"""Initial guesses for IK: a table of feasible configurations hashed by where they put the tip.

Built once per robot from random feasible joints (batch FK), it answers "which known
configurations put the tip near this target?" in O(1): the target's voxel and its neighbours.
A start a few millimetres from the solution lets the refiner finish in a handful of steps.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from tdcr.kinematics.chain import batch_forward
from tdcr.kinematics.limits import JointLimits
from tdcr.kinematics.workspace import sample_feasible


class SeedTable:
    """Feasible configurations indexed by a voxel hash of their tip positions."""

    def __init__(self, limits: JointLimits, size: int = 30000, per_voxel: int = 4, seed: int = 0):
        rng = np.random.default_rng(seed)
        q = sample_feasible(limits, size, rng)
        tips, _ = batch_forward(q[:, 0::3], q[:, 1::3], q[:, 2::3])
        span = tips.max(axis=0) - tips.min(axis=0)
        # Voxels sized so that an average occupied one holds a few samples; the tip set is
        # roughly a thick shell, so use the bounding box volume with a fill allowance.
        volume = float(np.prod(np.maximum(span, 1e-3)))
        self.voxel = (volume * 0.25 * per_voxel / size) ** (1.0 / 3.0)
        self.q = q.tolist()
        self.tips = tips.tolist()
        self._tips_array = tips
        self.cells: dict[tuple[int, int, int], list[int]] = {}
        keys = np.floor(tips / self.voxel).astype(int).tolist()
        for index, key in enumerate(keys):
            bucket = self.cells.setdefault(tuple(key), [])
            if len(bucket) < per_voxel:
                bucket.append(index)

    def nearest(self, target: Sequence[float], count: int) -> list[list[float]]:
        """Up to `count` stored configurations with tips near the target, nearest first."""
        h = self.voxel
        cx, cy, cz = (math.floor(c / h) for c in target)
        found: list[int] = []
        for reach in (0, 1, 2):
            if reach:
                found = []
                rng_ = range(-reach, reach + 1)
                for i in rng_:
                    for j in rng_:
                        for k in rng_:
                            found += self.cells.get((cx + i, cy + j, cz + k), ())
            else:
                found = list(self.cells.get((cx, cy, cz), ()))
            if len(found) >= count:
                break
        if len(found) < count:
            # Far from every sample (e.g. an unreachable target): a full nearest search.
            d2 = ((self._tips_array - np.asarray(target, dtype=float)) ** 2).sum(axis=1)
            found = np.argsort(d2)[:count].tolist()
        tx, ty, tz = target

        def distance2(index: int) -> float:
            x, y, z = self.tips[index]
            return (x - tx) ** 2 + (y - ty) ** 2 + (z - tz) ** 2

        found.sort(key=distance2)
        return [self.q[i] for i in found[:count]]
