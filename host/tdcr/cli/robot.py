"""Robot commands: status, arm, disarm, home, estop, clear, move, play, record, jog, validate."""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import re
import sys
import time

import numpy as np

from tdcr.errors import CommandError, MotionError, UsageError
from tdcr.session import HOME_METHODS, JOG_LEAD_S


# --- options shared by every command -----------------------------------------------------------

def _common(parser: argparse.ArgumentParser, robot: bool = True) -> None:
    parser._negative_number_matcher = re.compile(r"^-\.?\d")  # `--position -0.1,0,0.2` is a value
    if robot:
        parser.add_argument("--robot", metavar="FILE",
                            help="robot description TOML or built-in name (default: the running sim's, "
                                 "else prototype)")
    parser.add_argument("--connect", action="append", metavar="CONN",
                        help="pymavlink connection string of one controller, repeat per controller "
                             "(udpout:127.0.0.1:14560, tcp:HOST:PORT, /dev/ttyACM0,115200); "
                             "default: the running sim (`tdcr sim start`)")
    parser.add_argument("--timeout", type=float, default=5.0, metavar="S",
                        help="seconds to wait for the controllers to answer (default 5)")




def _stream_options(parser: argparse.ArgumentParser, interactive: bool = False) -> None:
    parser.add_argument("--speed-scale", type=float, default=1.0, metavar="F",
                        help="fraction of the actuators' rated speed, 0 < F <= 1 (default 1)")
    parser.add_argument("--arm", action="store_true",
                        help="arm the controllers for this motion (else they must be armed already)")
    parser.add_argument("--rate", type=float, default=50.0, metavar="HZ",
                        help="setpoint rate on the robot's clock (default 50)")
    if interactive:
        parser.add_argument("--lead", type=float, default=JOG_LEAD_S, metavar="S",
                            help=f"setpoint lead time on the robot's clock (default {JOG_LEAD_S:g})")
    else:
        parser.add_argument("--lead", type=float, default=None, metavar="S",
                            help="setpoint lead time on the robot's clock (default: as much as the "
                                 "controllers queue, about 0.56 s at 50 Hz, so a stalled host is "
                                 "absorbed)")
    parser.add_argument("--record", metavar="FILE.csv", help="also record telemetry to this file")


def register(subparsers) -> None:
    status = subparsers.add_parser("status", help="controllers' state, faults, cables and tip")
    _common(status)
    status.add_argument("--json", action="store_true", help="machine-readable output")
    status.set_defaults(func=run_status)

    for name, helptext in (("arm", "arm every controller (closed-loop control on)"),
                           ("disarm", "disarm every controller (outputs off)"),
                           ("estop", "emergency stop: outputs off at once on every controller"),
                           ("clear", "clear latched faults and leave FAULT / ESTOP for DISARMED")):
        parser = subparsers.add_parser(name, help=helptext)
        _common(parser)
        parser.set_defaults(func=run_simple, action=name)

    home = subparsers.add_parser("home", help="reference the actuators (homing) and wait for it")
    _common(home)
    home.add_argument("--method", choices=sorted(HOME_METHODS), default="end-stop",
                      help="end-stop: drive to the retracted stops; current: declare this pose home "
                           "(needs --yes on a real robot)")
    home.add_argument("--yes", action="store_true",
                      help="with --method current: I confirm the robot is straight with every actuator "
                           "at home_position")
    home.add_argument("--no-wait", action="store_true", help="return once homing has started")
    home.set_defaults(func=run_home)

    move = subparsers.add_parser("move", help="move the tip to a position and/or direction, a shape (--arc), "
                                              "cable lengths, or one actuator (bring-up)")
    _common(move)
    from tdcr.cli.move_targets import add_move_target_options
    add_move_target_options(move)
    move.add_argument("--path", choices=("line", "joint"), default="line",
                      help="line: straight tip line (default); joint: straight in cable space")
    move.add_argument("--profile", choices=("min-jerk", "trapezoid"), default="min-jerk")
    move.add_argument("--tolerance", type=float, default=1.0, metavar="MM",
                      help="go to the nearest reachable tip when it is at most this far from the target "
                           "(a 2-DOF segment reaches only a curved surface; default 1 mm)")
    _stream_options(move)
    move.set_defaults(func=run_move)

    play = subparsers.add_parser("play", help="play a trajectory file (t,x,y,z poses or t,kappa1,phi1,... arcs)")
    _common(play)
    play.add_argument("file", metavar="FILE.csv")
    play.add_argument("--stretch", action="store_true",
                      help="slow down steps faster than the speed limit instead of refusing")
    _stream_options(play)
    play.set_defaults(func=run_play)

    record = subparsers.add_parser("record", help="record telemetry with the tip pose from FK")
    _common(record)
    record.add_argument("file", metavar="FILE.csv")
    record.add_argument("--duration", type=float, metavar="S",
                        help="seconds on the robot's clock (default: until Ctrl-C)")
    record.add_argument("--sample-rate", type=float, default=20.0, metavar="HZ",
                        help="rows per second on the robot's clock (default 20)")
    record.set_defaults(func=run_record)

    jog = subparsers.add_parser("jog", help="interactive: move the tip with keys (held keys move continuously)")
    _common(jog)
    _stream_options(jog, interactive=True)
    from tdcr.cli.jog_screen import add_jog_options
    add_jog_options(jog)
    jog.set_defaults(func=run_jog)

    validate = subparsers.add_parser("validate", help="RMSE (seed Eq. 8) of measured vs desired tip paths")
    validate.add_argument("measured", nargs="+", metavar="MEASURED.csv",
                          help="tdcr recordings or Tracker exports (one per test)")
    validate.add_argument("--reference", metavar="REF.csv",
                          help="desired trajectory (t,x,y,z or a tdcr recording's targets); default: "
                               "the targets in the first measured recording")
    validate.add_argument("--plot", metavar="FILE.png", help="write a plot like the seed's Fig. 9")
    validate.add_argument("--tracker-axes", default="x,z", metavar="A,B",
                          help="robot axes of a Tracker export's x and y (default x,z: the phi=0 plane)")
    validate.add_argument("--time-offset", type=float, metavar="S",
                          help="add to measured times to get reference times (default: match starts)")
    validate.add_argument("--origin-from-first", action="store_true",
                          help="shift each measured path so its first sample is on the reference")
    validate.add_argument("--json", action="store_true", help="machine-readable output")
    validate.set_defaults(func=run_validate)


# --- helpers -------------------------------------------------------------------------------------

@contextlib.contextmanager
def _session(args, sync_clocks: bool = True, robot=None):
    """The robot session of one command (tdcr/session.py does the work); closed, and disarmed if
    it armed anything, at the end. robot: the Robot already loaded for the command."""
    from tdcr.session import connect
    with connect(robot or getattr(args, "robot", None), args.connect, timeout=args.timeout,
                 sync_clocks=sync_clocks) as session:
        yield session


def _stream_settings(args):
    """--speed-scale, --rate, --lead, checked before anything connects or arms."""
    from tdcr.session import StreamSettings
    return StreamSettings(args.speed_scale, args.rate, args.lead).check()


def _check_output(path) -> None:
    """An output file that cannot be written refuses the command before it connects."""
    if path is None:
        return
    import pathlib
    folder = pathlib.Path(path).expanduser().resolve().parent
    if not folder.is_dir():
        raise UsageError(f"{path}: cannot write: folder {folder} does not exist")


class _ProgressPrinter:
    """One progress line, rewritten in place on a terminal, every ~0.5 s on a pipe."""

    def __init__(self, model, out=None):
        self.model = model
        self.out = out or sys.stdout
        self._last = 0.0
        self._tty = self.out.isatty()

    def __call__(self, progress) -> None:
        now = time.monotonic()
        if now - self._last < (0.1 if self._tty else 0.5):
            return
        self._last = now
        line = f"{progress.fraction:6.1%}  t {progress.robot_time:6.2f} s"
        if progress.measured is not None:
            try:
                tip = self.model.tip_from_cables(progress.measured)
                line += "  tip " + " ".join(f"{round(v, 4) + 0.0:+.4f}" for v in tip) + " m"
            except MotionError:
                pass
        self.out.write(("\r" + line + "   ") if self._tty else line + "\n")
        self.out.flush()

    def finish(self) -> None:
        if self._tty:
            self.out.write("\n")


def _say_moving(trajectory) -> None:
    print(f"moving: {trajectory.duration:.2f} s on the robot's clock, paced by {trajectory.pace}", flush=True)


def _finish(report) -> int:
    print(report.summary())
    print("disarmed: the lead screws hold the pose (`tdcr arm` or --arm before the next motion)")
    return 0




# --- commands ------------------------------------------------------------------------------------

def run_status(args) -> int:
    with _session(args, sync_clocks=False) as session:
        report = session.status()
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    print(f"robot {report['robot']}")
    for entry in report["controllers"]:
        print(f"{entry['name']} on {entry['connection']}: {entry['state']}, faults: "
              f"{', '.join(entry['faults']) or 'none'} (board {entry['board']}, firmware {entry['firmware']})")
        loop = entry["loop"]
        if loop is None:
            print("  loop: no TDCR_CONTROLLER_STATUS received")
        else:
            print(f"  loop: tick avg {_microseconds(loop['tick_avg_us'])}, max {_microseconds(loop['tick_max_us'])} "
                  f"of {loop['period_us']} us; start late p99 {loop['late_p99_us']} us, max "
                  f"{loop['late_max_us']} us, {loop['ticks_missed']} missed")
            print(f"  setpoints {loop['setpoints_accepted']} accepted, "
                  f"{loop['setpoints_rejected']} rejected, {loop['setpoints_dropped']} dropped (late or queue "
                  f"full); last reset {loop['reset_cause']}")
        print(f"  {_loss_line(entry['losses'])}")
        print(f"  {_signing_line(entry['signing'])}")
        if entry["commander"] is not None:
            print(f"  driven by {entry['commander']['text']}")
        for line in entry["fault_help"]:
            print(f"  {line}")
        for segment, cable in entry["segments"].items():
            if cable is None:
                print(f"  segment {segment}: no telemetry")
            else:
                print(f"  segment {segment}: cables " + " ".join(f"{v * 1000:.2f}" for v in cable["length"])
                      + " mm, setpoint " + " ".join(f"{v * 1000:.2f}" for v in cable["setpoint"]) + " mm")
    if report["tip"] is not None:
        print("tip " + " ".join(f"{round(v, 4) + 0.0:+.4f}" for v in report["tip"]) + " m")
    else:
        print(f"tip unknown: {report['tip_problem']}")
    for line in report["log"][-5:]:
        print(f"log {line}")
    return 0


def _microseconds(value) -> str:
    # The sim's loop runs in well under a microsecond of host CPU: 0 would read as "not measured".
    return "<1 us" if value == 0 else f"{value} us"


def _loss_line(losses) -> str:
    from tdcr.link import health
    return health.loss_line(losses)


def _signing_line(state) -> str:
    from tdcr.link import health
    return health.signing_line(state)


def run_simple(args) -> int:
    with _session(args, sync_clocks=False) as session:
        try:
            if args.action == "arm":
                session.arm(release=True)  # the next command's host (`tdcr move`, another process) claims them
                print("armed and holding: start a motion (`tdcr move`, `play`, `jog`) within ARM_IDLE_MS "
                      "(30 s by default), else the controllers disarm by themselves; the first host "
                      "to stream drives them")
            elif args.action == "disarm":
                session.disarm()
                print("disarmed")
            elif args.action == "estop":
                session.estop()
                print("e-stopped: outputs off; `tdcr clear` to return to DISARMED")
            else:
                session.clear()
                print("faults cleared: controllers DISARMED")
        except CommandError as exc:
            hint = {"arm": "see `tdcr status` for state and faults",
                    "clear": "a fault whose cause is still present stays set: see `tdcr status`"}
            raise type(exc)(f"{exc}; {hint.get(args.action, 'see `tdcr status`')}",
                            command=exc.command, result=exc.result) from None
    return 0


def run_home(args) -> int:
    with _session(args, sync_clocks=False) as session:
        if args.method == "current" and not args.yes and not session._all_sim():
            raise UsageError("--method current declares the present pose home: only right when the robot is "
                             "straight with every actuator at home_position. Say so with --yes, or home on the "
                             "end stops (the default method)")
        print(f"homing ({args.method}) started on {len(session.link.controllers)} controller(s)", flush=True)
        session.home(args.method, wait=not args.no_wait, straight=args.yes,
                     on_wait=lambda line: print("  " + line, flush=True))
        if not args.no_wait:
            print("homed: every controller DISARMED without faults (`tdcr arm` to move)")
    return 0


def run_move(args) -> int:
    from tdcr.cli.move_targets import parse_move_target
    from tdcr.robot import load_robot
    from tdcr import connections
    robot = load_robot(connections.robot_name(args.robot))
    target = parse_move_target(args, robot)  # bad input fails before any link is opened
    if not (math.isfinite(args.tolerance) and args.tolerance >= 0):
        raise UsageError(f"--tolerance {args.tolerance:g}: a distance in mm >= 0")
    settings = _stream_settings(args)
    _check_output(args.record)
    with _session(args, robot=robot) as session:
        printer = _ProgressPrinter(session.model)
        try:
            report = session.move(position=target.position, direction=target.direction, exact=args.exact,
                                  angle_tolerance=math.radians(args.angle_tolerance),
                                  arcs=target.arcs or None, cables=target.cables,
                                  actuator=target.actuator if target.kind == "actuator" else None,
                                  to=target.actuator_position if target.kind == "actuator" else None,
                                  path=args.path, profile=args.profile, tolerance=args.tolerance / 1000.0,
                                  arm=args.arm, record=args.record, on_progress=printer, on_start=_say_moving,
                                  speed_scale=settings.speed_scale, rate=settings.rate, lead=settings.lead)
        finally:
            printer.finish()
        return _finish(report)


def run_play(args) -> int:
    settings = _stream_settings(args)
    _check_output(args.record)
    with _session(args) as session:
        printer = _ProgressPrinter(session.model)
        try:
            report = session.play(args.file, stretch=args.stretch, arm=args.arm, record=args.record,
                                  on_progress=printer, on_start=_say_moving, speed_scale=settings.speed_scale,
                                  rate=settings.rate, lead=settings.lead)
        finally:
            printer.finish()
        return _finish(report)


def run_record(args) -> int:
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise UsageError("--duration must be > 0 s")
    _check_output(args.file)
    with _session(args) as session:
        print(f"recording to {args.file}" + (f" for {args.duration:g} s" if args.duration else ", Ctrl-C to stop"),
              flush=True)
        rows = session.record(args.file, args.duration, args.sample_rate)
        print(f"{rows} rows written to {args.file}")
    return 0


def run_jog(args) -> int:
    from tdcr.cli.jog_screen import jog_settings, run_jog_session
    settings = jog_settings(args)
    stream = _stream_settings(args)
    _check_output(args.record)
    with _session(args) as session:
        session._refuse_unless_ready(args.arm, "jog")
        run_jog_session(session, settings, stream, sys.stdin.fileno(), sys.stdout, arm=args.arm,
                        record=args.record)
        print("disarmed: the lead screws hold the pose (`tdcr arm` or --arm before the next motion)")
    return 0


def run_validate(args) -> int:
    from tdcr.motion import validate
    reference_path = args.reference or args.measured[0]
    reference = validate.load_track(reference_path, reference=True, tracker_axes=args.tracker_axes)
    if args.reference is None and not np.all(np.isfinite(reference.xyz)):
        raise UsageError(f"{reference_path} has no x_target,y_target,z_target columns: pass --reference")
    tracks = [validate.align(validate.load_track(p, tracker_axes=args.tracker_axes), reference,
                             args.time_offset, args.origin_from_first) for p in args.measured]
    results = [(track.label, validate.rmse(track, reference)) for track in tracks]
    mean = validate.average(tracks, reference) if len(tracks) > 1 else None
    if mean is not None:
        results.append(("average trajectory", validate.rmse(mean, reference)))
    if args.plot:
        validate.plot(reference, tracks, mean, args.plot)
    if args.json:
        print(json.dumps({label: r for label, r in results}, indent=2))
        return 0
    axes = [a for a in ("x", "y", "z") if any(a in r for _, r in results)]
    width = max(len(label) for label, _ in results)
    print(f"RMSE (seed Eq. 8) against {reference_path}, in m")
    print(f"{'test':<{width}}  " + "  ".join(f"{a:>8}" for a in axes) + f"  {'total':>8}  {'n':>5}")
    for label, r in results:
        print(f"{label:<{width}}  " + "  ".join(f"{r.get(a, math.nan):8.4f}" for a in axes)
              + f"  {r['total']:8.4f}  {r['n']:5d}")
    if len(tracks) > 1:
        totals = [r["total"] for _, r in results[:len(tracks)]]
        print(f"{'mean of tests':<{width}}  " + " " * (10 * len(axes)) + f"{sum(totals) / len(totals):8.4f}")
    if args.plot:
        print(f"plot written to {args.plot}")
    return 0
