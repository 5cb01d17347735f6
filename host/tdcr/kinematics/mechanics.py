"""Tendon mechanics of a calibrated robot: the shape that actuator pulls give when tendons go slack and stretch, and the stretch a shape's tensions cause.

The kinematic model (chain.py) assumes every cable is taut and inextensible: a cable's length
fixes the shape. A real robot's released cables go slack and carry nothing, and loaded ones
stretch. Quasi-static energy model (no friction, no gravity), for bending vectors b_k = (u_k, v_k):

    segment k's backbone stores   EI_k / (2 s_k) |b_k|^2
    tendon i, a spring that only pulls, stores   c_i / 2 max(0, e_i - g_i(b))^2

where e_i is how far its actuator has pulled it past just taut at straight, and g_i(b) is the
shortening of its path that the shape causes (straight length minus path length, summed over
the segments it runs through; common.py's path lengths). The shape minimizes the total. For a
continuous backbone g is linear in b, the energy is a convex piecewise quadratic, and Newton's
method on its active set (which tendons are taut) reaches the minimum exactly in a few steps.

Positions alone identify only ratios, so EI of segment 0 is 1 and a tendon's spring is given by
its stretch ratio lambda = (EI_k / s_k) / (c_i d_i^2): the stretch per unit of bending
shortening when the tendon alone bends its own segment (lambda = 0: inextensible).

Inverse: for a shape b, tensions T >= 0 balance the backbone, EI_k b_k / s_k = sum over the
tendons through segment k of T_i dg_i/db_k. Taking, segment by segment from the tip, the two of
its own tendons whose cone holds the moment left to balance (the least tension: no pretension)
gives T, and a cable must then be pulled by its shortening plus its stretch T_i / c_i. Pulled
exactly so, the energy's minimum is b again (its optimality conditions hold with that T), so the
forward and inverse maps agree; cables pulled less than that go slack.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tdcr.kinematics.common import shape_factors_array
from tdcr.robot import Robot

# Inextensible tendons are springs this much stiffer than their segment (lambda floor): stiff
# enough that the stretch is ~1e-9 of the bend (nm), soft enough that Newton's 2N x 2N
# matrices stay well conditioned in double precision.
STRETCH_FLOOR = 1e-9
_NEWTON_STEPS = 40
_LINE_SEARCH = 30
_CONVERGED = 1e-12  # rad, Newton step size at which a shape counts as solved
# Energy changes this small (relative) are rounding: near the minimum a step may not lower the
# energy any more in floating point, and must still be taken.
_ROUNDING = 1e-12
_KINK_MOVE = 1e-7  # rad


@dataclass(frozen=True)
class TendonMechanics:
    """The arrays the energy model needs for one robot (segments N, tendons T)."""

    lengths: np.ndarray  # (N,) m, segment arc lengths s_k
    sections: tuple[int, ...]  # (N,) spacer sections per segment, 0 = continuous
    stiffness: np.ndarray  # (N,) bending stiffness EI_k relative to segment 0
    segment: np.ndarray  # (T,) int, the segment each tendon ends at
    radius: np.ndarray  # (T,) m
    angle: np.ndarray  # (T,) rad
    stretch: np.ndarray  # (T,) lambda of each tendon (its segment's)

    @classmethod
    def of(cls, robot: Robot) -> "TendonMechanics":
        calibration = robot.calibration
        count = len(robot.segments)
        stiffness = calibration.bending_stiffness if calibration else (1.0,) * count
        stretch = calibration.tendon_stretch if calibration else (0.0,) * count
        segment, radius, angle, tendon_stretch = [], [], [], []
        for k, seg in enumerate(robot.segments):
            for a in seg.tendon_angles:
                segment.append(k)
                radius.append(seg.tendon_radius)
                angle.append(a)
                tendon_stretch.append(stretch[k])
        return cls(
            lengths=np.array([seg.length for seg in robot.segments], dtype=float),
            sections=tuple(seg.sections for seg in robot.segments),
            stiffness=np.array(stiffness, dtype=float),
            segment=np.array(segment, dtype=int),
            radius=np.array(radius, dtype=float),
            angle=np.array(angle, dtype=float),
            stretch=np.array(tendon_stretch, dtype=float),
        )

    @property
    def segment_count(self) -> int:
        return len(self.lengths)

    @property
    def tendon_count(self) -> int:
        return len(self.segment)

    @property
    def bending(self) -> np.ndarray:
        """(N,) EI_k / s_k: the backbone's stiffness in the bending vector."""
        return self.stiffness / self.lengths

    @property
    def springs(self) -> np.ndarray:
        """(T,) c_i from the stretch ratios."""
        # The floor is added, not a max(): the stretch's effect then stays smooth through 0,
        # where a fit starts it.
        return self.bending[self.segment] / ((self.stretch + STRETCH_FLOOR) * self.radius ** 2)

    @property
    def runs_through(self) -> np.ndarray:
        """(T, N) 1 where tendon i runs through segment k (k <= its segment)."""
        return (np.arange(self.segment_count)[None, :] <= self.segment[:, None]).astype(float)


def shortening(mech: TendonMechanics, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """g (M, T) and dg/db for shapes b (M, N, 2): (T, 2N) when every backbone is continuous
    (g is then linear, g = b G^T, the same G for every shape), else (M, T, 2N).

    Path of tendon i through segment k: sigma_k (s_k - d_i w_ik), w_ik = b_k . (cos, sin) alpha_i,
    sigma_k = sinc(theta_k / 2 n) (1 for continuous backbones): common.tendon_path_length.
    """
    m = b.shape[0]
    if not any(mech.sections):
        linear = _linear_map(mech)
        return b.reshape(m, -1) @ linear.T, linear
    direction = np.stack([np.cos(mech.angle), np.sin(mech.angle)], axis=1)  # (T, 2)
    w = np.einsum("mkj,tj->mtk", b, direction)  # (M, T, N)
    sigma = np.ones((m, mech.segment_count))
    slope = np.zeros((m, mech.segment_count))  # sigma'(theta) / theta
    theta = np.hypot(b[:, :, 0], b[:, :, 1])
    for k, n in enumerate(mech.sections):
        if n:
            sigma[:, k], slope[:, k] = _section_factor_array(theta[:, k], n)
    inner = mech.lengths[None, None, :] - mech.radius[None, :, None] * w  # (M, T, N)
    through = mech.runs_through[None]
    g = ((mech.lengths[None, None, :] - sigma[:, None, :] * inner) * through).sum(axis=2)
    grad = (sigma[:, None, :, None] * mech.radius[None, :, None, None] * direction[None, :, None, :]
            - slope[:, None, :, None] * inner[..., None] * b[:, None, :, :])
    return g, (grad * through[..., None]).reshape(m, mech.tendon_count, -1)


def _linear_map(mech: TendonMechanics) -> np.ndarray:
    """G (T, 2N) of continuous backbones: dg_i/db_k = d_i (cos, sin) alpha_i where i runs through k."""
    direction = np.stack([np.cos(mech.angle), np.sin(mech.angle)], axis=1) * mech.radius[:, None]
    return (mech.runs_through[:, :, None] * direction[:, None, :]).reshape(mech.tendon_count, -1)


def _section_factor_array(theta: np.ndarray, sections: int) -> tuple[np.ndarray, np.ndarray]:
    """sigma = sinc(theta / 2n) and sigma'(theta) / theta (common.section_factor and its slope)."""
    two_n = 2 * sections
    x = theta / two_n
    sinc, _, cos = shape_factors_array(x)
    t = x * x
    small = x < 0.05
    safe = np.where(small, 1.0, t)
    series = -1.0 / 3.0 + t / 30.0 - t * t / 840.0 + t * t * t / 45360.0
    slope = np.where(small, series, (cos - sinc) / safe)
    return sinc, slope / (two_n * two_n)


def _per_shape(grad: np.ndarray, m: int) -> np.ndarray:
    return np.broadcast_to(grad, (m, *grad.shape)) if grad.ndim == 2 else grad


def energy(mech: TendonMechanics, b: np.ndarray, pulls: np.ndarray) -> np.ndarray:
    """Total stored energy (M,) of shapes b under effective pulls (M, T)."""
    g, _ = shortening(mech, b)
    load = np.maximum(pulls - g, 0.0)
    return 0.5 * (b ** 2).sum(axis=2) @ mech.bending + 0.5 * (load ** 2) @ mech.springs


def energy_gradient(mech: TendonMechanics, b: np.ndarray, pulls: np.ndarray,
                    taut: np.ndarray | None = None) -> np.ndarray:
    """dE/db flattened to (M, 2N): zero at the shape the pulls give.

    taut: a fixed (M, T) choice of which tendons pull (else those stretched now). Derivatives
    at a solution must keep its active set: with near-inextensible tendons a parameter step
    bigger than their nanometre stretch would otherwise flip slack ones taut at a 1e9 times
    stiffer spring."""
    g, grad = shortening(mech, b)
    load = pulls - g
    tension = mech.springs[None, :] * (np.maximum(load, 0.0) if taut is None else np.where(taut, load, 0.0))
    backbone = (mech.bending[None, :, None] * b).reshape(b.shape[0], -1)
    if grad.ndim == 2:
        return backbone - tension @ grad
    return backbone - np.einsum("mt,mta->ma", tension, grad)


def _hessian(mech: TendonMechanics, b: np.ndarray, pulls: np.ndarray) -> np.ndarray:
    """Gauss-Newton Hessian (M, 2N, 2N): exact for continuous backbones."""
    g, grad = shortening(mech, b)
    taut = (pulls - g > 0.0) * mech.springs[None, :]
    if grad.ndim == 2:
        h = np.einsum("mt,ta,tb->mab", taut, grad, grad, optimize=True)
    else:
        h = np.einsum("mt,mta,mtb->mab", taut, grad, grad, optimize=True)
    h += np.diag(np.repeat(mech.bending, 2))[None]
    return h


def solve_shapes(mech: TendonMechanics, pulls: np.ndarray, start: np.ndarray | None = None
                 ) -> tuple[np.ndarray, np.ndarray]:
    """The shapes b (M, N, 2) that effective pulls (M, T) give, and the energy's Hessian there.

    pulls are past just taut at straight (actuator pull less the tendon's offset), m. Newton
    steps on the active set; along each step the energy is minimized exactly for continuous
    backbones (it is a convex piecewise quadratic in the step length, kinked where a tendon
    goes slack or taut), else by backtracking. Near-inextensible tendons make the energy's
    curvature jump by ~1e9 at those kinks: a plain Newton step would overshoot them by far.
    """
    pulls = np.atleast_2d(np.asarray(pulls, dtype=float))
    m, n = pulls.shape[0], mech.segment_count
    b = np.zeros((m, n, 2)) if start is None else np.array(start, dtype=float).reshape(m, n, 2)
    linear = not any(mech.sections)
    current = energy(mech, b, pulls)
    todo = np.ones(m, dtype=bool)
    for _ in range(_NEWTON_STEPS):
        idx = np.flatnonzero(todo)
        if not len(idx):
            break
        bi, pi = b[idx], pulls[idx]
        h = _hessian(mech, bi, pi)
        step = -np.linalg.solve(h, energy_gradient(mech, bi, pi)[..., None])[..., 0].reshape(bi.shape)
        if linear:
            scale = _exact_step(mech, bi, pi, step)
            trial = bi + scale[:, None, None] * step
            trial_energy = energy(mech, trial, pi)
        else:
            scale = np.ones(len(idx))
            trial = bi + step
            trial_energy = energy(mech, trial, pi)
            allowed = current[idx] + _ROUNDING * np.abs(current[idx])
            worse = trial_energy > allowed
            for _ in range(_LINE_SEARCH):
                if not worse.any():
                    break
                scale[worse] *= 0.5
                trial[worse] = bi[worse] + scale[worse, None, None] * step[worse]
                trial_energy[worse] = energy(mech, trial[worse], pi[worse])
                worse = trial_energy > allowed
        gain = current[idx] - trial_energy
        b[idx] = trial
        current[idx] = trial_energy
        # Continuous: judged on the move, the exact minimum along the step; at the minimum a
        # tendon with no tension sits on its kink, where Newton keeps flipping it by ~1e-8 rad
        # for no energy: that is converged too (a 1e-7 rad move is nanometres at the tip).
        # Otherwise on the full Newton step: a backtracking that had to shorten it says
        # nothing about the minimum.
        moved = np.abs(scale[:, None, None] * step if linear else step).reshape(len(idx), -1).max(axis=1)
        stalled = (moved < _KINK_MOVE) & (gain <= _ROUNDING * np.abs(current[idx])) if linear else False
        todo[idx] = (moved > _CONVERGED) & ~stalled
    return b, _hessian(mech, b, pulls)


def _exact_step(mech: TendonMechanics, b: np.ndarray, pulls: np.ndarray, step: np.ndarray) -> np.ndarray:
    """The step length t in (0, 1] minimizing the energy along b + t step (continuous backbones).

    phi'(t) = A t + B - sum_i c_i a_i max(0, eps_i - t a_i), with a_i = dg_i . step and
    eps_i = pulls_i - g_i(b), is piecewise linear and nondecreasing: its root lies between two
    consecutive kinks t = eps_i / a_i, where it is linear.
    """
    m = b.shape[0]
    g, grad = shortening(mech, b)
    flat_b, flat_s = b.reshape(m, -1), step.reshape(m, -1)
    bending = np.repeat(mech.bending, 2)
    slope_a = (bending * flat_s * flat_s).sum(axis=1)
    slope_b = (bending * flat_b * flat_s).sum(axis=1)
    a = flat_s @ grad.T  # (M, T)
    eps = pulls - g
    springs = mech.springs[None, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        kinks = np.where(np.abs(a) > 0, eps / a, np.inf)
    kinks = np.where((kinks > 0) & (kinks < 1), kinks, 1.0)
    points = np.sort(np.concatenate([kinks, np.ones((m, 1))], axis=1), axis=1)  # (M, T + 1)

    def derivative(t):  # t (M, K) -> phi'(t) (M, K)
        load = np.maximum(eps[:, None, :] - t[:, :, None] * a[:, None, :], 0.0)
        return slope_a[:, None] * t + slope_b[:, None] - (springs[:, None, :] * a[:, None, :] * load).sum(axis=2)

    at_points = derivative(points)
    at_zero = derivative(np.zeros((m, 1)))[:, 0]
    rising = at_points >= 0.0
    first = np.where(rising.any(axis=1), rising.argmax(axis=1), points.shape[1] - 1)
    rows = np.arange(m)
    t_hi, d_hi = points[rows, first], at_points[rows, first]
    t_lo = np.where(first > 0, points[rows, np.maximum(first - 1, 0)], 0.0)
    d_lo = np.where(first > 0, at_points[rows, np.maximum(first - 1, 0)], at_zero)
    span = d_hi - d_lo
    with np.errstate(divide="ignore", invalid="ignore"):
        root = np.where(span > 0, t_lo - d_lo * (t_hi - t_lo) / span, t_hi)
    t = np.where(rising.any(axis=1), np.clip(root, t_lo, t_hi), 1.0)
    # A direction that does not descend (rounding at the minimum) is taken whole: it is tiny.
    return np.where(at_zero < 0.0, t, 1.0)


def tensions(mech: TendonMechanics, b: np.ndarray) -> np.ndarray:
    """The least tensions T (M, T) >= 0 holding shapes b (M, N, 2): no pretension; per segment,
    from the tip, the two own tendons whose cone contains the moment left to balance."""
    m = b.shape[0]
    _, flat = shortening(mech, b)
    grad = _per_shape(flat, m).reshape(m, mech.tendon_count, mech.segment_count, 2)
    tension = np.zeros((m, mech.tendon_count))
    for k in range(mech.segment_count - 1, -1, -1):
        moment = mech.bending[k] * b[:, k, :]
        distal = mech.segment > k
        if distal.any():
            moment = moment - np.einsum("mt,mtj->mj", tension[:, distal], grad[:, distal, k, :])
        own = np.flatnonzero(mech.segment == k)
        # Neighbours around the backbone: the cones between them cover every direction (the
        # robot file guarantees no gap of 180 deg or more).
        own = own[np.argsort(np.mod(mech.angle[own], 2 * math.pi))]
        best = np.full(m, -np.inf)
        chosen = np.zeros((m, 2))
        pair_of = np.zeros((m, 2), dtype=int)
        for a, c in zip(own, np.roll(own, -1)):
            va, vc = grad[:, a, k, :], grad[:, c, k, :]
            det = va[:, 0] * vc[:, 1] - va[:, 1] * vc[:, 0]
            safe = np.where(np.abs(det) > 1e-300, det, 1.0)
            ta = (moment[:, 0] * vc[:, 1] - moment[:, 1] * vc[:, 0]) / safe
            tc = (va[:, 0] * moment[:, 1] - va[:, 1] * moment[:, 0]) / safe
            score = np.minimum(ta, tc)  # >= 0 inside the cone
            better = score > best
            best = np.where(better, score, best)
            chosen[better] = np.stack([ta, tc], axis=1)[better]
            pair_of[better] = (a, c)
        chosen = np.maximum(chosen, 0.0)  # rounding at a cone's edge
        rows = np.arange(m)
        tension[rows, pair_of[:, 0]] += chosen[:, 0]
        tension[rows, pair_of[:, 1]] += chosen[:, 1]
    return tension


def stretches(mech: TendonMechanics, b: np.ndarray) -> np.ndarray:
    """How far each cable stretches (M, T), m, under the least tensions holding shapes b."""
    return tensions(mech, b) / mech.springs[None, :]


class ShapeStretch:
    """stretches() for one shape in plain floats: the IK asks for cable lengths thousands of times
    per solve, where numpy's per-call overhead on 3-vectors would dominate (same math, tested
    against stretches())."""

    def __init__(self, mech: TendonMechanics):
        self.mech = mech
        n = mech.segment_count
        self.bending = [float(k) for k in mech.bending]
        self.sections = mech.sections
        self.lengths = [float(s) for s in mech.lengths]
        self.tendons = [(int(mech.segment[i]), float(mech.radius[i]), math.cos(mech.angle[i]),
                         math.sin(mech.angle[i])) for i in range(mech.tendon_count)]
        # Stretch per unit tension, 1 / c_i: the springs the forward solve uses (floor included,
        # so the two maps are exact inverses).
        self.compliance = [float(1.0 / c) for c in mech.springs]
        self.pairs = []  # per segment: neighbouring own tendons around the backbone
        for k in range(n):
            own = [i for i in range(mech.tendon_count) if mech.segment[i] == k]
            own.sort(key=lambda i: float(np.mod(mech.angle[i], 2 * math.pi)))
            self.pairs.append(list(zip(own, own[1:] + own[:1])))

    def _gradient(self, i: int, k: int, u: float, v: float, sigma: float, slope: float) -> tuple[float, float]:
        """dg_i/db_k (see shortening)."""
        _, d, c, s = self.tendons[i]
        if self.sections[k] == 0:
            return d * c, d * s
        inner = self.lengths[k] - d * (u * c + v * s)
        return sigma * d * c - slope * inner * u, sigma * d * s - slope * inner * v

    def __call__(self, q) -> list[float]:
        """Stretch of every cable (m) for flat joints q = [u1, v1, s1, ...]."""
        from tdcr.kinematics.common import section_factor, section_factor_slope
        n = len(self.bending)
        shape = []
        for k in range(n):
            u, v = float(q[3 * k]), float(q[3 * k + 1])
            theta = math.hypot(u, v)
            shape.append((u, v, section_factor(theta, self.sections[k]),
                          section_factor_slope(theta, self.sections[k])))
        tension = [0.0] * len(self.tendons)
        for k in range(n - 1, -1, -1):
            u, v, sigma, slope = shape[k]
            mx, my = self.bending[k] * u, self.bending[k] * v
            for i, (last, *_rest) in enumerate(self.tendons):
                if last > k and tension[i]:
                    gx, gy = self._gradient(i, k, u, v, sigma, slope)
                    mx -= tension[i] * gx
                    my -= tension[i] * gy
            best, chosen = -math.inf, None
            for a, c in self.pairs[k]:
                ax, ay = self._gradient(a, k, u, v, sigma, slope)
                cx, cy = self._gradient(c, k, u, v, sigma, slope)
                det = ax * cy - ay * cx
                if abs(det) < 1e-300:
                    continue
                ta = (mx * cy - my * cx) / det
                tc = (ax * my - ay * mx) / det
                if min(ta, tc) > best:
                    best, chosen = min(ta, tc), (a, c, ta, tc)
            if chosen is not None:
                a, c, ta, tc = chosen
                tension[a] += max(ta, 0.0)
                tension[c] += max(tc, 0.0)
        return [t * comp for t, comp in zip(tension, self.compliance)]
