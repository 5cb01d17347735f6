"""Single-segment maps: shape factors, transform, arc <-> tendon lengths (continuous, n-section)."""

from __future__ import annotations

import math
from decimal import Decimal, getcontext

import numpy as np
import pytest
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st

from tdcr.kinematics.common import (
    Arc,
    Bend,
    arc_from_cables,
    arc_to_bend,
    bend_from_cables,
    bend_to_arc,
    cables_from_arc,
    segment_matrix,
    shape_factors,
    shape_factors_array,
    shape_slopes,
)

DEFAULT_ANGLES = [math.radians(a) for a in (90, 210, 330)]
D = 0.035
S = 0.22

getcontext().prec = 60


def _dec_sin_cos(x: float) -> tuple[Decimal, Decimal]:
    """sin and cos to ~50 digits by Taylor series (|x| < 10 converges quickly at 60 digits)."""
    x = Decimal(x)
    sin = cos = Decimal(0)
    term = Decimal(1)
    for k in range(120):
        if k % 2 == 0:
            cos += term if k % 4 == 0 else -term
        else:
            sin += term if k % 4 == 1 else -term
        term = term * x / (k + 1)
    return sin, cos


def _reference_factors(theta: float) -> tuple[float, float, float, float]:
    """(sinc, gfac, sinc slope, gfac slope) in 60-digit arithmetic."""
    t = Decimal(theta)
    sin, cos = _dec_sin_cos(theta)
    sinc = sin / t
    gfac = (1 - cos) / (t * t)
    sinc_slope = (cos - sinc) / (t * t)
    gfac_slope = (sinc - 2 * gfac) / (t * t)
    return float(sinc), float(gfac), float(sinc_slope), float(gfac_slope)


@pytest.mark.parametrize("theta", [1e-9, 1e-6, 1e-4, 1e-2, 0.049999, 0.05, 0.050001, 0.3, 1.0, 1.5707963, 3.0])
def test_shape_factors_match_high_precision(theta):
    sinc, gfac, _ = shape_factors(theta)
    sinc_slope, gfac_slope = shape_slopes(theta)
    ref = _reference_factors(theta)
    assert sinc == pytest.approx(ref[0], rel=1e-15)
    assert gfac == pytest.approx(ref[1], rel=1e-15)
    assert sinc_slope == pytest.approx(ref[2], rel=1e-11)
    assert gfac_slope == pytest.approx(ref[3], rel=1e-11)


def test_shape_factors_at_zero_are_the_limits():
    assert shape_factors(0.0) == (1.0, 0.5, 1.0)
    assert shape_slopes(0.0) == pytest.approx((-1 / 3, -1 / 12), rel=1e-15)


def test_array_factors_equal_scalar_factors():
    thetas = np.concatenate([[0.0, 1e-12, 0.05, 0.0499999], np.linspace(0, 3, 301)])
    sinc, gfac, cos = shape_factors_array(thetas)
    for i, theta in enumerate(thetas):
        assert (sinc[i], gfac[i], cos[i]) == pytest.approx(shape_factors(theta), rel=1e-15)


def test_naive_tip_formula_loses_digits_but_ours_does_not():
    # design.md: the naive (1 - cos theta) / kappa loses ~7 digits at kappa = 1e-4.
    kappa = 1e-4
    ref = float((1 - _dec_sin_cos(kappa * S)[1]) / Decimal(kappa))
    ours = segment_matrix(arc_to_bend(Arc(S, kappa, 0.0)))[0, 3]
    naive = (1 - math.cos(kappa * S)) / kappa
    assert ours == pytest.approx(ref, rel=1e-15)
    assert abs(naive - ref) / ref > 1e-10  # the reason for the sinc forms


def _textbook_transform(s: float, kappa: float, phi: float) -> np.ndarray:
    """Rz(phi) [Ry(theta), p] Rz(-phi) multiplied out (the seed's Eq. 1), for kappa not tiny."""

    def rz(a):
        c, s_ = math.cos(a), math.sin(a)
        m = np.eye(4)
        m[:2, :2] = [[c, -s_], [s_, c]]
        return m

    theta = kappa * s
    inplane = np.eye(4)
    inplane[:3, :3] = [[math.cos(theta), 0, math.sin(theta)], [0, 1, 0], [-math.sin(theta), 0, math.cos(theta)]]
    inplane[:3, 3] = [(1 - math.cos(theta)) / kappa, 0, math.sin(theta) / kappa]
    return rz(phi) @ inplane @ rz(-phi)


@settings(max_examples=1500, deadline=None)
@given(
    s=st.floats(0.05, 0.5),
    kappa=st.floats(0.5, 12.0),
    phi=st.floats(-math.pi, math.pi),
)
def test_transform_equals_textbook_product(s, kappa, phi):
    ours = segment_matrix(arc_to_bend(Arc(s, kappa, phi)))
    np.testing.assert_allclose(ours, _textbook_transform(s, kappa, phi), atol=1e-13)
    rotation = ours[:3, :3]
    np.testing.assert_allclose(rotation @ rotation.T, np.eye(3), atol=1e-14)
    assert np.linalg.det(rotation) == pytest.approx(1.0, abs=1e-14)


def test_tip_moves_toward_phi_and_straight_is_exact():
    straight = segment_matrix(Bend(0.0, 0.0, S))
    np.testing.assert_array_equal(straight, [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, S], [0, 0, 0, 1]])
    for phi in (0.0, 1.0, -2.5, math.pi):
        tip = segment_matrix(arc_to_bend(Arc(S, 3.0, phi)))[:3, 3]
        assert math.atan2(tip[1], tip[0]) == pytest.approx(math.atan2(math.sin(phi), math.cos(phi)), abs=1e-12)


def test_seed_equation_7_is_the_continuous_model():
    # l1 = s(1 - kappa d sin phi), l2 = s(1 + kappa d sin(pi/3 + phi)), l3 = s(1 - kappa d cos(pi/6 + phi))
    for kappa, phi in [(0.0, 0.0), (3.0, 0.4), (7.1, -2.9), (5.0, math.pi / 2)]:
        lengths = cables_from_arc(Arc(S, kappa, phi), 0, D, DEFAULT_ANGLES)
        expected = [
            S * (1 - kappa * D * math.sin(phi)),
            S * (1 + kappa * D * math.sin(math.pi / 3 + phi)),
            S * (1 - kappa * D * math.cos(math.pi / 6 + phi)),
        ]
        assert lengths == pytest.approx(expected, abs=1e-15)


def test_n_section_formula_matches_design_text():
    # l_i = 2 n sin(kappa s / 2n) (1/kappa - d cos(theta_i - phi)) where kappa is not tiny.
    for n, kappa, phi in [(7, 7.142857, 0.0), (1, 2.0, 1.0), (14, 0.3, -3.0)]:
        lengths = cables_from_arc(Arc(S, kappa, phi), n, D, DEFAULT_ANGLES)
        expected = [
            2 * n * math.sin(kappa * S / (2 * n)) * (1 / kappa - D * math.cos(a - phi)) for a in DEFAULT_ANGLES
        ]
        assert lengths == pytest.approx(expected, rel=1e-13)


def test_n_section_tends_to_continuous():
    arc = Arc(S, 1 / 0.14, 0.7)
    continuous = np.array(cables_from_arc(arc, 0, D, DEFAULT_ANGLES))
    gaps = [np.abs(np.array(cables_from_arc(arc, n, D, DEFAULT_ANGLES)) - continuous).max() for n in (1, 2, 4, 8, 16, 1000)]
    assert all(b < a for a, b in zip(gaps, gaps[1:]))
    assert gaps[2] / gaps[3] == pytest.approx(4.0, rel=0.02)  # the gap shrinks as 1/n^2
    assert gaps[-1] < 1e-7


def test_design_sums_equal_the_fit_for_evenly_spaced_tendons():
    bend = arc_to_bend(Arc(S, 4.0, 2.2))
    lengths = cables_from_arc(Arc(S, 4.0, 2.2), 0, D, DEFAULT_ANGLES)
    u = -2 / (3 * D) * sum(l * math.cos(a) for l, a in zip(lengths, DEFAULT_ANGLES))
    v = -2 / (3 * D) * sum(l * math.sin(a) for l, a in zip(lengths, DEFAULT_ANGLES))
    fitted = bend_from_cables(lengths, 0, D, DEFAULT_ANGLES)
    assert (fitted.u, fitted.v, fitted.s) == pytest.approx((u, v, sum(lengths) / 3), abs=1e-14)
    assert (u, v) == pytest.approx((bend.u, bend.v), abs=1e-13)


def test_equal_l2_l3_gives_phi_where_the_seeds_atan_divides_by_zero():
    # l2 = l3 happens for phi = +-pi/2; the seed's Eq. 4 divides by l2 - l3 there.
    for phi in (math.pi / 2, -math.pi / 2):
        lengths = cables_from_arc(Arc(S, 5.0, phi), 7, D, DEFAULT_ANGLES)
        assert lengths[1] == pytest.approx(lengths[2], abs=1e-15)
        arc = arc_from_cables(lengths, 7, D, DEFAULT_ANGLES)
        assert arc.phi == pytest.approx(phi, abs=1e-12)
        assert arc.kappa == pytest.approx(5.0, rel=1e-12)


def test_phi_quadrant_is_right_where_plain_atan_is_not():
    phi = 2.5  # second quadrant
    lengths = cables_from_arc(Arc(S, 3.0, phi), 0, D, DEFAULT_ANGLES)
    l1, l2, l3 = lengths
    seed_eq4 = math.atan(math.sqrt(3) / 3 * (l3 + l2 - 2 * l1) / (l2 - l3))
    assert abs(seed_eq4 - phi) > 1.0  # their Eq. 4 lands in the wrong quadrant
    assert arc_from_cables(lengths, 0, D, DEFAULT_ANGLES).phi == pytest.approx(phi, abs=1e-12)


def _same_arc(a: Arc, b: Arc, kappa_tol: float) -> None:
    assert a.s == pytest.approx(b.s, rel=1e-12)
    assert a.kappa == pytest.approx(b.kappa, abs=kappa_tol)
    if b.kappa * b.s > 1e-6:  # phi is meaningless at straight
        assert math.cos(a.phi - b.phi) == pytest.approx(1.0, abs=1e-9)
    # Compare through (u, v): exact even where phi is not meaningful.
    ua, ub = arc_to_bend(a), arc_to_bend(b)
    assert (ua.u, ua.v) == pytest.approx((ub.u, ub.v), abs=1e-11)


@settings(max_examples=3000, deadline=None)
@given(
    s=st.floats(0.05, 0.5),
    kappa=st.one_of(st.just(0.0), st.just(1e-9), st.floats(0.0, 1e-6), st.floats(0.0, 1 / 0.14)),
    phi=st.one_of(
        st.floats(-math.pi, math.pi),
        st.sampled_from([math.pi, -math.pi, math.nextafter(math.pi, 0), math.nextafter(-math.pi, 0)]),
    ),
    sections=st.sampled_from([0, 1, 3, 7, 14]),
    radius=st.floats(0.001, 0.1),
    offset=st.floats(-math.pi, math.pi),
)
@example(s=0.22, kappa=0.0, phi=0.0, sections=7, radius=0.035, offset=0.0)
@example(s=0.22, kappa=1e-9, phi=math.pi, sections=7, radius=0.035, offset=0.0)
@example(s=0.22, kappa=1 / 0.14, phi=-math.pi / 2, sections=7, radius=0.035, offset=0.0)
def test_arc_cables_arc_round_trip(s, kappa, phi, sections, radius, offset):
    # The n-section map is one-to-one while each joint bends less than pi (robot files check it).
    # Within 1 % of a joint bent by pi the map is so ill-conditioned that rounding of the
    # lengths alone moves s by more than 1e-12 (hypothesis found theta = 3.125 on one section).
    assume(sections == 0 or kappa * s < 0.99 * sections * math.pi)
    angles = [a + offset for a in DEFAULT_ANGLES]
    arc = Arc(s, kappa, phi)
    back = arc_from_cables(cables_from_arc(arc, sections, radius, angles), sections, radius, angles)
    # A kappa below ~1e-13 / (d s) is below the rounding of the lengths themselves.
    _same_arc(back, bend_to_arc(arc_to_bend(arc)), kappa_tol=1e-12 / (radius * s))


def test_uneven_tendon_layout_round_trips():
    angles = [math.radians(a) for a in (0, 100, 200, 280)]
    arc = Arc(0.3, 4.0, -1.0)
    back = arc_from_cables(cables_from_arc(arc, 5, 0.02, angles), 5, 0.02, angles)
    _same_arc(back, arc, 1e-10)


def test_impossible_lengths_raise():
    with pytest.raises(ValueError):
        bend_from_cables([0.22, 0.22], 7, D, DEFAULT_ANGLES)
    with pytest.raises(ValueError):
        bend_from_cables([0.0, 5.0, -5.0], 1, D, DEFAULT_ANGLES)  # |U, V| > 2n
    with pytest.raises(ValueError):
        bend_from_cables([-0.1, -0.1, -0.1], 0, D, DEFAULT_ANGLES)
