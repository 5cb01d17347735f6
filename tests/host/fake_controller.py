"""A small stand-in segment controller for host tests: pymavlink on a UDP loopback socket, no firmware.

It answers what the host's link uses (heartbeat, SEGMENT_INFO, commands, parameters, TIMESYNC),
accepts timed setpoints and moves its cables toward them at a speed limit, on a clock that may
be offset from the host's and run `time_scale` times faster. Switches let tests break it: refuse
a command, drop packets, go silent, report another dialect hash.
"""

from __future__ import annotations

import math
import socket
import threading
import time
from dataclasses import dataclass, field

from tdcr import protocol

USER1 = protocol.CONTROLLER_COMPONENT_FIRST
BOOT, DISARMED, HOMING, ARMED, FAULT, ESTOP = range(6)
FAULT_WATCHDOG = 1
FAULT_SETPOINT_INVALID = 16
FAULT_NOT_HOMED = 256
FAULT_HOMING_FAILED = 2048
LATCHED_FAULTS = 0xFFFF & ~FAULT_NOT_HOMED

MAV_RESULT_ACCEPTED, MAV_RESULT_TEMPORARILY_REJECTED, MAV_RESULT_DENIED = 0, 1, 2
MAV_RESULT_UNSUPPORTED = 3
MAV_CMD_ARM = 400
MAV_CMD_PREFLIGHT_STORAGE = 245
MAV_CMD_REQUEST_MESSAGE = 512
MAV_CMD_SET_MESSAGE_INTERVAL = 511


@dataclass
class FakeSegment:
    index: int
    nominal: float = 0.22  # cable length when straight, m
    length: float = 0.22  # backbone length s
    radius: float = 0.035
    angles_deg: tuple = (90.0, 210.0, 330.0)
    sections: int = 7
    lengths: list = field(default_factory=list)  # measured, m
    queue: list = field(default_factory=list)  # [(time_s, [lengths])], controller clock
    anchor: tuple | None = None  # (time_s, lengths) the target moves from
    last_seq: int = 0

    def __post_init__(self):
        if not self.lengths:
            self.lengths = [self.nominal] * 3


class FakeController:
    def __init__(self, index: int = 0, segments: tuple[int, ...] = (0,), system_id: int = 1,
                 time_scale: float = 1.0, clock_offset: float = 123.0, speed_max: float = 0.0057,
                 stroke: float = 0.150, home_position: float = 0.075, heartbeat_hz: float = 10.0,
                 telemetry_hz: float = 50.0, watchdog: float = 0.7, arm_idle: float = 30.0,
                 home_time: float = 0.05, queue_capacity: int = 32, lead_max: float = 2.0,
                 late_max: float = 0.5,
                 homed: bool = False, board: str = "fake", nominals: tuple[float, ...] | None = None):
        self.component = USER1 + index
        self.system_id = system_id
        self.time_scale = time_scale
        self.clock_offset = clock_offset
        self.speed_max = speed_max
        self.stroke = stroke
        self.home_position = home_position
        self.heartbeat_period = 1.0 / heartbeat_hz
        self.telemetry_period = 1.0 / telemetry_hz
        # Controller s armed without a setpoint before it disarms (the firmware's WDG_TIMEOUT_MS +
        # WDG_HOLD_MS, counted from arming or the last setpoint).
        self.watchdog = watchdog
        # Armed but no setpoint yet: it holds this long (ARM_IDLE_MS), as the firmware does.
        self.arm_idle = arm_idle
        # The setpoint checks of firmware/core/controller.c: queue length, SP_LEAD_MAX_MS and
        # SP_LATE_MAX_MS (controller s).
        self.queue_capacity = queue_capacity
        self.lead_max = lead_max
        self.late_max = late_max
        self._streaming = False
        self.home_time = home_time
        self.board = board
        nominals = nominals or tuple(0.22 * (i + 1) for i in segments)
        self.segments = {s: FakeSegment(s, nominal=n) for s, n in zip(segments, nominals)}
        self.state = DISARMED
        self.faults = 0 if homed else FAULT_NOT_HOMED
        self.dialect_hash = protocol.dialect_hash()
        self.params: dict[str, tuple[float, int]] = {
            "WDG_TIMEOUT_MS": (300.0, 6), "PID_KP": (2.5, 9), "SEGMENT": (float(segments[0]), 2),
            "TELEM_HZ": (telemetry_hz, 9),
        }
        self.saved_params: dict | None = None
        # Test switches.
        self.ack_override: dict[int, int] = {}  # command -> MAV_RESULT to answer instead
        self.refusal_text: dict[int, str] = {}  # command -> STATUSTEXT sent before its ACK
        self.ack_to: tuple[int, int] | None = None  # address ACKs to this host, not the sender
        self.drop_commands = 0  # ignore this many COMMAND_LONGs (lost packets)
        self.drop_identity_requests = 0  # ignore this many requests for TDCR_SEGMENT_INFO
        self.telemetry_pause_after_home = 0.0  # s without heartbeats or telemetry after a HOME ack
        self._telemetry_paused_until = 0.0
        self.drop_param_sets = 0
        self.drop_param_lists = 0  # ignore this many PARAM_REQUEST_LISTs
        self.homing_fails = False  # homing ends in FAULT (HOMING_FAILED), still not homed
        self.silent = False  # sends nothing, answers nothing (a killed controller)
        self.answer_timesync = True
        # What the host sent, for assertions.
        self.commands: list[tuple[int, tuple]] = []
        self.setpoints: list = []
        self.rejected = 0
        self.dropped = 0
        self.accepted = 0

        self._mav = protocol.new_link(system_id, self.component)
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.bind(("127.0.0.1", 0))
        self._sock.settimeout(0.002)
        self.port = self._sock.getsockname()[1]
        self._peer = None
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._start = time.monotonic()
        self._last_setpoint = 0.0
        self._home_done_at = None
        self._thread = threading.Thread(target=self._run, name=f"fake controller {index}", daemon=True)

    @property
    def connection(self) -> str:
        return f"udpout:127.0.0.1:{self.port}"

    def start(self) -> "FakeController":
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=1.0)
        self._sock.close()

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()

    def sign_with(self, key: bytes) -> None:
        """Sign every frame sent from now on, as a keyed controller does (receiving is unchanged)."""
        with self._lock:
            self._mav.signing.secret_key = key
            self._mav.signing.link_id = 0
            self._mav.signing.timestamp = 1
            self._mav.signing.sign_outgoing = True
            self._mav.signing.allow_unsigned_callback = lambda mav, msg_id: True

    def stream_to(self, address: tuple[str, int]) -> None:
        """Send to `address` as to a host that spoke to it earlier (as the sim firmware does to
        every host heard in its last 10 s, whether or not that host's socket is still open)."""
        with self._lock:
            self._peer = address

    def inject_fault(self, flags: int) -> None:
        """A latched fault as the firmware would raise it: outputs off, state FAULT, a STATUSTEXT."""
        with self._lock:
            self.faults |= flags
            self.state = FAULT
            self._send(self._mav.statustext_encode(3, f"fault 0x{flags:x} on actuator 1".encode()))

    def now(self) -> float:
        """Controller clock, s."""
        return self.clock_at(time.monotonic())

    def clock_at(self, host: float) -> float:
        """Controller clock (s) at a host time.monotonic() value."""
        return self.clock_offset + self.time_scale * (host - self._start)

    # -- wire ------------------------------------------------------------------------------------
    def _send(self, msg) -> None:
        if self._peer is None or self.silent:
            return
        try:
            self._sock.sendto(msg.pack(self._mav), self._peer)
        except OSError:
            pass

    def _run(self) -> None:
        next_beat = next_telem = 0.0
        while not self._stop.is_set():
            try:
                data, addr = self._sock.recvfrom(4096)
                if not self.silent:
                    self._peer = addr
                    for msg in self._mav.parse_buffer(data) or []:
                        with self._lock:
                            self._handle(msg)
            except (socket.timeout, BlockingIOError):
                pass
            except OSError:
                return
            now = time.monotonic()
            with self._lock:
                self._step()
                if now < self._telemetry_paused_until:
                    continue  # a stalled link: nothing reaches the host for a while
                if now >= next_beat:
                    next_beat = now + self.heartbeat_period
                    self._send(self._heartbeat())
                if now >= next_telem:
                    next_telem = now + self.telemetry_period
                    for seg in self.segments.values():
                        self._send(self._cable_state(seg))
                    self._send(self._status())

    def _heartbeat(self):
        return self._mav.heartbeat_encode(18, 8, 128 if self.state == ARMED else 0, self.state, 4)

    def _cable_state(self, seg: FakeSegment):
        target = self._target(seg, self.now())
        return self._mav.tdcr_cable_state_encode(
            int(self.now() * 1e6), seg.lengths, target, [0.0] * 3, [0, 0, 0], self.faults, seg.last_seq,
            [0, 0, 0], seg.index, self.state, len(seg.queue))

    def _status(self):
        return self._mav.tdcr_controller_status_encode(
            int(self.now() * 1e6), 0, self.faults, 50, self.accepted, self.rejected, self.dropped,
            1000, 20, self.state, 0, 0, 0, 0, 0, 0, 0, 0, 0, 120, 7, 1)

    def _segment_info(self, seg: FakeSegment):
        lo = [seg.nominal - self.home_position] * 3
        hi = [seg.nominal + self.stroke - self.home_position] * 3
        return self._mav.tdcr_segment_info_encode(
            [0x1000 + self.component, 0, 0], 0x01000000, self.dialect_hash, seg.length, seg.radius,
            [math.radians(a) for a in seg.angles_deg], lo, hi, self.speed_max, seg.index,
            len(self.segments), 3 * len(self.segments), seg.sections, 2, self.board.encode(),
            self.queue_capacity, int(self.lead_max * 1000))

    def _ack(self, command: int, result: int, to: tuple[int, int] = (255, 190)):
        self._send(self._mav.command_ack_encode(command, result, 0, 0, *to))

    # -- behaviour -------------------------------------------------------------------------------
    def _handle(self, msg) -> None:
        kind = msg.get_type()
        if kind == "COMMAND_LONG" and msg.target_component in (0, self.component):
            if self.drop_commands > 0:
                self.drop_commands -= 1
                return
            if (msg.command == MAV_CMD_REQUEST_MESSAGE and self.drop_identity_requests > 0
                    and int(msg.param1) == protocol.MAVLINK_MSG_ID_TDCR_SEGMENT_INFO):
                self.drop_identity_requests -= 1
                return
            self.commands.append((msg.command, (msg.param1, msg.param2, msg.param3)))
            result = self.ack_override.get(msg.command)
            if result is None:
                result = self._command(msg)
            if msg.command in self.refusal_text:  # the firmware says why before it refuses
                self._send(self._mav.statustext_encode(4, self.refusal_text[msg.command].encode()))
            if msg.target_component == self.component or result != MAV_RESULT_UNSUPPORTED:
                self._ack(msg.command, result, self.ack_to or (msg.get_srcSystem(), msg.get_srcComponent()))
            if msg.command == protocol.MAV_CMD_TDCR_HOME:
                self._telemetry_paused_until = time.monotonic() + self.telemetry_pause_after_home
            if msg.command == MAV_CMD_REQUEST_MESSAGE and result == MAV_RESULT_ACCEPTED:
                if int(msg.param1) == protocol.MAVLINK_MSG_ID_TDCR_SEGMENT_INFO:
                    for seg in self.segments.values():
                        if int(msg.param2) in (-1, seg.index):
                            self._send(self._segment_info(seg))
                elif int(msg.param1) == 0:
                    self._send(self._heartbeat())
        elif kind == "TIMESYNC" and msg.tc1 == 0 and self.answer_timesync:
            self._send(self._mav.timesync_encode(int(self.now() * 1e9), msg.ts1))
        elif kind == "PARAM_REQUEST_LIST" and msg.target_component == self.component:
            if self.drop_param_lists > 0:
                self.drop_param_lists -= 1
                return
            for i, name in enumerate(self.params):
                self._send(self._param_value(name))
        elif kind == "PARAM_REQUEST_READ" and msg.target_component == self.component:
            names = list(self.params)
            name = msg.param_id if msg.param_index < 0 else (
                names[msg.param_index] if msg.param_index < len(names) else None)
            if name in self.params:
                self._send(self._param_value(name))
        elif kind == "PARAM_SET" and msg.target_component == self.component:
            if self.drop_param_sets > 0:
                self.drop_param_sets -= 1
                return
            if msg.param_id in self.params:
                _, ptype = self.params[msg.param_id]
                value = msg.param_value
                if msg.param_id == "PID_KP" and value > 100:
                    value = 100.0  # clamped, as a real firmware keeps a range
                self.params[msg.param_id] = (value, ptype)
                self._send(self._param_value(msg.param_id))
        elif kind == "TDCR_CABLE_SETPOINT" and msg.target_component == self.component:
            self._setpoint(msg)

    def _param_value(self, name: str):
        names = list(self.params)
        value, ptype = self.params[name]
        return self._mav.param_value_encode(name.encode(), value, ptype, len(names), names.index(name))

    def _command(self, msg) -> int:
        cmd = msg.command
        if cmd == MAV_CMD_REQUEST_MESSAGE:
            return MAV_RESULT_ACCEPTED if int(msg.param1) in (
                0, protocol.MAVLINK_MSG_ID_TDCR_SEGMENT_INFO) else MAV_RESULT_UNSUPPORTED
        if cmd == protocol.MAV_CMD_TDCR_ESTOP:
            self.state = ESTOP
            for seg in self.segments.values():
                seg.queue.clear()
                seg.anchor = None
            return MAV_RESULT_ACCEPTED
        if cmd == protocol.MAV_CMD_TDCR_CLEAR_FAULTS:
            self.faults &= ~LATCHED_FAULTS
            if self.state in (FAULT, ESTOP):
                self.state = DISARMED
            return MAV_RESULT_ACCEPTED
        if self.state == ESTOP:
            return MAV_RESULT_TEMPORARILY_REJECTED
        if cmd == MAV_CMD_ARM:
            if msg.param1 == 1:
                if self.state == ARMED:
                    return MAV_RESULT_ACCEPTED
                if self.state != DISARMED or self.faults:
                    return MAV_RESULT_TEMPORARILY_REJECTED
                self.state = ARMED
                self._last_setpoint = self.now()
                self._streaming = False
                for seg in self.segments.values():
                    seg.queue.clear()
                    seg.anchor = (self.now(), list(seg.lengths))
            else:
                if self.state == ARMED:
                    self.state = DISARMED
            return MAV_RESULT_ACCEPTED
        if cmd == protocol.MAV_CMD_TDCR_RELEASE:
            return MAV_RESULT_ACCEPTED if self.state == ARMED else MAV_RESULT_TEMPORARILY_REJECTED
        if cmd == protocol.MAV_CMD_TDCR_HOME:
            if self.state != DISARMED:
                return MAV_RESULT_TEMPORARILY_REJECTED
            self.state = HOMING
            self._home_done_at = self.now() + self.home_time
            return MAV_RESULT_ACCEPTED
        if cmd in (MAV_CMD_PREFLIGHT_STORAGE, MAV_CMD_SET_MESSAGE_INTERVAL):
            if cmd == MAV_CMD_PREFLIGHT_STORAGE:
                self.saved_params = dict(self.params)
            return MAV_RESULT_ACCEPTED
        return MAV_RESULT_UNSUPPORTED

    def _setpoint(self, msg) -> None:
        seg = self.segments.get(msg.segment)
        t = msg.time_usec * 1e-6
        lengths = list(msg.length)
        lo = seg.nominal - self.home_position if seg else 0
        hi = seg.nominal + self.stroke - self.home_position if seg else 0
        valid = (seg is not None and self.state == ARMED
                 and all(math.isfinite(x) and lo - 1e-6 <= x <= hi + 1e-6 for x in lengths)
                 and t <= self.now() + self.lead_max)
        self.setpoints.append((msg.segment, t, lengths, msg.flags, msg.seq, self.now()))
        # As the firmware: a point too late, or one that finds the queue full, is dropped and
        # counted, not a fault (its timing is wrong, not its content).
        late = t < self.now() - self.late_max
        full = not msg.flags & 2 and seg is not None and \
            len([i for i in seg.queue if i[0] < t]) >= self.queue_capacity
        if valid and (late or full):
            self.dropped += 1
            return
        if not valid:
            self.rejected += 1
            if self.state == ARMED:
                self.faults |= FAULT_SETPOINT_INVALID
                self.state = FAULT
            return
        self.accepted += 1
        if msg.flags & 2:  # CLEAR_QUEUE
            seg.anchor = (self.now(), self._target(seg, self.now()))
            seg.queue.clear()
        seg.queue = [item for item in seg.queue if item[0] < t] + [(t, lengths)]
        seg.last_seq = msg.seq
        self._last_setpoint = self.now()
        self._streaming = True

    def _target(self, seg: FakeSegment, now: float) -> list[float]:
        """Linear interpolation of the queue, like firmware/core/setpoint.c."""
        if seg.anchor is None:
            return list(seg.lengths)
        while seg.queue and seg.queue[0][0] <= now:
            seg.anchor = seg.queue.pop(0)
        if not seg.queue:
            return list(seg.anchor[1])
        (t0, a), (t1, b) = seg.anchor, seg.queue[0]
        f = 0.0 if t1 <= t0 else min(max((now - t0) / (t1 - t0), 0.0), 1.0)
        return [x + f * (y - x) for x, y in zip(a, b)]

    def _step(self) -> None:
        now = self.now()
        dt = now - getattr(self, "_last_step", now)
        self._last_step = now
        if self.state == HOMING and now >= self._home_done_at:
            if self.homing_fails:
                self.faults |= FAULT_HOMING_FAILED
                self.state = FAULT
            else:
                self.faults &= ~FAULT_NOT_HOMED
                self.state = DISARMED
        if self.state != ARMED:
            return
        # As the firmware: silence counts from the newest setpoint's arrival or, when later, from
        # the time of the last point queued (the host's plan runs until then).
        queued_until = max((seg.queue[-1][0] if seg.queue else seg.anchor[0]
                            for seg in self.segments.values() if seg.queue or seg.anchor), default=0.0)
        quiet = now - max(self._last_setpoint, queued_until)
        if quiet > (self.watchdog if self._streaming else self.arm_idle):
            self.faults |= FAULT_WATCHDOG
            self.state = DISARMED
            return
        step = self.speed_max * dt
        for seg in self.segments.values():
            target = self._target(seg, now)
            seg.lengths = [x + max(-step, min(step, t - x)) for x, t in zip(seg.lengths, target)]
