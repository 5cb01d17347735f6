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


def _mat_mul(a, b):
    return tuple(
        tuple(a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j] for j in range(3))
        for i in range(3)
    )


def _mat_vec(a, x):
    return tuple(a[i][0] * x[0] + a[i][1] * x[1] + a[i][2] * x[2] for i in range(3))


def segment_frames(bends: Sequence[Bend]) -> list[np.ndarray]:
    """4x4 transforms of every segment's tip frame in the robot base frame, base to tip."""
    rotation = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
    position = (0.0, 0.0, 0.0)
    frames = []
    for u, v, s in bends:
        sinc, g, c = shape_factors(math.hypot(u, v))
        local_r = (
            (1.0 - g * u * u, -g * u * v, sinc * u),
            (-g * u * v, 1.0 - g * v * v, sinc * v),
            (-sinc * u, -sinc * v, c),
        )
        step = _mat_vec(rotation, (s * g * u, s * g * v, s * sinc))
        position = (position[0] + step[0], position[1] + step[1], position[2] + step[2])
        rotation = _mat_mul(rotation, local_r)
        frame = np.eye(4)
        frame[:3, :3] = rotation
        frame[:3, 3] = position
        frames.append(frame)
    return frames


def forward(bends: Sequence[Bend]) -> np.ndarray:
    """4x4 tip transform of the chain in the base frame (one configuration)."""
    return segment_frames(bends)[-1]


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
        jp, jz are None unless asked for, z is None unless with_direction.

        Why this form: with A_k the rotation of segment k's base and r_k the tip seen from
        segment k's end (in that frame), p = b_k + A_k (p_k + R_k r_k), so
        dp/du_k = A_k (dp_k/du_k + dR_k/du_k r_k); r_k comes from a backward pass.
        """
        n = self.segment_count
        bases = []  # A_k (rotation of segment k's base frame), as row tuples
        locals_ = []  # (u, v, s, sinc, g, c, R_k rows)
        rot = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
        px = py = pz = 0.0
        for k in range(n):
            u, v, s = q[3 * k], q[3 * k + 1], q[3 * k + 2]
            theta = math.sqrt(u * u + v * v)
            sinc, g, c = shape_factors(theta)
            guu, guv, gvv = g * u * u, g * u * v, g * v * v
            su, sv = sinc * u, sinc * v
            r = ((1.0 - guu, -guv, su), (-guv, 1.0 - gvv, sv), (-su, -sv, c))
            lx, ly, lz = s * g * u, s * g * v, s * sinc
            (a0, a1, a2), (b0, b1, b2), (c0, c1, c2) = rot
            px += a0 * lx + a1 * ly + a2 * lz
            py += b0 * lx + b1 * ly + b2 * lz
            pz += c0 * lx + c1 * ly + c2 * lz
            bases.append(rot)
            locals_.append((u, v, s, theta, sinc, g, c, r))
            rot = (
                (a0 * r[0][0] + a1 * r[1][0] + a2 * r[2][0],
                 a0 * r[0][1] + a1 * r[1][1] + a2 * r[2][1],
                 a0 * r[0][2] + a1 * r[1][2] + a2 * r[2][2]),
                (b0 * r[0][0] + b1 * r[1][0] + b2 * r[2][0],
                 b0 * r[0][1] + b1 * r[1][1] + b2 * r[2][1],
                 b0 * r[0][2] + b1 * r[1][2] + b2 * r[2][2]),
                (c0 * r[0][0] + c1 * r[1][0] + c2 * r[2][0],
                 c0 * r[0][1] + c1 * r[1][1] + c2 * r[2][1],
                 c0 * r[0][2] + c1 * r[1][2] + c2 * r[2][2]),
            )
        position = (px, py, pz)
        direction = (rot[0][2], rot[1][2], rot[2][2]) if with_direction else None
        if not with_jacobian:
            return position, direction, None, None

        jp: list = [None] * (3 * n)
        jz: list | None = [None] * (3 * n) if with_direction else None
        tip_r = (0.0, 0.0, 0.0)  # tip seen from the end of segment k, in that frame
        tip_z = (0.0, 0.0, 1.0)  # tip z-axis in that frame
        for k in range(n - 1, -1, -1):
            u, v, s, theta, sinc, g, c, r = locals_[k]
            a_sl, g_sl = shape_slopes(theta)
            base = bases[k]
            du, dv = _rotated_vector_derivatives(u, v, sinc, g, c, a_sl, g_sl, tip_r)
            # Segment k's own tip moves too: dp_k/du = s (g_sl u u + g, g_sl u v, a_sl u).
            du = (du[0] + s * (g_sl * u * u + g), du[1] + s * g_sl * u * v, du[2] + s * a_sl * u)
            dv = (dv[0] + s * g_sl * u * v, dv[1] + s * (g_sl * v * v + g), dv[2] + s * a_sl * v)
            jp[3 * k] = _mat_vec(base, du)
            jp[3 * k + 1] = _mat_vec(base, dv)
            jp[3 * k + 2] = _mat_vec(base, (g * u, g * v, sinc))  # p_k is linear in s
            if jz is not None:
                zu, zv = _rotated_vector_derivatives(u, v, sinc, g, c, a_sl, g_sl, tip_z)
                jz[3 * k] = _mat_vec(base, zu)
                jz[3 * k + 1] = _mat_vec(base, zv)
                jz[3 * k + 2] = (0.0, 0.0, 0.0)
                tip_z = _mat_vec(r, tip_z)
            rr = _mat_vec(r, tip_r)
            tip_r = (s * g * u + rr[0], s * g * v + rr[1], s * sinc + rr[2])
        return position, direction, jp, jz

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


def _rotated_vector_derivatives(u, v, sinc, g, c, a_sl, g_sl, r):
    """d(R r)/du and d(R r)/dv for a fixed vector r, R the segment rotation in (u, v).

    R r = (r0 - g u w + sinc u r2, r1 - g v w + sinc v r2, -sinc w + c r2), w = u r0 + v r1,
    with d(sinc)/du = a_sl u, dg/du = g_sl u, dc/du = -sinc u.
    """
    r0, r1, r2 = r
    w = u * r0 + v * r1
    common_u = -g_sl * u * w + a_sl * u * r2  # shared by both x and y rows along u
    common_v = -g_sl * v * w + a_sl * v * r2
    du = (
        common_u * u - g * w - g * u * r0 + sinc * r2,
        common_u * v - g * v * r0,
        -a_sl * u * w - sinc * r0 - sinc * u * r2,
    )
    dv = (
        common_v * u - g * u * r1,
        common_v * v - g * w - g * v * r1 + sinc * r2,
        -a_sl * v * w - sinc * r1 - sinc * v * r2,
    )
    return du, dv


def tip_jacobian(robot: Robot, bends: Sequence[Bend]) -> np.ndarray:
    """Analytic 3 x 3N Jacobian of the tip position w.r.t. q = [u_1, v_1, s_1, ...]."""
    _, _, jp, _ = ChainModel(robot).tip(flatten(bends))
    return np.array(jp).T


def direction_jacobian(robot: Robot, bends: Sequence[Bend]) -> np.ndarray:
    """Analytic 3 x 3N Jacobian of the tip z-axis w.r.t. q."""
    _, _, _, jz = ChainModel(robot).tip(flatten(bends), with_direction=True)
    return np.array(jz).T
