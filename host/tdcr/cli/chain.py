"""`tdcr chain init|list|add|remove|verify`: grow or shrink the robot file (comments and order kept) and check the boards against it."""

from __future__ import annotations

import argparse
import math
import pathlib

import tomlkit

from tdcr import inventory, provision
from tdcr import robot as robot_description
from tdcr.cli import targets
from tdcr.errors import RobotFileError, UsageError
from tdcr.kinematics.limits import JointLimits
from tdcr.robot import Robot

# How far a controller's report may be from the file, m: it keeps 32-bit floats in mm, whose
# rounding is below 1e-7 m for lengths up to the parameters' 2 m range.
_TOLERANCE_M = 1e-6


def register(subparsers) -> None:
    parser = subparsers.add_parser("chain", help="add or remove segments in the robot file and verify the boards")
    sub = parser.add_subparsers(dest="chain_command", metavar="ACTION", required=True)

    init = sub.add_parser("init", help="start a robot file of your own from a shipped one")
    init.add_argument("file")
    init.add_argument("--from", dest="source", default=robot_description.DEFAULT_ROBOT,
                      help=f"built-in robot to copy (default {robot_description.DEFAULT_ROBOT}; "
                           f"{', '.join(robot_description.builtin_robot_names())})")
    init.add_argument("--force", action="store_true", help="overwrite an existing file")
    init.set_defaults(func=run_init)

    listing = sub.add_parser("list", help="the segments and which controller drives each")
    targets.add_robot_option(listing)
    listing.set_defaults(func=run_list)

    add = sub.add_parser("add", help="add a segment at the tip (a copy of the tip segment unless told)")
    add.add_argument("--robot", required=True, help="robot file to edit")
    add.add_argument("--like", type=int, help="copy this segment (default: the tip segment)")
    add.add_argument("--length", type=float, help="backbone length, m")
    add.add_argument("--tendon-radius", type=float, help="tendon radius, m")
    add.add_argument("--sections", type=int, help="spacer sections")
    add.add_argument("--max-curvature", type=float, help="curvature limit, 1/m")
    add.add_argument("--angles", help="tendon angles, deg, comma separated (default: the copied "
                     "segment's turned to where its holes are farthest from every other segment's)")
    add.add_argument("--connect", help="connection string of the new segment's controller")
    add.set_defaults(func=run_add)

    remove = sub.add_parser("remove", help="remove the tip segment (and its controller)")
    remove.add_argument("--robot", required=True, help="robot file to edit")
    remove.add_argument("--segment", type=int, help="must be the tip segment (the default)")
    remove.set_defaults(func=run_remove)

    verify = sub.add_parser("verify", help="check every configured segment answers with the expected "
                            "identity and parameters, and no controller is unaccounted for")
    targets.add_robot_option(verify)
    targets.add_connect_option(verify)
    verify.set_defaults(func=run_verify)


# -- the file ------------------------------------------------------------------------------------

def _editable(path_text: str) -> tuple[pathlib.Path, tomlkit.TOMLDocument]:
    path = pathlib.Path(path_text)
    if not path.is_file():
        hint = (f"; built-in robots are read-only: start your own with `tdcr chain init {path_text}.toml "
                f"--from {path_text}`" if path_text in robot_description.builtin_robot_names()
                else f"; start one with `tdcr chain init {path_text}`")
        raise RobotFileError(f"{path_text}: no such robot file{hint}")
    robot_description.load_robot(path)  # refuse to edit a file that is already invalid
    return path, tomlkit.parse(path.read_text(encoding="utf-8"))


def _write(path: pathlib.Path, doc: tomlkit.TOMLDocument) -> Robot:
    """Validate the edited text as a robot file, then replace the file in one step."""
    text = tomlkit.dumps(doc)
    robot = robot_description.parse_robot(text, str(path))
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(path)
    return robot


def _table(values: dict, comment: str | None = None):
    table = tomlkit.table()
    if comment:
        table.comment(comment)
    for key, value in values.items():
        table.add(key, value)
    table.add(tomlkit.nl())
    return table


def run_init(args: argparse.Namespace) -> int:
    path = pathlib.Path(args.file)
    if path.exists() and not args.force:
        raise UsageError(f"{path} exists (add --force to overwrite it)")
    doc = tomlkit.parse(robot_description.builtin_robot_text(args.source))
    doc["name"] = path.stem  # the lab's robot from now on, not the one it was copied from
    doc["description"] = f"started from the built-in {args.source} with `tdcr chain init`"
    path.write_text(tomlkit.dumps(doc), encoding="utf-8")
    robot = robot_description.load_robot(path)
    print(f"wrote {path}: a copy of {args.source} ({len(robot.segments)} segment(s)); edit it or grow it "
          f"with `tdcr chain add --robot {path}`")
    return 0


def run_list(args: argparse.Namespace) -> int:
    robot = targets.load(args)
    print(f"{robot.name} ({robot.source}): {len(robot.segments)} segment(s), {robot.actuator_count} actuators")
    for k, seg in enumerate(robot.nominal_segments):
        config = robot.controller_of(k)
        angles = ", ".join(f"{math.degrees(a):g}" for a in seg.tendon_angles)
        channels = config.segments.index(k) * 3
        print(f"  segment {k}: length {seg.length:g} m, tendon radius {seg.tendon_radius:g} m, "
              f"{seg.sections} sections, tendons at {angles} deg; controller {config.index} channels "
              f"{channels + 1}-{channels + seg.tendon_count} "
              f"({config.connection or 'the sim'})")
        if robot.calibration is not None:
            cal = robot.segments[k]
            print(f"    calibrated ({robot.calibration.model or 'calibration'}, host only): length "
                  f"{cal.length:.5g} m, tendon radius {cal.tendon_radius:.4g} m, tendons at "
                  + ", ".join(f"{math.degrees(a):.4g}" for a in cal.tendon_angles) + " deg")
    return 0


def _drop_calibration(doc: tomlkit.TOMLDocument, path: pathlib.Path) -> None:
    """A calibration fitted to one chain does not describe another: remove it, and say so."""
    if "calibration" in doc:
        del doc["calibration"]
        print(f"{path}: removed its [calibration] (fitted to the chain before this change): record the "
              f"robot again and run `tdcr calibrate fit`")


def run_add(args: argparse.Namespace) -> int:
    path, doc = _editable(args.robot)
    segments = doc["segments"]
    like = len(segments) - 1 if args.like is None else args.like
    if not 0 <= like < len(segments):
        raise UsageError(f"--like {like}: the robot has segments 0..{len(segments) - 1}")
    values = {key: value for key, value in segments[like].unwrap().items()}
    overrides = {"length": args.length, "tendon_radius": args.tendon_radius, "sections": args.sections,
                 "max_curvature": args.max_curvature}
    values.update({key: value for key, value in overrides.items() if value is not None})
    if args.angles is not None:
        try:
            values["tendon_angles_deg"] = [float(a) for a in args.angles.split(",")]
        except ValueError:
            raise UsageError(f"--angles '{args.angles}': expected degrees separated by commas") from None
    else:
        pattern = values.get("tendon_angles_deg", list(robot_description.DEFAULT_TENDON_ANGLES_DEG))
        values["tendon_angles_deg"] = _free_angles(robot_description.load_robot(str(path)), pattern,
                                                   float(values["tendon_radius"]))
    new = len(segments)
    segments.append(_table(values, f"segment {new}, added by `tdcr chain add`"))
    _drop_calibration(doc, path)
    if "controllers" in doc or args.connect:
        if "controllers" not in doc:
            # The file relied on the default layout: write it out, then add the new board.
            doc["controllers"] = tomlkit.aot()
            for k in range(new):
                doc["controllers"].append(_table({"segments": [k]}))
        board = {"segments": [new]}
        if args.connect:
            board["connection"] = args.connect
        doc["controllers"].append(_table(board, f"drives segment {new}"))
    robot = _write(path, doc)
    config = robot.controller_of(new)
    print(f"{path}: added segment {new} (tendons at "
          f"{', '.join(f'{a:g}' for a in values['tendon_angles_deg'])} deg), driven by controller "
          f"{config.index}; its cables run through segments 0..{new}")
    print(f"next: give its board its identity with `tdcr flash --segment {new} --robot {path}` "
          f"(in SITL: restart the sim with `tdcr sim stop && tdcr sim start --robot {path}`, then "
          f"`tdcr flash --env sim --segment {new} --robot {path}`), then `tdcr chain verify --robot {path}`")
    return 0


def _free_angles(robot: Robot, pattern: list[float], radius: float) -> list[float | int]:
    """The copied segment's tendon pattern turned to where its holes are farthest from every other
    tendon's hole (they all pass through the base segment's disks), in whole degrees."""
    existing = [(seg.tendon_radius, angle) for seg in robot.segments for angle in seg.tendon_angles]

    def clearance(turn_deg: int) -> float:
        return min(math.hypot(radius * math.cos(math.radians(a + turn_deg)) - r * math.cos(b),
                              radius * math.sin(math.radians(a + turn_deg)) - r * math.sin(b))
                   for a in pattern for r, b in existing)

    def in_order(turn_deg: int) -> bool:  # the tendons keep their order around the backbone from 0 deg
        turned = [(a + turn_deg) % 360.0 for a in pattern]
        return turned == sorted(turned)

    best = max(range(360), key=lambda turn: (round(clearance(turn), 9), in_order(turn), -turn))
    return [_tidy((a + best) % 360.0) for a in pattern]


def _tidy(degrees: float) -> float | int:
    rounded = round(degrees, 9)
    return int(rounded) if rounded.is_integer() else rounded


def run_remove(args: argparse.Namespace) -> int:
    path, doc = _editable(args.robot)
    segments = doc["segments"]
    tip = len(segments) - 1
    if args.segment is not None and args.segment != tip:
        raise UsageError(f"only the tip segment ({tip}) can be removed: segments are numbered from the "
                         f"base and every distal cable runs through the ones before it")
    if tip == 0:
        raise UsageError("a robot needs at least one segment")
    del segments[tip]
    _drop_calibration(doc, path)
    if "controllers" in doc:
        boards = doc["controllers"]
        for i in range(len(boards) - 1, -1, -1):
            served = list(boards[i]["segments"])
            if tip not in served:
                continue
            if len(served) == 1:
                del boards[i]
            else:
                # A 6-channel board keeps its first segment and becomes a 3-channel one.
                boards[i]["segments"] = [s for s in served if s != tip]
                if "actuators" in boards[i]:
                    boards[i]["actuators"] = 3
                if "encoder_reversed" in boards[i]:
                    boards[i]["encoder_reversed"] = list(boards[i]["encoder_reversed"])[:3]
    robot = _write(path, doc)
    print(f"{path}: removed segment {tip}; {len(robot.segments)} segment(s) left, "
          f"{len(robot.controller_configs())} controller(s)")
    return 0


# -- verify --------------------------------------------------------------------------------------

def _check_reports(robot: Robot, config, found: inventory.FoundController) -> list[str]:
    """What the controller's TDCR_SEGMENT_INFO says against the robot file and host limits."""
    problems = []
    limits = JointLimits(robot)
    first_cable = {k: sum(s.tendon_count for s in robot.segments[:k]) for k in range(len(robot.segments))}
    for info in found.segments:
        k = info.segment
        if k not in config.segments:
            continue
        seg = robot.nominal_segments[k]  # what flash gave the board; a [calibration] is the host's
        expected = {"length": seg.length, "tendon radius": seg.tendon_radius}
        reported = {"length": info.length, "tendon radius": info.tendon_radius}
        for what, value in expected.items():
            if abs(reported[what] - value) > _TOLERANCE_M:
                problems.append(f"segment {k} reports {what} {reported[what]:.6g} m, the file says {value:g} m")
        if info.sections != seg.sections:
            problems.append(f"segment {k} reports {info.sections} sections, the file says {seg.sections}")
        for t in range(seg.tendon_count):
            cable = first_cable[k] + t
            for name, got, want in (("shortest", info.length_min[t], limits.cable_min[cable]),
                                    ("longest", info.length_max[t], limits.cable_max[cable])):
                if abs(got - want) > _TOLERANCE_M:
                    problems.append(f"segment {k} cable {t}: the controller's {name} length {got * 1e3:.3f} mm, "
                                    f"the host kinematics' {want * 1e3:.3f} mm")
    return problems


def run_verify(args: argparse.Namespace) -> int:
    robot = targets.load(args)
    connections = targets.connections(robot, args.connect)
    failures = 0
    with inventory.survey(connections, signing_key=targets.signing_key(args, robot)) as found:
        on_sim = any(c.is_sim for c in found.controllers)
        accounted = set()
        for config in robot.controller_configs():
            segs = ", ".join(map(str, config.segments))
            name = f"controller {config.index} (segment{'s' if len(config.segments) > 1 else ''} {segs})"
            remedy = inventory.flash_hint(config.segments[0], on_sim, args.robot)
            candidates = [c for c in found.controllers if c.index == config.index
                          or set(c.segment_numbers) & set(config.segments)]
            accounted.update(id(c) for c in candidates)
            if not candidates:
                print(f"FAIL {name}: no controller answers as it on {', '.join(connections)}: power and cable? "
                      f"a new board gets its identity with {remedy}")
                failures += 1
                continue
            if len(candidates) > 1:
                print(f"FAIL {name}: {len(candidates)} controllers answer for it: "
                      + ", ".join(c.label for c in candidates) + " (see `tdcr scan`)")
                failures += 1
                continue
            board = candidates[0]
            problems = []
            if config.connection and board.connection != config.connection:
                problems.append(f"answers on {board.connection}, the file says {config.connection}")
            if board.identity_error:
                problems.append(board.identity_error)
            elif board.dialect_ok is False:
                problems.append("speaks another dialect: rebuild and reflash it from this checkout")
            else:
                if board.segment_numbers != config.segments:
                    problems.append(f"drives segments {','.join(map(str, board.segment_numbers)) or 'none (unassigned)'}")
                if board.actuator_count != config.actuators:
                    problems.append(f"has {board.actuator_count} actuators, the file says {config.actuators}")
                changes = provision.differences(board.params().list(),
                                                provision.controller_parameters(robot, config))
                if changes:
                    problems.append(f"{len(changes)} parameter(s) differ: " + "; ".join(map(str, changes[:5]))
                                    + (" ..." if len(changes) > 5 else ""))
                problems += _check_reports(robot, config, board)
            if problems:
                failures += 1
                print(f"FAIL {name} ({board.label}): " + "; ".join(problems) + f". Fix: {remedy}")
            else:
                print(f"ok   {name}: {board.connection}, {board.actuator_count} actuators, identity, "
                      f"geometry and cable mapping as {robot.source} says")
        for board in found.controllers:
            if id(board) not in accounted:
                failures += 1
                print(f"FAIL {board.label}: not in {robot.source} (unaccounted for): add its segment with "
                      f"`tdcr chain add`, or disconnect it")
    print(f"{robot.name}: {'all ' + str(len(robot.controller_configs())) + ' controller(s) verified' if not failures else str(failures) + ' problem(s)'}")
    return 1 if failures else 0
