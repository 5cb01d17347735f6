"""Initial guesses for IK: a table of feasible configurations hashed by where they put the tip.

Built once per robot from random feasible joints (batch FK), it answers "which known
configurations put the tip near this target?" in O(1): the target's voxel and its neighbours.
A start a few millimetres from the solution lets the refiner finish in a handful of steps.
"""

from __future__ import annotations

import heapq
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
        self._tips_array = tips
        # Each cell holds (x, y, z, index) tuples so a lookup scores candidates without
        # indexing back into the table: this lookup is a third of a typical solve.
        self.cells: dict[tuple[int, int, int], list[tuple[float, float, float, int]]] = {}
        keys = np.floor(tips / self.voxel).astype(int).tolist()
        for index, (key, tip) in enumerate(zip(keys, tips.tolist())):
            bucket = self.cells.setdefault(tuple(key), [])
            if len(bucket) < per_voxel:
                bucket.append((tip[0], tip[1], tip[2], index))
        self._neighbourhood = [
            (i, j, k) for i in (-1, 0, 1) for j in (-1, 0, 1) for k in (-1, 0, 1)
        ]

    def nearest(self, target: Sequence[float], count: int) -> list[list[float]]:
        """Up to `count` stored configurations with tips near the target, nearest first.

        Looks in the target's voxel and its 26 neighbours; far from every sample (e.g. an
        unreachable target) it falls back to a full search.
        """
        h = self.voxel
        tx, ty, tz = target
        cx, cy, cz = math.floor(tx / h), math.floor(ty / h), math.floor(tz / h)
        cells = self.cells
        scored = [
            ((x - tx) ** 2 + (y - ty) ** 2 + (z - tz) ** 2, index)
            for i, j, k in self._neighbourhood
            for x, y, z, index in cells.get((cx + i, cy + j, cz + k), ())
        ]
        if len(scored) < count:
            d2 = ((self._tips_array - np.asarray(target, dtype=float)) ** 2).sum(axis=1)
            return [self.q[i] for i in np.argsort(d2)[:count].tolist()]
        return [self.q[index] for _, index in heapq.nsmallest(count, scored)]
