"""IK for any chain: tip position, direction or full pose; guesses, projected LM, restarts, result.

Guesses, in order: the caller's warm start (e.g. the previous solution along a path), closed
forms (one segment's arc to a position; for a direction, every segment bent in its plane), then
the seed table's configurations nearest the target. The first refinement within tolerance
wins; otherwise the target is out of reach (or over-constrained) and the answer holds one part
exactly (`exact`) with the other as close as the robot allows, or gives the nearest feasible
pose; reachable = False and the errors say how far off it is. Every returned pose is within all
limits. See docs/kinematics.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

from tdcr.kinematics.chain import ChainModel, _chain_pose, flatten, home_bends, unflatten
from tdcr.kinematics.common import Arc, Bend, bend_to_arc
from tdcr.kinematics.ik.pose import PoseProblem, PoseTarget
from tdcr.kinematics.ik.seeds import SeedTable
from tdcr.kinematics.ik.solvers.closed_form import single_segment_bend
from tdcr.kinematics.ik.solvers.levenberg_marquardt import refine
from tdcr.kinematics.ik.solvers.pose_lm import PoseRefinement, refine_pose
from tdcr.kinematics.limits import JointLimits
from tdcr.robot import Robot

DEFAULT_TOLERANCE = 1e-6  # m
DEFAULT_ANGLE_TOLERANCE = 1e-6  # rad
# Attempts that end nearest the target get the held-part refinement when the whole is not met.
_PRIORITY_STARTS = 2
# After this many failed attempts at a pose, check whether its position or orientation alone is
# out of reach (then so is the whole, and further attempts would only fail slowly).
_CHECK_PARTS_AFTER = 1
_PLAIN_SEEDS = 2  # full-orientation targets: table seeds tried as they are before the others
_SECONDARY_ITERATIONS = 30  # for the part not held: it converges linearly, the last steps gain little
# Iterations an attempt may take to cut its error by 4 before the next guess is tried.
_PATIENCE = 3
# Hopeful attempts whose errors agree this well (relative) while far above tolerance have all
# found the same constrained minimum: the target is out of reach, more starts only cost time.
_AGREE = 0.02
_AGREE_ABOVE = 1e-4  # m
# Pose attempts stop by patience on a plateau before they converge: demand closer agreement.
_POSE_AGREE = 1e-3
_NEAREST_STARTS = 2
_NEAREST_ITERATIONS = 100
_POSE_PATIENCE = 6


@dataclass(frozen=True)
class IKResult:
    bends: list[Bend]
    position: tuple[float, float, float]  # tip position reached, m
    error_m: float  # distance from the target position, m (0 without one)
    reachable: bool  # every part of the target met within its tolerance
    cables: list[float]  # cable path lengths, m, actuator order
    actuator_positions: list[float]  # m, each within 0..stroke
    iterations: int  # LM iterations over all attempts
    attempts: int  # initial guesses tried
    direction: tuple[float, float, float] = (0.0, 0.0, 1.0)  # tip z axis reached
    rotation: tuple[float, ...] = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)  # tip frame, row-major
    angle_error_rad: float = 0.0  # from the target direction (or rotation); 0 without one
    exact: str = "position"  # which part was held exactly when not both could be met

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
        # Angles weigh in the pose cost like a lever arm of half the chain (m per rad).
        self.orientation_length = 0.5 * sum(seg.length for seg in robot.segments)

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
        local: bool = False,
    ) -> IKResult:
        """Joints placing the tip at `target` (m, base frame), or the nearest feasible pose.

        local: search only from `initial` (no closed form, no seed table), so the answer
        continues the given shape (jogging, paths) and never jumps to another branch of
        solutions; an unmet target then gives the nearest pose from there."""
        target = tuple(float(c) for c in target)
        if len(target) != 3 or not all(math.isfinite(c) for c in target):
            raise ValueError("target must be 3 finite coordinates")
        guesses: list[list[float]] = []
        if initial is not None:
            guesses.append(self._feasible_start(flatten(initial)))
        if local and initial is None:
            raise ValueError("a local solve needs an initial shape")
        if len(self.robot.segments) == 1 and not local:
            seg = self.robot.segments[0]
            guess = single_segment_bend(target, None if seg.extensible else seg.length)
            guesses.append(self._feasible_start(guess))
        tried = []
        iterations = 0
        attempts = 0
        table_used = False
        while attempts < max_attempts:
            if not guesses:
                if table_used or local:
                    break
                table_used = True
                first_table = len(tried)
                guesses = self.seeds.nearest(target, max_attempts - attempts)
                if self.seeds.distance(target) > self.seeds.voxel:
                    # Farther from every sample than their spacing: outside the workspace, as
                    # good as certain. One hopeful attempt, then the nearest pose.
                    guesses = guesses[:1]
                continue
            attempts += 1
            result = refine(
                self.model, self.limits, target, guesses.pop(0), tolerance, max_iterations,
                patience=_PATIENCE,
            )
            iterations += result.iterations
            if result.error <= tolerance:
                return self._position_result(result.q, result.position, result.error, True, iterations, attempts)
            tried.append(result)
            if table_used and _agree([r.error for r in tried[first_table:]]):
                tried = [min(tried, key=lambda r: r.error)]  # one basin: one start is enough
                break
        # Every hopeful attempt gave up or missed: the target is likely out of reach. The best
        # ones run to their (constrained) minimum: the nearest pose.
        problem = PoseProblem(self.model, self.limits.free, PoseTarget(position=target), self.orientation_length)
        tried.sort(key=lambda r: r.error)
        best = None
        for start in tried[:_NEAREST_STARTS]:
            final = refine_pose(problem, self.limits, start.q, ("position",),
                                lambda e: e.position_error <= tolerance, _NEAREST_ITERATIONS, second_order=True)
            iterations += final.iterations
            if best is None or final.evaluation.position_error < best.evaluation.position_error:
                best = final
        e = best.evaluation
        return self._result(best.q, e.position, e.rotation, e.position_error, 0.0, e.position_error <= tolerance,
                            iterations, attempts, "position")

    def _position_result(self, q, position, error, reachable, iterations, attempts) -> IKResult:
        _, rotation, _, _ = self.model.pose(q, with_jacobian=False)
        return self._result(q, position, rotation, error, 0.0, reachable, iterations, attempts, "position")

    def _result(self, q, position, rotation, error_m, angle_error, reachable, iterations, attempts,
                exact) -> IKResult:
        cables = self.model.cables(q)
        return IKResult(
            bends=unflatten(q),
            position=tuple(position),
            error_m=error_m,
            reachable=reachable,
            cables=cables,
            actuator_positions=self.limits.actuator_positions(cables),
            iterations=iterations,
            attempts=attempts,
            direction=(rotation[2], rotation[5], rotation[8]),
            rotation=tuple(rotation),
            angle_error_rad=angle_error,
            exact=exact,
        )

    # --- pose targets -----------------------------------------------------------------------

    def solve_pose(
        self,
        position: Sequence[float] | None = None,
        direction: Sequence[float] | None = None,
        rotation: Sequence[float] | None = None,
        exact: str = "position",
        initial: Sequence[Bend] | None = None,
        tolerance: float = DEFAULT_TOLERANCE,
        angle_tolerance: float = DEFAULT_ANGLE_TOLERANCE,
        max_attempts: int = 12,
        max_iterations: int = 60,
        local: bool = False,
    ) -> IKResult:
        """Joints putting the tip at a position and/or pointing it along a direction (its z axis)
        or turning it to a full rotation, within every limit.

        When the target cannot be met as a whole (out of reach, or more constraints than the
        robot has degrees of freedom: 2 inextensible segments have 4 for a position and
        direction's 5), `exact` chooses what is held: "position" (the direction as close as the
        robot can while the position is met) or "direction" (likewise the other way round). If
        even that part is out of reach, its nearest feasible pose is returned. Raises
        ValueError for a malformed target. local: as for solve(), search only from `initial`.
        """
        target = PoseTarget.make(position, direction, rotation, exact)
        if local and initial is None:
            raise ValueError("a local solve needs an initial shape")
        if target.orientation is None:
            return self.solve(target.position, initial=initial, tolerance=tolerance,
                              max_attempts=max_attempts, max_iterations=max_iterations, local=local)
        problem = PoseProblem(self.model, self.limits.free, target, self.orientation_length)

        def met(evaluation) -> bool:
            return evaluation.position_error <= tolerance and evaluation.angle_error <= angle_tolerance

        objective = ("position", "orientation")
        tried: list[PoseRefinement] = []
        iterations = attempts = 0
        table_errors = []  # of attempts from the seed table: independent starts
        alone = None  # the nearest pose of a part that is out of reach by itself
        under_actuated = len(self.limits.free) < target.constraint_count()
        for guess, from_table in self._pose_guesses(target, initial, max_attempts, local):
            if attempts >= max_attempts:
                break
            attempts += 1
            result = refine_pose(problem, self.limits, guess, objective, met, max_iterations,
                                 patience=_POSE_PATIENCE)
            iterations += result.iterations
            if met(result.evaluation):
                return self._pose_result(result, target, True, iterations, attempts)
            tried.append(result)
            if attempts == _CHECK_PARTS_AFTER and target.position is not None:
                # Most reachable targets are met by now. If either part alone is out of reach,
                # so is the whole: skip the remaining attempts (each would fail slowly).
                alone = self._part_out_of_reach(target, tried, tolerance, angle_tolerance, local)
                if alone is not None:
                    break
            # Attempts ending on the same plateau mean the target is out of reach, when the robot
            # has fewer degrees of freedom than the target constraints (2 inextensible segments
            # for a position and direction: 4 for 5): such a target is met only where FK made it,
            # and a start near there meets it at once. With enough freedom, starts often share a
            # local minimum short of a reachable target: only converged attempts count then.
            if from_table and (under_actuated or result.stationary):
                table_errors.append(result.cost ** 0.5)
                if _agree(table_errors, _POSE_AGREE, 2 if under_actuated else 3):
                    break  # two independent starts found the same minimum: the target is out of reach
        # Not met as a whole: hold one part, bring the other as close as the robot allows.
        held = "position" if target.position is not None and exact == "position" else "orientation"
        other = "orientation" if held == "position" else ("position" if target.position is not None else None)
        held_tolerance = tolerance if held == "position" else angle_tolerance
        held_count = 3 if held == "position" else (3 if target.orientation == "rotation" else 2)

        def held_error(evaluation) -> float:
            return evaluation.position_error if held == "position" else evaluation.angle_error

        def held_met(evaluation) -> bool:
            return held_error(evaluation) <= held_tolerance

        def other_error(evaluation) -> float:
            return evaluation.angle_error if held == "position" else evaluation.position_error

        tried.sort(key=lambda r: r.cost)
        starts = tried[:_PRIORITY_STARTS]
        if alone is not None:
            part, nearest = alone
            if part == held:  # out of reach by itself: its nearest pose is the answer
                iterations += nearest.iterations
                return self._pose_result(nearest, target, False, iterations, attempts)
            starts = [nearest] + starts[:1]
        best = None
        seen: list[list[float]] = []
        for start in starts:
            first = self._meet_held(problem, target, held, held_met, start.q, tolerance, angle_tolerance,
                                    max_iterations, local)
            iterations += first.iterations
            if any(max(abs(a - b) for a, b in zip(first.q, q)) < 1e-9 for q in seen):
                continue  # the same place as an earlier start: the same answer
            seen.append(first.q)
            final = first
            if other is not None and held_met(first.evaluation) and len(self.limits.free) > held_count:
                second = refine_pose(problem, self.limits, first.q, (other,), met, _SECONDARY_ITERATIONS,
                                     held=held, second_order=True)
                iterations += second.iterations
                if held_met(second.evaluation) and other_error(second.evaluation) < other_error(first.evaluation):
                    final = second
            if best is None or self._better(final.evaluation, best.evaluation, held_error, held_tolerance,
                                            other_error):
                best = final
        return self._pose_result(best, target, met(best.evaluation), iterations, attempts)

    def _part_out_of_reach(self, target, tried, tolerance, angle_tolerance, local):
        """(part, its nearest pose) for the position or the orientation when that part alone is
        out of reach, else None."""
        best = min(tried, key=lambda r: r.cost)
        problem = PoseProblem(self.model, self.limits.free, target, self.orientation_length)
        position = self.solve(target.position, initial=unflatten(best.q), tolerance=tolerance, local=local)
        if not position.reachable:
            q = flatten(position.bends)
            return "position", PoseRefinement(q, problem.evaluate(q), 0.0, position.iterations, True)
        orientation = self.solve_pose(direction=target.direction, rotation=target.rotation,
                                      initial=unflatten(best.q), angle_tolerance=angle_tolerance, local=local)
        if not orientation.reachable:
            q = flatten(orientation.bends)
            return "orientation", PoseRefinement(q, problem.evaluate(q), 0.0, orientation.iterations, True)
        return None

    def _meet_held(self, problem, target, held, held_met, q, tolerance, angle_tolerance,
                   max_iterations, local=False) -> PoseRefinement:
        """From q, a configuration meeting the held part (or nearest to it): the position solver
        warm-started at q for a position, for an orientation the distal segment pointed and a
        refinement of the orientation alone."""
        if held == "position":
            found = self.solve(target.position, initial=unflatten(q), tolerance=tolerance, local=local)
            start = flatten(found.bends)
            evaluation = problem.evaluate(start)
            return PoseRefinement(start, evaluation, 0.0, found.iterations)
        pointed = self._point_last_segment(q, target.direction)
        start = pointed if self.limits.feasible(pointed) else q
        found = refine_pose(problem, self.limits, start, ("orientation",), held_met, max_iterations,
                            second_order=True)
        if held_met(found.evaluation) or target.position is None:
            return found
        # Stuck short of it (a limit in the way): the orientation alone, solved from scratch.
        alone = self.solve_pose(direction=target.direction, rotation=target.rotation, initial=unflatten(q),
                                angle_tolerance=angle_tolerance, local=local)
        q_alone = flatten(alone.bends)
        evaluation = problem.evaluate(q_alone)
        if evaluation.angle_error < found.evaluation.angle_error:
            return PoseRefinement(q_alone, evaluation, 0.0, found.iterations + alone.iterations)
        return found

    @staticmethod
    def _better(a, b, held_error, held_tolerance, other_error) -> bool:
        """Is evaluation a better answer than b: the held part first (all that meet it tie),
        then the other part."""
        ea, eb = held_error(a), held_error(b)
        if max(ea, eb) > held_tolerance:
            return ea < eb
        return other_error(a) < other_error(b)

    def _pose_result(self, refinement, target, reachable, iterations, attempts) -> IKResult:
        e = refinement.evaluation
        return self._result(refinement.q, e.position, e.rotation, e.position_error, e.angle_error,
                            reachable, iterations, attempts, target.exact)

    def _pose_guesses(self, target: PoseTarget, initial, count: int, local: bool = False):
        """Initial guesses, best first, made one at a time (most solves need only the first):
        the warm start, closed forms, then the seed table's nearest poses."""
        if initial is not None:
            start = self._feasible_start(flatten(initial))
            yield start, False
            yield self._feasible_start(self._point_last_segment(start, target.direction)), False
        if local:
            return
        if target.position is None:
            yield self._feasible_start(self._even_bend(target.direction)), False
        elif len(self.robot.segments) == 1:
            seg = self.robot.segments[0]
            yield self._feasible_start(
                single_segment_bend(target.position, None if seg.extensible else seg.length)), False
        for q in self._table_guesses(target, count):
            yield q, True

    def _table_guesses(self, target: PoseTarget, count: int):
        """Seed-table configurations nearest the pose, each first with its distal segment turned
        so the direction is met exactly (a segment's direction fixes its bending vector), then
        as stored. For a full orientation, after the first few, each seed is first taken to the
        position and direction (a 5-constraint solve, which 6 DOF meet easily): from there only
        the roll is left, along the curve of such solutions. A generator: most solves need
        only the first guess."""
        near = self.seeds.nearest_pose(target.position, target.direction, target.rotation,
                                       self.orientation_length, count)
        for k, q in enumerate(near):
            if target.rotation is not None and target.position is not None and k >= _PLAIN_SEEDS:
                pointed = self.solve_pose(target.position, direction=target.direction, initial=unflatten(q),
                                          max_attempts=2)
                if pointed.reachable:
                    yield flatten(pointed.bends)
                continue
            pointed = self._point_last_segment(q, target.direction)
            if self.limits.feasible(pointed):
                yield pointed
            yield q

    def _point_last_segment(self, q: Sequence[float], direction: Sequence[float]) -> list[float]:
        """q with the distal segment's bend chosen so the tip points along `direction`, given
        the proximal segments: its bend angle is the angle of the direction from its base's z
        axis, its plane the direction's azimuth there (clamped to its curvature disk)."""
        q = list(q)
        i = len(q) - 3
        r, _ = _chain_pose(q[:i]) if i else ((1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0), None)
        dx = r[0] * direction[0] + r[3] * direction[1] + r[6] * direction[2]  # R^T d
        dy = r[1] * direction[0] + r[4] * direction[1] + r[7] * direction[2]
        dz = r[2] * direction[0] + r[5] * direction[1] + r[8] * direction[2]
        rho = math.hypot(dx, dy)
        theta = math.atan2(rho, dz)
        if rho > 0.0:
            q[i], q[i + 1] = theta * dx / rho, theta * dy / rho
        else:
            q[i], q[i + 1] = 0.0, 0.0
        self.limits.clamp_segments(q)
        return q

    def _even_bend(self, direction: Sequence[float]) -> list[float]:
        """Every segment bent in the direction's azimuth plane, sharing its angle from z in
        proportion to the bend each can take: an exact direction-only answer when within
        limits (bends about one axis add up)."""
        q = list(self._home)
        rho = math.hypot(direction[0], direction[1])
        theta = math.atan2(rho, direction[2])
        if rho == 0.0:
            return q
        capacity = [seg.max_curvature * seg.length for seg in self.robot.segments]
        total = sum(capacity)
        for k, cap in enumerate(capacity):
            share = min(theta * cap / total, cap)
            q[3 * k] = share * direction[0] / rho
            q[3 * k + 1] = share * direction[1] / rho
        return q


def _agree(errors, relative: float | None = None, count: int = 2) -> bool:
    """Have `count` attempts ended at (nearly) the same error, well away from the target?"""
    relative = _AGREE if relative is None else relative
    errors = sorted(errors)
    return any(errors[i + count - 1] - errors[i] <= relative * errors[i] and errors[i] > _AGREE_ABOVE
               for i in range(len(errors) - count + 1))


_SOLVERS: dict[Robot, IKSolver] = {}


def solve_position(robot: Robot, target: Sequence[float], **options) -> IKResult:
    """IKSolver(robot).solve(target, ...), reusing one solver (and seed table) per robot."""
    solver = _SOLVERS.get(robot)
    if solver is None:
        solver = _SOLVERS[robot] = IKSolver(robot)
    return solver.solve(target, **options)
