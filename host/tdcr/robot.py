"""Robot description: load a TOML file into validated, immutable dataclasses (docs/robot.md)."""

from __future__ import annotations

import math
import pathlib
import tomllib
from dataclasses import dataclass, replace
from importlib import resources
from typing import Any, Callable

from tdcr.errors import RobotFileError

DEFAULT_ROBOT = "prototype"
_BUILTIN_DIR = "robots"


@dataclass(frozen=True)
class Actuator:
    """The linear actuator that pulls every cable (all actuators of a robot are the same model)."""

    stroke: float  # m, usable travel 0..stroke
    max_speed: float  # m/s, rated no-load speed
    home_position: float  # m, actuator position when the robot is straight at nominal lengths
    max_pull_force: float  # N
    max_push_force: float  # N
    # m/s^2; None = max_speed reached in DEFAULT_ACCELERATION_TIME (the file may say otherwise)
    max_acceleration: float | None = None

    @property
    def acceleration_limit(self) -> float:
        """m/s^2: the file's max_acceleration, else rated speed within DEFAULT_ACCELERATION_TIME."""
        if self.max_acceleration is not None:
            return self.max_acceleration
        return self.max_speed / DEFAULT_ACCELERATION_TIME


# A DC gear motor on a lead screw (the seed's ECO-WORTHY actuators) spins up in tens of
# milliseconds; 0.1 s to rated speed is a conservative assumption a real actuator should confirm
# (the sim plant's time constant is 0.05 s). Set max_acceleration in the robot file to override.
DEFAULT_ACCELERATION_TIME = 0.1  # s


@dataclass(frozen=True)
class Segment:
    """One constant-curvature segment and the tendons that terminate at its tip."""

    length: float  # m, nominal backbone length s (the straight, home length)
    tendon_radius: float  # m, distance d of this segment's tendons from the backbone
    sections: int  # spacer sections n; 0 = continuous backbone
    tendon_angles: tuple[float, ...]  # rad, angle of each tendon about z from x
    extensible: bool
    max_curvature: float  # 1/m
    length_min: float  # m, equal to length when inextensible
    length_max: float  # m, equal to length when inextensible

    @property
    def tendon_count(self) -> int:
        return len(self.tendon_angles)


# The firmware drives whole segments of 3 tendons: 3 actuator channels per segment, one or two
# segments per board (ACT_COUNT 3 or 6); CTRL_INDEX (component id 25 + index) stays <= 73.
TENDONS_PER_CONTROLLER_SEGMENT = 3
MAX_SEGMENTS_PER_CONTROLLER = 2
MAX_CONTROLLERS = 74
CABLE_PULLS = ("retract", "extend")


@dataclass(frozen=True)
class ControllerConfig:
    """One segment controller board: which segments it drives and how its actuators are mounted.

    Channel 3 j + k (0-based; parameter ACT<3j+k+1>_*) pulls tendon k of the controller's j-th
    segment, tendons in the order of that segment's tendon_angles_deg.
    """

    index: int  # CTRL_INDEX: its position among the controllers; component id = 25 + index
    segments: tuple[int, ...]  # robot segment numbers, 0 = base, consecutive
    connection: str | None = None  # pymavlink connection string; None = the running sim
    cable_pull: str = "retract"  # which stroke direction shortens the cable
    encoder_reversed: tuple[bool, ...] | None = None  # per channel; None = leave the board's setting

    @property
    def actuators(self) -> int:
        return TENDONS_PER_CONTROLLER_SEGMENT * len(self.segments)


@dataclass(frozen=True)
class Calibration:
    """What `tdcr calibrate fit` found beyond the segments' geometry ([calibration], docs/robot.md).

    The calibrated geometry (lengths, tendon radii and angles) replaces the file's in
    Robot.segments, so every kinematic caller uses it; the rest lives here. All of it is the
    host's: the controllers keep the nominal [[segments]] (Robot.nominal_segments).
    """

    tendon_offsets: tuple[float, ...]  # m per actuator: pull past home at which the tendon is just taut, straight
    tendon_stretch: tuple[float, ...]  # per segment: cable stretch per unit of bending shortening (0 = none)
    bending_stiffness: tuple[float, ...]  # per segment: EI relative to segment 0
    frame_rotation: tuple[float, float, float] = (0.0, 0.0, 0.0)  # rad, rotation vector, base -> measurement frame
    frame_translation: tuple[float, float, float] = (0.0, 0.0, 0.0)  # m, the base's origin in the measurement frame
    tip_marker: tuple[float, float, float] = (0.0, 0.0, 0.0)  # m, the tracked point in the tip frame
    model: str = ""  # which candidate model the fit chose


@dataclass(frozen=True)
class Plant:
    """The sim's hidden truth ([plant], docs/robot.md): the robot as it really is, which only
    `tdcr sim` uses (its actuators and its simulated tracker, tdcr/sim_tracker.py) and a
    calibration should find. Every other command ignores it.
    """

    segments: tuple[Segment, ...]  # the real geometry (the nominal [[segments]] where not given)
    calibration: Calibration  # the real offsets, stretch, stiffness, tracker frame and marker
    tracker_noise: float = 0.0003  # m, standard deviation per axis of the simulated tracker
    backlash: float = 0.0  # m, actuator backlash (the sim's --backlash)
    deadband: float | None = None  # static friction: |duty| below which a motor does not turn; None = the sim's
    encoder_noise: float = 0.0  # encoder count jitter, counts peak to peak (the sim's --noise)

    def robot(self, nominal: "Robot") -> "Robot":
        """The robot as the plant really is: a calibrated robot whose calibration is the truth."""
        return replace(nominal, segments=self.segments, calibration=self.calibration,
                       nominal=nominal.nominal_segments, plant=None)


@dataclass(frozen=True)
class Robot:
    """A serial chain of segments, base to tip, and the actuator model pulling their cables."""

    name: str
    segments: tuple[Segment, ...]  # the kinematic model: calibrated geometry when calibrated
    actuator: Actuator
    source: str = "<memory>"  # where it was loaded from, for messages
    controllers: tuple[ControllerConfig, ...] = ()  # as written in the file; () = none given
    calibration: Calibration | None = None
    # The [[segments]] as written: what the controllers store and report (provision, match checks)
    # and what the cables' home lengths are measured from. None = the same as segments.
    nominal: tuple[Segment, ...] | None = None
    tendon_diameter: float | None = None  # m, the cables'; None: not given (holes >= 1 mm apart)
    plant: Plant | None = None  # the sim's hidden truth ([plant]); only `tdcr sim` reads it
    signing_key: pathlib.Path | None = None  # the file's signing_key, resolved; None = the default path

    @property
    def nominal_segments(self) -> tuple[Segment, ...]:
        return self.segments if self.nominal is None else self.nominal

    @property
    def actuator_count(self) -> int:
        return sum(seg.tendon_count for seg in self.segments)

    def controller_configs(self) -> tuple[ControllerConfig, ...]:
        """The controllers of the file, or by default one 3-actuator controller per segment."""
        if self.controllers:
            return self.controllers
        return tuple(ControllerConfig(index=k, segments=(k,)) for k in range(len(self.segments)))

    def controller_of(self, segment: int) -> ControllerConfig:
        for config in self.controller_configs():
            if segment in config.segments:
                return config
        raise RobotFileError(f"{self.source}: the robot has no segment {segment} "
                             f"(segments 0..{len(self.segments) - 1}, 0 = base)")


# ---------------------------------------------------------------------------------------------
# Schema. Each key: (required, parse function, what is expected). A parse function returns the
# value or raises _Bad(expected). Adding a key is one line here plus its check.


class _Bad(Exception):
    """A value that fails its check; the message says what was expected."""


def _number(value: Any, what: str) -> float:
    # bool is an int subclass in Python; `true` is not a length.
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise _Bad(what)
    return float(value)


def _positive(what: str) -> Callable[[Any], float]:
    def parse(value: Any) -> float:
        number = _number(value, what)
        if number <= 0:
            raise _Bad(what)
        return number

    return parse


def _string(value: Any) -> str:
    if not isinstance(value, str):
        raise _Bad("a string")
    return value


def _boolean(value: Any) -> bool:
    if not isinstance(value, bool):
        raise _Bad("true or false")
    return value


def _sections(value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise _Bad("an integer >= 0 (0 = continuous backbone)")
    return value


def _tendon_angles(value: Any) -> tuple[float, ...]:
    what = "a list of at least 3 distinct angles in degrees, not all within one half-plane"
    if not isinstance(value, list) or len(value) < 3:
        raise _Bad(what)
    angles = [_number(a, what) for a in value]
    wrapped = sorted(a % 360.0 for a in angles)
    gaps = [b - a for a, b in zip(wrapped, wrapped[1:])] + [wrapped[0] + 360.0 - wrapped[-1]]
    # Cables only pull: to bend in every direction the tendons must surround the backbone,
    # i.e. no gap between neighbours may reach 180 deg. Coincident tendons are a typo.
    if min(gaps) < 1e-9 or max(gaps) >= 180.0:
        raise _Bad(what)
    # One convention everywhere: -30 and 330 are the same hole, and the controllers store 0..360.
    return tuple(math.radians(a % 360.0) for a in angles)


# Without a tendon_diameter, holes closer than this (centre to centre) are refused: they overlap
# for any cable a lab would use (the ftdcr v4's nearest holes are 1.06 mm apart, 0.2 mm cables).
MIN_HOLE_SPACING_DEFAULT = 0.001  # m
HOLE_SPACING_PER_DIAMETER = 2.0  # with a tendon_diameter: a wall as thick as the cable between holes


def hole_spacing(tendon_diameter: float | None) -> float:
    """The least distance (m) allowed between the centres of two tendon holes in one disk."""
    if tendon_diameter is None:
        return MIN_HOLE_SPACING_DEFAULT
    return HOLE_SPACING_PER_DIAMETER * tendon_diameter


def hole_conflict(segments, spacing: float) -> str | None:
    """The first pair of tendon holes closer than `spacing` in some disk, in words, or None.

    A segment's tendons run through the disks of every proximal segment, so the disks of segment
    j carry the holes of every tendon of segments j..N-1, each at its own radius and angle: every
    pair of tendons meets in the disks of the more proximal of their two segments."""
    holes = [(k, t, seg.tendon_radius, angle) for k, seg in enumerate(segments)
             for t, angle in enumerate(seg.tendon_angles)]
    for i, (k1, t1, r1, a1) in enumerate(holes):
        for k2, t2, r2, a2 in holes[i + 1:]:
            distance = math.hypot(r1 * math.cos(a1) - r2 * math.cos(a2), r1 * math.sin(a1) - r2 * math.sin(a2))
            if distance < spacing:
                return (f"tendon {t2} of segment {k2} ({math.degrees(a2):.4g} deg, radius {r2 * 1000:.4g} mm) "
                        f"passes {distance * 1000:.2f} mm from tendon {t1} of segment {k1} "
                        f"({math.degrees(a1):.4g} deg, radius {r1 * 1000:.4g} mm) in the disks of segment "
                        f"{k1}: holes need {spacing * 1000:.3g} mm between centres")
    return None


def _segment_numbers(value: Any) -> tuple[int, ...]:
    what = (f"a list of 1 to {MAX_SEGMENTS_PER_CONTROLLER} consecutive segment numbers "
            f"(0 = base), e.g. [0] or [0, 1]")
    if not isinstance(value, list) or not 1 <= len(value) <= MAX_SEGMENTS_PER_CONTROLLER:
        raise _Bad(what)
    if any(isinstance(v, bool) or not isinstance(v, int) or v < 0 for v in value):
        raise _Bad(what)
    if any(b != a + 1 for a, b in zip(value, value[1:])):
        raise _Bad(what)  # the firmware drives segments SEG_INDEX and SEG_INDEX + 1
    return tuple(value)


def _actuator_count(value: Any) -> int:
    if isinstance(value, bool) or value not in (3, 6):
        raise _Bad("3 (one segment) or 6 (two segments)")
    return value


def _connection(value: Any) -> str:
    if not isinstance(value, str) or not value.strip():
        raise _Bad("a pymavlink connection string, e.g. \"/dev/ttyACM0,115200\" or \"udpout:127.0.0.1:14561\"")
    return value.strip()


def _cable_pull(value: Any) -> str:
    if value not in CABLE_PULLS:
        raise _Bad("\"retract\" (retracting the actuator shortens the cable) or \"extend\"")
    return value


def _booleans(value: Any) -> tuple[bool, ...]:
    if not isinstance(value, list) or not all(isinstance(v, bool) for v in value):
        raise _Bad("a list of true/false, one per actuator channel")
    return tuple(value)


_TOP_KEYS: dict[str, tuple[bool, str]] = {
    "name": (False, "a string"),
    "description": (False, "a string"),
    "actuator": (True, "a table [actuator]"),
    "segments": (True, "one or more [[segments]] tables"),
    "controllers": (False, "[[controllers]] tables, one per segment controller board"),
    "calibration": (False, "a table [calibration] written by `tdcr calibrate fit`"),
    "tendon_diameter": (False, "the cables' diameter > 0 in m (tendon holes are then kept 2 diameters "
                               "apart, centre to centre)"),
    "plant": (False, "a table [plant]: the sim's hidden truth"),
    "signing_key": (False, "the path of the robot's MAVLink signing key file, relative to the robot file "
                           "(default: ~/.config/tdcr/keys/<name>.key; docs/signing.md)"),
}

_ACTUATOR_KEYS: dict[str, tuple[bool, Callable[[Any], Any]]] = {
    "stroke": (True, _positive("a stroke > 0 in m")),
    "max_speed": (True, _positive("a speed > 0 in m/s")),
    "home_position": (True, _positive("a position > 0 in m, below stroke")),
    "max_pull_force": (True, _positive("a force > 0 in N")),
    "max_push_force": (True, _positive("a force > 0 in N")),
    "max_acceleration": (False, _positive("an acceleration > 0 in m/s^2")),
}

_SEGMENT_KEYS: dict[str, tuple[bool, Callable[[Any], Any]]] = {
    "length": (True, _positive("a length > 0 in m")),
    "tendon_radius": (True, _positive("a radius > 0 in m, below 1/max_curvature")),
    "sections": (True, _sections),
    "tendon_angles_deg": (False, _tendon_angles),
    "extensible": (False, _boolean),
    "max_curvature": (True, _positive("a curvature > 0 in 1/m")),
    "length_min": (False, _positive("a length > 0 in m, at most length")),
    "length_max": (False, _positive("a length in m, at least length")),
}

_CONTROLLER_KEYS: dict[str, tuple[bool, Callable[[Any], Any]]] = {
    "segments": (True, _segment_numbers),
    "actuators": (False, _actuator_count),
    "connection": (False, _connection),
    "cable_pull": (False, _cable_pull),
    "encoder_reversed": (False, _booleans),
}

def _vector3(what: str) -> Callable[[Any], tuple[float, float, float]]:
    def parse(value: Any) -> tuple[float, float, float]:
        if not isinstance(value, list) or len(value) != 3:
            raise _Bad(what)
        return tuple(_number(v, what) for v in value)

    return parse


def _numbers(value: Any) -> tuple[float, ...]:
    what = "a list of numbers, one per tendon of the segment"
    if not isinstance(value, list) or not value:
        raise _Bad(what)
    return tuple(_number(v, what) for v in value)


def _non_negative(what: str) -> Callable[[Any], float]:
    def parse(value: Any) -> float:
        number = _number(value, what)
        if number < 0:
            raise _Bad(what)
        return number

    return parse


def _name(value: Any) -> str:
    if not isinstance(value, str):
        raise _Bad("a string")
    return value


_CALIBRATION_KEYS: dict[str, tuple[bool, Callable[[Any], Any]]] = {
    "model": (False, _name),
    "frame_rotation_deg": (False, _vector3("a rotation vector [x, y, z] in degrees")),
    "frame_translation": (False, _vector3("a position [x, y, z] in m")),
    "tip_marker": (False, _vector3("a position [x, y, z] in m in the tip frame")),
    "segments": (True, lambda v: v),  # checked table by table below
}

_CALIBRATED_SEGMENT_KEYS: dict[str, tuple[bool, Callable[[Any], Any]]] = {
    "length": (False, _positive("a calibrated length > 0 in m")),
    "tendon_radius": (False, _positive("a calibrated radius > 0 in m, below 1/max_curvature")),
    "tendon_angles_deg": (False, _tendon_angles),
    "tendon_offsets": (False, _numbers),
    "tendon_stretch": (False, _non_negative("a stretch ratio >= 0 (0 = inextensible cables)")),
    "bending_stiffness": (False, _positive("a bending stiffness > 0 relative to segment 0")),
}

def _fraction(value: Any) -> float:
    number = _number(value, "a fraction of full duty in [0, 0.9]")
    if not 0 <= number <= 0.9:
        raise _Bad("a fraction of full duty in [0, 0.9]")
    return number


def _at_most(limit: float, what: str) -> Callable[[Any], float]:
    def parse(value: Any) -> float:
        number = _non_negative(what)(value)
        if number > limit:
            raise _Bad(what)
        return number

    return parse


# [plant]: the truth [calibration] describes, plus what only a sim has (its tracker's noise, the
# actuators' imperfections); the limits are the sim firmware's own (tdcr-sim --help).
_PLANT_KEYS: dict[str, tuple[bool, Callable[[Any], Any]]] = {
    **{key: spec for key, spec in _CALIBRATION_KEYS.items() if key not in ("model", "segments")},
    "tracker_noise": (False, _at_most(0.01, "a standard deviation in m, 0 to 0.01")),
    "backlash": (False, _at_most(0.01, "a backlash in m, 0 to 0.01")),
    "deadband": (False, _fraction),
    "encoder_noise": (False, _at_most(100.0, "encoder count jitter, 0 to 100 counts peak to peak")),
    "segments": (False, lambda v: v),  # checked table by table, like [[calibration.segments]]
}

DEFAULT_TENDON_ANGLES_DEG = (90.0, 210.0, 330.0)  # design.md section 2, the seed's Eq. 7


class _Reader:
    """Validates one parsed file; every error names the file, the key and what is expected."""

    def __init__(self, source: str):
        self.source = source

    def fail(self, where: str, key: str, expected: str, got: Any = None) -> RobotFileError:
        got_text = "" if got is None else f", got {got!r}"
        return RobotFileError(f"{self.source}: {where}key '{key}': expected {expected}{got_text}")

    def table(self, data: dict, schema: dict, where: str) -> dict[str, Any]:
        unknown = sorted(set(data) - set(schema))
        if unknown:
            raise self.fail(where, unknown[0], "one of " + ", ".join(schema), "unknown key")
        values = {}
        for key, (required, parse) in schema.items():
            if key not in data:
                if required:
                    raise self.fail(where, key, _expected(parse), "nothing (missing key)")
                continue
            try:
                values[key] = parse(data[key])
            except _Bad as bad:
                raise self.fail(where, key, str(bad), data[key]) from None
        return values

    def actuator(self, data: Any) -> Actuator:
        if not isinstance(data, dict):
            raise self.fail("", "actuator", "a table [actuator]", data)
        values = self.table(data, _ACTUATOR_KEYS, "[actuator] ")
        if values["home_position"] >= values["stroke"]:
            raise self.fail(
                "[actuator] ", "home_position",
                f"a position below stroke = {values['stroke']} m", values["home_position"],
            )
        return Actuator(**values)

    def segment(self, data: Any, number: int) -> Segment:
        where = f"segment {number} ([[segments]] table), "
        if not isinstance(data, dict):
            raise self.fail("", "segments", "an array of tables [[segments]]", data)
        values = self.table(data, _SEGMENT_KEYS, where)
        length = values["length"]
        max_curvature = values["max_curvature"]
        extensible = values.get("extensible", False)
        if values["tendon_radius"] >= 1.0 / max_curvature:
            # A tendon farther out than the tightest bend radius would cross the backbone.
            raise self.fail(
                where, "tendon_radius",
                f"a radius below 1/max_curvature = {1.0 / max_curvature:.6g} m",
                values["tendon_radius"],
            )
        if not extensible:
            for key in ("length_min", "length_max"):
                if key in values:
                    raise self.fail(where, key, "no length range unless extensible = true", values[key])
        length_min = values.get("length_min", length)
        length_max = values.get("length_max", length)
        if length_min > length:
            raise self.fail(where, "length_min", f"at most length = {length} m", length_min)
        if length_max < length:
            raise self.fail(where, "length_max", f"at least length = {length} m", length_max)
        sections = values["sections"]
        if sections > 0 and max_curvature * length_max >= sections * math.pi:
            # Each spacer joint bends by theta / n; at pi the disks would fold onto each other
            # and the n-section tendon map stops being invertible.
            raise self.fail(
                where, "max_curvature",
                f"a curvature below sections * pi / length = {sections * math.pi / length_max:.6g} 1/m",
                max_curvature,
            )
        angles = values.get("tendon_angles_deg")
        if angles is None:
            angles = tuple(math.radians(a) for a in DEFAULT_TENDON_ANGLES_DEG)
        return Segment(
            length=length,
            tendon_radius=values["tendon_radius"],
            sections=sections,
            tendon_angles=angles,
            extensible=extensible,
            max_curvature=max_curvature,
            length_min=length_min,
            length_max=length_max,
        )

    def controller(self, data: Any, number: int, segments: tuple[Segment, ...]) -> ControllerConfig:
        where = f"controller {number} ([[controllers]] table), "
        if not isinstance(data, dict):
            raise self.fail("", "controllers", "an array of tables [[controllers]]", data)
        values = self.table(data, _CONTROLLER_KEYS, where)
        served = values["segments"]
        for k in served:
            if k >= len(segments):
                raise self.fail(where, "segments",
                                f"segment numbers 0..{len(segments) - 1} (the file has "
                                f"{len(segments)} [[segments]], 0 = base)", list(served))
            if segments[k].tendon_count != TENDONS_PER_CONTROLLER_SEGMENT:
                raise self.fail(where, "segments",
                                f"segments of {TENDONS_PER_CONTROLLER_SEGMENT} tendons (the firmware "
                                f"drives 3 per segment; segment {k} has {segments[k].tendon_count})",
                                list(served))
        actuators = TENDONS_PER_CONTROLLER_SEGMENT * len(served)
        if values.get("actuators", actuators) != actuators:
            raise self.fail(where, "actuators",
                            f"{actuators} for {len(served)} segment(s) (3 per segment)", values["actuators"])
        reversed_ = values.get("encoder_reversed")
        if reversed_ is not None and len(reversed_) != actuators:
            raise self.fail(where, "encoder_reversed", f"{actuators} entries, one per channel",
                            list(reversed_))
        return ControllerConfig(index=number, segments=served, connection=values.get("connection"),
                                cable_pull=values.get("cable_pull", "retract"),
                                encoder_reversed=reversed_)

    def controllers(self, data: Any, segments: tuple[Segment, ...]) -> tuple[ControllerConfig, ...]:
        if not isinstance(data, list) or not data:
            raise self.fail("", "controllers", _TOP_KEYS["controllers"][1], data)
        if len(data) > MAX_CONTROLLERS:
            raise self.fail("", "controllers", f"at most {MAX_CONTROLLERS} controllers", len(data))
        configs = tuple(self.controller(c, i, segments) for i, c in enumerate(data))
        owner: dict[int, int] = {}
        for config in configs:
            for k in config.segments:
                if k in owner:
                    raise self.fail(f"[[controllers]] {config.index + 1}, ", "segments",
                                    f"segments no other controller drives (segment {k} is "
                                    f"already driven by controller {owner[k]} of [[controllers]])", list(config.segments))
                owner[k] = config.index
        missing = [k for k in range(len(segments)) if k not in owner]
        if missing:
            raise self.fail("", "controllers", f"a controller for every segment (none drives segment "
                            f"{', '.join(map(str, missing))})", "incomplete [[controllers]]")
        return configs

    def calibration(self, data: Any, segments: tuple[Segment, ...], actuator: Actuator,
                    name: str = "calibration", keys: dict = _CALIBRATION_KEYS
                    ) -> tuple[tuple[Segment, ...], Calibration, dict[str, Any]]:
        """The calibrated segments (geometry replaced), the rest of [calibration] and its values
        as parsed; name and keys: another table of the same form ([plant])."""
        if not isinstance(data, dict):
            raise self.fail("", name, _TOP_KEYS[name][1], data)
        values = self.table(data, keys, f"[{name}] ")
        tables = values.get("segments", [{} for _ in segments])
        if not isinstance(tables, list) or len(tables) != len(segments):
            again = ("a calibration of another chain does not apply: fit it again" if name == "calibration"
                     else "a plant of another chain does not apply")
            raise self.fail(f"[{name}] ", "segments",
                            f"{len(segments)} [[{name}.segments]] tables, one per [[segments]] ({again})",
                            f"{len(tables) if isinstance(tables, list) else tables}")
        calibrated, offsets, stretch, stiffness = [], [], [], []
        for k, (table, seg) in enumerate(zip(tables, segments)):
            where = f"segment {k} ([[{name}.segments]] table), "
            if not isinstance(table, dict):
                raise self.fail(f"[{name}] ", "segments", f"an array of tables [[{name}.segments]]", table)
            cal = self.table(table, _CALIBRATED_SEGMENT_KEYS, where)
            if seg.extensible:
                # The tendon mechanics holds each segment at its length; an extensible one's
                # length is a joint, which it does not model.
                raise self.fail(f"[{name}] ", "segments", "inextensible segments only (the tendon "
                                f"mechanics holds each segment at its length; segment {k} is extensible)",
                                f"a {name} of an extensible segment")
            length = cal.get("length", seg.length)
            radius = cal.get("tendon_radius", seg.tendon_radius)
            if radius >= 1.0 / seg.max_curvature:
                raise self.fail(where, "tendon_radius", f"a radius below 1/max_curvature = "
                                f"{1.0 / seg.max_curvature:.6g} m", radius)
            if seg.sections > 0 and seg.max_curvature * length >= seg.sections * math.pi:
                raise self.fail(where, "length", f"a length below sections * pi / max_curvature = "
                                f"{seg.sections * math.pi / seg.max_curvature:.6g} m", length)
            angles = cal.get("tendon_angles_deg", seg.tendon_angles)
            for key, count in (("tendon_angles_deg", len(angles)), ("tendon_offsets", len(cal.get("tendon_offsets", angles)))):
                if count != seg.tendon_count:
                    raise self.fail(where, key, f"{seg.tendon_count} values, one per tendon of segment {k}",
                                    table[key])
            own_offsets = cal.get("tendon_offsets", (0.0,) * seg.tendon_count)
            if any(abs(o) >= actuator.stroke for o in own_offsets):
                raise self.fail(where, "tendon_offsets", f"offsets smaller than the stroke ({actuator.stroke} m)",
                                table["tendon_offsets"])
            offsets.extend(own_offsets)
            stretch.append(cal.get("tendon_stretch", 0.0))
            stiffness.append(cal.get("bending_stiffness", 1.0))
            calibrated.append(replace(seg, length=length, length_min=length, length_max=length,
                                      tendon_radius=radius, tendon_angles=angles))
        rotation = tuple(math.radians(a) for a in values.get("frame_rotation_deg", (0.0, 0.0, 0.0)))
        return tuple(calibrated), Calibration(
            tendon_offsets=tuple(offsets), tendon_stretch=tuple(stretch), bending_stiffness=tuple(stiffness),
            frame_rotation=rotation, frame_translation=values.get("frame_translation", (0.0, 0.0, 0.0)),
            tip_marker=values.get("tip_marker", (0.0, 0.0, 0.0)), model=values.get("model", ""),
        ), values

    def plant(self, data: Any, segments: tuple[Segment, ...], actuator: Actuator) -> Plant:
        real, truth, values = self.calibration(data, segments, actuator, "plant", _PLANT_KEYS)
        return Plant(segments=real, calibration=replace(truth, model="plant"),
                     tracker_noise=values.get("tracker_noise", Plant.tracker_noise),
                     backlash=values.get("backlash", 0.0), deadband=values.get("deadband"),
                     encoder_noise=values.get("encoder_noise", 0.0))



    def robot(self, data: dict, default_name: str) -> Robot:
        unknown = sorted(set(data) - set(_TOP_KEYS))
        if unknown:
            raise self.fail("", unknown[0], "one of " + ", ".join(_TOP_KEYS), "unknown key")
        for key, (required, expected) in _TOP_KEYS.items():
            if required and key not in data:
                raise self.fail("", key, expected, "nothing (missing key)")
        for key in ("name", "description"):
            if key in data and not isinstance(data[key], str):
                raise self.fail("", key, "a string", data[key])
        segments = data["segments"]
        if not isinstance(segments, list) or not segments:
            raise self.fail("", "segments", _TOP_KEYS["segments"][1], segments)
        parsed = tuple(self.segment(seg, i) for i, seg in enumerate(segments))
        diameter = None
        if "tendon_diameter" in data:
            diameter = data["tendon_diameter"]
            if isinstance(diameter, bool) or not isinstance(diameter, (int, float)) or not 0 < diameter < 0.05:
                raise self.fail("", "tendon_diameter", _TOP_KEYS["tendon_diameter"][1], diameter)
            diameter = float(diameter)
        conflict = hole_conflict(parsed, hole_spacing(diameter))
        if conflict:
            raise RobotFileError(f"{self.source}: [[segments]] tendon holes collide: {conflict}; change "
                                 f"tendon_angles_deg (or tendon_radius) of a segment")
        controllers = self.controllers(data["controllers"], parsed) if "controllers" in data else ()
        actuator = self.actuator(data["actuator"])
        calibrated, calibration = parsed, None
        if "calibration" in data:
            calibrated, calibration, _ = self.calibration(data["calibration"], parsed, actuator)
        plant = self.plant(data["plant"], parsed, actuator) if "plant" in data else None
        signing_key = None
        if "signing_key" in data:
            value = data["signing_key"]
            if not isinstance(value, str) or not value.strip():
                raise self.fail("", "signing_key", _TOP_KEYS["signing_key"][1], value)
            signing_key = pathlib.Path(value).expanduser()
            if not signing_key.is_absolute():
                base = pathlib.Path(self.source).parent if pathlib.Path(self.source).is_file() else pathlib.Path.cwd()
                signing_key = (base / signing_key).absolute()
        return Robot(
            name=data.get("name", default_name),
            segments=calibrated,
            actuator=actuator,
            source=self.source,
            controllers=controllers,
            calibration=calibration,
            nominal=parsed if calibration is not None else None,
            tendon_diameter=diameter,
            plant=plant,
            signing_key=signing_key,
        )


def _expected(parse: Callable[[Any], Any]) -> str:
    """What a parse function expects, found by feeding it a value no key accepts."""
    try:
        parse(object())
    except _Bad as bad:
        return str(bad)
    return "a value"  # pragma: no cover - every parser rejects object()


def parse_robot(text: str, source: str = "<string>") -> Robot:
    """Validate TOML text; raises RobotFileError naming source, key and what is expected."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise RobotFileError(f"{source}: not valid TOML: {exc}") from None
    return _Reader(source).robot(data, pathlib.Path(source).stem)


def builtin_robot_names() -> list[str]:
    folder = resources.files("tdcr").joinpath(_BUILTIN_DIR)
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def builtin_robot_text(name: str) -> str:
    """The TOML text of a shipped robot, comments included (to start a file of one's own)."""
    if name not in builtin_robot_names():
        raise RobotFileError(f"{name}: no such built-in robot (built-in robots: "
                             f"{', '.join(builtin_robot_names())})")
    return resources.files("tdcr").joinpath(_BUILTIN_DIR, f"{name}.toml").read_text(encoding="utf-8")


def load_robot(path_or_name: str | pathlib.Path | None = None) -> Robot:
    """Load a robot file, or a shipped robot by name ("prototype", "extended"); None = default."""
    if path_or_name is None:
        path_or_name = DEFAULT_ROBOT
    path = pathlib.Path(path_or_name)
    if path.is_file():
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise RobotFileError(f"{path}: cannot read robot file: {exc}") from None
        return parse_robot(text, str(path))
    name = str(path_or_name)
    if name in builtin_robot_names():
        return parse_robot(builtin_robot_text(name), f"{name}.toml (built in)")
    raise RobotFileError(
        f"{name}: no such robot file (built-in robots: {', '.join(builtin_robot_names())})"
    )
