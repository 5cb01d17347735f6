"""Projected Levenberg-Marquardt (damped least squares) for tip position within joint limits.

Step: dq = J^T (J J^T + lambda I)^-1 e over the free joints (u, v, and s when extensible),
i.e. the minimum-norm damped step, which uses the redundancy of several segments gently. Near
a reachable target lambda shrinks to ~0 and the step becomes Gauss-Newton: quadratic
convergence.

Limits: if the step would leave the feasible set (curvature disks, length ranges, actuator
strokes), the limits it breaks become equalities for this step: it moves onto their
(linearized) boundaries and spends the remaining freedom on the target inside their tangent
space. Merely clipping the free step instead zig-zags along a boundary for dozens of steps. A
limit whose multiplier has the wrong sign is released by itself: the next free step points
inward. Every trial is then pushed exactly into the feasible set before it is judged, so every
iterate, and the answer, is within limits.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

from tdcr.kinematics.chain import ChainModel
from tdcr.kinematics.limits import JointLimits

_LAMBDA_START = 1e-3  # times trace(J J^T) / 3: the Jacobian's squared scale, in m^2
_LAMBDA_FLOOR = 1e-14
_LAMBDA_CEILING = 1e4  # beyond this the steps are ~0: a constrained or unconstrained minimum
_SHRINK, _GROW = 0.1, 10.0
_STALL = 1e-15  # relative cost decrease below which an accepted step counts as no progress
_PROGRESS = 0.25  # error factor a hopeful attempt must achieve within `patience` iterations


@dataclass
class Refinement:
    q: list[float]
    position: tuple[float, float, float]
    error: float  # m, |target - tip|
    iterations: int


def _solve(matrix: list[list[float]], rhs: list[float]) -> list[float] | None:
    """Gaussian elimination with partial pivoting for tiny dense systems; None if singular."""
    n = len(rhs)
    a = [row[:] + [b] for row, b in zip(matrix, rhs)]
    for col in range(n):
        pivot = max(range(col, n), key=lambda r: abs(a[r][col]))
        if abs(a[pivot][col]) < 1e-300:
            return None
        a[col], a[pivot] = a[pivot], a[col]
        inv = 1.0 / a[col][col]
        for r in range(col + 1, n):
            f = a[r][col] * inv
            if f:
                row_r, row_c = a[r], a[col]
                for c in range(col, n + 1):
                    row_r[c] -= f * row_c[c]
    x = [0.0] * n
    for r in range(n - 1, -1, -1):
        x[r] = (a[r][n] - sum(a[r][c] * x[c] for c in range(r + 1, n))) / a[r][r]
    return x


def _free_step(cols, e, lam):
    """dq = J^T (J J^T + lam I)^-1 e, with J's columns `cols`; None if singular."""
    a00 = a01 = a02 = a11 = a12 = a22 = 0.0
    for c0, c1, c2 in cols:
        a00 += c0 * c0
        a01 += c0 * c1
        a02 += c0 * c2
        a11 += c1 * c1
        a12 += c1 * c2
        a22 += c2 * c2
    d00, d11, d22 = a00 + lam, a11 + lam, a22 + lam
    # Symmetric 3x3 solve by cofactors: faster than any loop for this one size.
    m00 = d11 * d22 - a12 * a12
    m01 = a02 * a12 - a01 * d22
    m02 = a01 * a12 - a02 * d11
    m11 = d00 * d22 - a02 * a02
    m12 = a01 * a02 - d00 * a12
    m22 = d00 * d11 - a01 * a01
    det = d00 * m00 + a01 * m01 + a02 * m02
    if det <= 0.0:
        return None
    ex, ey, ez = e
    y0 = (m00 * ex + m01 * ey + m02 * ez) / det
    y1 = (m01 * ex + m11 * ey + m12 * ez) / det
    y2 = (m02 * ex + m12 * ey + m22 * ez) / det
    return [c0 * y0 + c1 * y1 + c2 * y2 for c0, c1, c2 in cols]


def _bounded_step(cols, e, lam, normals, gaps):
    """DLS step with n_a . dq = gap_a for each active limit a (rows `normals` over free joints).

    dq = dq_p + (J P)^T (J P J^T + lam I)^-1 (e - J dq_p), P = I - N^T (N N^T)^-1 N the
    projector onto the limits' tangent space and dq_p = N^T (N N^T)^-1 gaps the shortest move
    onto them. None if the limits are dependent or leave no freedom.
    """
    m, k = len(cols), len(normals)
    if k >= m:
        return None
    gram = [[sum(x * y for x, y in zip(na, nb)) for nb in normals] for na in normals]
    jn = [[sum(cols[i][r] * normals[a][i] for i in range(m)) for a in range(k)] for r in range(3)]
    if k == 1:  # the usual case: one limit in the way, and G^-1 is a division
        if gram[0][0] <= 0.0:
            return None
        z = [gaps[0] / gram[0][0]]
        w = [[jn[r][0] / gram[0][0]] for r in range(3)]
    else:
        z = _solve(gram, list(gaps))
        w = [_solve(gram, jn[r]) for r in range(3)]
        if z is None or any(row is None for row in w):
            return None
    dq_p = [sum(normals[a][i] * z[a] for a in range(k)) for i in range(m)]
    # J P, column by column: col_i - sum_a (J N^T G^-1)_a n_a[i]
    jp_cols = [
        tuple(cols[i][r] - sum(w[r][a] * normals[a][i] for a in range(k)) for r in range(3))
        for i in range(m)
    ]
    residual = [e[r] - sum(cols[i][r] * dq_p[i] for i in range(m)) for r in range(3)]
    tangent = _free_step(jp_cols, residual, lam)
    if tangent is None:
        return None
    return [p + t for p, t in zip(dq_p, tangent)]


def _step_along_limits(limits, q, trial, cols, e, lam):
    """Redo a step that broke limits: add broken limits to the active set one at a time (a
    limit broken by the free step is often satisfied once another one is respected, and each
    active limit costs a degree of freedom), then project what is left exactly."""
    active: dict = {}
    for _ in range(len(cols) - 1):
        broken = limits.linearized_violations(q, trial)
        new = [key for key in broken if key not in active]
        if not new:
            break  # only active limits, broken to second order: projection's job
        active[new[0]] = broken[new[0]]
        bounded = _bounded_step(
            cols, e, lam, [n for n, _ in active.values()], [g for _, g in active.values()]
        )
        if bounded is None:
            break
        trial = list(q)
        for i, d in zip(limits.free, bounded):
            trial[i] += d
        if limits.feasible(trial):
            return trial
    # Limits curve away from their linearization: finish the job exactly.
    return limits.project(trial)


def refine(
    model: ChainModel,
    limits: JointLimits,
    target: Sequence[float],
    q: list[float],
    tolerance: float,
    max_iterations: int,
    patience: int | None = None,
) -> Refinement:
    """Move a feasible q toward a tip position; stops at tolerance, a minimum, or the budget.

    With `patience`, also gives up when the error has not shrunk by _PROGRESS within that many
    iterations: converging steps shrink it far faster, so slow progress means a crawl along
    limits toward a local minimum, and a fresh start is cheaper than the crawl.
    """
    free = limits.free
    tx, ty, tz = target
    p, _, jp, _ = model.tip(q)
    e = (tx - p[0], ty - p[1], tz - p[2])
    cost = e[0] * e[0] + e[1] * e[1] + e[2] * e[2]
    goal = tolerance * tolerance
    cols = [jp[i] for i in free]
    scale = sum(c[0] * c[0] + c[1] * c[1] + c[2] * c[2] for c in cols) / 3.0
    lam = _LAMBDA_START * scale
    iterations = 0
    stalls = 0
    costs = []  # cost before each iteration, for the patience test
    while cost > goal and iterations < max_iterations:
        costs.append(cost)
        if patience and len(costs) > patience and cost > costs[-1 - patience] * _PROGRESS ** 2:
            break
        iterations += 1
        dq = _free_step(cols, e, lam)
        trial = None
        if dq is not None:
            trial = list(q)
            for i, d in zip(free, dq):
                trial[i] += d
            if not limits.feasible(trial):
                trial = _step_along_limits(limits, q, trial, cols, e, lam)
        if trial is None:
            lam *= _GROW
            if lam > _LAMBDA_CEILING * scale:
                break
            continue
        p_t, _, jp_t, _ = model.tip(trial)
        f = (tx - p_t[0], ty - p_t[1], tz - p_t[2])
        cost_t = f[0] * f[0] + f[1] * f[1] + f[2] * f[2]
        if cost_t < cost:
            stalls = stalls + 1 if cost - cost_t <= _STALL * cost else 0
            q, p, e, cost = trial, p_t, f, cost_t
            cols = [jp_t[i] for i in free]
            lam = max(lam * _SHRINK, _LAMBDA_FLOOR * scale)
            if stalls >= 3:
                break
        else:
            lam *= _GROW
            if lam > _LAMBDA_CEILING * scale:
                break
    return Refinement(q, p, cost ** 0.5, iterations)
