"""`tdcr kin`: forward and inverse kinematics, workspace plot and a demo, from the command line."""

from __future__ import annotations

import argparse
import json
import math
import pathlib
import re
import sys
import time

from tdcr.errors import UsageError
from tdcr.kinematics.chain import (
    ChainModel,
    backbone_points,
    bends_from_cables,
    flatten,
    forward,
)
from tdcr.kinematics.common import Arc, Bend, arc_to_bend, bend_to_arc
from tdcr.kinematics.ik import DEFAULT_ANGLE_TOLERANCE, DEFAULT_TOLERANCE, IKSolver
from tdcr.kinematics.ik.pose import EXACT_CHOICES, rotation_from_vector
from tdcr.kinematics.limits import JointLimits
from tdcr.robot import Robot, load_robot

IK_EPILOG = """\
exit status:
  0  the target is reached within the tolerances
  1  it is not: the nearest pose within every limit is printed (JSON too) and stderr says
     how far off it is
  2  bad input (an unparsable number, a zero direction, ...), nothing printed on stdout
"""
UNREACHABLE_EXIT = 1

# Relative slack when checking an inextensible segment's given s against its length, so that
# a value printed with 15 digits and read back is accepted.
_LENGTH_MATCH = 1e-9


def register(subparsers) -> None:
    kin = subparsers.add_parser("kin", help="kinematics: fk, ik, workspace, demo")
    sub = kin.add_subparsers(dest="kin_command", metavar="SUBCOMMAND", required=True)

    def robot_option(parser):
        parser.add_argument(
            "--robot", metavar="FILE",
            help="robot description TOML, or a built-in name (default: prototype)",
        )

    fk = sub.add_parser("fk", help="forward kinematics from arcs or cable lengths")
    _accept_negative_lists(fk)
    robot_option(fk)
    source = fk.add_mutually_exclusive_group(required=True)
    source.add_argument(
        "--arc", action="append", metavar="S,KAPPA,PHI",
        help="arc of one segment (m, 1/m, rad); repeat once per segment, base first",
    )
    source.add_argument(
        "--cables", metavar="C1,C2,C3[,...]",
        help="cable path lengths (m), one per actuator in segment order",
    )
    fk.add_argument("--json", action="store_true", help="machine-readable output")
    fk.set_defaults(func=run_fk)

    ik = sub.add_parser(
        "ik", help="inverse kinematics for a tip position, direction or full pose",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=IK_EPILOG,
    )
    _accept_negative_lists(ik)
    robot_option(ik)
    ik.add_argument("--position", metavar="X,Y,Z", help="tip position target in the base frame (m)")
    ik.add_argument("--direction", metavar="DX,DY,DZ",
                    help="tip direction target: the tip frame's z axis in the base frame (any length)")
    ik.add_argument("--rotation", metavar="RX,RY,RZ",
                    help="full tip orientation as an axis-angle vector in the base frame (rad); "
                         "its z axis is the direction, so give one of --direction and --rotation")
    ik.add_argument("--exact", choices=EXACT_CHOICES, default="position",
                    help="what is met exactly when position and direction cannot both be (e.g. 2 "
                         "inextensible segments have 4 DOF for 5 constraints); the other is met as "
                         "closely as the robot allows (default position)")
    # Millimetres and degrees, as `tdcr move` takes them.
    ik.add_argument(
        "--tolerance", type=float, default=DEFAULT_TOLERANCE * 1e3, metavar="MM",
        help=f"position tolerance for reachable (default {DEFAULT_TOLERANCE * 1e3:g} mm)",
    )
    ik.add_argument("--angle-tolerance", type=float, default=math.degrees(DEFAULT_ANGLE_TOLERANCE), metavar="DEG",
                    help=f"direction / orientation tolerance for reachable (default "
                         f"{math.degrees(DEFAULT_ANGLE_TOLERANCE):.2g} deg)")
    ik.add_argument("--json", action="store_true", help="machine-readable output")
    ik.set_defaults(func=run_ik)

    ws = sub.add_parser("workspace", help="sample the reachable tip set; plot and print its extent")
    robot_option(ws)
    ws.add_argument("--out", required=True, metavar="FILE", help="image to write (e.g. workspace.png)")
    ws.add_argument("--samples", type=int, default=20000, help="configurations to sample")
    ws.add_argument("--json", action="store_true", help="print the extent as JSON")
    ws.set_defaults(func=run_workspace)

    demo = sub.add_parser("demo", help="the seed's planar experiment and a 2-segment IK round trip")
    demo.add_argument("--out-dir", default="out", metavar="DIR", help="where figures go (default out/)")
    demo.set_defaults(func=run_demo)


# --- input parsing --------------------------------------------------------------------------


def _accept_negative_lists(parser: argparse.ArgumentParser) -> None:
    """Let `--position -0.1,0,0.2` mean a value, not an unknown option.

    argparse only treats plain negative numbers ("-0.1") as values; a comma list starting with
    a minus looks like an option to it. None of our options starts with "-<digit>", so widen
    its (private, but stable since Python 3.2) matcher on these parsers.
    """
    parser._negative_number_matcher = re.compile(r"^-\.?\d")


def parse_numbers(text: str, option: str, count: int | None = None) -> list[float]:
    """Comma-separated finite floats; UsageError naming the option otherwise."""
    parts = [p.strip() for p in text.split(",")]
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise UsageError(f"{option} {text!r}: expected comma-separated numbers") from None
    if not all(math.isfinite(v) for v in values):
        raise UsageError(f"{option} {text!r}: NaN and infinity are not positions or lengths")
    if count is not None and len(values) != count:
        raise UsageError(f"{option} {text!r}: expected {count} values, got {len(values)}")
    return values


def bends_from_arc_options(robot: Robot, arcs: list[str]) -> list[Bend]:
    if len(arcs) != len(robot.segments):
        raise UsageError(
            f"--arc given {len(arcs)} times; {robot.name} has {len(robot.segments)} segment(s), "
            "give one --arc S,KAPPA,PHI per segment"
        )
    bends = []
    for k, (text, seg) in enumerate(zip(arcs, robot.segments)):
        s, kappa, phi = parse_numbers(text, "--arc", 3)
        if s <= 0:
            raise UsageError(f"--arc {text!r}: segment {k} needs s > 0 m")
        if kappa < 0:
            raise UsageError(f"--arc {text!r}: kappa must be >= 0 (bend the other way with phi + pi)")
        if not seg.extensible and abs(s - seg.length) > _LENGTH_MATCH * seg.length:
            raise UsageError(
                f"--arc {text!r}: segment {k} is inextensible with s = {seg.length:g} m"
            )
        bends.append(arc_to_bend(Arc(s, kappa, phi)))
    return bends


# --- output ---------------------------------------------------------------------------------


def pose_report(robot: Robot, bends: list[Bend]) -> dict:
    """The JSON contract: arcs, cables, tip; plus actuator positions and any broken limits."""
    model = ChainModel(robot)
    limits = JointLimits(robot, model)
    q = flatten(bends)
    tip = forward(bends)
    cables = model.cables(q)
    violations = limits.violations(q, cables)
    return {
        "arcs": [
            {"s": a.s, "kappa": a.kappa, "phi": a.phi} for a in (bend_to_arc(b) for b in bends)
        ],
        "cables": cables,
        "tip": {"position": [float(x) for x in tip[:3, 3]], "direction": [float(x) for x in tip[:3, 2]],
                "rotation": tip[:3, :3].tolist()},
        "actuator_positions": limits.actuator_positions(cables),
        "within_limits": not violations,
        "violations": [v.message for v in violations],
    }


def print_pose(report: dict, title: str) -> None:
    from rich.console import Console
    from rich.table import Table

    console = Console()
    table = Table(title=title)
    for column in ("segment", "s (m)", "kappa (1/m)", "phi (deg)"):
        table.add_column(column, justify="right")
    for k, arc in enumerate(report["arcs"]):
        table.add_row(str(k + 1), f"{arc['s']:.6f}", f"{arc['kappa']:.6f}", f"{math.degrees(arc['phi']):.3f}")
    console.print(table)
    cables = Table(title="cables")
    for column in ("actuator", "cable length (m)", "actuator position (m)"):
        cables.add_column(column, justify="right")
    for j, (length, x) in enumerate(zip(report["cables"], report["actuator_positions"])):
        cables.add_row(str(j + 1), f"{length:.6f}", f"{x:.6f}")
    console.print(cables)
    x, y, z = report["tip"]["position"]
    console.print(f"tip position: ({x:.6f}, {y:.6f}, {z:.6f}) m")
    dx, dy, dz = report["tip"]["direction"]
    console.print(f"tip direction (z axis): ({dx:.6f}, {dy:.6f}, {dz:.6f})")
    for message in report["violations"]:
        console.print(f"[yellow]outside limits:[/yellow] {message}")


# --- commands -------------------------------------------------------------------------------


def run_fk(args: argparse.Namespace) -> int:
    robot = load_robot(args.robot)
    if args.arc:
        bends = bends_from_arc_options(robot, args.arc)
    else:
        lengths = parse_numbers(args.cables, "--cables", robot.actuator_count)
        if any(length <= 0 for length in lengths):
            raise UsageError(f"--cables {args.cables!r}: cable lengths must be > 0 m")
        try:
            bends = bends_from_cables(robot, lengths)
        except ValueError as exc:
            raise UsageError(f"--cables {args.cables!r}: {exc}") from None
    report = pose_report(robot, bends)
    if args.json:
        print(json.dumps(report))
    else:
        print_pose(report, f"{robot.name}: forward kinematics")
    return 0


def run_ik(args: argparse.Namespace) -> int:
    robot = load_robot(args.robot)
    position = parse_numbers(args.position, "--position", 3) if args.position is not None else None
    direction = parse_numbers(args.direction, "--direction", 3) if args.direction is not None else None
    rotation = None
    if args.rotation is not None:
        rotation = rotation_from_vector(parse_numbers(args.rotation, "--rotation", 3))
    if position is None and direction is None and rotation is None:
        raise UsageError("give a target: --position X,Y,Z and/or --direction DX,DY,DZ (or --rotation RX,RY,RZ)")
    if direction is not None and rotation is not None:
        raise UsageError("give one of --direction and --rotation (a rotation fixes the direction)")
    if direction is not None and math.hypot(*direction) < 1e-9:
        raise UsageError(f"--direction {args.direction!r}: a direction must not be zero")
    for option, value in (("--tolerance", args.tolerance), ("--angle-tolerance", args.angle_tolerance)):
        if not (value > 0 and math.isfinite(value)):
            raise UsageError(f"{option} {value}: expected a value > 0")
    result = IKSolver(robot).solve_pose(position, direction, rotation, exact=args.exact,
                                        tolerance=args.tolerance / 1e3,
                                        angle_tolerance=math.radians(args.angle_tolerance))
    report = pose_report(robot, result.bends)
    target = {"position": position,
              "direction": None if direction is None else [c / math.hypot(*direction) for c in direction],
              "rotation": None if rotation is None else [list(rotation[i:i + 3]) for i in (0, 3, 6)]}
    report.update(
        reachable=result.reachable, error_m=result.error_m, angle_error_rad=result.angle_error_rad,
        exact=args.exact, target=target,
    )
    if args.json:
        print(json.dumps(report))
    else:
        print_pose(report, f"{robot.name}: inverse kinematics")
        verdict = "reachable" if result.reachable else "NOT reachable: nearest pose shown"
        print(f"{verdict}; position error {result.error_m:.3g} m, angle error "
              f"{math.degrees(result.angle_error_rad):.3g} deg")
    if not result.reachable:
        both = position is not None and (direction is not None or rotation is not None)
        held = f" ({args.exact} held exactly where it can be)" if both else ""
        off = []
        if position is not None:
            off.append(f"position off by {result.error_m * 1000:.3f} mm")
        if direction is not None or rotation is not None:
            off.append(f"{'direction' if rotation is None else 'orientation'} by "
                       f"{math.degrees(result.angle_error_rad):.3f} deg")
        print(f"tdcr: target not reached{held}: {', '.join(off)}", file=sys.stderr)
        return UNREACHABLE_EXIT
    return 0


def run_workspace(args: argparse.Namespace) -> int:
    from tdcr.kinematics.plot import plot_workspace
    from tdcr.kinematics.workspace import sample_workspace

    robot = load_robot(args.robot)
    if args.samples < 1:
        raise UsageError(f"--samples {args.samples}: expected at least 1")
    out = pathlib.Path(args.out)
    if not out.parent.is_dir():
        raise UsageError(f"--out {args.out}: folder {out.parent} does not exist")
    workspace = sample_workspace(robot, args.samples)
    plot_workspace(workspace.tips, out, f"{robot.name}: tip workspace ({args.samples} samples)")
    extent = workspace.extent()
    if args.json:
        print(json.dumps(extent | {"out": str(out)}))
    else:
        lo, hi = extent["min"], extent["max"]
        print(f"wrote {out}")
        for axis, a, b in zip("xyz", lo, hi):
            print(f"{axis}: {a:+.4f} .. {b:+.4f} m")
        print(f"max radius from axis: {extent['max_radius']:.4f} m; "
              f"max distance from base: {extent['max_distance']:.4f} m")
    return 0


# --- demo -----------------------------------------------------------------------------------

SEED_KAPPA_MAX = 1 / 0.14  # 1/m, the seed's planar experiment (design.md section 1)


def run_demo(args: argparse.Namespace) -> int:
    """The seed's planar bend on the prototype, then IK round trips on the extended design."""
    from rich.console import Console
    from rich.table import Table

    from tdcr.kinematics.plot import plot_planar_shapes

    console = Console()
    out_dir = pathlib.Path(args.out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)

    prototype = load_robot("prototype")
    seg = prototype.segments[0]
    model, limits = ChainModel(prototype), JointLimits(prototype)
    table = Table(title="Seed experiment: prototype, phi = 0, s = 0.22 m, kappa 0 .. 1/0.14 m^-1")
    for column in ("kappa (1/m)", "l1 (m)", "l2 (m)", "l3 (m)", "actuators (mm)", "tip x (m)", "tip z (m)"):
        table.add_column(column, justify="right")
    shapes, labels = [], []
    steps = 8
    for i in range(steps + 1):
        kappa = SEED_KAPPA_MAX * i / steps
        bends = [arc_to_bend(Arc(seg.length, kappa, 0.0))]
        q = flatten(bends)
        cables = model.cables(q)
        tip = model.tip(q, with_jacobian=False)[0]
        moves = ", ".join(f"{1000 * x:.1f}" for x in limits.actuator_positions(cables))
        table.add_row(f"{kappa:.3f}", *(f"{c:.4f}" for c in cables), moves, f"{tip[0]:.4f}", f"{tip[2]:.4f}")
        shapes.append(backbone_points(bends))
        labels.append(f"kappa {kappa:.2f}")
    console.print(table)
    figure = out_dir / "kin_demo_planar.png"
    plot_planar_shapes(shapes, labels, figure, "prototype: the seed's planar experiment")
    console.print(f"backbone shapes: {figure}")

    extended = load_robot("extended")
    solver = IKSolver(extended)
    started = time.perf_counter()
    solver.seeds  # built once per robot; not part of a solve
    setup_ms = 1000 * (time.perf_counter() - started)
    table = Table(title=f"IK round trip: extended (2 segments); seed table built in {setup_ms:.0f} ms")
    for column in ("target (m)", "arcs kappa, phi(deg)", "error (m)", "reachable", "time (ms)"):
        table.add_column(column, justify="right")
    arcs_in = [
        [Arc(0.22, 3.0, 0.3), Arc(0.22, 5.0, -2.0)],
        [Arc(0.22, 6.5, 2.5), Arc(0.22, 2.0, 1.0)],
        [Arc(0.22, 0.0, 0.0), Arc(0.22, 7.0, math.pi)],
    ]
    targets = [tuple(forward([arc_to_bend(a) for a in arcs])[:3, 3]) for arcs in arcs_in]
    targets.append((0.5, 0.0, 0.1))  # beyond reach: nearest feasible pose
    for target in targets:
        started = time.perf_counter()
        result = solver.solve(target)
        elapsed = 1000 * (time.perf_counter() - started)
        arcs = "; ".join(f"{a.kappa:.3f}, {math.degrees(a.phi):.1f}" for a in result.arcs)
        table.add_row(
            "(" + ", ".join(f"{c:.4f}" for c in target) + ")", arcs,
            f"{result.error_m:.2e}", "yes" if result.reachable else "no", f"{elapsed:.2f}",
        )
    console.print(table)
    return 0
