"""Single-segment constant-curvature maps: arc <-> bending vector <-> tendon lengths, transform.

Conventions (design.md section 2): the segment's base frame has z along the backbone; phi is the
bending-plane angle about z from x; theta = kappa * s. Joints are the bending vector
(u, v) = theta (cos phi, sin phi) and the arc length s. Everything here is written in (u, v) so
it stays smooth through the straight pose, where phi is undefined.

Tendon path length for a tendon at radius d and angle alpha (w = u cos alpha + v sin alpha):
    continuous backbone:  l = s - d w
    n spacer sections:    l = sigma (s - d w),  sigma = sinc(theta / 2n)
The second form is the design's 2 n sin(kappa s / 2n) (1/kappa - d cos(alpha - phi)) rewritten;
it tends to the first as n grows and has no 1/kappa to blow up at straight.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import NamedTuple, Sequence

import numpy as np

# Below this bend angle the closed forms of the shape factors lose digits to cancellation
# ((sinc - 2 g) / theta^2 is O(1) built from O(1) terms that cancel); a 4-term series is then
# exact to rounding (next term ~ theta^8 / 10^6 < 1e-16).
_SERIES_BELOW = 0.05


class Bend(NamedTuple):
    """Joint coordinates of one segment: bending vector (u, v) in rad and arc length s in m."""

    u: float
    v: float
    s: float


@dataclass(frozen=True)
class Arc:
    """Arc parameters of one segment: length s (m), curvature kappa (1/m), plane angle phi (rad)."""

    s: float
    kappa: float
    phi: float


def arc_to_bend(arc: Arc) -> Bend:
    theta = arc.kappa * arc.s
    return Bend(theta * math.cos(arc.phi), theta * math.sin(arc.phi), arc.s)


def bend_to_arc(bend: Bend) -> Arc:
    """phi = atan2(v, u) in (-pi, pi]; 0 at straight, where it is meaningless."""
    theta = math.hypot(bend.u, bend.v)
    return Arc(bend.s, theta / bend.s, math.atan2(bend.v, bend.u) if theta > 0.0 else 0.0)


# --- shape factors --------------------------------------------------------------------------
# With theta = |(u, v)|, the segment's rotation and tip position are polynomials in u, v times
#   sinc(theta) = sin(theta) / theta,   gfac(theta) = (1 - cos theta) / theta^2,   cos(theta).
# Their derivatives along u are f'(theta) u / theta, so the Jacobian needs the "slopes"
#   sinc'(theta) / theta  and  gfac'(theta) / theta, both smooth and even in theta.


def shape_factors(theta: float) -> tuple[float, float, float]:
    """(sinc, gfac, cos) of the bend angle, accurate to rounding for every theta >= 0."""
    if theta < _SERIES_BELOW:
        t = theta * theta
        sinc = 1.0 - t / 6.0 * (1.0 - t / 20.0 * (1.0 - t / 42.0 * (1.0 - t / 72.0)))
        gfac = 0.5 - t / 24.0 * (1.0 - t / 30.0 * (1.0 - t / 56.0 * (1.0 - t / 90.0)))
        return sinc, gfac, math.cos(theta)
    half_sinc = math.sin(0.5 * theta) / (0.5 * theta)
    # (1 - cos)/theta^2 = sinc(theta/2)^2 / 2: no cancellation, unlike the textbook form.
    return math.sin(theta) / theta, 0.5 * half_sinc * half_sinc, math.cos(theta)


def shape_slopes(theta: float) -> tuple[float, float]:
    """(sinc'(theta)/theta, gfac'(theta)/theta), accurate to ~1e-12 relative for every theta >= 0."""
    t = theta * theta
    if theta < _SERIES_BELOW:
        sinc_slope = -1.0 / 3.0 + t / 30.0 - t * t / 840.0 + t * t * t / 45360.0
        gfac_slope = -1.0 / 12.0 + t / 180.0 - t * t / 6720.0 + t * t * t / 453600.0
        return sinc_slope, gfac_slope
    sinc, gfac, cos = shape_factors(theta)
    return (cos - sinc) / t, (sinc - 2.0 * gfac) / t


def rotation_slope(theta: float) -> float:
    """h = (1 - sinc(theta)) / theta^2, the third factor of SO(3)'s left Jacobian (angular
    velocity of a segment's tip frame per change of its bending vector); accurate to ~1e-13."""
    if theta < _SERIES_BELOW:
        t = theta * theta
        return 1.0 / 6.0 - t / 120.0 * (1.0 - t / 42.0 * (1.0 - t / 72.0))
    return (1.0 - math.sin(theta) / theta) / (theta * theta)


def shape_factors_array(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """shape_factors for an array of bend angles (vectorized; same formulas and switch point)."""
    theta = np.asarray(theta, dtype=float)
    t = theta * theta
    small = theta < _SERIES_BELOW
    safe = np.where(small, 1.0, theta)  # keeps the closed form away from 0/0 where unused
    half_sinc = np.sin(0.5 * safe) / (0.5 * safe)
    sinc = np.where(
        small,
        1.0 - t / 6.0 * (1.0 - t / 20.0 * (1.0 - t / 42.0 * (1.0 - t / 72.0))),
        np.sin(safe) / safe,
    )
    gfac = np.where(
        small,
        0.5 - t / 24.0 * (1.0 - t / 30.0 * (1.0 - t / 56.0 * (1.0 - t / 90.0))),
        0.5 * half_sinc * half_sinc,
    )
    return sinc, gfac, np.cos(theta)


def sinc(x: float) -> float:
    return shape_factors(abs(x))[0]


# --- transform ------------------------------------------------------------------------------


def segment_transform(bend: Bend) -> tuple[tuple[tuple[float, ...], ...], tuple[float, float, float]]:
    """Rotation R (rows) and tip position p of one segment in its base frame.

    T = Rz(phi) [Ry(theta), p_plane] Rz(-phi) written in (u, v): with sinc, gfac, cos of theta,
        R = [[1 - g u^2, -g u v, sinc u], [-g u v, 1 - g v^2, sinc v], [-sinc u, -sinc v, cos]]
        p = s (g u, g v, sinc)
    which is the design's (1 - cos)/kappa = s sin(theta/2) sinc(theta/2) form, exact at 0.
    """
    u, v, s = bend
    sinc_t, g, c = shape_factors(math.hypot(u, v))
    rotation = (
        (1.0 - g * u * u, -g * u * v, sinc_t * u),
        (-g * u * v, 1.0 - g * v * v, sinc_t * v),
        (-sinc_t * u, -sinc_t * v, c),
    )
    return rotation, (s * g * u, s * g * v, s * sinc_t)


def segment_matrix(bend: Bend) -> np.ndarray:
    """The 4x4 homogeneous transform of one segment."""
    rotation, position = segment_transform(bend)
    matrix = np.eye(4)
    matrix[:3, :3] = rotation
    matrix[:3, 3] = position
    return matrix


# --- tendons --------------------------------------------------------------------------------


def section_factor(theta: float, sections: int) -> float:
    """sigma = sinc(theta / 2n): the n-section tendon length over the continuous one (1 if n = 0)."""
    if sections == 0:
        return 1.0
    return shape_factors(theta / (2 * sections))[0]


def section_factor_slope(theta: float, sections: int) -> float:
    """sigma'(theta) / theta, for derivatives of tendon lengths along u and v."""
    if sections == 0:
        return 0.0
    two_n = 2 * sections
    return shape_slopes(theta / two_n)[0] / (two_n * two_n)


def tendon_path_length(bend: Bend, sections: int, radius: float, angle: float) -> float:
    """Length of a tendon at (radius, angle) through one segment with `sections` spacers."""
    u, v, s = bend
    w = u * math.cos(angle) + v * math.sin(angle)
    return section_factor(math.hypot(u, v), sections) * (s - radius * w)


def cables_from_arc(arc: Arc, sections: int, radius: float, angles: Sequence[float]) -> list[float]:
    """Tendon lengths of one segment for an arc (continuous if sections == 0, else n-section)."""
    bend = arc_to_bend(arc)
    return [tendon_path_length(bend, sections, radius, a) for a in angles]


@functools.lru_cache(maxsize=64)
def _tendon_fit(radius: float, angles: tuple[float, ...]) -> "_TendonFit":
    return _TendonFit(radius, angles)


class _TendonFit:
    """Least-squares inverse of l_i = a - d (U cos alpha_i + V sin alpha_i) for one tendon set.

    For evenly spaced angles this is exactly the design's sums
    U = -(2/(N d)) sum l_i cos alpha_i, V = -(2/(N d)) sum l_i sin alpha_i, a = mean(l); for any
    other layout it is the same linear map, fitted.
    """

    def __init__(self, radius: float, angles: Sequence[float]):
        design = np.column_stack(
            [np.ones(len(angles)), -radius * np.cos(angles), -radius * np.sin(angles)]
        )
        self.pseudo_inverse = np.linalg.pinv(design)

    def __call__(self, lengths: Sequence[float]) -> tuple[float, float, float]:
        a, big_u, big_v = self.pseudo_inverse @ np.asarray(lengths, dtype=float)
        return float(a), float(big_u), float(big_v)


def bend_from_cables(
    lengths: Sequence[float], sections: int, radius: float, angles: Sequence[float]
) -> Bend:
    """Invert tendon lengths of one segment to its bend; s comes from the lengths (exact form).

    Continuous: (U, V) is (u, v) and a is s. n sections: (U, V) = 2n sin(theta/2n)(cos, sin) phi,
    so theta = 2n asin(|U, V| / 2n), and a = s sinc(theta/2n). Raises ValueError when no arc of
    this model has these lengths (|U, V| > 2n, or a non-positive length).
    """
    if len(lengths) != len(angles):
        raise ValueError(f"expected {len(angles)} tendon lengths, got {len(lengths)}")
    a, big_u, big_v = _tendon_fit(float(radius), tuple(angles))(lengths)
    chord = math.hypot(big_u, big_v)
    if sections == 0:
        theta, sigma = chord, 1.0
    else:
        two_n = 2 * sections
        if chord > two_n:
            raise ValueError("tendon lengths differ more than any n-section arc allows")
        theta = two_n * math.asin(chord / two_n)
        sigma = section_factor(theta, sections)
    if a <= 0.0:
        raise ValueError("tendon lengths give a non-positive arc length")
    # (u, v) = (U, V) * theta / chord = (U, V) / sigma: no division by a vanishing chord.
    return Bend(big_u / sigma, big_v / sigma, a / sigma)


def arc_from_cables(
    lengths: Sequence[float], sections: int, radius: float, angles: Sequence[float]
) -> Arc:
    """Arc parameters (s, kappa, phi) from one segment's tendon lengths; see bend_from_cables."""
    return bend_to_arc(bend_from_cables(lengths, sections, radius, angles))
