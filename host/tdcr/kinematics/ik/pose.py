"""Pose targets for IK: tip position, tip direction (the tip frame's z axis), full orientation.

A target names any of: a position (3 constraints), a direction (2: a unit vector, the roll
about it free) or a full rotation (3: direction and roll). Its residual blocks and their
Jacobian rows over the free joints come from ChainModel.pose:
- position: e = p* - p, rows dp/dq;
- direction: the rotation vector taking z to z*, in the tip's (x, y) axes (it has no z
  component), rows x . w and y . w of the angular-velocity Jacobian w;
- rotation: e = log(R* R^T) in the base frame, rows w.
Angles are weighted by a length (m per rad) so one cost adds metres and radians.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

from tdcr.kinematics.chain import ChainModel

EXACT_CHOICES = ("position", "direction")
# A rotation given as 9 numbers must be orthonormal to this (rounded output read back is fine).
_ORTHONORMAL = 1e-6


def _unit(vector: Sequence[float], what: str) -> tuple[float, float, float]:
    values = tuple(float(c) for c in vector)
    if len(values) != 3 or not all(math.isfinite(c) for c in values):
        raise ValueError(f"{what} must be 3 finite numbers")
    norm = math.sqrt(sum(c * c for c in values))
    if norm < 1e-9:
        raise ValueError(f"{what} must not be zero")
    return (values[0] / norm, values[1] / norm, values[2] / norm)


def rotation_from_vector(vector: Sequence[float]) -> tuple[float, ...]:
    """Rotation (9 floats, row-major) of an axis-angle vector (rad), by Rodrigues' formula."""
    wx, wy, wz = (float(c) for c in vector)
    angle = math.sqrt(wx * wx + wy * wy + wz * wz)
    if angle < 1e-8:
        a, b = 1.0 - angle * angle / 6.0, 0.5 - angle * angle / 24.0
    else:
        a, b = math.sin(angle) / angle, (1.0 - math.cos(angle)) / (angle * angle)
    return (1.0 - b * (wy * wy + wz * wz), -a * wz + b * wx * wy, a * wy + b * wx * wz,
            a * wz + b * wx * wy, 1.0 - b * (wx * wx + wz * wz), -a * wx + b * wy * wz,
            -a * wy + b * wx * wz, a * wx + b * wy * wz, 1.0 - b * (wx * wx + wy * wy))


def rotation_vector(r: Sequence[float]) -> tuple[float, float, float]:
    """Axis-angle vector (rad) of a rotation (9 floats, row-major): log(R), angle in [0, pi]."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = r
    sx, sy, sz = r21 - r12, r02 - r20, r10 - r01  # 2 sin(angle) * axis
    sine2 = math.sqrt(sx * sx + sy * sy + sz * sz)
    cosine = 0.5 * (r00 + r11 + r22 - 1.0)
    angle = math.atan2(0.5 * sine2, cosine)
    if angle < 1e-8:
        return (0.5 * sx, 0.5 * sy, 0.5 * sz)
    if angle < math.pi - 1e-4:
        f = angle / sine2
        return (f * sx, f * sy, f * sz)
    # Near pi the antisymmetric part vanishes: the axis comes from the symmetric part,
    # R + I = 2 a a^T (1 - cos) / ... -> take its largest column, signed by the small sine.
    diag = (r00, r11, r22)
    i = max(range(3), key=lambda k: diag[k])
    col = [(r00, r10, r20), (r01, r11, r21), (r02, r12, r22)][i]
    axis = [col[k] + (1.0 if k == i else 0.0) for k in range(3)]
    norm = math.sqrt(sum(c * c for c in axis))
    axis = [c / norm for c in axis]
    if axis[0] * sx + axis[1] * sy + axis[2] * sz < 0:
        axis = [-c for c in axis]
    return (angle * axis[0], angle * axis[1], angle * axis[2])


def angle_between(a: Sequence[float], b: Sequence[float]) -> float:
    """Angle between two unit vectors, rad, accurate at 0 and pi (atan2 of |a x b| and a . b)."""
    cx, cy, cz = a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]
    return math.atan2(math.sqrt(cx * cx + cy * cy + cz * cz), a[0] * b[0] + a[1] * b[1] + a[2] * b[2])


def rotation_angle_between(a: Sequence[float], b: Sequence[float]) -> float:
    """Angle of the rotation taking rotation a to rotation b (9 floats each), rad."""
    # trace(a^T b) = 1 + 2 cos(angle); the antisymmetric part of a^T b gives 2 sin(angle) axis.
    m = [[sum(a[3 * k + i] * b[3 * k + j] for k in range(3)) for j in range(3)] for i in range(3)]
    sx, sy, sz = m[2][1] - m[1][2], m[0][2] - m[2][0], m[1][0] - m[0][1]
    return math.atan2(0.5 * math.sqrt(sx * sx + sy * sy + sz * sz), 0.5 * (m[0][0] + m[1][1] + m[2][2] - 1.0))


@dataclass(frozen=True)
class PoseTarget:
    """What the tip should reach. `exact` says which part is met exactly when the robot cannot
    meet both (e.g. 2 inextensible segments: 4 DOF for 5 constraints); the other is met as
    closely as the robot allows."""

    position: tuple[float, float, float] | None = None  # m, base frame
    direction: tuple[float, float, float] | None = None  # unit tip z axis, base frame
    rotation: tuple[float, ...] | None = None  # 9 floats row-major; its z column is `direction`
    exact: str = "position"

    @classmethod
    def make(cls, position: Sequence[float] | None = None, direction: Sequence[float] | None = None,
             rotation: Sequence[float] | None = None, exact: str = "position") -> "PoseTarget":
        """A validated target: ValueError naming what is wrong."""
        if exact not in EXACT_CHOICES:
            raise ValueError(f"exact must be one of {', '.join(EXACT_CHOICES)}, not {exact!r}")
        if position is not None:
            position = tuple(float(c) for c in position)
            if len(position) != 3 or not all(math.isfinite(c) for c in position):
                raise ValueError("target must be 3 finite coordinates")
        if rotation is not None:
            rotation = _rotation_matrix(rotation)
            z = (rotation[2], rotation[5], rotation[8])
            if direction is not None and angle_between(_unit(direction, "direction"), z) > _ORTHONORMAL:
                raise ValueError("direction and rotation disagree: give one of them")
            direction = z
        elif direction is not None:
            direction = _unit(direction, "direction")
        if position is None and direction is None:
            raise ValueError("a target needs a position, a direction or a rotation")
        return cls(position, direction, rotation, exact)

    @property
    def orientation(self) -> str | None:
        """'rotation', 'direction' or None: what the target asks of the tip's orientation."""
        if self.rotation is not None:
            return "rotation"
        return "direction" if self.direction is not None else None

    def constraint_count(self) -> int:
        return (3 if self.position is not None else 0) + {"rotation": 3, "direction": 2, None: 0}[self.orientation]


def _rotation_matrix(rotation: Sequence[float]) -> tuple[float, ...]:
    flat = []
    for item in rotation:
        if isinstance(item, (list, tuple)) or hasattr(item, "__len__"):
            flat.extend(float(c) for c in item)
        else:
            flat.append(float(item))
    if len(flat) != 9 or not all(math.isfinite(c) for c in flat):
        raise ValueError("rotation must be a 3x3 matrix of finite numbers")
    for i in range(3):
        for j in range(3):
            dot = sum(flat[3 * k + i] * flat[3 * k + j] for k in range(3))
            if abs(dot - (1.0 if i == j else 0.0)) > _ORTHONORMAL:
                raise ValueError("rotation must be orthonormal (R^T R = I)")
    det = (flat[0] * (flat[4] * flat[8] - flat[5] * flat[7]) - flat[1] * (flat[3] * flat[8] - flat[5] * flat[6])
           + flat[2] * (flat[3] * flat[7] - flat[4] * flat[6]))
    if det < 0:
        raise ValueError("rotation must be a rotation (determinant +1), not a reflection")
    return tuple(flat)


@dataclass
class Evaluation:
    """One configuration judged against a target: residual blocks, errors, the tip pose."""

    position: tuple[float, float, float]
    rotation: tuple[float, ...]
    position_error: float  # m (0 when the target has no position)
    angle_error: float  # rad (0 when the target has no orientation)
    blocks: dict  # "position" / "orientation" -> (residual list, Jacobian rows over free joints)


class PoseProblem:
    """Residuals and Jacobian rows of one target over the free joints of one robot."""

    def __init__(self, model: ChainModel, free: Sequence[int], target: PoseTarget, length: float):
        self.model = model
        self.free = list(free)
        self.target = target
        self.length = length  # m per rad: angles in the cost weigh like this lever arm

    def evaluate(self, q: Sequence[float], with_jacobian: bool = True) -> Evaluation:
        target, free, weight = self.target, self.free, self.length
        p, r, jp, jw = self.model.pose(q, with_jacobian)
        blocks = {}
        position_error = angle_error = 0.0
        if target.position is not None:
            tx, ty, tz = target.position
            e = [tx - p[0], ty - p[1], tz - p[2]]
            position_error = math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
            rows = None
            if with_jacobian:
                rows = [[jp[i][c] for i in free] for c in range(3)]
            blocks["position"] = (e, rows)
        if target.rotation is not None:
            t00, t01, t02, t10, t11, t12, t20, t21, t22 = target.rotation
            r00, r01, r02, r10, r11, r12, r20, r21, r22 = r
            # R* R^T, then its log: the turn (base frame) that takes the tip onto the target.
            e = list(rotation_vector((
                t00 * r00 + t01 * r01 + t02 * r02, t00 * r10 + t01 * r11 + t02 * r12, t00 * r20 + t01 * r21 + t02 * r22,
                t10 * r00 + t11 * r01 + t12 * r02, t10 * r10 + t11 * r11 + t12 * r12, t10 * r20 + t11 * r21 + t12 * r22,
                t20 * r00 + t21 * r01 + t22 * r02, t20 * r10 + t21 * r11 + t22 * r12, t20 * r20 + t21 * r21 + t22 * r22)))
            angle_error = math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
            rows = None
            if with_jacobian:
                rows = [[weight * jw[i][c] for i in free] for c in range(3)]
            blocks["orientation"] = ([weight * c for c in e], rows)
        elif target.direction is not None:
            x = (r[0], r[3], r[6])
            y = (r[1], r[4], r[7])
            z = (r[2], r[5], r[8])
            d = target.direction
            cx, cy, cz = z[1] * d[2] - z[2] * d[1], z[2] * d[0] - z[0] * d[2], z[0] * d[1] - z[1] * d[0]
            sine = math.sqrt(cx * cx + cy * cy + cz * cz)
            angle_error = math.atan2(sine, z[0] * d[0] + z[1] * d[1] + z[2] * d[2])
            if sine > 1e-12:
                f = angle_error / sine
                ex = f * (cx * x[0] + cy * x[1] + cz * x[2])
                ey = f * (cx * y[0] + cy * y[1] + cz * y[2])
            elif angle_error > 1.0:  # pointing exactly away: any axis across z turns it over
                ex, ey = angle_error, 0.0
            else:
                ex = ey = 0.0
            rows = None
            if with_jacobian:
                rows = [[weight * (x[0] * jw[i][0] + x[1] * jw[i][1] + x[2] * jw[i][2]) for i in free],
                        [weight * (y[0] * jw[i][0] + y[1] * jw[i][1] + y[2] * jw[i][2]) for i in free]]
            blocks["orientation"] = ([weight * ex, weight * ey], rows)
        return Evaluation(p, r, position_error, angle_error, blocks)
