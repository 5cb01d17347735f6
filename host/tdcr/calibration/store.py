"""Writing a calibration into a robot file: the [calibration] table (docs/robot.md), the user's own text and comments kept.

The nominal file is parsed with tomlkit (which keeps comments and layout), any earlier
[calibration] is replaced, and the result is validated as a robot file before it is written,
in one step (a temporary file, then a rename), so a failed write never leaves half a file.
"""

from __future__ import annotations

import datetime
import math
import pathlib

import tomlkit

from tdcr.calibration.fit import Calibration
from tdcr.calibration.model import robot_length
from tdcr.errors import UsageError
from tdcr.robot import Robot, builtin_robot_names, builtin_robot_text, parse_robot


def _round(value: float, digits: int = 7) -> float:
    """Enough significant digits for the file (um and 1e-4 deg), none of the float noise."""
    if value == 0 or not math.isfinite(value):
        return float(value)
    return float(f"{value:.{digits}g}")


def nominal_text(robot_arg: str) -> str:
    """The text of the robot file given as --robot (a path or a built-in name)."""
    path = pathlib.Path(robot_arg)
    if path.is_file():
        try:
            return path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise UsageError(f"{path}: cannot read: {exc}") from None
    if robot_arg in builtin_robot_names():
        return builtin_robot_text(robot_arg)
    raise UsageError(f"{robot_arg}: no such robot file")


def calibrated_text(text: str, calibration: Calibration, command: str = "") -> str:
    """The robot file text with [calibration] set from a fit (any earlier one replaced)."""
    doc = tomlkit.parse(text)
    if "calibration" in doc:
        del doc["calibration"]
    result = calibration.fit
    robot: Robot = result.robot
    cal = robot.calibration
    sigma = {p.name: s for p, s in zip(result.model.parameters, result.sigma)}
    length = robot_length(result.model.nominal)
    table = tomlkit.table()
    chosen = calibration.chosen
    when = datetime.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M")
    lines = [f"Fitted by `tdcr calibrate fit` on {when} from {calibration.data.source} "
             f"({len(calibration.data)} samples)."]
    if command:
        lines.append(f"Command: {command}")
    if chosen is not None:
        lines.append(f"Model '{result.spec.name}', chosen by cross-validation by motion: held-out mean tip error "
                     f"{chosen.mean * 1e3:.2f} mm ({100 * chosen.mean / length:.2f} % of the length).")
    lines.append(f"On the fitted data: mean {result.errors.mean() * 1e3:.2f} mm, max {result.errors.max() * 1e3:.1f} mm. "
                 f"Comments give each value's 1-sigma.")
    lines.append("Host only: the controllers keep the [[segments]] above; `tdcr calibrate evaluate` checks it.")
    for line in lines:
        table.add(tomlkit.comment(line))
    table.add("model", result.spec.name)
    rotation = [_round(math.degrees(a)) for a in cal.frame_rotation]
    table.add("frame_rotation_deg", rotation)
    table["frame_rotation_deg"].comment("base -> tracker frame, rotation vector")
    table.add("frame_translation", [_round(v) for v in cal.frame_translation])
    table["frame_translation"].comment("m, the base's origin in the tracker frame")
    if any(cal.tip_marker):
        table.add("tip_marker", [_round(v) for v in cal.tip_marker])
        table["tip_marker"].comment("m, the tracked point in the tip frame, +- " + ", ".join(
            f"{sigma.get(f'tip marker {a}', 0) * 1e3:.2f}" for a in "xyz") + " mm")
    segments = tomlkit.aot()
    first = 0
    for k, seg in enumerate(robot.segments):
        entry = tomlkit.table()
        nominal = robot.nominal_segments[k]
        entry.add("length", _round(seg.length))
        entry["length"].comment(f"m, +- {sigma.get(f'segment {k} length', 0) * 1e3:.2f} mm "
                                f"(nominal {nominal.length:g})")
        entry.add("tendon_radius", _round(seg.tendon_radius))
        entry["tendon_radius"].comment(f"m, +- {sigma.get(f'segment {k} tendon radius', 0) * 1e3:.3f} mm "
                                       f"(nominal {nominal.tendon_radius:g})")
        angles = [_round(math.degrees(a) % 360.0 if math.degrees(a) % 360.0 <= 180.0 else
                         math.degrees(a) % 360.0 - 360.0) for a in seg.tendon_angles]
        entry.add("tendon_angles_deg", angles)
        turn = [sigma.get(f"tendon {first + t} angle", sigma.get(f"segment {k} tendon angles", 0.0))
                for t in range(seg.tendon_count)]
        entry["tendon_angles_deg"].comment("+- " + ", ".join(f"{math.degrees(s):.2f}" for s in turn) + " deg")
        offsets = list(cal.tendon_offsets[first:first + seg.tendon_count])
        entry.add("tendon_offsets", [_round(o) for o in offsets])
        entry["tendon_offsets"].comment("m, pull at which each is just taut, straight; +- " + ", ".join(
            f"{sigma.get(f'tendon {first + t} offset', 0) * 1e3:.2f}" for t in range(seg.tendon_count)) + " mm")
        entry.add("tendon_stretch", _round(cal.tendon_stretch[k], 5))
        if f"segment {k} cable stretch" in sigma:
            entry["tendon_stretch"].comment(f"+- {sigma[f'segment {k} cable stretch']:.4f}")
        entry.add("bending_stiffness", _round(cal.bending_stiffness[k], 5))
        if f"segment {k} log bending stiffness" in sigma:
            entry["bending_stiffness"].comment(
                f"relative to segment 0, +- {100 * sigma[f'segment {k} log bending stiffness']:.1f} %")
        segments.append(entry)
        first += seg.tendon_count
    table.add("segments", segments)
    doc.add(tomlkit.nl())
    doc.add("calibration", table)
    return tomlkit.dumps(doc)


def write(path: str | pathlib.Path, text: str) -> Robot:
    """Validate text as a robot file, then write it in one step; returns the robot it describes."""
    path = pathlib.Path(path)
    robot = parse_robot(text, str(path))
    tmp = path.with_name(path.name + ".tmp")
    try:
        tmp.write_text(text, encoding="utf-8")
        tmp.replace(path)
    except OSError as exc:
        raise UsageError(f"{path}: cannot write: {exc}") from None
    return robot
