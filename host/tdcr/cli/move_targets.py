"""`tdcr move` targets: a pose (--position / --direction), --arc, --cables, or --actuator N --to MM; parsed, then planned.

Parsing happens before any link is opened, so bad input fails at once with exit status 2; the
planning itself is tdcr.motion.moves.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass

import numpy as np

from tdcr.cli.kin import parse_numbers
from tdcr.errors import UsageError
from tdcr.kinematics import Arc
from tdcr.kinematics.ik.pose import EXACT_CHOICES


@dataclass(frozen=True)
class MoveTarget:
    kind: str  # "pose", "arc", "cables", "actuator"
    position: np.ndarray | None = None
    direction: np.ndarray | None = None
    arcs: tuple[Arc, ...] = ()
    cables: np.ndarray | None = None
    actuator: int = -1  # 0-based
    actuator_position: float = 0.0  # m along its stroke


def add_move_target_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--position", metavar="X,Y,Z", help="tip position target in the base frame (m)")
    parser.add_argument("--direction", metavar="DX,DY,DZ",
                        help="tip direction target: the tip frame's z axis in the base frame (any length); "
                             "with or without --position")
    parser.add_argument("--exact", choices=EXACT_CHOICES, default="position",
                        help="with --position and --direction, what is met exactly when not both can be "
                             "(2 inextensible segments have 4 DOF for 5 constraints; default position)")
    parser.add_argument("--angle-tolerance", type=float, default=1.0, metavar="DEG",
                        help="go to the nearest direction the robot can point when it is at most this far "
                             "from --direction (default 1 deg)")
    parser.add_argument("--arc", action="append", metavar="S,KAPPA,PHI",
                        help="target shape: one arc per segment, base first (m, 1/m, rad), straight in "
                             "cable space")
    parser.add_argument("--cables", metavar="C1,C2,...", help="target cable path lengths (m), actuator order")
    parser.add_argument("--actuator", type=int, metavar="N",
                        help="bring-up: move only actuator N (1-based, actuator order) to --to; the others hold")
    parser.add_argument("--to", type=float, metavar="MM",
                        help="with --actuator: its position along the stroke, mm (0 .. stroke; home_position "
                             "is straight)")


def parse_move_target(args, robot) -> MoveTarget:
    """The one target the options name; UsageError for none, several, or bad values."""
    given = [name for name, present in (
        ("--position/--direction", args.position is not None or args.direction is not None),
        ("--arc", bool(args.arc)), ("--cables", args.cables is not None),
        ("--actuator", args.actuator is not None or args.to is not None)) if present]
    if not given:
        raise UsageError("give a target: --position and/or --direction, --arc per segment, --cables, "
                         "or --actuator N --to MM")
    if len(given) > 1:
        raise UsageError(f"give one kind of target, not {' and '.join(given)}")
    if not (math.isfinite(args.angle_tolerance) and args.angle_tolerance > 0):
        raise UsageError("--angle-tolerance must be > 0 deg")
    kind = given[0]
    if kind == "--position/--direction":
        position = direction = None
        if args.position is not None:
            position = np.array(parse_numbers(args.position, "--position", 3))
        if args.direction is not None:
            direction = np.array(parse_numbers(args.direction, "--direction", 3))
            norm = float(np.linalg.norm(direction))
            if norm < 1e-9:
                raise UsageError(f"--direction {args.direction!r}: a direction must not be zero")
            direction = direction / norm
        return MoveTarget("pose", position=position, direction=direction)
    if kind == "--arc":
        from tdcr.cli.kin import bends_from_arc_options
        bends_from_arc_options(robot, args.arc)  # counts, signs, inextensible lengths
        arcs = tuple(Arc(*parse_numbers(text, "--arc", 3)) for text in args.arc)
        return MoveTarget("arc", arcs=arcs)
    if kind == "--cables":
        cables = np.array(parse_numbers(args.cables, "--cables", robot.actuator_count))
        if np.any(cables <= 0):
            raise UsageError(f"--cables {args.cables!r}: cable lengths must be > 0 m")
        return MoveTarget("cables", cables=cables)
    if args.actuator is None or args.to is None:
        raise UsageError("--actuator N and --to MM go together")
    if not 1 <= args.actuator <= robot.actuator_count:
        raise UsageError(f"--actuator {args.actuator}: the robot has actuators 1..{robot.actuator_count}")
    stroke_mm = robot.actuator.stroke * 1000
    if not (math.isfinite(args.to) and 0 <= args.to <= stroke_mm):
        raise UsageError(f"--to {args.to:g}: an actuator position within its stroke, 0..{stroke_mm:g} mm")
    return MoveTarget("actuator", actuator=args.actuator - 1, actuator_position=args.to / 1000)


def plan_move(target: MoveTarget, model, start: np.ndarray, args, profile):
    """(trajectory, the tip it ends at or None) for a parsed target, from the measured cables."""
    from tdcr.motion import moves
    if target.kind == "pose":
        trajectory = moves.pose_move(model, start, target.position, target.direction, exact=args.exact,
                                     path=args.path, speed_scale=args.speed_scale, profile=profile,
                                     tolerance=args.tolerance / 1000.0,
                                     angle_tolerance=math.radians(args.angle_tolerance))
        return trajectory, model.tip_from_cables(trajectory.end) if target.position is not None else None
    if target.kind == "arc":
        trajectory = moves.arc_move(model, start, target.arcs, args.speed_scale, profile)
    elif target.kind == "cables":
        trajectory = moves.cable_move(model, start, target.cables, args.speed_scale, profile)
    else:
        trajectory = moves.actuator_move(model, start, target.actuator, target.actuator_position,
                                         args.speed_scale, profile)
    return trajectory, None
