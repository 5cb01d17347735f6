"""Chains: FK as a product of segment transforms, batch FK, tendon coupling, analytic Jacobian."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tdcr.kinematics.chain import (
    ChainModel,
    batch_cable_lengths,
    batch_forward,
    bends_from_cables,
    cable_lengths,
    direction_jacobian,
    flatten,
    forward,
    tip_jacobian,
    unflatten,
)
from tdcr.kinematics.common import Arc, Bend, arc_to_bend, segment_matrix, tendon_path_length
from tdcr.kinematics.workspace import sample_workspace
from tdcr.robot import load_robot

PROTOTYPE = load_robot("prototype")
EXTENDED = load_robot("extended")


def _extensible(robot):
    segments = tuple(
        dataclasses.replace(seg, extensible=True, length_min=0.8 * seg.length, length_max=1.2 * seg.length)
        for seg in robot.segments
    )
    return dataclasses.replace(robot, segments=segments)


def _three_segments():
    segs = EXTENDED.segments + (dataclasses.replace(EXTENDED.segments[0], sections=0, length=0.15),)
    return dataclasses.replace(EXTENDED, segments=segs)


bend_values = st.one_of(st.just(0.0), st.just(1e-9), st.floats(-1e-5, 1e-5), st.floats(-1.1, 1.1))


@st.composite
def configurations(draw, segments: int):
    return [Bend(draw(bend_values), draw(bend_values), draw(st.floats(0.15, 0.3))) for _ in range(segments)]


def test_seed_planar_experiment_tip_path():
    # phi = 0, s = 0.22, kappa 0 .. 1/0.14: the tip follows x = (1 - cos ks)/k, z = sin(ks)/k.
    for kappa in np.linspace(0, 1 / 0.14, 41):
        tip = forward([arc_to_bend(Arc(0.22, kappa, 0.0))])[:3, 3]
        if kappa == 0:
            expected = (0.0, 0.0, 0.22)
        else:
            expected = ((1 - math.cos(kappa * 0.22)) / kappa, 0.0, math.sin(kappa * 0.22) / kappa)
        assert tip == pytest.approx(expected, abs=1e-15)
    # At the seed's limit the tip sits ~0.140 m out and 0.140 m up (a quarter circle of r 0.14).
    end = forward([arc_to_bend(Arc(0.22, 1 / 0.14, 0.0))])[:3, 3]
    assert end == pytest.approx((0.14009, 0.0, 0.14000), abs=1e-5)


@settings(max_examples=400, deadline=None)
@given(configurations(3))
def test_chain_is_the_product_of_segment_transforms(bends):
    product = np.eye(4)
    for bend in bends:
        product = product @ segment_matrix(bend)
    np.testing.assert_allclose(forward(bends), product, atol=1e-14)
    model = ChainModel(_three_segments())
    position, direction, _, _ = model.tip(flatten(bends), with_jacobian=False, with_direction=True)
    np.testing.assert_allclose(position, product[:3, 3], atol=1e-14)
    np.testing.assert_allclose(direction, product[:3, 2], atol=1e-14)


def test_batch_forward_equals_the_loop():
    rng = np.random.default_rng(3)
    for segments in (1, 2, 3):
        u = rng.uniform(-1.5, 1.5, (500, segments))
        v = rng.uniform(-1.5, 1.5, (500, segments))
        u[:10] = 0.0  # straight and nearly straight rows take the series branch
        v[:10] = np.linspace(0, 1e-7, 10)[:, None]
        s = rng.uniform(0.1, 0.3, (500, segments))
        positions, rotations = batch_forward(u, v, s)
        for i in range(500):
            frame = forward([Bend(u[i, k], v[i, k], s[i, k]) for k in range(segments)])
            np.testing.assert_allclose(positions[i], frame[:3, 3], atol=1e-14)
            np.testing.assert_allclose(rotations[i], frame[:3, :3], atol=1e-14)


def test_forward_takes_no_segments_and_bends_given_as_lists():
    # The first segment has its own path in the kernel (no products with the base's identity).
    np.testing.assert_array_equal(forward([]), np.eye(4))
    bends = [Bend(0.8, -0.3, 0.2), Bend(-1.1, 0.4, 0.18)]
    for count in (1, 2):
        expected = np.eye(4)
        for bend in bends[:count]:
            expected = expected @ segment_matrix(bend)
        np.testing.assert_allclose(forward([list(b) for b in bends[:count]]), expected, atol=1e-15)
        np.testing.assert_allclose(forward(bends[:count]), expected, atol=1e-15)


def test_distal_cables_run_through_proximal_segments():
    bends = [arc_to_bend(Arc(0.22, 4.0, 0.5)), arc_to_bend(Arc(0.22, 6.0, -2.0))]
    lengths = cable_lengths(EXTENDED, bends)
    distal = EXTENDED.segments[1]
    for j, angle in enumerate(distal.tendon_angles):
        expected = sum(tendon_path_length(b, 7, distal.tendon_radius, angle) for b in bends)
        assert lengths[3 + j] == pytest.approx(expected, abs=1e-15)
    # Bending only the proximal segment changes the distal cables too (the coupling).
    only_proximal = cable_lengths(EXTENDED, [bends[0], Bend(0.0, 0.0, 0.22)])
    assert all(abs(l - 0.44) > 1e-3 for l in only_proximal[3:])


def test_batch_cable_lengths_equal_the_loop():
    rng = np.random.default_rng(4)
    u, v = rng.uniform(-1.5, 1.5, (200, 2)), rng.uniform(-1.5, 1.5, (200, 2))
    s = np.full((200, 2), 0.22)
    batch = batch_cable_lengths(EXTENDED, u, v, s)
    model = ChainModel(EXTENDED)
    for i in range(200):
        q = flatten([Bend(u[i, k], v[i, k], 0.22) for k in range(2)])
        np.testing.assert_allclose(batch[i], cable_lengths(EXTENDED, unflatten(q)), atol=1e-15)
        np.testing.assert_allclose(batch[i], model.cables(q), atol=1e-15)


@settings(max_examples=1500, deadline=None)
@given(configurations(2))
def test_cables_to_bends_round_trip_through_coupling(bends):
    robot = _extensible(EXTENDED)
    bends = [Bend(b.u, b.v, min(max(b.s, 0.18), 0.26)) for b in bends]
    back = bends_from_cables(robot, cable_lengths(robot, bends))
    np.testing.assert_allclose(flatten(back), flatten(bends), atol=1e-10)


def test_inextensible_segments_keep_their_length_from_cables():
    bends = [arc_to_bend(Arc(0.22, 3.0, 1.0)), arc_to_bend(Arc(0.22, 2.0, -1.0))]
    lengths = [l + 0.001 for l in cable_lengths(EXTENDED, bends)]  # common-mode slack
    back = bends_from_cables(EXTENDED, lengths)
    assert [b.s for b in back] == [0.22, 0.22]
    with pytest.raises(ValueError):
        bends_from_cables(EXTENDED, lengths[:5])


def _numeric_jacobian(model, q, direction: bool, h=1e-6):
    columns = []
    for i in range(len(q)):
        plus, minus = list(q), list(q)
        plus[i] += h
        minus[i] -= h
        pick = 1 if direction else 0
        columns.append(
            (np.array(model.tip(plus, False, True)[pick]) - np.array(model.tip(minus, False, True)[pick])) / (2 * h)
        )
    return np.array(columns).T


@settings(max_examples=600, deadline=None)
@given(configurations(3))
def test_analytic_jacobian_matches_finite_differences(bends):
    robot = _three_segments()
    model = ChainModel(robot)
    q = flatten(bends)
    np.testing.assert_allclose(tip_jacobian(robot, bends), _numeric_jacobian(model, q, False), atol=2e-8)
    np.testing.assert_allclose(direction_jacobian(robot, bends), _numeric_jacobian(model, q, True), atol=2e-8)


@settings(max_examples=600, deadline=None)
@given(configurations(2))
def test_cable_gradient_matches_finite_differences(bends):
    model = ChainModel(EXTENDED)
    q = flatten(bends)
    h = 1e-6
    for cable in range(6):
        numeric = []
        for i in range(6):
            plus, minus = list(q), list(q)
            plus[i] += h
            minus[i] -= h
            numeric.append((model.cables(plus)[cable] - model.cables(minus)[cable]) / (2 * h))
        np.testing.assert_allclose(model.cable_gradient(q, cable), numeric, atol=1e-9)


def test_jacobian_at_straight_is_regular_in_bending_vector():
    # (kappa, phi) coordinates are singular at straight; (u, v) are not: full rank there.
    jac = tip_jacobian(PROTOTYPE, [Bend(0.0, 0.0, 0.22)])
    assert jac[:, :2] == pytest.approx(np.array([[0.11, 0], [0, 0.11], [0, 0]]), abs=1e-15)
    assert np.linalg.matrix_rank(tip_jacobian(EXTENDED, [Bend(0, 0, 0.22)] * 2)[:, [0, 1, 3, 4]]) == 2


def test_workspace_extent_of_the_prototype():
    workspace = sample_workspace(PROTOTYPE, 5000)
    # A 0.22 m segment bent at most 1/0.14: the tip stays within a cap of the quarter circle.
    assert workspace.max_radius <= 0.14009 + 1e-9
    assert workspace.minimum[2] >= 0.14 - 1e-9
    assert workspace.maximum[2] <= 0.22 + 1e-12
    assert workspace.max_radius > 0.13  # and samples reach near the edge
    extent = workspace.extent()
    assert extent["samples"] == 5000 and len(extent["min"]) == 3
