"""Multi-segment kinematics: tendon routing and coupling, FK, batch FK, analytic tip Jacobian.

Segments chain base to tip, T = T_1 T_2 ... T_N. A cable of segment k runs through segments
1..k at its own radius and angle, so its length is the sum of its path lengths over them.

Joint vectors are flat: q = [u_1, v_1, s_1, u_2, v_2, s_2, ...] (3 entries per segment, the s of
an inextensible segment held at its length). The scalar routines here use the math module on
plain floats: for 2-4 segments that is several times faster than numpy on 3x3 arrays, and the
IK solver calls them thousands of times per second.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from tdcr.kinematics.common import (
    Bend,
    bend_from_cables,
    rotation_slope,
    section_factor,
    section_factor_slope,
    shape_factors,
    shape_factors_array,
    shape_slopes,
    tendon_path_length,
)
from tdcr.robot import Robot


@dataclass(frozen=True)
class Tendon:
    """One actuator's cable: the segment it ends at (0-based), its radius and angle, and how its
    length at the actuator relates to its path through the robot."""

    segment: int
    radius: float
    angle: float
    # m, the cable length its actuator holds at home_position: the straight path at the file's
    # nominal lengths (the controllers' ACTn_HOME), calibrated or not.
    home_length: float = 0.0
    # m, cable length at the actuator minus the path length, taut and unstretched: 0 for a
    # nominal robot; calibrated, home_length - calibrated straight path - the tendon's offset.
    offset: float = 0.0


def tendon_routing(robot: Robot) -> list[Tendon]:
    """Every cable in actuator order: segment by segment, tendons in the file's order.

    This is where a calibration's per-tendon terms enter the kinematics: every cable length the
    host computes or reads (cable_lengths, ChainModel.cables, bends_from_cables, the limits) is
    the length at the actuator, the same as the controllers' (docs/robot.md [calibration]).
    """
    offsets = robot.calibration.tendon_offsets if robot.calibration else None
    tendons = []
    for k, seg in enumerate(robot.segments):
        home = sum(s.length for s in robot.nominal_segments[:k + 1])
        straight = sum(s.length for s in robot.segments[:k + 1])
        for angle in seg.tendon_angles:
            offset = 0.0 if offsets is None else home - straight - offsets[len(tendons)]
            tendons.append(Tendon(k, seg.tendon_radius, angle, home, offset))
    return tendons


def _stretch_model(robot: Robot):
    """The stretch of every cable for one shape (mechanics.ShapeStretch) when the robot's cables
    stretch (calibrated), else None."""
    if robot.calibration is None or not any(robot.calibration.tendon_stretch):
        return None
    from tdcr.kinematics.mechanics import ShapeStretch, TendonMechanics
    return ShapeStretch(TendonMechanics.of(robot))


def _stretches(stretch, q: Sequence[float]) -> np.ndarray:
    return np.asarray(stretch(q))


def home_bends(robot: Robot) -> list[Bend]:
    """The straight pose at nominal lengths (where the actuators sit at home_position)."""
    return [Bend(0.0, 0.0, seg.length) for seg in robot.segments]


def flatten(bends: Sequence[Bend]) -> list[float]:
    return [x for bend in bends for x in bend]


def unflatten(q: Sequence[float]) -> list[Bend]:
    return [Bend(float(q[i]), float(q[i + 1]), float(q[i + 2])) for i in range(0, len(q), 3)]


# --- forward kinematics ---------------------------------------------------------------------


def _chain_pose(q: Sequence[float]):
    """Tip rotation (9 floats, row-major) and position (3 floats) of flat joints q: scalar math,
    no arrays (numpy costs more than the arithmetic at this size). forward() and
    segment_frames() run on it; ChainModel.pose is the same loop with Jacobians."""
    if not q:
        return (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0), (0.0, 0.0, 0.0)
    # The first segment's frame is the base's, so R = L and p = l: no products (on one segment,
    # the products were a third of forward()'s time).
    u, v, s = q[0], q[1], q[2]
    sinc, g, c = shape_factors(math.sqrt(u * u + v * v))
    guv, su, sv = g * u * v, sinc * u, sinc * v
    r00, r01, r02 = 1.0 - g * u * u, -guv, su
    r10, r11, r12 = -guv, 1.0 - g * v * v, sv
    r20, r21, r22 = -su, -sv, c
    px, py, pz = s * g * u, s * g * v, s * sinc
    for i in range(3, len(q), 3):
        u, v, s = q[i], q[i + 1], q[i + 2]
        sinc, g, c = shape_factors(math.sqrt(u * u + v * v))
        guu, guv, gvv, su, sv = g * u * u, g * u * v, g * v * v, sinc * u, sinc * v
        lx, ly, lz = s * g * u, s * g * v, s * sinc
        px += r00 * lx + r01 * ly + r02 * lz
        py += r10 * lx + r11 * ly + r12 * lz
        pz += r20 * lx + r21 * ly + r22 * lz
        # R <- R L with L = [[1 - guu, -guv, su], [-guv, 1 - gvv, sv], [-su, -sv, c]]
        r00, r01, r02 = (r00 * (1.0 - guu) - r01 * guv - r02 * su,
                         -r00 * guv + r01 * (1.0 - gvv) - r02 * sv,
                         r00 * su + r01 * sv + r02 * c)
        r10, r11, r12 = (r10 * (1.0 - guu) - r11 * guv - r12 * su,
                         -r10 * guv + r11 * (1.0 - gvv) - r12 * sv,
                         r10 * su + r11 * sv + r12 * c)
        r20, r21, r22 = (r20 * (1.0 - guu) - r21 * guv - r22 * su,
                         -r20 * guv + r21 * (1.0 - gvv) - r22 * sv,
                         r20 * su + r21 * sv + r22 * c)
    return (r00, r01, r02, r10, r11, r12, r20, r21, r22), (px, py, pz)


def _frame(rotation, position) -> np.ndarray:
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = rotation
    px, py, pz = position
    # A flat float iterator, reshaped in place: building the array is most of forward()'s cost
    # beyond the kernel (np.fromiter 1.3 us, np.array of a flat tuple 1.5, of nested tuples 1.9).
    frame = np.fromiter((r00, r01, r02, px, r10, r11, r12, py, r20, r21, r22, pz, 0.0, 0.0, 0.0, 1.0), float, 16)
    frame.shape = (4, 4)
    return frame


def segment_frames(bends: Sequence[Bend]) -> list[np.ndarray]:
    """4x4 transforms of every segment's tip frame in the robot base frame, base to tip."""
    q = flatten(bends)
    return [_frame(*_chain_pose(q[:i])) for i in range(3, len(q) + 1, 3)]


def forward(bends: Sequence[Bend]) -> np.ndarray:
    """4x4 tip transform of the chain in the base frame (one configuration)."""
    if len(bends) == 1:
        q = bends[0]  # one segment's bend is the flat joint vector already
    else:
        try:
            q = sum(bends, ())  # Bends are tuples: 0.2 us, where a flattening list takes 0.5
        except TypeError:  # bends given as lists
            q = [x for bend in bends for x in bend]
    return _frame(*_chain_pose(q))


def backbone_points(bends: Sequence[Bend], per_segment: int = 20) -> np.ndarray:
    """Points along the backbone (for plots): (N * per_segment + 1, 3), base to tip."""
    points = [np.zeros(3)]
    base = np.eye(4)
    for bend in bends:
        for i in range(1, per_segment + 1):
            f = i / per_segment
            partial = Bend(bend.u * f, bend.v * f, bend.s * f)  # same curvature, shorter arc
            points.append((base @ forward([partial]))[:3, 3])
        base = base @ forward([bend])
    return np.array(points)


def batch_forward(
    u: np.ndarray, v: np.ndarray, s: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Tip positions (M, 3) and rotations (M, 3, 3) for M configurations of N segments.

    u, v, s are (M, N) arrays (s may broadcast, e.g. shape (N,) for inextensible robots).
    """
    u = np.atleast_2d(np.asarray(u, dtype=float))
    v = np.atleast_2d(np.asarray(v, dtype=float))
    s = np.broadcast_to(np.asarray(s, dtype=float), u.shape)
    count, segments = u.shape
    position = np.zeros((count, 3))
    rotation = np.broadcast_to(np.eye(3), (count, 3, 3)).copy()
    for k in range(segments):
        uk, vk, sk = u[:, k], v[:, k], s[:, k]
        sinc, g, c = shape_factors_array(np.hypot(uk, vk))
        local = np.empty((count, 3, 3))
        local[:, 0, 0] = 1.0 - g * uk * uk
        local[:, 0, 1] = local[:, 1, 0] = -g * uk * vk
        local[:, 0, 2] = sinc * uk
        local[:, 1, 1] = 1.0 - g * vk * vk
        local[:, 1, 2] = sinc * vk
        local[:, 2, 0] = -sinc * uk
        local[:, 2, 1] = -sinc * vk
        local[:, 2, 2] = c
        step = np.stack([sk * g * uk, sk * g * vk, sk * sinc], axis=1)
        position += np.einsum("mij,mj->mi", rotation, step)
        rotation = rotation @ local
    return position, rotation


# --- tendon coupling ------------------------------------------------------------------------


def cable_lengths(robot: Robot, bends: Sequence[Bend]) -> list[float]:
    """Length of every actuator's cable: its path summed over the segments it runs through
    (plus, calibrated, its offset less its stretch under the tensions holding the shape)."""
    lengths = []
    for tendon in tendon_routing(robot):
        lengths.append(
            tendon.offset + sum(
                tendon_path_length(bends[k], robot.segments[k].sections, tendon.radius, tendon.angle)
                for k in range(tendon.segment + 1)
            )
        )
    mechanics = _stretch_model(robot)
    if mechanics is not None:
        stretch = _stretches(mechanics, flatten(bends))
        lengths = [length - float(x) for length, x in zip(lengths, stretch)]
    return lengths


def batch_cable_lengths(robot: Robot, u: np.ndarray, v: np.ndarray, s: np.ndarray) -> np.ndarray:
    """cable_lengths for M configurations: (M, actuators)."""
    u = np.atleast_2d(np.asarray(u, dtype=float))
    v = np.atleast_2d(np.asarray(v, dtype=float))
    s = np.broadcast_to(np.asarray(s, dtype=float), u.shape)
    theta = np.hypot(u, v)
    sigma = np.ones_like(theta)
    for k, seg in enumerate(robot.segments):
        if seg.sections:
            sigma[:, k] = shape_factors_array(theta[:, k] / (2 * seg.sections))[0]
    columns = []
    for tendon in tendon_routing(robot):
        k = tendon.segment + 1
        w = u[:, :k] * math.cos(tendon.angle) + v[:, :k] * math.sin(tendon.angle)
        columns.append(tendon.offset + (sigma[:, :k] * (s[:, :k] - tendon.radius * w)).sum(axis=1))
    lengths = np.stack(columns, axis=1)
    if robot.calibration is not None and any(robot.calibration.tendon_stretch):
        from tdcr.kinematics.mechanics import TendonMechanics, stretches
        lengths = lengths - stretches(TendonMechanics.of(robot), np.stack([u, v], axis=2))
    return lengths


def bends_from_cables(robot: Robot, lengths: Sequence[float]) -> list[Bend]:
    """Invert actuator cable lengths to the chain's bends, proximal segment first.

    Segment k's cables also run through segments 1..k-1, whose shapes are known by then: their
    path lengths there are subtracted, and the rest is inverted as a single segment. An
    inextensible segment keeps its nominal length (a common-mode offset of its cables is slack
    or stretch, not shape). Raises ValueError for a wrong count or lengths no arc produces.
    """
    if len(lengths) != robot.actuator_count:
        raise ValueError(f"expected {robot.actuator_count} cable lengths, got {len(lengths)}")
    if robot.calibration is not None:
        return _calibrated_bends(robot, lengths)
    bends: list[Bend] = []
    start = 0
    for k, seg in enumerate(robot.segments):
        own = []
        for j, angle in enumerate(seg.tendon_angles):
            proximal = sum(
                tendon_path_length(bends[m], robot.segments[m].sections, seg.tendon_radius, angle)
                for m in range(k)
            )
            own.append(lengths[start + j] - proximal)
        start += seg.tendon_count
        bend = bend_from_cables(own, seg.sections, seg.tendon_radius, seg.tendon_angles)
        if not seg.extensible:
            bend = Bend(bend.u, bend.v, seg.length)
        bends.append(bend)
    return bends


def free_length_bends(robot: Robot, lengths: Sequence[float]) -> list[Bend]:
    """Each segment's bend with its length left free: what its own cables alone say, proximal
    paths taken off segment by segment (nominal model). For an inextensible segment, s less its
    length is the common mode of its cables: > 0 slack, < 0 pulling the backbone together."""
    bends: list[Bend] = []
    start = 0
    for k, seg in enumerate(robot.segments):
        own = []
        for j, angle in enumerate(seg.tendon_angles):
            proximal = sum(tendon_path_length(bends[m], robot.segments[m].sections, seg.tendon_radius, angle)
                           for m in range(k))
            own.append(float(lengths[start + j]) - proximal)
        start += seg.tendon_count
        bends.append(bend_from_cables(own, seg.sections, seg.tendon_radius, seg.tendon_angles))
    return bends


def _calibrated_bends(robot: Robot, lengths: Sequence[float]) -> list[Bend]:
    """The shape cable lengths give under a calibration's tendon mechanics: a cable pulled less
    than its path needs is slack and holds nothing (mechanics.py), which the least-squares inverse
    above cannot know."""
    from tdcr.kinematics.mechanics import TendonMechanics, solve_shapes
    values = np.asarray(lengths, dtype=float)
    if not np.all(np.isfinite(values)):
        raise ValueError(f"cable lengths must be finite, got {list(lengths)}")
    routing = tendon_routing(robot)
    straight = np.array([sum(s.length for s in robot.segments[:t.segment + 1]) for t in routing])
    offset = np.array([t.offset for t in routing])
    b, _ = solve_shapes(TendonMechanics.of(robot), (offset + straight - values)[None, :])
    return [Bend(float(b[0, k, 0]), float(b[0, k, 1]), seg.length) for k, seg in enumerate(robot.segments)]


# --- scalar kernels for the IK solver -------------------------------------------------------


class ChainModel:
    """A robot flattened to plain floats for fast repeated tip / Jacobian / cable evaluation."""

    def __init__(self, robot: Robot):
        self.robot = robot
        self.segment_count = len(robot.segments)
        self.sections = [seg.sections for seg in robot.segments]
        routing = tendon_routing(robot)
        # Per cable: last segment index, radius * cos(angle), radius * sin(angle).
        self.tendons = [
            (t.segment, t.radius * math.cos(t.angle), t.radius * math.sin(t.angle))
            for t in routing
        ]
        self.offsets = [t.offset for t in routing]
        # Calibrated cables that stretch: the cable lengths a shape needs include the stretch
        # under the tensions holding it (mechanics.py); None when they do not stretch.
        self.mechanics = _stretch_model(robot)
        self._stretch_q: tuple | None = None
        self._stretch_jacobian: np.ndarray | None = None

    def tip(self, q: Sequence[float], with_jacobian: bool = True, with_direction: bool = False):
        """Tip position p, tip z-axis z, and their Jacobians as lists of 3N columns.

        Returns (p, z, jp, jz): p and z 3-tuples; jp[i] = dp/dq_i, jz[i] = dz/dq_i (3-tuples);
        jp, jz are None unless asked for, z is None unless with_direction. A view of pose():
        the z-axis turns with the tip frame, dz/dq_i = w_i x z.
        """
        position, r, jp, jw = self.pose(q, with_jacobian)
        if not with_direction:
            return position, None, jp, None
        zx, zy, zz = r[2], r[5], r[8]
        jz = None if jw is None else [
            (w1 * zz - w2 * zy, w2 * zx - w0 * zz, w0 * zy - w1 * zx) for w0, w1, w2 in jw]
        return position, (zx, zy, zz), jp, jz

    def pose(self, q: Sequence[float], with_jacobian: bool = True):
        """Tip position p, rotation R and the Jacobians of position and orientation.

        Returns (p, r, jp, jw): p a 3-tuple, r 9 floats (row-major), jp[i] = dp/dq_i and
        jw[i] the tip frame's angular velocity per unit dq_i (both 3-tuples in the base frame,
        3N columns; None unless asked for).

        Why this form: a segment's rotation is exp([w]) with w = (-v, u, 0) in its base frame
        (a turn about an axis in its xy plane), so its angular velocity is J_l(w) dw with SO(3)'s
        left Jacobian J_l = I + g [w] + h [w]^2, linear in what FK already computed. Every joint
        of segment k turns everything distal of the segment's end rigidly:
        dp/du_k = A_k dp_k/du_k + w_u x (p - e_k), with A_k segment k's base rotation and e_k
        its end. One forward pass, no backward pass.
        """
        r00 = r11 = r22 = 1.0
        r01 = r02 = r10 = r12 = r20 = r21 = 0.0
        px = py = pz = 0.0
        stored = []
        for i in range(0, 3 * self.segment_count, 3):
            u, v, s = q[i], q[i + 1], q[i + 2]
            theta = math.sqrt(u * u + v * v)
            sinc, g, c = shape_factors(theta)
            guu, guv, gvv, su, sv = g * u * u, g * u * v, g * v * v, sinc * u, sinc * v
            lx, ly, lz = s * g * u, s * g * v, s * sinc
            if with_jacobian:
                stored.append((r00, r01, r02, r10, r11, r12, r20, r21, r22, u, v, s, theta, sinc, g))
            px += r00 * lx + r01 * ly + r02 * lz
            py += r10 * lx + r11 * ly + r12 * lz
            pz += r20 * lx + r21 * ly + r22 * lz
            if with_jacobian:
                stored[-1] += (px, py, pz)
            r00, r01, r02 = (r00 * (1.0 - guu) - r01 * guv - r02 * su,
                             -r00 * guv + r01 * (1.0 - gvv) - r02 * sv,
                             r00 * su + r01 * sv + r02 * c)
            r10, r11, r12 = (r10 * (1.0 - guu) - r11 * guv - r12 * su,
                             -r10 * guv + r11 * (1.0 - gvv) - r12 * sv,
                             r10 * su + r11 * sv + r12 * c)
            r20, r21, r22 = (r20 * (1.0 - guu) - r21 * guv - r22 * su,
                             -r20 * guv + r21 * (1.0 - gvv) - r22 * sv,
                             r20 * su + r21 * sv + r22 * c)
        position = (px, py, pz)
        rotation = (r00, r01, r02, r10, r11, r12, r20, r21, r22)
        if not with_jacobian:
            return position, rotation, None, None
        jp: list = []
        jw: list = []
        for a00, a01, a02, a10, a11, a12, a20, a21, a22, u, v, s, theta, sinc, g, ex, ey, ez in stored:
            h = rotation_slope(theta)
            a_sl, g_sl = shape_slopes(theta)
            dx, dy, dz = px - ex, py - ey, pz - ez
            # Angular velocity per du and dv in the segment's base frame, then in the base frame.
            lu0, lu1, lu2 = -h * u * v, 1.0 - h * v * v, -g * v
            lv0, lv1, lv2 = h * u * u - 1.0, h * u * v, g * u
            wu = (a00 * lu0 + a01 * lu1 + a02 * lu2, a10 * lu0 + a11 * lu1 + a12 * lu2,
                  a20 * lu0 + a21 * lu1 + a22 * lu2)
            wv = (a00 * lv0 + a01 * lv1 + a02 * lv2, a10 * lv0 + a11 * lv1 + a12 * lv2,
                  a20 * lv0 + a21 * lv1 + a22 * lv2)
            # The segment's own end: dp_k/du = s (g_sl u^2 + g, g_sl u v, a_sl u), dp_k/ds = p_k / s.
            su0, su1, su2 = s * (g_sl * u * u + g), s * g_sl * u * v, s * a_sl * u
            sv0, sv1, sv2 = s * g_sl * u * v, s * (g_sl * v * v + g), s * a_sl * v
            ss0, ss1, ss2 = g * u, g * v, sinc
            jp.append((a00 * su0 + a01 * su1 + a02 * su2 + wu[1] * dz - wu[2] * dy,
                       a10 * su0 + a11 * su1 + a12 * su2 + wu[2] * dx - wu[0] * dz,
                       a20 * su0 + a21 * su1 + a22 * su2 + wu[0] * dy - wu[1] * dx))
            jp.append((a00 * sv0 + a01 * sv1 + a02 * sv2 + wv[1] * dz - wv[2] * dy,
                       a10 * sv0 + a11 * sv1 + a12 * sv2 + wv[2] * dx - wv[0] * dz,
                       a20 * sv0 + a21 * sv1 + a22 * sv2 + wv[0] * dy - wv[1] * dx))
            jp.append((a00 * ss0 + a01 * ss1 + a02 * ss2, a10 * ss0 + a11 * ss1 + a12 * ss2,
                       a20 * ss0 + a21 * ss1 + a22 * ss2))
            jw.append(wu)
            jw.append(wv)
            jw.append((0.0, 0.0, 0.0))  # s stretches the arc; it does not turn the tip
        return position, rotation, jp, jw

    def cables(self, q: Sequence[float]) -> list[float]:
        """Actuator cable path lengths (coupled through proximal segments)."""
        sigma = [
            section_factor(math.sqrt(q[3 * k] ** 2 + q[3 * k + 1] ** 2), n)
            for k, n in enumerate(self.sections)
        ]
        lengths = []
        for (last, dc, ds), offset in zip(self.tendons, self.offsets):
            total = offset
            for k in range(last + 1):
                total += sigma[k] * (q[3 * k + 2] - dc * q[3 * k] - ds * q[3 * k + 1])
            lengths.append(total)
        if self.mechanics is not None:
            stretch = _stretches(self.mechanics, q)
            lengths = [length - float(x) for length, x in zip(lengths, stretch)]
        return lengths

    def cable_gradient(self, q: Sequence[float], cable: int) -> list[float]:
        """d(length of one cable)/dq over all 3N joints."""
        last, dc, ds = self.tendons[cable]
        grad = [0.0] * (3 * self.segment_count)
        for k in range(last + 1):
            u, v, s = q[3 * k], q[3 * k + 1], q[3 * k + 2]
            theta = math.sqrt(u * u + v * v)
            sigma = section_factor(theta, self.sections[k])
            slope = section_factor_slope(theta, self.sections[k])
            inner = s - dc * u - ds * v
            grad[3 * k] = slope * u * inner - sigma * dc
            grad[3 * k + 1] = slope * v * inner - sigma * ds
            grad[3 * k + 2] = sigma
        if self.mechanics is not None:
            jacobian = self._stretch_derivatives(q)
            grad = [g - float(d) for g, d in zip(grad, jacobian[cable])]
        return grad

    def _stretch_derivatives(self, q: Sequence[float]) -> np.ndarray:
        """d(stretch)/dq (cables x 3N) by central differences: the least-tension distribution is
        piecewise smooth (a tendon joins or leaves at a cone's edge), so there is no neat closed
        form; cached for the last q, since limit projection asks once per violated cable."""
        key = tuple(float(x) for x in q)
        if key != self._stretch_q:
            step = 1e-7
            columns = []
            for i in range(len(key)):
                if i % 3 == 2:
                    columns.append(np.zeros(len(self.tendons)))  # s is fixed when calibrated
                    continue
                up, down = list(key), list(key)
                up[i] += step
                down[i] -= step
                columns.append((_stretches(self.mechanics, up) - _stretches(self.mechanics, down)) / (2 * step))
            self._stretch_q, self._stretch_jacobian = key, np.stack(columns, axis=1)
        return self._stretch_jacobian


def tip_jacobian(robot: Robot, bends: Sequence[Bend]) -> np.ndarray:
    """Analytic 3 x 3N Jacobian of the tip position w.r.t. q = [u_1, v_1, s_1, ...]."""
    _, _, jp, _ = ChainModel(robot).tip(flatten(bends))
    return np.array(jp).T


def direction_jacobian(robot: Robot, bends: Sequence[Bend]) -> np.ndarray:
    """Analytic 3 x 3N Jacobian of the tip z-axis w.r.t. q."""
    _, _, _, jz = ChainModel(robot).tip(flatten(bends), with_direction=True)
    return np.array(jz).T
