"""A connected robot for scripts and the CLI: the safe sequence of every command in one place.

    import tdcr
    with tdcr.connect() as robot:          # the running sim; tdcr.connect("lab.toml"), connect=[...]
        robot.home()
        robot.move(position=(0.03, 0.0, 0.217))
        print(robot.tip())

Every motion checks the robot file against the controllers, plans, checks the whole plan against
the robot's limits (motion/limits.py) and every argument and output file, and only then arms;
it streams, and disarms when it ends, however it ends (an exception in the caller's callback, a
closed pipe, Ctrl-C, a signal the CLI turns into one). Closing the session (or leaving the
`with` block, or the interpreter exiting) disarms what it armed. Nothing here installs signal
handlers or prints: a notebook can hold a session open between cells.
"""

from __future__ import annotations

import math
import pathlib
import statistics
import threading
import time
import weakref
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from tdcr import connections as connections_of
from tdcr import protocol
from tdcr.errors import CommandError, LinkError, MotionError, UsageError
from tdcr.robot import Robot, load_robot

ARMED, DISARMED, HOMING, FAULT, ESTOP = 3, 1, 2, 4, 5
FAULT_NOT_HOMED = 256
HOME_METHODS = {"end-stop": 0, "current": 1}
RECORD_RATE_HZ = 20.0  # rows per second of a motion's recording, on the robot's clock
# A jog's setpoint lead (robot s): a key shows in motion this much after its first new setpoint
# (sent with the next 20 ms tick); planned motions queue as much as fits. 0.05 s was tried: on the 4x
# sim under two busy loops (12.5 ms of host margin) setpoints arrived late in 2 of 4 runs; 0.1 s
# passed every run. Shorter on a quiet host: --lead (StreamSettings.lead).
JOG_LEAD_S = 0.1


def connect(robot: Robot | str | pathlib.Path | None = None, connect: str | Sequence[str] | None = None,
            timeout: float = 5.0, sync_clocks: bool = True) -> "Session":
    """A session with the robot: `robot` is a robot file, a built-in name or a Robot (default: the
    running sim's); `connect` one pymavlink connection string or a list (default: the robot
    file's connections, else the running sim). sync_clocks=False skips fitting the controllers'
    clocks (reading and simple commands need none; motions do). Raises LinkError when nothing answers."""
    if isinstance(robot, Robot):
        description = robot
    else:
        description = load_robot(connections_of.robot_name(None if robot is None else str(robot)))
    explicit = [connect] if isinstance(connect, str) else list(connect or ())
    return Session(description, connections_of.connections(description, explicit), timeout=timeout,
                   sync_clocks=sync_clocks)


@dataclass
class MotionReport:
    """How a motion ended: where the tip is, how far from the target, what the stream saw."""

    tip: np.ndarray | None  # measured tip position at the end, m
    target: np.ndarray | None  # the tip position asked for (a move's), else the planned final tip, m
    error: float | None  # m between them
    host_seconds: float
    robot_seconds: float
    settled: bool
    late_ticks: int
    dropped: int
    disarm_problems: list[str]
    direction: np.ndarray | None = None  # measured tip z axis at the end, when a direction was asked
    target_direction: np.ndarray | None = None  # the direction asked for (unit)
    angle_error: float | None = None  # rad between them

    def summary(self) -> str:
        if self.tip is None:
            return f"done in {self.host_seconds:.2f} s"
        line = (f"done in {self.host_seconds:.2f} s ({self.robot_seconds:.2f} s on the robot's clock): tip "
                + " ".join(f"{round(v, 4) + 0.0:+.4f}" for v in self.tip) + " m")
        if self.error is not None:
            line += f", {self.error * 1000:.2f} mm from the target"
        if self.angle_error is not None:
            line += (", direction " + " ".join(f"{round(v, 3) + 0.0:+.3f}" for v in self.direction)
                     + f", {math.degrees(self.angle_error):.2f} deg from the target direction")
        if not self.settled:
            line += " (cables still settling)"
        if self.late_ticks:
            line += f"; {self.late_ticks} setpoints sent late (host too busy?)"
        if self.dropped:
            line += f"; the controllers dropped {self.dropped} setpoints as late or beyond their queue"
        return line


@dataclass(frozen=True)
class StreamSettings:
    """How setpoints go out, checked before anything is armed."""

    speed_scale: float = 1.0
    rate: float = 50.0  # Hz on the robot's clock
    lead: float | None = None  # s on the robot's clock; None = as much as the controllers queue

    def check(self) -> "StreamSettings":
        if not (math.isfinite(self.speed_scale) and 0 < self.speed_scale <= 1):
            raise UsageError(f"speed scale {self.speed_scale:g} must be in (0, 1]: 1 = the actuators' rated speed")
        if not (math.isfinite(self.rate) and 1.0 <= self.rate <= 500.0):
            raise UsageError(f"setpoint rate {self.rate:g} Hz must be within 1..500 Hz")
        if self.lead is not None and not (math.isfinite(self.lead) and 0 < self.lead <= 5.0):
            raise UsageError(f"lead {self.lead:g} s must be within (0, 5] s")
        return self


def _close_link(link, armed_flag: list, owns_link: bool = True) -> None:
    """Finalizer: a session dropped or left open at interpreter exit disarms what it armed."""
    try:
        if armed_flag[0] or link.started_motion:
            link.stop_all(estop=False)
    finally:
        if owns_link:
            link.close()


class Session:
    """One robot on its link. Use tdcr.connect(); close() (or `with`) when done."""

    def __init__(self, robot: Robot, connections: Sequence[str], timeout: float = 5.0,
                 sync_clocks: bool = True):
        from tdcr.link import RobotLink, signing
        self._setup(robot, RobotLink.connect(list(connections), timeout=timeout, sync_clocks=sync_clocks,
                                             signing_key=signing.key_for(robot)), True)

    @classmethod
    def over(cls, robot: Robot, link) -> "Session":
        """A session on a RobotLink opened elsewhere: closing it disarms what it armed and leaves
        the link open for its owner."""
        session = cls.__new__(cls)
        session._setup(robot, link, False)
        return session

    def _setup(self, robot: Robot, link, owns_link: bool) -> None:
        self.robot = robot
        self.link = link
        self._armed = [False]  # shared with the finalizer: this session armed the controllers
        self._finalizer = weakref.finalize(self, _close_link, self.link, self._armed, owns_link)
        self._lock = threading.RLock()  # one motion at a time from this session
        self._model = None
        # The first telemetry shows where the robot is; without it no command can check its state.
        self.link.telemetry.wait(
            lambda t: all(c.component_id in t.heartbeats for c in self.link.controllers), 1.5)

    # --- life cycle -----------------------------------------------------------------------------
    def close(self) -> None:
        """Disarm what this session armed (if still armed by it) and close the link."""
        self._finalizer()

    def __enter__(self) -> "Session":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def model(self):
        """The robot in cable space, limits narrowed to the controllers'; checks the robot file
        against them first (MotionError/LinkError naming the difference)."""
        if self._model is None:
            from tdcr.motion import KinematicModel
            self.check_robot_matches()
            self._model = KinematicModel(self.robot, self.link.segments)
        return self._model

    # --- reading (open to every host) ----------------------------------------------------------------
    def check_robot_matches(self) -> None:
        """The robot file and the controllers must describe the same segments, or IK drives the
        wrong cables. Compared are the file's [[segments]] as written, what `tdcr flash` gave the
        boards: a [calibration] refines the host's model only (docs/robot.md)."""
        robot, link = self.robot, self.link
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
                                    f"{link.controller_of(k).name}: fix the robot file or reassign the "
                                    f"controller with `tdcr flash --segment {k}`")
        extra = sorted(set(link.segments) - set(range(len(robot.segments))))
        if extra:
            raise LinkError(f"controllers drive segments {extra} that {robot.source} does not have: "
                            f"use the matching --robot file")

    def cables(self) -> np.ndarray:
        """Measured cable lengths, m, actuators in robot order (segments base to tip)."""
        model = self.model
        link = self.link
        if not link.telemetry.wait(lambda t: all(k in t.cable_states for k in range(model.segment_count)), 1.5):
            missing = [k for k in range(model.segment_count) if k not in link.telemetry.cable_states]
            raise LinkError(f"no TDCR_CABLE_STATE from segments {missing}: is telemetry enabled on the controllers?")
        states = link.telemetry.newest_cable_states()
        return np.concatenate([np.asarray(states[k].length[:s.stop - s.start]) for k, s in enumerate(model.slices)])

    def tip(self) -> np.ndarray:
        """Measured tip position, m (FK of the measured cables). MotionError while any controller
        is not homed: its cable lengths mean nothing then."""
        unhomed = [c.name for c in self.link.controllers if self.link.fault_flags(c) & FAULT_NOT_HOMED]
        if unhomed:
            raise MotionError(f"{', '.join(unhomed)} not homed: the tip is unknown until `tdcr home`")
        return self.model.tip_from_cables(self.cables())

    def blockers(self) -> list[tuple[str, str]]:
        """Why the robot cannot move now, per controller: (kind, sentence with the command that
        fixes it). kind is "fault", "not homed", "homing" or "not armed"."""
        from tdcr.link import state_name
        found = []
        for controller in self.link.controllers:
            state = self.link.state(controller)
            flags = self.link.fault_flags(controller)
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

    def status(self) -> dict:
        """Every controller's state, faults, loop timing, losses, commander and cables, and the
        tip (None with the reason when unknown): what `tdcr status --json` prints."""
        from tdcr.link import health, state_name
        link = self.link
        link.telemetry.wait(lambda t: all(k in t.cable_states for k in link.segments), 1.0)
        self._request_controller_status()
        states = link.telemetry.newest_cable_states()
        report = {"robot": self.robot.name, "controllers": []}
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
                "signing": health.signing(status),
                "segments": {},
            }
            for info in controller.segments:
                cable = states.get(info.segment)
                entry["segments"][info.segment] = None if cable is None else {
                    "length": list(cable.length), "setpoint": list(cable.length_setpoint),
                    "queue_depth": cable.queue_depth}
            report["controllers"].append(entry)
        try:
            report["tip"] = self.tip().tolist()
        except (LinkError, MotionError) as exc:
            report["tip"] = None
            report["tip_problem"] = str(exc)
        report["log"] = [f"[{e.component_id}] {e.text}" for e in link.telemetry.log]
        return report

    def _request_controller_status(self) -> None:
        """Ask controllers not yet heard for TDCR_CONTROLLER_STATUS (sent at 1 Hz), then wait briefly."""
        from tdcr.link.identity import MAV_CMD_REQUEST_MESSAGE
        link = self.link
        for controller in link.controllers:
            if controller.component_id not in link.telemetry.statuses:
                try:
                    controller.commands.send(MAV_CMD_REQUEST_MESSAGE,
                                             [protocol.MAVLINK_MSG_ID_TDCR_CONTROLLER_STATUS],
                                             timeout=0.3, retries=1)
                except LinkError:
                    pass  # its entry says "no TDCR_CONTROLLER_STATUS received"
        link.telemetry.wait(lambda t: all(c.component_id in t.statuses for c in link.controllers), 1.0)

    def params(self, segment: int = 0) -> dict[str, float | int]:
        """Every parameter of the controller driving `segment` (0 = base), name -> value."""
        if segment not in self.link.segments:
            raise UsageError(f"segment {segment}: the link has segments {sorted(self.link.segments)} "
                             f"(counted from 0 at the base)")
        return {name: p.value for name, p in self.link.controller_of(segment).params.list().items()}

    # --- commands --------------------------------------------------------------------------------
    def arm(self, release: bool = False) -> None:
        """Arm every controller (closed-loop control on, holding the pose). release=True hands them
        over armed to the next host to stream (as `tdcr arm` does); else this session drives them
        and disarms them when it closes."""
        blocking = [text for kind, text in self.blockers() if kind != "not armed"]
        if blocking:
            raise MotionError("cannot arm: " + "; ".join(blocking))
        self.link.arm()
        self._armed[0] = True
        if release:
            self.link.release()
            self._armed[0] = False

    def disarm(self) -> None:
        self.link.disarm()
        self._armed[0] = False
        self.link.started_motion = False

    def estop(self) -> None:
        """Outputs off at once on every controller (accepted from any host)."""
        problems = self.link.stop_all(estop=True)
        self._armed[0] = False
        if problems:
            raise LinkError("; ".join(problems))

    def clear(self) -> None:
        """Clear latched faults: FAULT / ESTOP become DISARMED (a fault whose cause remains stays)."""
        self.link.clear_faults()

    def home(self, method: str = "end-stop", wait: bool = True, straight: bool = False,
             on_wait: Callable[[str], None] | None = None, timeout: float = 600.0) -> None:
        """Reference the actuators. "end-stop" drives each to its retracted end stop; "current"
        declares the present pose home and needs straight=True (the user confirms the robot is
        straight at home_position), except on the sim, whose plant starts there. on_wait gets a
        line whenever the controllers' states change while homing."""
        if method not in HOME_METHODS:
            raise UsageError(f"home method {method!r}: choose from {', '.join(sorted(HOME_METHODS))}")
        if method == "current" and not straight and not self._all_sim():
            raise UsageError("home --method current declares the present pose home: only right when the robot "
                             "is straight with every actuator at home_position. Confirm that with --yes "
                             "(straight=True in Python), or use the end-stop method")
        link = self.link
        from tdcr.link import state_name
        with self._lock:
            link.home(HOME_METHODS[method])
            if not wait:
                link.started_motion = False  # homing runs on the boards; ours to stop no more
                return
            try:
                self._wait_homed(on_wait, timeout, state_name)
            except MotionError:
                raise  # the boards ended the homing themselves (a fault): they are safe as they are
            except BaseException:
                # The host gives up on a homing still running (Ctrl-C, a lost link, a bug): stop it.
                link.stop_all(estop=False)
                raise
            finally:
                link.started_motion = False

    def _all_sim(self) -> bool:
        return all(c.board == "sim" for c in self.link.controllers)

    def _wait_homed(self, on_wait, timeout, state_name) -> None:
        link = self.link
        deadline = time.monotonic() + timeout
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

        last_line = None
        while not link.telemetry.wait(lambda _: all(done_homing(c) for c in link.controllers), 1.0):
            link.check_alive(timeout=3.0)
            if time.monotonic() > deadline:
                raise LinkError(f"homing did not finish within {timeout:g} s")
            line = "homing: " + ", ".join(f"{c.name} {state_name(link.state(c))}" for c in link.controllers)
            if on_wait is not None and line != last_line:
                on_wait(line)
            last_line = line
        # Judged on the reports that ended the wait, not on a newer mix of messages.
        final = [(c, *link.report_since(c, acked)) for c in link.controllers]
        failed = [(c, state, flags) for c, state, flags in final if state != DISARMED or flags]
        if failed:
            raise MotionError("homing failed: " + "; ".join(
                f"{c.name} is {state_name(state)} ({', '.join(protocol.fault_names(flags))})"
                for c, state, flags in failed) + "; see `tdcr status` for the controllers' messages")

    # --- motions ---------------------------------------------------------------------------------
    def move(self, position: Sequence[float] | None = None, *, direction: Sequence[float] | None = None,
             exact: str = "position", angle_tolerance: float = math.radians(1.0),
             arcs: Sequence | None = None, cables: Sequence[float] | None = None,
             actuator: int | None = None, to: float | None = None,
             path: str = "line", profile: str = "min-jerk", tolerance: float = 1e-3,
             arm: bool = True, record: str | pathlib.Path | None = None,
             on_progress: Callable | None = None, on_start: Callable | None = None,
             **stream) -> MotionReport:
        """Move to one kind of target:
        - position (m, base frame) and/or direction (the tip's z axis): path="line" moves the tip
          straight (and turns it evenly), "joint" straight in cable space; exact says what is met
          exactly when not both can be ("position" or "direction"); tolerance (m) and
          angle_tolerance (rad) accept the nearest reachable pose that far off;
        - arcs: one Arc (or (s, kappa, phi)) per segment, base first, straight in cable space;
        - cables: cable lengths (m, actuator order), straight in cable space;
        - actuator (0-based) and to (m from its retracted end stop): bring-up, one actuator, the
          others held.
        arm=False: the controllers must be armed already (`tdcr arm`). on_start(trajectory) is
        called once the plan passed every check, before arming. stream: speed_scale, rate, lead."""
        from tdcr.kinematics import Arc
        from tdcr.motion import make_profile, moves
        from tdcr.motion.limits import Where, check_arcs
        settings = StreamSettings(**stream).check()
        kinds = [name for name, given in (("position/direction", position is not None or direction is not None),
                                          ("arcs", arcs is not None), ("cables", cables is not None),
                                          ("actuator", actuator is not None or to is not None)) if given]
        if len(kinds) != 1:
            raise UsageError("move needs one kind of target: position and/or direction, arcs, cables, "
                             f"or actuator with to (got {', '.join(kinds) or 'none'})")
        if path not in ("line", "joint"):
            raise UsageError(f"path {path!r}: line or joint")
        if not (math.isfinite(tolerance) and tolerance >= 0):
            raise UsageError(f"tolerance {tolerance!r} m must be a finite distance >= 0")
        if not (math.isfinite(angle_tolerance) and angle_tolerance > 0):
            raise UsageError(f"angle tolerance {angle_tolerance!r} rad must be > 0")
        shape = make_profile(profile)
        with self._lock:
            model = self.model
            self._refuse_unless_ready(arm, "move")
            start = self.cables()
            target, target_direction, consistent = None, None, True
            if kinds[0] == "position/direction":
                goal_position = None if position is None else _finite_vector(position, 3, "position")
                goal_direction = None if direction is None else _finite_vector(direction, 3, "direction")
                if goal_direction is not None:
                    norm = float(np.linalg.norm(goal_direction))
                    if norm < 1e-9:
                        raise UsageError("direction: must not be zero")
                    goal_direction = goal_direction / norm
                trajectory = moves.pose_move(model, start, goal_position, goal_direction, exact=exact, path=path,
                                             speed_scale=settings.speed_scale, profile=shape,
                                             tolerance=tolerance, angle_tolerance=angle_tolerance)
                # Judged against what was asked: --exact or a tolerance may plan an end elsewhere.
                target, target_direction = goal_position, goal_direction
            elif kinds[0] == "arcs":
                shapes = [a if isinstance(a, Arc) else Arc(*map(float, a)) for a in arcs]
                if len(shapes) != model.segment_count:
                    raise UsageError(f"arcs: {len(shapes)} given, the robot has {model.segment_count} segments")
                check_arcs(model, [shapes], Where("move --arc"))
                trajectory = moves.arc_move(model, start, shapes, settings.speed_scale, shape)
            elif kinds[0] == "cables":
                goal = _finite_vector(cables, model.actuator_count, "cable lengths")
                trajectory = moves.cable_move(model, start, goal, settings.speed_scale, shape)
            else:
                if actuator is None or to is None:
                    raise UsageError("actuator and to go together")
                trajectory = moves.actuator_move(model, start, int(actuator), float(to), settings.speed_scale, shape)
                consistent = False  # one cable alone, off every shape on purpose: bring-up
            return self.run(trajectory, source="move", target_tip=target, arm=arm, record=record,
                            on_progress=on_progress, on_start=on_start, settings=settings,
                            consistent=consistent, target_direction=target_direction)

    def time_scale(self) -> float:
        """Robot seconds per host second (the controllers' median clock rate; 1 on hardware)."""
        return statistics.median(c.clock.map.rate for c in self.link.controllers)

    def plan_play(self, file: str | pathlib.Path, speed_scale: float = 1.0, stretch: bool = False):
        """The trajectory of a play file from where the robot is, checked: (trajectory, final tip)."""
        from tdcr.kinematics import Arc
        from tdcr.motion import concatenate, joint_move, waypoints
        from tdcr.motion.files import read_play_file
        from tdcr.motion.limits import Where, check_arcs
        play = read_play_file(file, [s.length for s in self.robot.segments])
        model = self.model
        rows = [row + 2 for row in range(len(play.times))]  # data row numbers: the header is row 1
        where = Where(str(file), rows)
        if play.positions is not None:
            cables, tips = [], []
            near = self.cables()
            for row, tip in enumerate(play.positions):
                outcome = model.solve(tip, near_cables=near)
                if not outcome.reachable:
                    raise MotionError(f"{where.of(row)}: {outcome.reason(tip)}")
                cables.append(outcome.cables)
                near = outcome.cables
                tips.append(tip)
            tips = np.array(tips)
        else:
            arcs = [[Arc(*arc) for arc in row] for row in play.arcs]
            check_arcs(model, arcs, where)
            cables = [model.cables_from_arcs(row) for row in arcs]
            tips = np.array([model.tip_from_cables(c) for c in cables])
        start = self.cables()
        approach = joint_move(model, start, cables[0], speed_scale)
        approach.tips = np.array([model.tip_from_cables(start), tips[0]]) if len(approach.knots) == 2 else tips[:1]
        try:
            timed = waypoints(model, play.times, cables, speed_scale, stretch=stretch, tips=tips)
        except MotionError as exc:
            raise MotionError(f"{file}: {exc}") from None
        from tdcr.motion.limits import check_motion
        check_motion(model, timed, where)
        return concatenate([approach, timed]), tips[-1]

    def play(self, file: str | pathlib.Path, *, stretch: bool = False, arm: bool = True,
             record: str | pathlib.Path | None = None, on_progress: Callable | None = None,
             on_start: Callable | None = None, **stream) -> MotionReport:
        """Play a trajectory file: t,x,y,z tip positions (m) or t,kappa1,phi1[,s1],... arcs, after a
        joint-space approach to its first row. stretch=True slows steps too fast for the actuators."""
        settings = StreamSettings(**stream).check()
        with self._lock:
            self.model
            self._refuse_unless_ready(arm, "play")
            trajectory, final_tip = self.plan_play(file, settings.speed_scale, stretch)
            return self.run(trajectory, source=str(file), target_tip=final_tip, arm=arm, record=record,
                            on_progress=on_progress, on_start=on_start, settings=settings)

    def run(self, trajectory, *, source: str = "motion", target_tip=None, arm: bool = True,
            record: str | pathlib.Path | None = None, on_progress: Callable | None = None,
            on_start: Callable | None = None, settings: StreamSettings | None = None,
            consistent: bool = True, target_direction=None) -> MotionReport:
        """Check a planned trajectory against every limit, then arm, stream and disarm.
        target_tip / target_direction: what the report measures the end against."""
        from tdcr.motion.limits import Where, check_motion
        settings = (settings or StreamSettings()).check()
        with self._lock:
            model = self.model
            check_motion(model, trajectory, Where(source), consistent)
            if on_start is not None:
                on_start(trajectory)
            return self._drive(lambda streamer, progress: streamer.run(trajectory, on_progress=progress),
                               arm=arm, record=record, on_progress=on_progress, settings=settings,
                               target_tip=target_tip, robot_seconds=trajectory.duration,
                               target_direction=target_direction)

    def stream(self, feed, *, arm: bool = True, record: str | pathlib.Path | None = None,
               on_progress: Callable | None = None, settings: StreamSettings | None = None,
               on_streamer: Callable | None = None) -> MotionReport:
        """Stream a Feed (jogging: its planner keeps every setpoint inside the limits, as
        motion/limits.py's checks would), armed and disarmed as every motion is. on_streamer(streamer)
        is called once streaming is about to start (to hand a stop event to another thread)."""
        settings = (settings or StreamSettings()).check()

        def run(streamer, progress):
            if on_streamer is not None:
                on_streamer(streamer)
            return streamer.stream(feed, on_progress=progress)

        with self._lock:
            return self._drive(run, arm=arm, record=record, on_progress=on_progress, settings=settings,
                               target_tip=None, robot_seconds=None)

    def _refuse_unless_ready(self, arm: bool, what: str) -> None:
        """MotionError with the remedies unless every controller is armed (or only needs arming and
        the caller asked for it)."""
        blocking = [text for kind, text in self.blockers() if not (arm and kind == "not armed")]
        if blocking:
            raise MotionError(f"refusing to {what}: " + "; ".join(blocking))

    def _drive(self, run, *, arm, record, on_progress, settings, target_tip, robot_seconds,
               target_direction=None) -> MotionReport:
        """Arm (or claim controllers `tdcr arm` released) as the last step before streaming, run,
        and disarm whatever happens. The recording file is opened before arming: a path that
        cannot be written refuses the motion with the robot untouched."""
        from tdcr.motion import Streamer
        from tdcr.motion.streamer import disarm_after_interrupt
        self._refuse_unless_ready(arm, "move")
        recorder = Recorder(record, self.link, self.model, self.robot.name, RECORD_RATE_HZ) if record else None
        link = self.link
        try:
            link.arm()
            self._armed[0] = True
            streamer = Streamer(link, self.model.slices, rate_hz=settings.rate, lead_time=settings.lead)

            def progress(p):
                if recorder is not None and p.robot_now >= 0:
                    recorder.sample(p.robot_now)
                if on_progress is not None:
                    on_progress(p)

            result = run(streamer, progress)
        except KeyboardInterrupt:
            self._armed[0] = False
            raise disarm_after_interrupt(link) from None
        except BaseException:
            # Whatever failed (the caller's callback, a closed pipe, a bug), nothing stays armed.
            link.stop_all(estop=False)
            self._armed[0] = False
            link.started_motion = False
            raise
        finally:
            if recorder is not None:
                recorder.close()
        problems = link.stop_all(estop=False)
        self._armed[0] = False
        link.started_motion = False
        if problems:
            raise LinkError("motion done, but disarming failed: " + "; ".join(problems))
        tip = error = direction = angle_error = None
        if result.measured is not None:
            frame = self.model.tip_frame_from_cables(result.measured)
            tip = frame[:3, 3]
            if target_tip is not None:
                error = float(np.linalg.norm(tip - np.asarray(target_tip)))
            if target_direction is not None:
                from tdcr.kinematics.ik.pose import angle_between
                direction = frame[:3, 2]
                angle_error = float(angle_between(direction, np.asarray(target_direction, dtype=float)))
        return MotionReport(tip, None if target_tip is None else np.asarray(target_tip), error,
                            result.host_seconds, result.robot_seconds if robot_seconds is None else robot_seconds,
                            result.settled, result.late_ticks, result.dropped, problems, direction,
                            None if target_direction is None else np.asarray(target_direction, dtype=float),
                            angle_error)

    def record(self, file: str | pathlib.Path, duration: float | None = None, sample_rate: float = 20.0,
               stop: threading.Event | None = None) -> int:
        """Record telemetry with the tip from FK to a CSV for `duration` s on the robot's clock (or
        until `stop` is set, or Ctrl-C); returns the rows written. Arms nothing."""
        if duration is not None and not (math.isfinite(duration) and duration > 0):
            raise UsageError("duration must be > 0 s")
        if not (math.isfinite(sample_rate) and 0 < sample_rate <= 200):
            raise UsageError("sample rate must be within (0, 200] Hz")
        self.cables()
        recorder = Recorder(file, self.link, self.model, self.robot.name, sample_rate)
        try:
            while duration is None or recorder.robot_elapsed() < duration:
                if stop is not None and stop.is_set():
                    break
                recorder.sample()
                self.link.check_alive(timeout=3.0)
                time.sleep(min(0.01, recorder.period / recorder.scale / 2))
        except KeyboardInterrupt:
            pass
        finally:
            recorder.close()
        return recorder.writer.rows


class Recorder:
    """Rows of a recording from the newest telemetry, at a fixed rate on the robot's clock.

    A row's t is when its cable lengths were measured (the base segment's TDCR_CABLE_STATE
    time_usec, on the recording's timeline), not when the host got round to writing it: a
    loaded host writes late, and a row stamped with its writing time puts a moving cable up to
    a setpoint lead (0.56 s) away from where it was, which a tracker's samples then disagree
    with (calibrate fit, validate).
    """

    def __init__(self, path, link, model, robot_name: str, rate: float):
        from tdcr.motion.files import RecordingWriter
        self.link = link
        self.model = model
        self.writer = RecordingWriter(path, model.actuator_count, robot_name)
        self.period = 1.0 / rate
        self._next = 0.0
        self._start_host = time.monotonic()
        self.scale = statistics.median(c.clock.map.rate for c in link.controllers)
        self._origin_us: float | None = None  # the base controller's clock at t = 0 of the recording
        self._last_us: int | None = None

    def robot_elapsed(self) -> float:
        return (time.monotonic() - self._start_host) * self.scale

    def sample(self, robot_time: float | None = None) -> None:
        if robot_time is None:
            robot_time = self.robot_elapsed()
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
        if first.time_usec == self._last_us:
            return  # no new measurement since the last row
        if self._origin_us is None:
            base = next((c for c in self.link.controllers if c.component_id == first.component_id), None)
            now_us = base.clock.map.to_controller_us(time.monotonic()) if base is not None else first.time_usec
            self._origin_us = now_us - robot_time * 1e6
        self._last_us = first.time_usec
        measured_at = (first.time_usec - self._origin_us) / 1e6
        state = max(self.link.state(c) or 0 for c in self.link.controllers)
        faults = 0
        for controller in self.link.controllers:
            faults |= self.link.fault_flags(controller)
        self.writer.write(measured_at, tip, target, state if first else 0, faults, lengths, setpoints)

    def close(self) -> None:
        self.writer.close()


def _finite_vector(values, count: int, what: str) -> np.ndarray:
    try:
        vector = np.asarray([float(v) for v in values], dtype=float)
    except (TypeError, ValueError):
        raise UsageError(f"{what}: expected {count} numbers, got {values!r}") from None
    if vector.shape != (count,) or not np.all(np.isfinite(vector)):
        raise UsageError(f"{what}: expected {count} finite numbers, got {values!r}")
    return vector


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


__all__ = ["connect", "Session", "MotionReport", "StreamSettings", "Recorder", "CommandError"]
