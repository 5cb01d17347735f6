"""The calibration model: a robot's identifiable parameters as one vector, and the tips it predicts from actuator pulls (with their derivatives).

Prediction, for pulls p (past home) of every actuator:
    e = p - offsets                          (pull past just taut at straight)
    b = the shape the pulls give             (kinematics/mechanics.py: slack, stretch)
    tip = FK(b) + R_tip(b) marker            (chain.batch_forward, calibrated lengths)
    measured = R_frame tip + t_frame         (the tracker's frame)
It runs through the same code as the calibrated robot everywhere else (Robot ->
TendonMechanics), so what is fitted is what FK, IK and motion use.

Parameters and their priors (the fit pulls each toward its nominal value with weight 1/prior^2,
so a direction the data cannot see stays nominal instead of wandering): the frame (no physical
nominal: it starts from a Kabsch fit of the nominal model; 0.3 rad, 20 % of the length), per
segment its length (ruler-measured: 2 %), tendon radius (10 %) and the angle of its tendon set
(5 deg; not for segment 0, whose rotation about z is the frame's), per tendon its offset (a
quarter of the tendon radius), and the optional terms of a candidate model (TERMS): the cables'
stretch ratio per segment (0.5), each tendon's own angle (5 deg), the tracked point's offset from
the tip (twice the radius), the bending stiffness per segment (a factor e).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from tdcr.kinematics.chain import batch_forward
from tdcr.kinematics.mechanics import TendonMechanics, energy_gradient, shortening, solve_shapes
from tdcr.robot import Calibration, Robot

# Optional terms a candidate model may add to the geometry (frame, lengths, radii, angles,
# offsets): "stretch" (cable stretch ratio per segment), "holes" (each tendon's angle),
# "marker" (tracked point offset in the tip frame), "stiffness" (bending stiffness of segments
# 1.. relative to segment 0).
TERMS = ("stretch", "holes", "marker", "stiffness")


@dataclass(frozen=True)
class ModelSpec:
    """One candidate model: a name and the optional terms it fits."""

    name: str
    terms: frozenset[str] = frozenset()


# Simplest first, each adding a physical effect to the one before: the fit keeps the simplest
# whose cross-validated error is within a tolerance of the best (fit.choose).
# geometry: frame, lengths, tendon radii, a turn of each segment's tendon set, tendon offsets;
# stretch: + the cables' stretch ratio per segment; holes: + each tendon's own angle;
# marker: + the tracked point's offset from the tip; stiffness: + bending stiffness per segment.
CANDIDATES = (
    ModelSpec("geometry"),
    ModelSpec("stretch", frozenset({"stretch"})),
    ModelSpec("stretch+holes", frozenset({"stretch", "holes"})),
    ModelSpec("stretch+holes+marker", frozenset({"stretch", "holes", "marker"})),
    ModelSpec("stretch+holes+marker+stiffness", frozenset({"stretch", "holes", "marker", "stiffness"})),
)
MODELS = {spec.name: spec for spec in CANDIDATES}


@dataclass(frozen=True)
class Parameter:
    """One fitted number: where it goes, its nominal value, bounds and prior."""

    name: str  # what a report calls it, e.g. "segment 1 tendon radius"
    kind: str  # rotation, translation, length, radius, angle, offset, stretch, stiffness, marker
    index: int  # segment, tendon or axis number
    nominal: float
    lower: float
    upper: float
    prior: float  # standard deviation of the prior toward nominal
    unit: str  # how a report shows it: "mm", "deg" or "" (as is)

    def shown(self, value: float) -> float:
        return value * {"mm": 1e3, "deg": 180.0 / math.pi}.get(self.unit, 1.0)


# Kinds that change the tendon mechanics (and so the shape), and kinds that change where a
# shape's tip is seen; length does both.
_SHAPE_KINDS = {"length", "radius", "angle", "hole", "offset", "stretch", "stiffness"}
_VIEW_KINDS = {"length", "rotation", "translation", "marker"}


def rotation_matrix(vector) -> np.ndarray:
    """Rodrigues: the rotation by |vector| rad about vector."""
    v = np.asarray(vector, dtype=float)
    angle = float(np.linalg.norm(v))
    if angle < 1e-12:
        x, y, z = v
        return np.array([[1.0, -z, y], [z, 1.0, -x], [-y, x, 1.0]])
    k = v / angle
    cross = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(angle) * cross + (1.0 - math.cos(angle)) * cross @ cross


def rotation_vector(matrix: np.ndarray) -> np.ndarray:
    """The inverse of rotation_matrix (angle in [0, pi])."""
    m = np.asarray(matrix, dtype=float)
    cos = max(-1.0, min(1.0, (np.trace(m) - 1.0) / 2.0))
    angle = math.acos(cos)
    axis = np.array([m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]])
    if angle < 1e-9:
        return axis / 2.0
    if math.pi - angle < 1e-6:
        # Near a half turn the antisymmetric part vanishes: take the axis from the symmetric one.
        sym = (m + np.eye(3)) / 2.0
        k = np.sqrt(np.maximum(np.diag(sym), 0.0))
        i = int(np.argmax(k))
        k = sym[i] / k[i]
        return angle * k / np.linalg.norm(k)
    return angle * axis / (2.0 * math.sin(angle))


def kabsch(source: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotation R and translation t minimizing |R source + t - target| (rows are points)."""
    a_mean, b_mean = source.mean(axis=0), target.mean(axis=0)
    h = (source - a_mean).T @ (target - b_mean)
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(vt.T @ u.T)) or 1.0
    r = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    return r, b_mean - r @ a_mean


def robot_length(robot: Robot) -> float:
    return sum(seg.length for seg in robot.nominal_segments)


class CalibrationModel:
    """A nominal robot, a candidate model and an initial frame: parameters <-> calibrated robot."""

    def __init__(self, robot: Robot, spec: ModelSpec, frame: tuple[np.ndarray, np.ndarray]):
        if any(seg.extensible for seg in robot.nominal_segments):
            from tdcr.errors import UsageError
            raise UsageError(f"{robot.source}: calibrating extensible segments is not supported "
                             f"(their length is a joint, not a parameter)")
        self.nominal = replace(robot, segments=robot.nominal_segments, calibration=None, nominal=None)
        self.spec = spec
        self.frame_rotation = np.asarray(frame[0], dtype=float)  # the Kabsch start, refined by a rotation vector
        self.frame_translation = np.asarray(frame[1], dtype=float)
        self.parameters = self._parameters()
        self._cache: tuple | None = None

    def _parameters(self) -> list[Parameter]:
        segs = self.nominal.segments
        scale = robot_length(self.nominal)
        radius = float(np.mean([seg.tendon_radius for seg in segs]))
        out = [Parameter(f"frame rotation {a}", "rotation", i, 0.0, -math.pi, math.pi, 0.3, "deg")
               for i, a in enumerate("xyz")]
        out += [Parameter(f"frame translation {a}", "translation", i, float(self.frame_translation[i]),
                          float(self.frame_translation[i]) - 2 * scale, float(self.frame_translation[i]) + 2 * scale,
                          0.2 * scale, "mm") for i, a in enumerate("xyz")]
        for k, seg in enumerate(segs):
            # The sections' fold limit bounds a calibrated length as it bounds the nominal one.
            longest = 1.3 * seg.length
            if seg.sections:
                longest = min(longest, 0.999 * seg.sections * math.pi / seg.max_curvature)
            out.append(Parameter(f"segment {k} length", "length", k, seg.length, 0.7 * seg.length,
                                 longest, 0.02 * seg.length, "mm"))
            out.append(Parameter(f"segment {k} tendon radius", "radius", k, seg.tendon_radius,
                                 0.5 * seg.tendon_radius, min(1.5 * seg.tendon_radius, 0.999 / seg.max_curvature),
                                 0.1 * seg.tendon_radius, "mm"))
            if "holes" in self.spec.terms:
                # Each tendon's angle on its own ("tendon holes not where drawn"); segment 0's
                # common turn is the frame's rotation about z, which the weaker frame prior takes.
                first = sum(s.tendon_count for s in segs[:k])
                out += [Parameter(f"tendon {first + t} angle", "hole", first + t, 0.0, -math.radians(30),
                                  math.radians(30), math.radians(5), "deg") for t in range(seg.tendon_count)]
            elif k > 0:
                out.append(Parameter(f"segment {k} tendon angles", "angle", k, 0.0, -math.radians(30),
                                     math.radians(30), math.radians(5), "deg"))
            if "stretch" in self.spec.terms:
                out.append(Parameter(f"segment {k} cable stretch", "stretch", k, 0.0, 0.0, 3.0, 0.5, ""))
            if "stiffness" in self.spec.terms and k > 0:
                out.append(Parameter(f"segment {k} log bending stiffness", "stiffness", k, 0.0, -3.0, 3.0,
                                     1.0, ""))
        stroke = self.nominal.actuator.stroke
        limit = min(0.45 * stroke, 4.0 * radius)
        for i in range(self.nominal.actuator_count):
            out.append(Parameter(f"tendon {i} offset", "offset", i, 0.0, -limit, limit, 0.25 * radius, "mm"))
        if "marker" in self.spec.terms:
            out += [Parameter(f"tip marker {a}", "marker", i, 0.0, -0.2 * scale, 0.2 * scale, 2.0 * radius, "mm")
                    for i, a in enumerate("xyz")]
        return out

    # --- parameter vector <-> robot ---------------------------------------------------------

    @property
    def x0(self) -> np.ndarray:
        return np.array([p.nominal for p in self.parameters])

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return np.array([p.lower for p in self.parameters]), np.array([p.upper for p in self.parameters])

    @property
    def priors(self) -> np.ndarray:
        return np.array([p.prior for p in self.parameters])

    def values(self, x) -> dict[str, dict[int, float]]:
        out: dict[str, dict[int, float]] = {}
        for p, v in zip(self.parameters, x):
            out.setdefault(p.kind, {})[p.index] = float(v)
        return out

    def robot(self, x) -> Robot:
        """The calibrated robot for parameter vector x (nominal segments kept as `nominal`)."""
        v = self.values(x)
        segments = []
        first = 0
        for k, seg in enumerate(self.nominal.segments):
            length = v["length"][k]
            turn = v.get("angle", {}).get(k, 0.0)
            holes = v.get("hole", {})
            angles = tuple(a + turn + holes.get(first + t, 0.0) for t, a in enumerate(seg.tendon_angles))
            first += seg.tendon_count
            segments.append(replace(seg, length=length, length_min=length, length_max=length,
                                    tendon_radius=v["radius"][k], tendon_angles=angles))
        count = len(segments)
        rotation = self.frame_rotation @ rotation_matrix([v["rotation"][i] for i in range(3)])
        calibration = Calibration(
            tendon_offsets=tuple(v["offset"][i] for i in range(self.nominal.actuator_count)),
            tendon_stretch=tuple(v.get("stretch", {}).get(k, 0.0) for k in range(count)),
            bending_stiffness=tuple(math.exp(v.get("stiffness", {}).get(k, 0.0)) for k in range(count)),
            frame_rotation=tuple(float(a) for a in rotation_vector(rotation)),
            frame_translation=tuple(v["translation"][i] for i in range(3)),
            tip_marker=tuple(v.get("marker", {}).get(i, 0.0) for i in range(3)),
            model=self.spec.name,
        )
        return replace(self.nominal, segments=tuple(segments), calibration=calibration,
                       nominal=self.nominal.segments)

    # --- prediction -------------------------------------------------------------------------

    def predict(self, x, pulls: np.ndarray) -> np.ndarray:
        """Measured-frame tips (M, 3), m, for pulls (M, actuators), m."""
        return self._solve(np.asarray(x, dtype=float), pulls)[0]

    def jacobian(self, x, pulls: np.ndarray) -> np.ndarray:
        """d(tips)/dx (M, 3, P). The shape b minimizes the energy, so its derivative comes from
        the implicit function theorem, db/dx = -H^-1 d(dE/db)/dx, with H the energy's Hessian;
        d(dE/db)/dx and the view's derivatives are differences at the fixed shape, which need no
        new minimization (the costly part)."""
        x = np.asarray(x, dtype=float)
        tips, b, hessian, robot = self._solve(x, pulls)
        m, n = b.shape[0], b.shape[1]
        mech = TendonMechanics.of(robot)
        pulls_past = pulls - np.array(robot.calibration.tendon_offsets)[None, :]
        taut = pulls_past - shortening(mech, b)[0] > 0.0  # the solution's active set, kept
        gradient = energy_gradient(mech, b, pulls_past, taut)
        # d(view)/db: every bend component's difference in one batch (FK per call costs more in
        # numpy's overhead than in arithmetic).
        step_b = 1e-7
        moved = np.repeat(b.reshape(1, m, -1), 2 * n, axis=0)
        moved[np.arange(2 * n), :, np.arange(2 * n)] += step_b
        view = (_view(robot, moved.reshape(2 * n * m, n, 2)).reshape(2 * n, m, 3) - tips[None]) / step_b
        view = view.transpose(1, 2, 0)  # (M, 3, 2N)
        shape_rhs = np.zeros((m, 2 * n, len(x)))
        direct = np.zeros((m, 3, len(x)))
        tip_in_base = _tip(robot, b)
        _, grad = shortening(mech, b)
        springs = mech.springs
        for j, p in enumerate(self.parameters):
            h = 1e-6 * p.prior
            if p.kind == "offset":
                # e_i = pull_i - offset_i enters dE/db as -c_i e_i dg_i/db (while taut): exact.
                g_i = grad[p.index] if grad.ndim == 2 else grad[:, p.index, :]
                shape_rhs[:, :, j] = springs[p.index] * taut[:, p.index, None] * g_i
                continue
            moved_x = x.copy()
            moved_x[j] += h
            moved_robot = self.robot(moved_x)
            if p.kind in _SHAPE_KINDS:
                moved_mech = TendonMechanics.of(moved_robot)
                moved_pulls = pulls - np.array(moved_robot.calibration.tendon_offsets)[None, :]
                shape_rhs[:, :, j] = (energy_gradient(moved_mech, b, moved_pulls, taut) - gradient) / h
            if p.kind in ("rotation", "translation"):
                # The frame moves a tip already computed: no FK needed.
                direct[:, :, j] = (_framed(moved_robot, tip_in_base) - tips) / h
            elif p.kind in _VIEW_KINDS:
                direct[:, :, j] = (_view(moved_robot, b) - tips) / h
        db = -np.linalg.solve(hessian, shape_rhs)
        return np.einsum("mic,mcj->mij", view, db) + direct

    def _solve(self, x: np.ndarray, pulls: np.ndarray):
        cache = self._cache
        if cache is not None and cache[0] is pulls and np.array_equal(cache[1], x):
            return cache[2]
        robot = self.robot(x)
        start = cache[2][1] if cache is not None and cache[0] is pulls else None
        b, hessian = shape_of(robot, pulls, start)
        result = (_view(robot, b), b, hessian, robot)
        self._cache = (pulls, x.copy(), result)
        return result


def shape_of(robot: Robot, pulls: np.ndarray, start: np.ndarray | None = None):
    """Shapes b (M, N, 2) and the energy Hessians for pulls past home (M, actuators), m."""
    offsets = np.array(robot.calibration.tendon_offsets if robot.calibration else
                       (0.0,) * robot.actuator_count)
    return solve_shapes(TendonMechanics.of(robot), np.asarray(pulls, dtype=float) - offsets[None, :], start)


def _tip(robot: Robot, b: np.ndarray) -> np.ndarray:
    """The tracked point of shapes b (M, N, 2) in the base frame: the tip, plus the marker."""
    lengths = np.array([seg.length for seg in robot.segments])
    position, rotation = batch_forward(b[:, :, 0], b[:, :, 1], lengths)
    cal = robot.calibration
    if cal is not None and any(cal.tip_marker):
        position = position + np.einsum("mij,j->mi", rotation, np.array(cal.tip_marker))
    return position


def _framed(robot: Robot, points: np.ndarray) -> np.ndarray:
    """Base-frame points in the tracker's frame."""
    cal = robot.calibration
    if cal is None:
        return points
    return points @ rotation_matrix(cal.frame_rotation).T + np.array(cal.frame_translation)[None, :]


def _view(robot: Robot, b: np.ndarray) -> np.ndarray:
    """Where the tracker sees the tracked point of shapes b (M, N, 2)."""
    return _framed(robot, _tip(robot, b))


def predict_tips(robot: Robot, pulls: np.ndarray) -> np.ndarray:
    """Where a (calibrated) robot file says the tracker sees the tip for each row of pulls, m."""
    b, _ = shape_of(robot, pulls)
    return _view(robot, b)


def initial_frame(robot: Robot, pulls: np.ndarray, tips: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The tracker frame that best aligns the nominal model's tips with the measured ones
    (Kabsch on the rows where every axis is measured; with fewer than 3 axes, the identity and
    the mean offset)."""
    nominal = replace(robot, segments=robot.nominal_segments, calibration=None, nominal=None)
    predicted = predict_tips(nominal, pulls)
    full = np.all(np.isfinite(tips), axis=1)
    if full.sum() >= 3:
        return kabsch(predicted[full], tips[full])
    difference = tips - predicted
    seen = np.isfinite(difference)
    offset = np.where(seen, difference, 0.0).sum(axis=0) / np.maximum(seen.sum(axis=0), 1)
    return np.eye(3), offset
