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

from tdcr import protocol
from tdcr.errors import CommandError, LinkError, MotionError, UsageError
from tdcr.robot import load_robot

ARMED, DISARMED, HOMING, FAULT, ESTOP = 3, 1, 2, 4, 5
FAULT_NOT_HOMED = 256
HOME_METHODS = {"end-stop": 0, "current": 1}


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


JOG_LEAD_S = 0.1  # a key acts within about this (robot s); planned motions queue as much as fits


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
        _common(parser, robot=False)
        parser.set_defaults(func=run_simple, action=name)

    home = subparsers.add_parser("home", help="reference the actuators (homing) and wait for it")
    _common(home, robot=False)
    home.add_argument("--method", choices=sorted(HOME_METHODS), default="end-stop",
                      help="end-stop: drive to the retracted stops; current: declare this pose home")
    home.add_argument("--no-wait", action="store_true", help="return once homing has started")
    home.set_defaults(func=run_home)

    move = subparsers.add_parser("move", help="move the tip to a position (straight line through IK)")
    _common(move)
    move.add_argument("--position", required=True, metavar="X,Y,Z", help="tip target in the base frame (m)")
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

    jog = subparsers.add_parser("jog", help="interactive: move the tip with keys")
    _common(jog)
    jog.add_argument("--step", type=float, default=5.0, metavar="MM", help="initial step (default 5 mm)")
    _stream_options(jog, interactive=True)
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

def _sim_state():
    try:
        from tdcr import sim
        return sim.read_state()
    except Exception:  # no sim module or no state: commands then need --connect
        return None


def _connections(args) -> list[str]:
    if args.connect:
        return args.connect
    from tdcr import sim
    running = sim.running_connections()
    if not running:
        raise LinkError("no --connect given and no sim running: start one with `tdcr sim start` or "
                        "pass --connect CONN once per controller")
    return running


def _robot(args):
    name = getattr(args, "robot", None)
    if name is None and not args.connect:
        state = _sim_state()
        name = getattr(state, "robot", None)
    return load_robot(name)


@contextlib.contextmanager
def _connect(args, sync_clocks: bool = True):
    """The link to the robot for one command; closed at the end. A Ctrl-C after the command armed
    or homed the controllers disarms them, wherever it lands (planning, the seed table, a file)."""
    from tdcr.link import RobotLink
    from tdcr.motion.streamer import disarm_after_interrupt
    with RobotLink.connect(_connections(args), timeout=args.timeout, sync_clocks=sync_clocks) as link:
        # The first telemetry shows where the robot is; without it no command can check its state.
        link.telemetry.wait(lambda t: all(c.component_id in t.heartbeats for c in link.controllers), 1.5)
        try:
            yield link
        except KeyboardInterrupt:
            if not link.started_motion:
                raise
            raise disarm_after_interrupt(link) from None


def _check_robot_matches(robot, link) -> None:
    """The robot file and the controllers must describe the same segments, or IK drives the wrong cables.
    Compared are the file's [[segments]] as written, what `tdcr flash` gave the boards: a
    [calibration] refines the host's model only (docs/robot.md)."""
    for k, seg in enumerate(robot.nominal_segments):
        info = link.segments.get(k)
        if info is None:
            raise LinkError(f"{robot.source}: segment {k} has no controller on the link (segments there: "
                            f"{sorted(link.segments) or 'none'}); check --connect or `tdcr sim status`")
        if seg.tendon_count != 3:
            raise LinkError(f"{robot.source}: segment {k} has {seg.tendon_count} tendons; controllers drive 3")
        checks = [("length", seg.length, info.length), ("tendon_radius", seg.tendon_radius, info.tendon_radius)]
        # Angles compared as directions: the firmware keeps -360..360 deg, the file 0..360.
        checks += [(f"tendon angle {i} (deg)", math.degrees(a) % 360.0,
                    math.degrees(a) % 360.0 + math.remainder(math.degrees(b - a), 360.0))
                   for i, (a, b) in enumerate(zip(seg.tendon_angles, info.tendon_angles))]
        for what, ours, theirs in checks:
            if not math.isclose(ours, theirs, rel_tol=1e-3, abs_tol=1e-5):
                raise LinkError(f"segment {k}: {what} is {ours:.6g} in {robot.source} but {theirs:.6g} on "
                                f"{link.controller_of(k).name}: fix the robot file or reassign the controller "
                                f"with `tdcr flash --segment {k}`")
    extra = sorted(set(link.segments) - set(range(len(robot.segments))))
    if extra:
        raise LinkError(f"controllers drive segments {extra} that {robot.source} does not have: "
                        f"use the matching --robot file")


def _measured_cables(link, model) -> np.ndarray:
    if not link.telemetry.wait(lambda t: all(k in t.cable_states for k in range(model.segment_count)), 1.5):
        missing = [k for k in range(model.segment_count) if k not in link.telemetry.cable_states]
        raise LinkError(f"no TDCR_CABLE_STATE from segments {missing}: is telemetry enabled on the controllers?")
    states = link.telemetry.newest_cable_states()
    return np.concatenate([np.asarray(states[k].length[:s.stop - s.start]) for k, s in enumerate(model.slices)])


def _blockers(link) -> list[tuple[str, str]]:
    """Why the robot cannot move now, per controller: (kind, sentence with the command that fixes it).
    kind is "fault", "not homed", "homing" or "not armed"."""
    from tdcr.link import state_name
    found = []
    for controller in link.controllers:
        state = link.state(controller)
        flags = link.fault_flags(controller)
        if state in (ESTOP, FAULT) or flags & ~FAULT_NOT_HOMED:
            found.append(("fault", f"{controller.name} is {state_name(state)} with faults "
                                   f"{', '.join(protocol.fault_names(flags)) or 'none'}: remove the cause, "
                                   f"then `tdcr clear` and `tdcr arm`"))
        elif flags & FAULT_NOT_HOMED:
            found.append(("not homed", f"{controller.name} is not homed: run `tdcr home`"))
        elif state == HOMING:
            found.append(("homing", f"{controller.name} is still homing: wait for `tdcr home` to finish"))
        elif state != ARMED:
            found.append(("not armed", f"{controller.name} is {state_name(state)}: run `tdcr arm` right "
                                       f"before, or pass --arm"))
    return found


def _refuse_unless_ready(link, arm: bool, what: str) -> None:
    """MotionError with the remedies unless every controller is armed (or only needs arming and
    the user asked for it with --arm)."""
    blocking = [text for kind, text in _blockers(link) if not (arm and kind == "not armed")]
    if blocking:
        raise MotionError(f"refusing to {what}: " + "; ".join(blocking))


def _start_streamer(args, link, model):
    """Arm, or claim controllers armed already (`tdcr arm` released them), as the last thing before
    streaming (armed controllers without setpoints disarm after their watchdog time), and the
    streamer. Refused, naming it, when another host drives them."""
    from tdcr.motion import Streamer
    link.arm()
    return Streamer(link, model.slices, rate_hz=args.rate, lead_time=args.lead)


class _ProgressPrinter:
    """One progress line, rewritten in place on a terminal, every ~0.5 s on a pipe."""

    def __init__(self, model, out=None, recorder=None):
        self.model = model
        self.out = out or sys.stdout
        self.recorder = recorder
        self._last = 0.0
        self._tty = self.out.isatty()

    def __call__(self, progress) -> None:
        if self.recorder is not None and progress.robot_now >= 0:
            self.recorder.sample(progress.robot_now)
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


class _Recorder:
    """Rows of a recording from the newest telemetry, at a fixed rate on the robot's clock."""

    def __init__(self, path, link, model, robot_name: str, rate: float):
        from tdcr.motion.files import RecordingWriter
        self.link = link
        self.model = model
        self.writer = RecordingWriter(path, model.actuator_count, robot_name)
        self.period = 1.0 / rate
        self._next = 0.0
        self._start_host = time.monotonic()
        import statistics
        self._scale = statistics.median(c.clock.map.rate for c in link.controllers)

    def sample(self, robot_time: float | None = None) -> None:
        if robot_time is None:
            robot_time = (time.monotonic() - self._start_host) * self._scale
        if robot_time < self._next:
            return
        self._next = robot_time + self.period
        states = self.link.telemetry.newest_cable_states()
        if not all(k in states for k in range(self.model.segment_count)):
            return
        lengths = np.concatenate([states[k].length[:s.stop - s.start] for k, s in enumerate(self.model.slices)])
        setpoints = np.concatenate([states[k].length_setpoint[:s.stop - s.start]
                                    for k, s in enumerate(self.model.slices)])
        try:
            tip = self.model.tip_from_cables(lengths)
            target = self.model.tip_from_cables(setpoints)
        except MotionError:
            return  # a sample no arc explains (e.g. before homing): not a pose to record
        first = states[0]
        state = max(self.link.state(c) or 0 for c in self.link.controllers)
        faults = 0
        for controller in self.link.controllers:
            faults |= self.link.fault_flags(controller)
        self.writer.write(robot_time, tip, target, state if first else 0, faults, lengths, setpoints)

    def close(self) -> None:
        self.writer.close()


def _report_motion(model, link, target_tip, result) -> None:
    measured = result.measured
    if measured is None:
        return
    tip = model.tip_from_cables(measured)
    line = f"done in {result.host_seconds:.2f} s ({result.robot_seconds:.2f} s on the robot's clock): tip " \
           + " ".join(f"{round(v, 4) + 0.0:+.4f}" for v in tip) + " m"
    if target_tip is not None:
        line += f", {np.linalg.norm(tip - target_tip) * 1000:.2f} mm from the target"
    if not result.settled:
        line += " (cables still settling)"
    if result.late_ticks:
        line += f"; {result.late_ticks} setpoints sent late (host too busy?)"
    if result.dropped:
        line += f"; the controllers dropped {result.dropped} setpoints as late or beyond their queue"
    print(line)


def _finish_motion(link) -> None:
    """Disarm after a motion: the host stops streaming now, and a controller left armed without
    setpoints would disarm itself after its watchdog with a latched fault."""
    problems = link.stop_all(estop=False)
    if problems:
        raise LinkError("motion done, but disarming failed: " + "; ".join(problems))
    print("disarmed: the lead screws hold the pose (`tdcr arm` or --arm before the next motion)")


def _parse_position(text: str) -> np.ndarray:
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise UsageError(f"--position {text!r}: expected X,Y,Z in m") from None
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise UsageError(f"--position {text!r}: expected 3 finite numbers X,Y,Z in m")
    return np.array(values)


def _run_stream(args, link, model, trajectory, target_tip, robot_name) -> int:
    streamer = _start_streamer(args, link, model)
    recorder = _Recorder(args.record, link, model, robot_name, 20.0) if args.record else None
    printer = _ProgressPrinter(model, recorder=recorder)
    print(f"moving: {trajectory.duration:.2f} s on the robot's clock, paced by {trajectory.pace}")
    try:
        result = streamer.run(trajectory, on_progress=printer)
    finally:
        printer.finish()
        if recorder is not None:
            recorder.close()
    _report_motion(model, link, target_tip, result)
    _finish_motion(link)
    return 0


# --- commands ------------------------------------------------------------------------------------

def run_status(args) -> int:
    from tdcr.link import health, state_name
    from tdcr.motion import KinematicModel
    robot = _robot(args)
    with _connect(args, sync_clocks=False) as link:
        link.telemetry.wait(lambda t: all(k in t.cable_states for k in link.segments), 1.0)
        _request_controller_status(link)
        states = link.telemetry.newest_cable_states()
        report = {"robot": robot.name, "controllers": []}
        for controller in link.controllers:
            flags = link.fault_flags(controller)
            status = link.telemetry.statuses.get(controller.component_id)
            entry = {
                "name": controller.name, "component": controller.component_id,
                "connection": controller.channel.connection, "board": controller.board,
                "firmware": controller.segments[0].firmware_version_text if controller.segments else "",
                "state": state_name(link.state(controller)), "faults": protocol.fault_names(flags),
                "fault_help": health.fault_remedies(flags),
                "loop": _loop_health(status), "losses": health.losses(status),
                "commander": health.commander(status),
                "segments": {},
            }
            for info in controller.segments:
                cable = states.get(info.segment)
                entry["segments"][info.segment] = None if cable is None else {
                    "length": list(cable.length), "setpoint": list(cable.length_setpoint),
                    "queue_depth": cable.queue_depth}
            report["controllers"].append(entry)
        try:
            _check_robot_matches(robot, link)
            model = KinematicModel(robot, link.segments)
            report["tip"] = model.tip_from_cables(_measured_cables(link, model)).tolist()
        except (LinkError, MotionError) as exc:
            report["tip"] = None
            report["tip_problem"] = str(exc)
        report["log"] = [f"[{e.component_id}] {e.text}" for e in link.telemetry.log]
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
            print(f"  loop: tick avg {loop['tick_avg_us']} us, max {loop['tick_max_us']} us of "
                  f"{loop['period_us']} us; start late p99 {loop['late_p99_us']} us, max "
                  f"{loop['late_max_us']} us, {loop['ticks_missed']} missed")
            print(f"  setpoints {loop['setpoints_accepted']} accepted, "
                  f"{loop['setpoints_rejected']} rejected, {loop['setpoints_dropped']} dropped (late or queue "
                  f"full); last reset {loop['reset_cause']}")
        print(f"  {health.loss_line(entry['losses'])}")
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


def _request_controller_status(link) -> None:
    """Ask controllers not yet heard for TDCR_CONTROLLER_STATUS (sent at 1 Hz), then wait briefly."""
    from tdcr.link.identity import MAV_CMD_REQUEST_MESSAGE
    for controller in link.controllers:
        if controller.component_id not in link.telemetry.statuses:
            try:
                controller.commands.send(MAV_CMD_REQUEST_MESSAGE,
                                         [protocol.MAVLINK_MSG_ID_TDCR_CONTROLLER_STATUS],
                                         timeout=0.3, retries=1)
            except LinkError:
                pass  # the line for it says "no TDCR_CONTROLLER_STATUS received"
    link.telemetry.wait(lambda t: all(c.component_id in t.statuses for c in link.controllers), 1.0)


def _loop_health(status) -> dict | None:
    """The control loop's timing and the setpoint counters from one TDCR_CONTROLLER_STATUS."""
    if status is None:
        return None
    return {"period_us": status.loop_period, "tick_avg_us": status.loop_time_avg,
            "tick_max_us": status.loop_time_max, "late_p99_us": status.tick_late_p99,
            "late_max_us": status.tick_late_max, "ticks_missed": status.ticks_missed,
            "setpoints_accepted": status.setpoints_accepted,
            "setpoints_rejected": status.setpoints_rejected, "setpoints_dropped": status.setpoints_dropped,
            "reset_cause": protocol.enum_name("TDCR_RESET_CAUSE", status.reset_cause)}


def run_simple(args) -> int:
    with _connect(args, sync_clocks=False) as link:
        try:
            if args.action == "arm":
                blocking = [text for kind, text in _blockers(link) if kind != "not armed"]
                if blocking:
                    raise MotionError("cannot arm: " + "; ".join(blocking))
                link.arm()
                link.release()  # the next command's host (`tdcr move`, another process) claims them
                print("armed and holding: start a motion (`tdcr move`, `play`, `jog`) within ARM_IDLE_MS "
                      "(30 s by default), else the controllers disarm by themselves; the first host "
                      "to stream drives them")
            elif args.action == "disarm":
                link.disarm()
                print("disarmed")
            elif args.action == "estop":
                problems = link.stop_all(estop=True)
                if problems:
                    raise LinkError("; ".join(problems))
                print("e-stopped: outputs off; `tdcr clear` to return to DISARMED")
            else:
                link.clear_faults()
                print("faults cleared: controllers DISARMED")
        except CommandError as exc:
            hint = {"arm": "see `tdcr status` for state and faults",
                    "clear": "a fault whose cause is still present stays set: see `tdcr status`"}
            raise type(exc)(f"{exc}; {hint.get(args.action, 'see `tdcr status`')}",
                            command=exc.command, result=exc.result) from None
    return 0


def run_home(args) -> int:
    from tdcr.link import state_name
    with _connect(args, sync_clocks=False) as link:
        link.home(HOME_METHODS[args.method])
        print(f"homing ({args.method}) started on {len(link.controllers)} controller(s)")
        if args.no_wait:
            return 0
        deadline = time.monotonic() + 600.0
        acked = time.monotonic()  # every controller has acknowledged: it is homing now
        seen_homing: set[int] = set()

        def done_homing(controller) -> bool:
            report = link.report_since(controller, acked)
            if report is None:
                return False
            state, flags = report
            if state == HOMING:
                seen_homing.add(controller.component_id)
                return False
            # Only reports received after the ack count: when the link stalls, the newest report
            # is one from before the command (DISARMED, not homed), not the end of homing. Should
            # such a report still come after the ack (reordered), wait for HOMING or its end.
            return (controller.component_id in seen_homing or state != DISARMED
                    or not flags & FAULT_NOT_HOMED)

        def finished(_):
            return all(done_homing(c) for c in link.controllers)

        while not link.telemetry.wait(finished, 1.0):
            link.check_alive(timeout=3.0)
            if time.monotonic() > deadline:
                raise LinkError("homing did not finish within 10 minutes")
            print("  homing: " + ", ".join(f"{c.name} {state_name(link.state(c))}" for c in link.controllers))
        # Judged on the reports that ended the wait, not on a newer mix of messages.
        final = [(c, *link.report_since(c, acked)) for c in link.controllers]
        failed = [(c, state, flags) for c, state, flags in final if state != DISARMED or flags]
        if failed:
            raise MotionError("homing failed: " + "; ".join(
                f"{c.name} is {state_name(state)} ({', '.join(protocol.fault_names(flags))})"
                for c, state, flags in failed) + "; see `tdcr status` for the controllers' messages")
        print("homed: every controller DISARMED without faults (`tdcr arm` to move)")
    return 0


def run_move(args) -> int:
    from tdcr.motion import KinematicModel, joint_move, line_move, make_profile
    target = _parse_position(args.position)
    robot = _robot(args)
    with _connect(args) as link:
        _check_robot_matches(robot, link)
        model = KinematicModel(robot, link.segments)
        _refuse_unless_ready(link, args.arm, "move")
        start = _measured_cables(link, model)
        profile = make_profile(args.profile)
        tolerance = args.tolerance / 1000.0
        if args.path == "line":
            trajectory = line_move(model, start, target, args.speed_scale, profile, goal_tolerance=tolerance)
        else:
            outcome = model.solve(target, near_cables=start)
            if not outcome.reachable and outcome.error > tolerance:
                raise MotionError(outcome.reason(target))
            trajectory = joint_move(model, start, outcome.cables, args.speed_scale, profile)
        return _run_stream(args, link, model, trajectory, target, robot.name)


def run_play(args) -> int:
    from tdcr.kinematics import Arc
    from tdcr.motion import KinematicModel, concatenate, joint_move, waypoints
    from tdcr.motion.files import read_play_file
    robot = _robot(args)
    play = read_play_file(args.file, [s.length for s in robot.segments])
    with _connect(args) as link:
        _check_robot_matches(robot, link)
        model = KinematicModel(robot, link.segments)
        _refuse_unless_ready(link, args.arm, "move")
        if play.positions is not None:
            cables, tips = [], []
            near = _measured_cables(link, model)
            for row, tip in enumerate(play.positions):
                outcome = model.solve(tip, near_cables=near)
                if not outcome.reachable:
                    raise MotionError(f"{args.file}: row {row + 2}: {outcome.reason(tip)}")
                cables.append(outcome.cables)
                near = outcome.cables
                tips.append(tip)
            tips = np.array(tips)
        else:
            cables = [model.cables_from_arcs([Arc(*arc) for arc in row]) for row in play.arcs]
            tips = np.array([model.tip_from_cables(c) for c in cables])
        start = _measured_cables(link, model)
        approach = joint_move(model, start, cables[0], args.speed_scale)
        approach.tips = np.array([model.tip_from_cables(start), tips[0]]) if len(approach.knots) == 2 else tips[:1]
        timed = waypoints(model, play.times, cables, args.speed_scale, stretch=args.stretch, tips=tips)
        trajectory = concatenate([approach, timed])
        return _run_stream(args, link, model, trajectory, tips[-1], robot.name)


def run_record(args) -> int:
    from tdcr.motion import KinematicModel
    robot = _robot(args)
    if args.duration is not None and not args.duration > 0:
        raise UsageError("--duration must be > 0 s")
    with _connect(args) as link:
        _check_robot_matches(robot, link)
        model = KinematicModel(robot, link.segments)
        _measured_cables(link, model)
        recorder = _Recorder(args.file, link, model, robot.name, args.sample_rate)
        print(f"recording to {args.file}" + (f" for {args.duration:g} s" if args.duration else ", Ctrl-C to stop"))
        try:
            while args.duration is None or (time.monotonic() - recorder._start_host) * recorder._scale < args.duration:
                recorder.sample()
                link.check_alive(timeout=3.0)
                time.sleep(min(0.01, recorder.period / recorder._scale / 2))
        except KeyboardInterrupt:
            pass
        finally:
            recorder.close()
        print(f"{recorder.writer.rows} rows written to {args.file}")
    return 0


def run_jog(args) -> int:
    from tdcr.motion import KinematicModel
    from tdcr.motion.jog import JogFeed, KeyReader, controller_lines
    if not 0 < args.step <= 50:
        raise UsageError("--step must be in (0, 50] mm")
    robot = _robot(args)
    with _connect(args) as link:
        _check_robot_matches(robot, link)
        model = KinematicModel(robot, link.segments)
        _refuse_unless_ready(link, args.arm, "jog")
        streamer = _start_streamer(args, link, model)
        keys = KeyReader(sys.stdin.fileno())
        feed = JogFeed(model, _measured_cables(link, model), keys, sys.stdout,
                       status=lambda: controller_lines(link), speed_scale=args.speed_scale,
                       step=args.step / 1000.0)
        recorder = _Recorder(args.record, link, model, robot.name, 20.0) if args.record else None
        try:
            feed.draw(force=True)
            streamer.stream(feed, on_progress=(lambda p: p.robot_now >= 0 and recorder.sample(p.robot_now))
                            if recorder else None)
        finally:
            keys.close()
            if recorder is not None:
                recorder.close()
        feed.draw(force=True)
        _finish_motion(link)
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
