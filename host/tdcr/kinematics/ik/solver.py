"""Tip-position IK for any chain: initial guesses, projected LM refinement, restarts, result.

Guesses, in order: the caller's warm start (e.g. the previous solution along a path), the
closed-form arc for a single segment, then the seed table's configurations nearest the target.
The first refinement within tolerance wins; otherwise the closest feasible pose found is
returned with reachable = False and its distance. Every returned pose is within all limits.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

from tdcr.kinematics.chain import ChainModel, home_bends, flatten, unflatten
from tdcr.kinematics.common import Arc, Bend, bend_to_arc
from tdcr.kinematics.ik.seeds import SeedTable
from tdcr.kinematics.ik.solvers.closed_form import single_segment_bend
from tdcr.kinematics.ik.solvers.levenberg_marquardt import refine
from tdcr.kinematics.limits import JointLimits
from tdcr.robot import Robot

DEFAULT_TOLERANCE = 1e-6  # m
# Iterations an attempt may take to cut its error by 4 before the next guess is tried.
_PATIENCE = 3


@dataclass(frozen=True)
class IKResult:
    bends: list[Bend]
    position: tuple[float, float, float]  # tip position reached, m
    error_m: float  # distance from the target, m
    reachable: bool  # error_m <= tolerance
    cables: list[float]  # cable path lengths, m, actuator order
    actuator_positions: list[float]  # m, each within 0..stroke
    iterations: int  # LM iterations over all attempts
    attempts: int  # initial guesses tried

    @property
    def arcs(self) -> list[Arc]:
        return [bend_to_arc(b) for b in self.bends]


class IKSolver:
    """Reusable IK for one robot (builds its seed table on first use)."""

    def __init__(self, robot: Robot, seed_table_size: int | None = None):
        self.robot = robot
        self.model = ChainModel(robot)
        self.limits = JointLimits(robot, self.model)
        # Redundant chains have a curve of solutions per target, so a sparse table is enough;
        # grow it with the joint count to keep guesses close.
        dof = len(self.limits.free)
        self.seed_table_size = seed_table_size or min(60000, 4000 * 2 ** max(dof - 2, 0))
        self._seeds: SeedTable | None = None
        self._home = flatten(home_bends(robot))

    @property
    def seeds(self) -> SeedTable:
        if self._seeds is None:
            self._seeds = SeedTable(self.limits, self.seed_table_size)
        return self._seeds

    def prepare(self) -> None:
        """Build the seed table now rather than at the first solve whose own guesses all miss."""
        _ = self.seeds

    def _feasible_start(self, q: Sequence[float]) -> list[float]:
        q = list(q)
        if self.limits.feasible(q):
            return q
        projected = self.limits.project(q)
        return projected if projected is not None else self.limits.toward_feasible(self._home, q)

    def solve(
        self,
        target: Sequence[float],
        initial: Sequence[Bend] | None = None,
        tolerance: float = DEFAULT_TOLERANCE,
        max_attempts: int = 8,
        max_iterations: int = 60,
    ) -> IKResult:
        """Joints placing the tip at `target` (m, base frame), or the nearest feasible pose."""
        target = tuple(float(c) for c in target)
        if len(target) != 3 or not all(math.isfinite(c) for c in target):
            raise ValueError("target must be 3 finite coordinates")
        guesses: list[list[float]] = []
        if initial is not None:
            guesses.append(self._feasible_start(flatten(initial)))
        if len(self.robot.segments) == 1:
            seg = self.robot.segments[0]
            guess = single_segment_bend(target, None if seg.extensible else seg.length)
            guesses.append(self._feasible_start(guess))
        best = None
        iterations = 0
        attempts = 0
        table_used = False
        while attempts < max_attempts:
            if not guesses:
                if table_used:
                    break
                table_used = True
                guesses = self.seeds.nearest(target, max_attempts - attempts)
                continue
            attempts += 1
            result = refine(
                self.model, self.limits, target, guesses.pop(0), tolerance, max_iterations,
                patience=_PATIENCE,
            )
            iterations += result.iterations
            if best is None or result.error < best.error:
                best = result
            if best.error <= tolerance:
                break
        if best.error > tolerance:
            # Every hopeful attempt gave up or missed: the target is likely out of reach, so
            # let the best one run to its (constrained) minimum: the nearest pose.
            result = refine(self.model, self.limits, target, best.q, tolerance, max_iterations)
            iterations += result.iterations
            best = result if result.error < best.error else best
        cables = self.model.cables(best.q)
        return IKResult(
            bends=unflatten(best.q),
            position=tuple(best.position),
            error_m=best.error,
            reachable=best.error <= tolerance,
            cables=cables,
            actuator_positions=self.limits.actuator_positions(cables),
            iterations=iterations,
            attempts=attempts,
        )


_SOLVERS: dict[Robot, IKSolver] = {}


def solve_position(robot: Robot, target: Sequence[float], **options) -> IKResult:
    """IKSolver(robot).solve(target, ...), reusing one solver (and seed table) per robot."""
    solver = _SOLVERS.get(robot)
    if solver is None:
        solver = _SOLVERS[robot] = IKSolver(robot)
    return solver.solve(target, **options)
