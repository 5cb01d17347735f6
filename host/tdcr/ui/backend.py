"""The dashboard's one adapter to the robot: snapshots and shapes, jog, move, e-stop, params, recordings.

The server and the page reach the robot only through RobotBackend. It is built on the Python
API: a tdcr.session (robot file, connections, status, blockers, homing, arming and disarming of
every motion, recordings) and `tdcr jog`'s library (tdcr.motion.jog.JogSession, driven through
its JogCommand), imported rather than copied.

Threads: the link's receive threads feed the telemetry; one jog session (while armed) streams on
its own thread; a recording samples on its own thread. The server calls the blocking methods
from an executor, never from its event loop (snapshot() is the exception: it only reads).
"""

from __future__ import annotations

import contextlib
import datetime
import itertools
import math
import pathlib
import statistics
import threading
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from tdcr import protocol
from tdcr.errors import LinkError, MotionError, MotionInterrupted, TdcrError, UsageError
from tdcr.kinematics import batch_forward, bends_from_cables, tendon_routing
from tdcr.link import RobotLink, state_name
from tdcr.motion import KinematicModel
from tdcr.motion import jog as jog_module
from tdcr.session import JOG_LEAD_S
from tdcr.session import Recorder as SessionRecorder

MAV_CMD_SET_MESSAGE_INTERVAL = 511
FIRMWARE_CABLE_STATE_HZ = 20.0  # the firmware's default TDCR_CABLE_STATE rate, restored on close
JOG_RATE_HZ = 50.0  # setpoint rate of a jog session on the robot's clock, as `tdcr jog` uses
MODES = ("translate", "tilt", "actuator")
# Step bounds per jog mode (SI units: m, rad, m) and their defaults.
# The page's jog modes and the terminal jog's they are.
PAGE_MODES = {"translate": "base", "tilt": "tilt", "actuator": "actuator"}
STEP_LIMITS = {"translate": (0.0005, 0.050),
               "tilt": (math.radians(0.5), math.radians(15.0)),
               "actuator": (0.0001, 0.010)}
STEP_DEFAULTS = {"translate": 0.005, "tilt": math.radians(3.0), "actuator": 0.002}
SPEED_LIMITS = (1 / 16, 1.0)  # of the jog's speed (JogCommand.set_speed_factor)
AXES = ("+x", "-x", "+y", "-y", "+z", "-z")
CONTINUOUS_DISKS = 8  # disks drawn on a continuous-model segment (sections = 0)
LOG_KEPT = 300


def _round(points) -> list:
    """Coordinates to 10 um: enough for the page, and a third of the JSON of full floats."""
    return np.round(np.asarray(points, dtype=float), 5).tolist()


class LossCounter:
    """Frames received and lost per controller, from the MAVLink sequence numbers of its messages.

    A gap in a sender's sequence is frames lost on the way (serial noise, UDP, CAN reassembly);
    a step back of more than half the range is reordering or a reboot, not counted as loss.
    """

    def __init__(self):
        self._lock = threading.Lock()
        self._last: dict[tuple[int, int], int] = {}
        self.received: dict[int, int] = {}
        self.lost: dict[int, int] = {}
        self.longest_gap: dict[int, float] = {}  # s between two messages, the longest so far
        self._heard: dict[int, float] = {}

    def __call__(self, msg) -> None:
        key = (msg.get_srcSystem(), msg.get_srcComponent())
        seq = msg.get_seq()
        now = time.monotonic()
        with self._lock:
            heard = self._heard.get(key[1])
            if heard is not None:
                self.longest_gap[key[1]] = max(self.longest_gap.get(key[1], 0.0), now - heard)
            self._heard[key[1]] = now
            last = self._last.get(key)
            self._last[key] = seq
            component = key[1]
            self.received[component] = self.received.get(component, 0) + 1
            if last is not None:
                gap = (seq - last - 1) % 256
                if 0 < gap < 128:
                    self.lost[component] = self.lost.get(component, 0) + gap

    def of(self, component: int) -> tuple[int, int, float]:
        with self._lock:
            return (self.received.get(component, 0), self.lost.get(component, 0),
                    self.longest_gap.get(component, 0.0))


class JogSession:
    """The robot armed and streaming: `tdcr jog`'s library (tdcr.motion.jog.JogSession) on a thread
    of its own, driven by the page's buttons through its JogCommand; the tdcr.session arms it and
    disarms it however the stream ends."""

    def __init__(self, backend: "RobotBackend", measured: np.ndarray):
        self.backend = backend
        self.robot = backend._robot_session()
        settings = backend.jog
        self.jog = jog_module.JogSession(
            backend.model, measured, tick=1.0 / JOG_RATE_HZ, time_scale=self.robot.time_scale(),
            settings=jog_module.JogSettings(step=settings.steps["translate"], tilt_step=settings.steps["tilt"],
                                            cable_step=settings.steps["actuator"]))
        self.command = self.jog.command
        self.apply(settings)
        self.streamer = None
        self.error: str | None = None
        self.estopped = False
        self.ended = threading.Event()
        self._thread = threading.Thread(target=self._run, name="ui-jog-session", daemon=True)

    def apply(self, settings: "JogSettings") -> None:
        """The page's mode, steps, speed and actuator, on the fly."""
        self.command.set_mode(PAGE_MODES[settings.mode])
        self.command.set_actuator(settings.actuator)
        self.command.update_settings(step=settings.steps["translate"], tilt_step=settings.steps["tilt"],
                                     cable_step=settings.steps["actuator"])
        self.command.set_speed_factor(settings.speed)

    def start(self) -> None:
        self.jog.start()  # the planner, and the GIL switch interval the streamer needs
        self._thread.start()

    def _run(self) -> None:
        from tdcr.session import StreamSettings
        try:
            self.robot.stream(self.jog.feed, arm=True, settings=StreamSettings(rate=JOG_RATE_HZ, lead=JOG_LEAD_S),
                              on_streamer=self._streaming)
            self.backend.say("disarmed: the lead screws hold the pose")
        except MotionInterrupted as exc:
            if not self.estopped:
                self.backend.say(str(exc))
        except TdcrError as exc:  # a fault or a lost controller: the streamer e-stopped them
            if not self.estopped:
                self.error = str(exc)
                self.backend.say(f"motion stopped: {exc}")
        except Exception as exc:  # the session disarmed them; say what broke
            self.error = f"{type(exc).__name__}: {exc}"
            self.backend.say(f"jog session failed ({self.error}); the controllers were disarmed")
        finally:
            self.jog.close()
            self.ended.set()

    def _streaming(self, streamer) -> None:
        self.streamer = streamer

    def view(self):
        return self.jog.view()

    def stop(self, timeout: float = 5.0) -> None:
        """End streaming: the feed finishes, the session disarms the controllers."""
        self.command.request_quit()
        self.ended.wait(timeout)

    @property
    def active(self) -> bool:
        return not self.ended.is_set()


@dataclass
class JogSettings:
    steps: dict
    speed: float  # fraction of the rated actuator speed
    mode: str = "translate"
    actuator: int = 0


class Recording:
    """A recording in progress: the rows of `tdcr record`, sampled on a thread of its own."""

    def __init__(self, backend: "RobotBackend", path: pathlib.Path, rate_hz: float = 20.0):
        self.path = path
        self.started = time.time()
        self._recorder = SessionRecorder(path, backend.link, backend.model, backend.robot.name, rate_hz)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="ui-recording", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        period = self._recorder.period / self._recorder.scale  # host s between rows
        while not self._stop.is_set():
            self._recorder.sample()
            self._stop.wait(min(0.01, period / 2))

    @property
    def rows(self) -> int:
        return self._recorder.writer.rows

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self._recorder.close()


class ShapeLayout:
    """Which points the page draws, as rows of one batch FK call: row r is the chain with segment
    k bent to a fraction of its arc and the segments after it left out (zero length), so its
    frame is that point of segment k's backbone. Fixed per robot."""

    def __init__(self, robot):
        fractions, owner, on_disk = [], [], []
        count = len(robot.segments)
        for k, seg in enumerate(robot.segments):
            sections = seg.sections or CONTINUOUS_DISKS
            for i in range(0 if k == 0 else 1, 2 * sections + 1):  # i = 0 of k > 0: the tip of k - 1
                f = i / (2 * sections)
                fractions.append([1.0] * k + [f] + [0.0] * (count - k - 1))
                owner.append(k)
                on_disk.append(i % 2 == 0)
        self.fractions = np.array(fractions)
        owner, on_disk = np.array(owner), np.array(on_disk)
        self.backbone_rows, self.disk_rows = [], []
        for k in range(count):
            rows = np.flatnonzero(owner == k)
            if k > 0:  # a segment's points start at the tip of the one before it
                rows = np.concatenate([[np.flatnonzero(owner == k - 1)[-1]], rows])
            self.backbone_rows.append(rows)
            self.disk_rows.append(rows[on_disk[rows]] if k == 0 else
                                  rows[np.concatenate([[True], on_disk[rows[1:]]])])
        # A cable of segment k passes the disks of segments 0..k at its own radius and angle.
        routing = tendon_routing(robot)
        self.tendon_rows = [np.concatenate([self.disk_rows[0]] + [self.disk_rows[m][1:] for m in range(1, t.segment + 1)])
                            for t in routing]
        self.holes = [np.array([t.radius * math.cos(t.angle), t.radius * math.sin(t.angle), 0.0]) for t in routing]


class RobotBackend:
    """Everything the dashboard does to and reads from the robot."""

    def __init__(self, robot, link: RobotLink, model: KinematicModel, record_dir: pathlib.Path,
                 telemetry_hz: float | None = None):
        self.robot = robot
        self.link = link
        self.model = model
        self.record_dir = record_dir
        self.telemetry_hz = telemetry_hz
        self.loss = LossCounter()
        for channel in link.channels:
            channel.add_listener(self.loss)
        self.jog = JogSettings(steps=dict(STEP_DEFAULTS), speed=1.0)
        self.session: JogSession | None = None
        self.robot_session = None  # the tdcr.session.Session when opened with open()
        self.recording: Recording | None = None
        self.last_recording: pathlib.Path | None = None
        self._lock = threading.RLock()  # one robot command at a time
        self._param_lock = threading.Lock()  # one parameter exchange at a time
        self._log: list[dict] = []
        self._log_seq = 0
        self._log_lock = threading.Lock()
        self._shape_cache: dict[tuple, dict] = {}
        self._shape_keys = itertools.count(1)  # tells the page a shape is new (or not)
        self.listeners: list[Callable[[], None]] = []  # called on every cable state (any thread)
        link.telemetry.subscribe(self._on_record)
        self._routing = tendon_routing(robot)
        self._layout = ShapeLayout(robot)
        self._fault_bits = [bit for bit in protocol.load_dialect().enums["TDCR_FAULT"]
                            if bit and not bit & (bit - 1)]

    # -- opening and closing ---------------------------------------------------------------------
    @classmethod
    def open(cls, robot_name: str | None = None, connect: list[str] | None = None, timeout: float = 5.0,
             record_dir: str | pathlib.Path = ".", telemetry_hz: float | None = 30.0) -> "RobotBackend":
        from tdcr.session import connect as connect_robot
        robot_session = connect_robot(robot_name, connect, timeout=timeout)
        try:
            model = robot_session.model  # checks the robot file against the controllers
            backend = cls(robot_session.robot, robot_session.link, model, pathlib.Path(record_dir), telemetry_hz)
            backend.robot_session = robot_session
            if telemetry_hz:
                backend._set_cable_state_rate(telemetry_hz)
            robot_session.cables()  # telemetry must flow, or the page has nothing
            return backend
        except BaseException:
            robot_session.close()
            raise

    def _set_cable_state_rate(self, hz: float) -> None:
        """TDCR_CABLE_STATE at `hz` per second of wall time (a sim's clock may run faster), never
        below the firmware's own rate: other hosts on the robot rely on that much."""
        scale = statistics.median(c.clock.map.rate for c in self.link.controllers)
        robot_hz = max(FIRMWARE_CABLE_STATE_HZ, hz / scale)
        try:
            self.link.set_message_interval(protocol.MAVLINK_MSG_ID_TDCR_CABLE_STATE, robot_hz)
        except LinkError as exc:
            self.say(f"could not set the telemetry rate to {robot_hz:g} Hz: {exc}")

    def close(self) -> None:
        """Disarm if armed, stop a recording, give the controllers their telemetry rate back."""
        with contextlib.suppress(Exception):
            self.disarm()
        if self.recording is not None:
            self.record_stop()
        if self.telemetry_hz:
            with contextlib.suppress(LinkError):
                self.link.set_message_interval(protocol.MAVLINK_MSG_ID_TDCR_CABLE_STATE, FIRMWARE_CABLE_STATE_HZ)
        if self.robot_session is not None:
            self.robot_session.close()
        else:
            self.link.close()

    # -- messages for the page ---------------------------------------------------------------------
    def _on_record(self, record) -> None:
        kind = type(record).__name__
        if kind == "StatusText":
            self._append_log(record.text, component=record.component_id, severity=record.severity)
        elif kind == "CableState":
            for listener in self.listeners:
                listener()

    def say(self, text: str) -> None:
        """A line in the page's log from the dashboard itself (component 0)."""
        self._append_log(text, component=0, severity=6)

    def _append_log(self, text: str, component: int, severity: int) -> None:
        with self._log_lock:
            self._log_seq += 1
            self._log.append({"seq": self._log_seq, "t": time.time(), "component": component,
                              "severity": severity, "text": text})
            del self._log[:-LOG_KEPT]

    def log_since(self, seq: int) -> list[dict]:
        with self._log_lock:
            return [entry for entry in self._log if entry["seq"] > seq]

    # -- what the page draws and shows ---------------------------------------------------------------
    def description(self) -> dict:
        """What does not change while the page is open: the robot's geometry, the fault catalog."""
        return {
            "robot": self.robot.name,
            "segments": [{"length": seg.length, "tendon_radius": seg.tendon_radius,
                          "tendon_angles": list(seg.tendon_angles), "sections": seg.sections,
                          "max_curvature": seg.max_curvature} for seg in self.robot.segments],
            "actuators": self.model.actuator_count,
            "tendon_segment": [t.segment for t in self._routing],
            "cable_min": self.model.cable_min.tolist(), "cable_max": self.model.cable_max.tolist(),
            "controllers": [{"name": c.name, "index": c.index, "component": c.component_id,
                             "connection": c.channel.connection,
                             "segments": [s.segment for s in c.segments]} for c in self.link.controllers],
            "faults": {protocol.fault_names(bit)[0]: protocol.fault_help(bit) for bit in self._fault_bits},
            "modes": list(MODES), "axes": list(AXES),
            "step_limits": {m: list(v) for m, v in STEP_LIMITS.items()},
            "speed_limits": list(SPEED_LIMITS),
            "home_tip": self.model.tip_from_cables(self.model.home_cables()).tolist(),
            "simulated": all(c.board == "sim" for c in self.link.controllers),
        }

    def _cables(self, states, field: str) -> np.ndarray | None:
        if not all(k in states for k in range(self.model.segment_count)):
            return None
        return np.concatenate([np.asarray(getattr(states[k], field)[:s.stop - s.start])
                               for k, s in enumerate(self.model.slices)])

    def shape(self, cables: np.ndarray, with_tendons: bool = True) -> dict:
        """Backbone, spacer disks and tendon paths the cable lengths give (existing FK: bends
        from cables, then each segment's constant-curvature arc). Cached per cable vector."""
        key = (tuple(np.round(cables, 7)), with_tendons)
        cached = self._shape_cache.get(key)
        if cached is not None:
            return cached
        try:
            bends = bends_from_cables(self.robot, list(map(float, cables)))
        except ValueError as exc:
            return {"problem": f"cable lengths give no shape: {exc}"}
        layout = self._layout
        u, v, s = (np.array([getattr(b, name) for b in bends]) for name in ("u", "v", "s"))
        positions, rotations = batch_forward(layout.fractions * u, layout.fractions * v, layout.fractions * s)
        rounded = np.round(positions, 5)
        disks = np.round(np.concatenate([positions, rotations[:, :, 2]], axis=1), 5)
        shape = {"segments": [{"backbone": rounded[rows].tolist(), "disks": disks[on_disk].tolist()}
                              for rows, on_disk in zip(layout.backbone_rows, layout.disk_rows)],
                 "tip": rounded[-1].tolist(), "key": next(self._shape_keys)}
        if with_tendons:
            shape["tendons"] = [np.round(positions[rows] + rotations[rows] @ hole, 5).tolist()
                                for rows, hole in zip(layout.tendon_rows, layout.holes)]
        if len(self._shape_cache) > 64:
            self._shape_cache.clear()
        self._shape_cache[key] = shape
        return shape

    def snapshot(self) -> dict:
        """The robot now, for one telemetry frame: never blocks, only reads what arrived."""
        link = self.link
        states = link.telemetry.newest_cable_states()
        now = time.monotonic()
        wall = time.time() - now  # host monotonic -> wall clock (the page's clock)
        controllers = []
        for c in link.controllers:
            flags = link.fault_flags(c)
            status = link.telemetry.statuses.get(c.component_id)
            received, lost, longest_gap = self.loss.of(c.component_id)
            cables = [states.get(info.segment) for info in c.segments]
            controllers.append({
                "name": c.name, "component": c.component_id, "state": state_name(link.state(c)),
                "faults": protocol.fault_names(flags), "silent_s": round(now - c.last_message, 3),
                "loss": {"received": received, "lost": lost, "longest_gap_s": round(longest_gap, 3),
                         "transport_loss_rate": c.channel.loss_rate,
                         "setpoints_rejected": getattr(status, "setpoints_rejected", None),
                         "setpoints_accepted": getattr(status, "setpoints_accepted", None)},
                "queue_depth": [s.queue_depth if s else None for s in cables],
            })
        measured = self._cables(states, "length")
        frame = {
            "t": max((s.received for s in states.values()), default=now) + wall,
            "controllers": controllers,
            "cables": None if measured is None else _round(measured),
            "setpoints": None,
            "shape": None, "ghost": None, "target_tip": None, "wanted_tip": None,
            "session": self._session_view(),
            "recording": self._recording_view(),
        }
        if measured is not None:
            setpoints = self._cables(states, "length_setpoint")
            frame["setpoints"] = _round(setpoints)
            frame["shape"] = self.shape(measured)
        session = self.session
        if session is not None and session.active:
            target = session.jog.planner.published
            frame["ghost"] = self.shape(target.cables, with_tendons=False)
            frame["target_tip"] = _round(target.position)
            frame["wanted_tip"] = _round(session.jog.planner.wanted_position)
        return frame

    def _session_view(self) -> dict:
        session = self.session
        view = {"active": bool(session and session.active), "mode": self.jog.mode,
                "actuator": self.jog.actuator, "steps": dict(self.jog.steps), "speed": self.jog.speed,
                "messages": [], "error": None}
        if session is not None:
            view["messages"] = list(session.command.messages)
            view["error"] = session.error
        return view

    def _recording_view(self) -> dict:
        recording = self.recording
        return {"active": recording is not None, "path": str(recording.path) if recording else None,
                "rows": recording.rows if recording else 0,
                "last": str(self.last_recording) if self.last_recording else None}

    def status_report(self) -> dict:
        """What `tdcr status --json` prints: the session's own report."""
        return self._robot_session().status()

    def _robot_session(self):
        if self.robot_session is None:
            from tdcr.session import Session
            self.robot_session = Session.over(self.robot, self.link)  # a link opened elsewhere (tests)
            self.robot_session._model = self.model
        return self.robot_session

    # -- commands ---------------------------------------------------------------------------------------
    def _blocking(self, allow: tuple[str, ...] = ()) -> list[str]:
        return [text for kind, text in self._robot_session().blockers() if kind not in allow]

    def _end_session(self) -> None:
        session = self.session
        if session is not None:
            session.stop()
            self.session = None

    def estop(self) -> list[str]:
        """Outputs off on every controller at once (an unacknowledged ESTOP to all first), then the
        jog session ends. Returns the problems (a controller that did not confirm); never raises."""
        problems = self.link.stop_all(estop=True)
        session = self.session
        if session is not None:
            session.estopped = True
            if session.streamer is not None:
                session.streamer.stop_event.set()
            session.command.request_quit()
        return problems

    def arm(self) -> str:
        """Arm and start holding the pose; the jog pad and move-to-point follow from here."""
        with self._lock:
            if self.session is not None and self.session.active:
                return "already armed"
            self.session = None
            blocking = self._blocking(allow=("not armed",))
            if blocking:
                raise MotionError("cannot arm: " + "; ".join(blocking))
            measured = self._robot_session().cables()
            session = JogSession(self, measured)  # builds the IK seed table before arming
            self.session = session
            session.start()
            return "armed: holding the pose; jog or move"

    def disarm(self) -> str:
        with self._lock:
            if self.session is not None and self.session.active:
                self._end_session()  # the streamer disarms
                return "disarmed"
            self.session = None
            problems = self.link.stop_all(estop=False)
            if problems:
                raise LinkError("disarming failed: " + "; ".join(problems))
            return "disarmed"

    def clear_faults(self) -> str:
        with self._lock:
            self.link.clear_faults()
            return "faults cleared"

    def home(self, method: str, straight: bool = False) -> str:
        """Start homing; the page follows it in the state panel. "current" needs straight=True
        off the sim: the user confirmed the robot is straight at home (the page asks)."""
        with self._lock:
            if self.session is not None and self.session.active:
                raise MotionError("disarm before homing")
            self.session = None
            self._robot_session().home(method, wait=False, straight=straight)
            return f"homing ({method}) started"

    def _session(self) -> JogSession:
        session = self.session
        if session is None or not session.active:
            blocking = self._blocking()
            raise MotionError("arm first" + (f": {'; '.join(blocking)}" if blocking else ""))
        return session

    def jog_settings(self, mode: str | None = None, step: float | None = None, speed: float | None = None,
                     actuator: int | None = None) -> dict:
        """Change the jog mode, the step of the current mode (m or rad), the speed (fraction of the
        rated actuator speed) or the actuator of actuator mode."""
        with self._lock:
            if mode is not None:
                if mode not in MODES:
                    raise UsageError(f"jog mode {mode!r}: one of {', '.join(MODES)}")
                if mode == "tilt" and self.model.segment_count < 2:
                    raise UsageError("tilt turns the tip with its position held, which needs 2 segments or "
                                     "more: a 1-segment robot turns its tip only by moving it (translate)")
                self.jog.mode = mode
            if step is not None:
                low, high = STEP_LIMITS[self.jog.mode]
                if not (math.isfinite(step) and low <= step <= high):
                    raise UsageError(f"{self.jog.mode} step {step:g} outside [{low:g}, {high:g}]")
                self.jog.steps[self.jog.mode] = step
            if speed is not None:
                if not (math.isfinite(speed) and SPEED_LIMITS[0] <= speed <= SPEED_LIMITS[1]):
                    raise UsageError(f"speed {speed:g} outside [{SPEED_LIMITS[0]:g}, {SPEED_LIMITS[1]:g}] "
                                     f"of the rated actuator speed")
                self.jog.speed = speed
            if actuator is not None:
                if not 0 <= actuator < self.model.actuator_count:
                    raise UsageError(f"actuator {actuator}: the robot has 0-{self.model.actuator_count - 1}")
                self.jog.actuator = actuator
            session = self.session
            if session is not None and session.active:
                session.apply(self.jog)
            return self._session_view()

    def jog_step(self, axis: str) -> str:
        """One step of the current mode toward axis (+x..-z; tilt: +x/-x/+y/-y; actuator: +/-): a
        click is a press and a release, which the jog turns into one step."""
        if axis not in AXES and axis not in ("+", "-"):
            raise UsageError(f"jog axis {axis!r}: one of {', '.join(AXES)}")
        session = self._session()
        mode, step = self.jog.mode, self.jog.steps[self.jog.mode]
        if mode == "translate" and axis not in AXES:
            raise UsageError("translate needs an axis +x..-z")
        if mode == "tilt" and axis not in AXES[:4]:
            raise UsageError("tilt needs an axis +x, -x, +y or -y")
        if mode == "actuator":
            # The page's buttons say what the cable does ("+" longer); the jog's "+" pulls.
            axis = "-" if axis.startswith("+") else "+"
        session.command.hold(axis)
        session.command.release()
        if mode == "translate":
            return f"step {axis} {step * 1000:.1f} mm"
        if mode == "actuator":
            return f"actuator {self.jog.actuator} {axis}{step * 1000:.2f} mm"
        return f"tilt {axis} {math.degrees(step):.1f} deg"

    def straight(self) -> str:
        self._session().command.go_home()
        return "moving to straight"

    def move_to(self, position) -> str:
        """Move the tip to a point in the base frame (m) as a jog target: within the actuators'
        speed, acceleration and jerk, the nearest reachable point when it is within 2 mm."""
        try:
            target = np.array([float(v) for v in position], dtype=float)
        except (TypeError, ValueError):
            raise UsageError(f"position {position!r}: expected 3 numbers x, y, z in m") from None
        if target.shape != (3,) or not np.all(np.isfinite(target)):
            raise UsageError(f"position {position!r}: expected 3 finite numbers x, y, z in m")
        self._session().command.go_to(target)
        return "moving"

    # -- parameters -------------------------------------------------------------------------------------
    def _controller(self, index: int):
        for controller in self.link.controllers:
            if controller.index == index:
                return controller
        raise UsageError(f"no controller {index} (there are: "
                         f"{', '.join(str(c.index) for c in self.link.controllers)})")

    def params_list(self, controller: int) -> list[dict]:
        target = self._controller(controller)
        with self._param_lock:
            values = target.params.list()
        return [{"name": p.name, "value": p.value, "integer": isinstance(p.value, int)} for p in values.values()]

    def param_set(self, controller: int, name: str, text: str) -> dict:
        """Write one parameter; the controller's answer is the value it keeps (ParamError when it
        refused: out of range, or a geometry parameter while armed)."""
        from tdcr.cli.param import _number
        value = _number(str(text).strip())
        target = self._controller(controller)
        with self._param_lock:
            kept = target.params.set(name, value)
        self.say(f"{target.name}: {name} = {kept.value} (in RAM until saved)")
        return {"name": kept.name, "value": kept.value, "integer": isinstance(kept.value, int)}

    def params_save(self, controller: int) -> str:
        target = self._controller(controller)
        with self._param_lock:
            target.params.save()
        return f"{target.name}: parameters stored in flash"

    # -- recordings -------------------------------------------------------------------------------------
    def record_start(self) -> str:
        with self._lock:
            if self.recording is not None:
                raise UsageError(f"already recording to {self.recording.path}")
            self.record_dir.mkdir(parents=True, exist_ok=True)
            stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
            path = self.record_dir / f"ui-{stamp}.csv"
            number = 1
            while path.exists():
                number += 1
                path = self.record_dir / f"ui-{stamp}-{number}.csv"
            self.recording = Recording(self, path)
            return f"recording to {path}"

    def record_stop(self) -> str:
        with self._lock:
            recording = self.recording
            if recording is None:
                raise UsageError("not recording")
            recording.stop()
            self.recording = None
            self.last_recording = recording.path
            return f"{recording.rows} rows written to {recording.path}"

    def recording_result(self, plot_path: pathlib.Path | None = None) -> dict:
        """The last recording against its own targets: the seed's Eq. 8 RMSE (as `tdcr validate`
        computes it), and the path plot of `tdcr validate --plot` when plot_path is given."""
        from tdcr.motion import validate
        path = self.last_recording
        if path is None:
            raise UsageError("no recording yet: start and stop one")
        reference = validate.load_track(path, reference=True)
        track = validate.align(validate.load_track(path), reference)
        result = validate.rmse(track, reference)
        if plot_path is not None:
            validate.plot(reference, [track], None, plot_path)
        return {"path": str(path), "rmse": result, "duration": float(reference.t[-1] - reference.t[0])}

    def workspace(self, count: int = 3000) -> list:
        """Tip positions of random feasible configurations (the optional workspace cloud)."""
        from tdcr.kinematics import sample_workspace
        return _round(sample_workspace(self.robot, count=count).tips)
