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

    def __init__(self, limits: JointLimits, size: int = 30000, per_voxel: int = 4, seed: int = 0,
                 per_voxel_pose: int = 24):
        rng = np.random.default_rng(seed)
        q = sample_feasible(limits, size, rng)
        tips, rotations = batch_forward(q[:, 0::3], q[:, 1::3], q[:, 2::3])
        self._q_array = q
        self._tip_norms = (tips * tips).sum(axis=1)  # |t|^2, so |t - x|^2 = |t|^2 - 2 t.x + |x|^2
        self._rotations = rotations.reshape(len(q), 9)
        self._directions = np.ascontiguousarray(rotations[:, :, 2])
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
        # Pose lookups score more candidates per voxel (by position and orientation at once),
        # so they keep more of them: indices into the arrays above.
        self.pose_cells: dict[tuple[int, int, int], list[int]] = {}
        keys = np.floor(tips / self.voxel).astype(int).tolist()
        for index, (key, tip) in enumerate(zip(keys, tips.tolist())):
            key = tuple(key)
            bucket = self.cells.setdefault(key, [])
            if len(bucket) < per_voxel:
                bucket.append((tip[0], tip[1], tip[2], index))
            pose_bucket = self.pose_cells.setdefault(key, [])
            if len(pose_bucket) < per_voxel_pose:
                pose_bucket.append(index)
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
            d2 = self._tip_norms - 2.0 * (self._tips_array @ np.asarray(target, dtype=float))
            return [self.q[i] for i in _smallest(d2, count).tolist()]
        return [self.q[index] for _, index in heapq.nsmallest(count, scored)]

    def distance(self, target: Sequence[float]) -> float:
        """Distance from the target to the nearest stored tip (m): far beyond the samples' spacing
        (a voxel) means the target is most likely outside the workspace."""
        d2 = self._tip_norms - 2.0 * (self._tips_array @ np.asarray(target, dtype=float))
        return math.sqrt(max(float(d2.min()) + float(np.dot(target, target)), 0.0))

    def nearest_pose(self, position: Sequence[float] | None, direction: Sequence[float] | None,
                     rotation: Sequence[float] | None, length: float, count: int) -> list[list[float]]:
        """Up to `count` stored configurations nearest a pose target, by
        |dp|^2 + length^2 |dz|^2 (or |dR|^2 / 2 for a full rotation: both ~ length^2 angle^2).

        With a position, only the samples in its voxel and the 26 around it are scored (all of
        them when that neighbourhood is empty); without, every sample is (by direction).
        """
        if position is not None:
            h = self.voxel
            cx, cy, cz = (math.floor(c / h) for c in position)
            cells = self.pose_cells
            indices: list[int] = []
            for i, j, k in self._neighbourhood:
                indices.extend(cells.get((cx + i, cy + j, cz + k), ()))
            pick = np.array(indices, dtype=np.intp) if len(indices) >= count else slice(None)
            score = self._tip_norms[pick] - 2.0 * (self._tips_array[pick] @ np.asarray(position, dtype=float))
        else:
            pick = slice(None)
            score = np.zeros(len(self.q))
        # |R - R*|^2 / 2 = 3 - trace(R^T R*) and |z - z*|^2 = 2 - 2 z.z*: both a dot product.
        if rotation is not None:
            score -= length * length * (self._rotations[pick] @ np.asarray(rotation, dtype=float))
        elif direction is not None:
            score -= 2.0 * length * length * (self._directions[pick] @ np.asarray(direction, dtype=float))
        chosen = _smallest(score, count)
        return self._q_array[chosen if isinstance(pick, slice) else pick[chosen]].tolist()


def _smallest(values: np.ndarray, count: int) -> np.ndarray:
    """Indices of the `count` smallest values, smallest first (a partition, not a full sort)."""
    if len(values) > count:
        part = np.argpartition(values, count - 1)[:count]
        return part[np.argsort(values[part])]
    return np.argsort(values)
