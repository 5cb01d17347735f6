"""Dense linear algebra for the IK steps' tiny systems (a few to a dozen unknowns), in plain floats.

At these sizes a numpy call costs more than the arithmetic, and the solvers take thousands of
steps per second; everything here is lists of floats and explicit loops.
"""

from __future__ import annotations

from operator import mul
from typing import Sequence


def normal_equations(rows: Sequence[Sequence[float]], residual: Sequence[float], n: int):
    """(J^T J, J^T e) for J given by its rows; J^T J as a full list of lists."""
    columns = list(zip(*rows)) if rows else [()] * n
    h = [[0.0] * n for _ in range(n)]
    for i, ci in enumerate(columns):
        hi = h[i]
        for j in range(i, n):
            hi[j] = h[j][i] = sum(map(mul, ci, columns[j]))
    return h, [sum(map(mul, ci, residual)) for ci in columns]


def cholesky(a: Sequence[Sequence[float]], shift: float = 0.0) -> list[list[float]] | None:
    """Lower factor L of a + shift I = L L^T (rows of L, each as long as its index + 1); None
    unless positive definite."""
    n = len(a)
    low: list[list[float]] = []
    for i in range(n):
        li: list[float] = []
        ai = a[i]
        for j in range(i):
            lj = low[j]
            li.append((ai[j] - sum(map(mul, li, lj))) / lj[j])
        total = ai[i] + shift - sum(map(mul, li, li))
        if total <= 0.0:
            return None
        li.append(total ** 0.5)
        low.append(li)
    return low


def cholesky_solve(low: Sequence[Sequence[float]], b: Sequence[float]) -> list[float]:
    """x with L L^T x = b."""
    n = len(b)
    y: list[float] = []
    for i in range(n):
        li = low[i]
        y.append((b[i] - sum(map(mul, li, y))) / li[i])
    x = [0.0] * n
    for i in range(n - 1, -1, -1):
        total = y[i]
        for k in range(i + 1, n):
            total -= low[k][i] * x[k]
        x[i] = total / low[i][i]
    return x


def solve(matrix: Sequence[Sequence[float]], rhs: Sequence[float]) -> list[float] | None:
    """Gaussian elimination with partial pivoting; None if (numerically) singular."""
    n = len(rhs)
    a = [list(row) + [b] for row, b in zip(matrix, rhs)]
    size = max((abs(x) for row in matrix for x in row), default=0.0)
    if size == 0.0:
        return None
    for col in range(n):
        pivot = max(range(col, n), key=lambda r: abs(a[r][col]))
        if abs(a[pivot][col]) <= 1e-13 * size:
            return None
        a[col], a[pivot] = a[pivot], a[col]
        inv = 1.0 / a[col][col]
        row_c = a[col]
        for r in range(col + 1, n):
            f = a[r][col] * inv
            if f:
                row_r = a[r]
                for c in range(col, n + 1):
                    row_r[c] -= f * row_c[c]
    x = [0.0] * n
    for r in range(n - 1, -1, -1):
        x[r] = (a[r][n] - sum(a[r][c] * x[c] for c in range(r + 1, n))) / a[r][r]
    return x


def constrained_minimum(low, b: Sequence[float], rows: Sequence[Sequence[float]],
                        rhs: Sequence[float]) -> tuple[list[float], list[float]] | None:
    """Minimizer x of 1/2 x^T H x - b^T x subject to rows x = rhs, with H = L L^T, and the
    multipliers mu of the rows (range space: x = H^-1 (b - C^T mu),
    (C H^-1 C^T) mu = C H^-1 b - rhs). None if the rows are dependent."""
    free = cholesky_solve(low, b)
    if not rows:
        return free, []
    columns = [cholesky_solve(low, row) for row in rows]  # H^-1 C^T, one column per row
    k = len(rows)
    schur = [[sum(a * c for a, c in zip(rows[i], columns[j])) for j in range(k)] for i in range(k)]
    gap = [sum(a * x for a, x in zip(rows[i], free)) - rhs[i] for i in range(k)]
    mu = solve(schur, gap)
    if mu is None:
        return None
    return [x - sum(columns[j][i] * mu[j] for j in range(k)) for i, x in enumerate(free)], mu
