"""Projected Levenberg-Marquardt for pose targets, with an optional task held exactly, within limits.

Each step minimizes |J dq - e|^2 + lambda |dq|^2 over the free joints (J, e: the objective's
residual blocks, e.g. position and weighted direction stacked) subject to equalities: the
linearized held task (J_h dq = e_h, "exact position, the direction as close as it gets") and
any limit the free step would break (moved onto its linearized boundary, as the position
solver does). The equality-constrained minimum comes from one Cholesky factor of the normal
matrix (range-space form, linalg.constrained_minimum). Every trial is then pushed exactly into
the feasible set before it is judged, so every iterate and the answer are within limits.

Trials are judged on cost = |e|^2 + PENALTY |e_h|^2: the held task's residual, driven to zero
by its equality rows, must stay there while the objective improves.
"""

from __future__ import annotations

from dataclasses import dataclass
from operator import mul
from typing import Callable, Sequence

from tdcr.kinematics.ik.pose import Evaluation, PoseProblem
from tdcr.kinematics.ik.solvers.linalg import cholesky, constrained_minimum, normal_equations, solve
from tdcr.kinematics.limits import JointLimits

_LAMBDA_START = 1e-3  # times trace(J^T J) / n
_LAMBDA_FLOOR = 1e-15
_LAMBDA_CEILING = 1e4
_SHRINK, _GROW = 0.1, 10.0
# An accepted step that cuts the cost by less than this fraction makes no progress: at a
# constrained minimum 100 mm away that is 5e-11 m per step, far below any tolerance.
_STALL = 1e-9
_REJECTIONS, _SMALL_GAIN = 4, 1e-6
_PROGRESS = 0.25  # error factor a hopeful attempt must reach within `patience` iterations
_CURVATURE_EVERY = 5  # iterations between fresh second-order terms (a lagged one converges as fast)
_RESTORE = 3  # Gauss-Newton steps that bring a trial back onto the held task
PENALTY = 1e6  # weight of the held task's squared residual when trials are judged


@dataclass
class PoseRefinement:
    q: list[float]
    evaluation: Evaluation
    cost: float
    iterations: int
    stationary: bool = False  # stopped at a (constrained) minimum, not by patience or budget


def _stack(evaluation: Evaluation, names: Sequence[str]):
    residual: list[float] = []
    rows: list = []
    for name in names:
        block = evaluation.blocks.get(name)
        if block is not None:
            residual.extend(block[0])
            if block[1] is not None:
                rows.extend(block[1])
    return residual, rows


def _cost(evaluation: Evaluation, objective: Sequence[str], held: str | None) -> float:
    total = 0.0
    for name in objective:
        block = evaluation.blocks.get(name)
        if block is not None:
            total += sum(e * e for e in block[0])
    if held is not None:
        total += PENALTY * sum(e * e for e in evaluation.blocks[held][0])
    return total


def _trial_step(limits: JointLimits, q, low, b, eq_rows, eq_rhs):
    """The constrained step from q, with limits broken by it added as equalities one at a time:
    (trial, multipliers of the held rows, {segment: multiplier of its curvature bound}), or None
    when no step is left."""
    free = limits.free
    found = constrained_minimum(low, b, eq_rows, eq_rhs)
    if found is None:
        return None
    dq, mu = found
    trial = list(q)
    for i, d in zip(free, dq):
        trial[i] += d
    if limits.feasible(trial):
        return trial, mu, {}
    rows, rhs = list(eq_rows), list(eq_rhs)
    keys: list = [None] * len(eq_rows)
    for _ in range(len(free) - len(eq_rows)):
        broken = limits.linearized_violations(q, trial)
        new = [key for key in broken if key not in keys]
        if not new:
            break
        row, gap = broken[new[0]]
        keys.append(new[0])
        rows.append(row)
        rhs.append(gap)
        if len(rows) >= len(free):
            break
        found = constrained_minimum(low, b, rows, rhs)
        if found is None:
            break
        dq, mu = found
        trial = list(q)
        for i, d in zip(free, dq):
            trial[i] += d
        if limits.feasible(trial):
            break
    bends = {key[1]: m for key, m in zip(keys, mu) if key is not None and key[0] == "curvature" and m > 0.0}
    if not limits.feasible(trial):
        trial = limits.project(trial)
        if trial is None:
            return None
    return trial, mu[:len(eq_rows)], bends


def _restore(problem, limits: JointLimits, trial, held: str, accuracy: float):
    """Bring a trial back onto the held task's solution set: up to _RESTORE minimum-norm
    Gauss-Newton steps on the held residual alone (a step along the held rows' linearization
    leaves the curved solution set by the square of its length). Returns (q, evaluation)."""
    evaluation = problem.evaluate(trial)
    for _ in range(_RESTORE):
        residual, rows = evaluation.blocks[held]
        if sum(e * e for e in residual) <= accuracy * accuracy:
            break
        gram = [[sum(map(mul, a, b)) for b in rows] for a in rows]
        y = solve(gram, residual)
        if y is None:
            break
        moved = list(trial)
        for col, index in enumerate(limits.free):
            moved[index] += sum(yi * row[col] for yi, row in zip(y, rows))
        if not limits.feasible(moved):
            moved = limits.project(moved)
            if moved is None:
                break
        trial, evaluation = moved, problem.evaluate(moved)
    return trial, evaluation


def _add_bound_curvature(limits: JointLimits, q, bends: dict, h) -> None:
    """Add mu (I - w w^T / |w|^2) / |w| to segment k's (u, v) block for each curvature bound
    held with multiplier mu: the bound's own curvature in the Lagrangian's Hessian. Without
    it every step runs along the bound's tangent and projection pulls it back inward, and a
    minimum on the bound is approached linearly (a ratio of 0.6 per step was measured)."""
    position = {index: col for col, index in enumerate(limits.free)}
    for k, mu in bends.items():
        iu, iv = position[3 * k], position[3 * k + 1]
        u, v = q[3 * k], q[3 * k + 1]
        theta2 = u * u + v * v
        if theta2 <= 0.0:
            continue
        f = mu / (theta2 ** 0.5) / theta2
        h[iu][iu] += f * v * v
        h[iv][iv] += f * u * u
        h[iu][iv] -= f * u * v
        h[iv][iu] -= f * u * v


def _second_order(problem, limits, q, objective, residual, rows, held, held_rows, held_mu):
    """The curvature of the residuals, to add to the Gauss-Newton matrix J^T J to make it the
    Lagrangian's Hessian: - sum_i e_i d^2 f_i / dq^2 for the objective (f what the residual
    e = f* - f measures) and + sum_i mu_i d^2 f_i / dq^2 for the held rows (their multipliers
    from the previous step).

    Gauss-Newton alone converges linearly, at a rate that nears 1 as the residual grows (a
    target 10 cm outside the workspace took hundreds of steps), and a held task's linearization
    alone walks off its curved solution set each step. The second derivatives come from
    forward differences of the analytic Jacobian, one pose evaluation per free joint. Where the
    sum makes the matrix indefinite, the damping grows until the Cholesky factor exists.
    Returns the term as a full matrix over the free joints.
    """
    n = len(limits.free)
    step = 1e-7
    h = [[0.0] * n for _ in range(n)]
    weights = [-e for e in residual]
    use_held = held is not None and held_mu is not None and len(held_mu) == len(held_rows)
    for j, index in enumerate(limits.free):
        shifted = list(q)
        shifted[index] += step
        evaluation = problem.evaluate(shifted)
        _, shifted_rows = _stack(evaluation, objective)
        pairs = list(zip(weights, rows, shifted_rows))
        if use_held:
            _, shifted_held = _stack(evaluation, (held,))
            pairs += list(zip(held_mu, held_rows, shifted_held))
        hj = h[j]
        for k in range(n):
            total = 0.0
            for w, row, row_s in pairs:
                total += w * (row_s[k] - row[k])
            hj[k] += total / step
    for j in range(n):
        for k in range(j):
            h[j][k] = h[k][j] = 0.5 * (h[j][k] + h[k][j])
    return h


def refine_pose(
    problem: PoseProblem,
    limits: JointLimits,
    q: list[float],
    objective: Sequence[str],
    goal: Callable[[Evaluation], bool],
    max_iterations: int,
    held: str | None = None,
    patience: int | None = None,
    second_order: bool = False,
    held_accuracy: float = 1e-9,
) -> PoseRefinement:
    """Move a feasible q toward the target; stops at the goal, a minimum, or the budget.

    objective: residual blocks to minimize ("position", "orientation"); held: a block kept at
    zero by equality rows (its linearization) while the objective improves. With `patience`,
    gives up when the cost has not shrunk by _PROGRESS^2 within that many iterations.
    """
    n = len(limits.free)
    evaluation = problem.evaluate(q)
    cost = _cost(evaluation, objective, held)
    lam = None
    iterations = stalls = 0
    costs: list[float] = []
    rejected = 0  # trials refused since the last accepted one
    last_gain = 1.0  # relative cost decrease of the last accepted step
    bends: dict = {}  # curvature bounds the last step held, with their multipliers
    held_mu = None  # multipliers of the held rows at the last step
    curvature = None  # second-order term of the Hessian, when asked for
    stationary = False
    while not goal(evaluation) and iterations < max_iterations:
        costs.append(cost)
        if patience and len(costs) > patience and cost > costs[-1 - patience] * _PROGRESS ** 2:
            break
        iterations += 1
        residual, rows = _stack(evaluation, objective)
        h, b = normal_equations(rows, residual, n)
        scale = max(sum(h[i][i] for i in range(n)) / n, 1e-30)  # of J^T J: positive
        eq_rhs, eq_rows = _stack(evaluation, (held,)) if held is not None else ([], [])
        if second_order:
            # The curvature changes slowly along the path: computed anew every _CURVATURE_EVERY
            # iterations (each costs one pose evaluation per joint), reused in between: measured
            # as fast to converge as computing it every step, for a fifth of the evaluations.
            if curvature is None or (iterations - 1) % _CURVATURE_EVERY == 0:
                curvature = _second_order(problem, limits, q, objective, residual, rows, held, eq_rows, held_mu)
            for i in range(n):
                hi, ci = h[i], curvature[i]
                for j in range(n):
                    hi[j] += ci[j]
        if bends:
            _add_bound_curvature(limits, q, bends, h)
        if lam is None:
            lam = _LAMBDA_START * scale
        low = cholesky(h, lam)
        stepped = None if low is None else _trial_step(limits, q, low, b, eq_rows, eq_rhs)
        trial = None
        if stepped is not None:
            trial, step_mu, step_bends = stepped
        if trial is None:
            lam *= _GROW
            rejected += 1
            if lam > _LAMBDA_CEILING * scale or (rejected >= _REJECTIONS and last_gain < _SMALL_GAIN):
                stationary = True
                break
            continue
        if held is not None:
            trial, judged = _restore(problem, limits, trial, held, held_accuracy)
        else:
            judged = problem.evaluate(trial)
        cost_t = _cost(judged, objective, held)
        if cost_t < cost:
            last_gain = (cost - cost_t) / cost
            stalls = stalls + 1 if last_gain <= _STALL else 0
            q, evaluation, cost, bends, held_mu = trial, judged, cost_t, step_bends, step_mu
            lam = max(lam * _SHRINK, _LAMBDA_FLOOR * scale)
            rejected = 0
            if stalls >= 2:
                stationary = True
                break
        else:
            lam *= _GROW
            rejected += 1
            # Refused again and again right after steps that gained almost nothing: rounding
            # noise at the minimum, not a step too long.
            if lam > _LAMBDA_CEILING * scale or (rejected >= _REJECTIONS and last_gain < _SMALL_GAIN):
                stationary = True
                break
    return PoseRefinement(q, evaluation, cost, iterations, stationary)
