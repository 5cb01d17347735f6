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


def _round(value: float, digits: int = 9) -> float:
    """Enough significant digits for the file (nm, 1e-6 deg), none of the float noise."""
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
    result = calibration.fit
    sigma = {p.name: s for p, s in zip(result.model.parameters, result.sigma)}
    length = robot_length(result.model.nominal)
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
    return with_calibration(text, result.robot, lines, sigma)


def with_calibration(text: str, robot: Robot, header: list[str] = (), sigma: dict[str, float] | None = None) -> str:
    """The robot file text with [calibration] set to robot.calibration and robot.segments' geometry
    (any earlier [calibration] replaced); header: comment lines atop the table; sigma: 1-sigma by
    parameter name (calibration.model), written as comments."""
    doc = tomlkit.parse(text)
    if "calibration" in doc:
        del doc["calibration"]
    sigma = sigma or {}
    cal = robot.calibration
    table = tomlkit.table()
    for line in [*header, "Host only: the controllers keep the [[segments]] above (docs/robot.md)."]:
        table.add(tomlkit.comment(line))
    if cal.model:
        table.add("model", cal.model)
    table.add("frame_rotation_deg", [_round(math.degrees(a)) for a in cal.frame_rotation])
    table["frame_rotation_deg"].comment("base -> tracker frame, rotation vector")
    table.add("frame_translation", [_round(v) for v in cal.frame_translation])
    table["frame_translation"].comment("m, the base's origin in the tracker frame")
    if any(cal.tip_marker):
        table.add("tip_marker", [_round(v) for v in cal.tip_marker])
        table["tip_marker"].comment("m, the tracked point in the tip frame" + (", +- " + ", ".join(
            f"{sigma[f'tip marker {a}'] * 1e3:.2f}" for a in "xyz") + " mm" if "tip marker x" in sigma else ""))
    segments = tomlkit.aot()
    first = 0
    for k, seg in enumerate(robot.segments):
        entry = tomlkit.table()
        nominal = robot.nominal_segments[k]

        def note(key: str, text: str) -> None:
            entry[key].comment(text)

        entry.add("length", _round(seg.length))  # calibrated robots are inextensible (robot.py)
        note("length", _plus_minus(sigma, f"segment {k} length", 1e3, "mm", "m, ")
             + f" (nominal {nominal.length:g})")
        entry.add("tendon_radius", _round(seg.tendon_radius))
        note("tendon_radius", _plus_minus(sigma, f"segment {k} tendon radius", 1e3, "mm", "m, ", 3)
             + f" (nominal {nominal.tendon_radius:g})")
        entry.add("tendon_angles_deg", [_round(_wrapped(math.degrees(a))) for a in seg.tendon_angles])
        spread = [sigma.get(f"tendon {first + t} angle", sigma.get(f"segment {k} tendon angles"))
                  for t in range(seg.tendon_count)]
        note("tendon_angles_deg", "deg" + ("" if None in spread else ", +- " + ", ".join(
            f"{math.degrees(x):.2f}" for x in spread)))
        entry.add("tendon_offsets", [_round(o) for o in cal.tendon_offsets[first:first + seg.tendon_count]])
        spread = [sigma.get(f"tendon {first + t} offset") for t in range(seg.tendon_count)]
        note("tendon_offsets", "m, pull at which each is just taut, straight" + ("" if None in spread else
             "; +- " + ", ".join(f"{x * 1e3:.2f}" for x in spread) + " mm"))
        entry.add("tendon_stretch", _round(cal.tendon_stretch[k], 5))
        note("tendon_stretch", "per unit of bending shortening" + _plus_minus(sigma, f"segment {k} cable stretch",
                                                                              1.0, "", ", ", 4))
        entry.add("bending_stiffness", _round(cal.bending_stiffness[k], 5))
        note("bending_stiffness", "EI relative to segment 0")
        segments.append(entry)
        first += seg.tendon_count
    table.add("segments", segments)
    doc.add(tomlkit.nl())
    doc.add("calibration", table)
    return tomlkit.dumps(doc)


def _plus_minus(sigma: dict, name: str, scale: float, unit: str, prefix: str = "", digits: int = 2) -> str:
    if name not in sigma:
        return prefix.rstrip(", ")
    return f"{prefix}+- {sigma[name] * scale:.{digits}f}" + (f" {unit}" if unit else "")


def _wrapped(degrees: float) -> float:
    """-180 < degrees <= 180."""
    d = degrees % 360.0
    return d - 360.0 if d > 180.0 else d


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
