"""The link to a whole robot: every controller discovered, identified and clock-synced, addressed by segment."""

from __future__ import annotations

import math
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Sequence

from tdcr import protocol
from tdcr.errors import CommandError, LinkError, LinkLostError
from tdcr.link.channel import Channel
from tdcr.link import commander as commander_rule
from tdcr.link.commands import CommandClient
from tdcr.link.heartbeat import HeartbeatSender, send_gcs_heartbeat
from tdcr.link.identity import (MAV_CMD_REQUEST_MESSAGE, SegmentInfo, check_dialect, controller_index,
                                discover, read_segment_infos)
from tdcr.link.params import ParamClient
from tdcr.link.telemetry import Telemetry
from tdcr.link.timesync import ClockRefresher, ClockSync

MAV_CMD_COMPONENT_ARM_DISARM = 400
MAV_CMD_SET_MESSAGE_INTERVAL = 511
MSG_ID_HEARTBEAT = 0

UNASSIGNED_SEGMENT = 255  # what a board without SEG_INDEX reports for its segments
SETPOINT_FLAG_VELOCITY_VALID = 1
SETPOINT_FLAG_CLEAR_QUEUE = 2


@dataclass
class Controller:
    """One segment controller: its address, its clients, the segments it drives."""

    channel: Channel
    system_id: int
    component_id: int
    segments: list[SegmentInfo]
    commands: CommandClient = field(init=False)
    params: ParamClient = field(init=False)
    clock: ClockSync = field(init=False)
    last_message: float = 0.0  # host time.monotonic() of its newest message of any kind
    last_heartbeat: float = 0.0

    def __post_init__(self) -> None:
        self.commands = CommandClient(self.channel, self.system_id, self.component_id, who=self.name)
        self.params = ParamClient(self.channel, self.system_id, self.component_id,
                                  commands=self.commands, who=self.name)
        self.clock = ClockSync(self.channel, self.system_id, self.component_id, who=self.name)

    @property
    def index(self) -> int:
        return controller_index(self.component_id)

    @property
    def name(self) -> str:
        segments = ", ".join(str(s.segment) for s in self.segments)
        label = "segment" if len(self.segments) == 1 else "segments"
        return f"controller {self.index} ({label} {segments})" if self.segments else f"controller {self.index}"

    @property
    def board(self) -> str:
        return self.segments[0].board if self.segments else ""


def state_name(state: int | None) -> str:
    return "UNKNOWN" if state is None else protocol.enum_name("TDCR_CONTROLLER_STATE", state)


class RobotLink:
    """Controllers reached over one or more channels, with telemetry, heartbeats and clocks running.

    Build it with RobotLink.connect(); close() it (or use it as a context manager) to stop the
    background threads and close the ports.
    """

    def __init__(self, channels: list[Channel], controllers: list[Controller], telemetry: Telemetry,
                 heartbeats: HeartbeatSender):
        self.channels = channels
        self.controllers = controllers
        self.telemetry = telemetry
        self._heartbeats = heartbeats
        self._by_component = {c.component_id: c for c in controllers}
        self._seq: dict[int, int] = {}
        self._seq_lock = threading.Lock()
        self.segments: dict[int, SegmentInfo] = {}
        for controller in controllers:
            for info in controller.segments:
                self.segments[info.segment] = info
        for channel in channels:
            channel.add_listener(self._note_alive)
        self._clock_refresher = ClockRefresher([c.clock for c in controllers])
        # True once this link armed or homed the controllers: a Ctrl-C from then on must disarm
        # them, or they would hold armed for ARM_IDLE_MS with nobody streaming.
        self.started_motion = False

    # -- building ------------------------------------------------------------------------------
    @classmethod
    def connect(cls, connections: Sequence[str], timeout: float = 5.0, check_dialects: bool = True,
                sync_clocks: bool = True, signing_key: bytes | None = None) -> "RobotLink":
        """Open every connection, discover its controllers by heartbeat, read their identity, refuse
        a dialect mismatch and fit their clocks. Raises LinkError naming what did not answer.
        signing_key: sign everything and hear only signed frames (tdcr.link.signing)."""
        if not connections:
            raise LinkError("no connection given (--connect CONN, e.g. udpout:127.0.0.1:14560, "
                            "/dev/ttyACM0,115200 or tcp:127.0.0.1:5760) and no sim running "
                            "(start one with `tdcr sim start`)")
        channels: list[Channel] = []
        telemetry = Telemetry()
        heartbeats = HeartbeatSender(channels)
        try:
            for connection in connections:
                channel = Channel(connection, signing_key=signing_key)
                channels.append(channel)
                telemetry.attach(channel)
            for channel in channels:
                _announce(channel)  # all at once: every controller starts answering in parallel
            # Each channel in its own thread: connecting to 8 controllers takes as long as to one.
            with ThreadPoolExecutor(max_workers=len(channels)) as pool:
                found = list(pool.map(lambda c: _controllers_on(c, timeout), channels))
            controllers = [controller for group in found for controller in group]
            _check_unique(controllers)
            if check_dialects:
                for controller in controllers:
                    for info in controller.segments:
                        check_dialect(info)
            heartbeats.start()
            link = cls(channels, controllers, telemetry, heartbeats)
            now = time.monotonic()
            for controller in controllers:
                controller.last_message = controller.last_heartbeat = now
            if sync_clocks:
                link.sync_clocks()
                link._clock_refresher.start()
            return link
        except BaseException:
            heartbeats.stop()
            for channel in channels:
                channel.close()
            raise

    def close(self) -> None:
        self._clock_refresher.stop()
        self._heartbeats.stop()
        for controller in self.controllers:
            controller.clock.close()
        self.telemetry.detach_all()
        for channel in self.channels:
            channel.close()

    def __enter__(self) -> "RobotLink":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- addressing ------------------------------------------------------------------------------
    def controller_of(self, segment: int) -> Controller:
        for controller in self.controllers:
            if any(info.segment == segment for info in controller.segments):
                return controller
        known = ", ".join(str(s) for s in sorted(self.segments)) or "none"
        raise LinkError(f"no controller drives segment {segment} (segments on the link: {known}); "
                        f"check the robot file against `tdcr scan`")

    def sync_clocks(self) -> None:
        for controller in self.controllers:
            controller.clock.sync()

    # -- state -----------------------------------------------------------------------------------
    def _note_alive(self, msg) -> None:
        controller = self._by_component.get(msg.get_srcComponent())
        if controller is None or msg.get_srcSystem() != controller.system_id:
            return
        now = time.monotonic()
        controller.last_message = now
        if msg.get_type() == "HEARTBEAT":
            controller.last_heartbeat = now

    def state(self, controller: Controller) -> int | None:
        """The controller's TDCR_CONTROLLER_STATE from its newest heartbeat, status or cable state.

        Every message that carries the state counts: one left out can be older than the newest
        report yet newer than the others (a HOMING heartbeat after a DISARMED status)."""
        return self._newest(controller, "state", self.telemetry.heartbeats, self.telemetry.statuses)

    def fault_flags(self, controller: Controller) -> int:
        """The controller's newest reported TDCR_FAULT flags (0 before any telemetry)."""
        flags = self._newest(controller, "fault_flags", self.telemetry.statuses)
        return 0 if flags is None else flags

    def _newest(self, controller: Controller, field: str, *own: dict):
        """`field` from the newest of the controller's own records (by component id, from each
        dict in `own`) and the cable states of its segments."""
        records = [records.get(controller.component_id) for records in own]
        records += [self.telemetry.cable_states.get(info.segment) for info in controller.segments]
        records = [r for r in records if r is not None]
        return getattr(max(records, key=lambda r: r.received), field) if records else None

    def report_since(self, controller: Controller, since: float) -> tuple[int, int] | None:
        """(state, fault flags) from the controller's newest status or cable state received after
        `since` (host time.monotonic()), or None while none has come."""
        records = [self.telemetry.statuses.get(controller.component_id)]
        records += [self.telemetry.cable_states.get(info.segment) for info in controller.segments]
        fresh = [r for r in records if r is not None and r.received > since]
        if not fresh:
            return None
        newest = max(fresh, key=lambda r: r.received)
        return newest.state, newest.fault_flags

    def lost(self, timeout: float = 3.0, heartbeat_only: bool = True) -> list[Controller]:
        """Controllers silent for more than timeout s (no heartbeat, or no message at all)."""
        now = time.monotonic()
        return [c for c in self.controllers
                if now - (c.last_heartbeat if heartbeat_only else c.last_message) > timeout]

    def check_alive(self, timeout: float = 3.0, heartbeat_only: bool = True) -> None:
        lost = self.lost(timeout, heartbeat_only)
        if lost:
            names = ", ".join(f"{c.name} on {c.channel.connection}" for c in lost)
            raise LinkLostError(f"link lost: no {'heartbeat' if heartbeat_only else 'message'} for "
                                f"{timeout:g} s from {names}", lost=tuple(c.component_id for c in lost))

    # -- commands to every controller -------------------------------------------------------------
    def _send_each(self, command: int, params: Sequence[float], timeout: float | None,
                   controllers: Sequence[Controller] | None, started_is_done: bool
                   ) -> tuple[list[Controller], list[CommandError]]:
        accepted: list[Controller] = []
        errors: list[CommandError] = []
        for controller in controllers or self.controllers:
            try:
                controller.commands.send(command, params, timeout=timeout,
                                         started_is_done=started_is_done)
                accepted.append(controller)
            except CommandError as exc:
                errors.append(commander_rule.explain(exc, controller.name))
        return accepted, errors

    @staticmethod
    def _raise_first(errors: list[CommandError], command: int) -> None:
        """The first error, carrying every controller's message when several refused."""
        if not errors:
            return
        first = errors[0]
        if len(errors) == 1:
            raise first
        message = "; ".join(str(e) for e in errors)
        if isinstance(first, commander_rule.DrivenByAnotherHost):
            raise commander_rule.DrivenByAnotherHost(message, first.system, first.component,
                                                     command=command, result=first.result,
                                                     reasons=first.reasons)
        raise type(first)(message, command=command, result=first.result, reasons=first.reasons)

    def command_all(self, command: int, params: Sequence[float] = (), timeout: float | None = None,
                    controllers: Sequence[Controller] | None = None,
                    started_is_done: bool = False) -> None:
        """Send to each controller; raises the first CommandError after trying all of them, so one
        refusal does not leave the others unasked. A refusal because another host drives a
        controller is a DrivenByAnotherHost naming it."""
        _, errors = self._send_each(command, params, timeout, controllers, started_is_done)
        self._raise_first(errors, command)

    def arm(self) -> None:
        """Arm every controller, or claim it: arming one that is armed already is accepted when this
        host drives it or nobody does (it was released), and refused, naming the commander, when
        another host drives it. When any refuses, the ones that accepted are disarmed again: no
        controller stays armed for a motion that will not run."""
        self.started_motion = True  # before the command: an interrupt may land between two acks
        accepted, errors = self._send_each(MAV_CMD_COMPONENT_ARM_DISARM, [1], None, None, False)
        if errors:
            for controller in accepted:
                try:
                    controller.commands.send(MAV_CMD_COMPONENT_ARM_DISARM, [0], timeout=0.3, retries=2)
                except LinkError:
                    pass  # its own watchdog disarms it; the refusal below is the news
            self.started_motion = False
            self._raise_first(errors, MAV_CMD_COMPONENT_ARM_DISARM)

    def release(self) -> None:
        """Stop being the controllers' commander, leaving them armed and holding for the next host
        to claim (`tdcr arm` does this before it exits, so that `tdcr move` may drive)."""
        self.command_all(protocol.MAV_CMD_TDCR_RELEASE)
        self.started_motion = False  # another host may drive them now: ours to stop no more

    def commander(self, controller: Controller) -> tuple[int, int] | None:
        """The host driving the controller by its newest TDCR_CONTROLLER_STATUS, None if nobody."""
        return commander_rule.commander_of(self.telemetry.statuses.get(controller.component_id))

    def disarm(self) -> None:
        self.command_all(MAV_CMD_COMPONENT_ARM_DISARM, [0])

    def home(self, method: int = 0) -> None:
        self.started_motion = True
        # A retry answered IN_PROGRESS found the homing its first try started (whose ACK was lost).
        self.command_all(protocol.MAV_CMD_TDCR_HOME, [-1, method], started_is_done=True)

    def estop(self) -> None:
        self.command_all(protocol.MAV_CMD_TDCR_ESTOP)

    def clear_faults(self, mask: int = 0) -> None:
        self.command_all(protocol.MAV_CMD_TDCR_CLEAR_FAULTS, [mask])

    def set_message_interval(self, message_id: int, rate_hz: float) -> None:
        self.command_all(MAV_CMD_SET_MESSAGE_INTERVAL, [message_id, 1e6 / rate_hz])

    def stop_all(self, estop: bool, lost: Sequence[int] = ()) -> list[str]:
        """Stop every controller as fast as possible: first one unacknowledged command to all (so they
        stop within one packet time of each other), then confirm each with retries. ESTOP when
        estop, else disarm (escalated to ESTOP if the disarm is not confirmed). Controllers whose
        component id is in `lost` get the command but no wait for a confirmation that cannot come.
        Returns problems, never raises: it runs while something already went wrong."""
        command, params = ((protocol.MAV_CMD_TDCR_ESTOP, []) if estop
                           else (MAV_CMD_COMPONENT_ARM_DISARM, [0]))
        for controller in self.controllers:
            try:
                controller.commands.send_nowait(command, params)
            except LinkError:
                pass  # the confirmation below reports it
        problems = []
        for controller in self.controllers:
            if controller.component_id in lost:
                problems.append(f"{controller.name} is lost and could not be stopped by the host "
                                f"(its own watchdog disarms it)")
                continue
            try:
                controller.commands.send(command, params, timeout=0.3, retries=2)
                continue
            except LinkError as exc:
                explained = commander_rule.explain(exc, controller.name) if isinstance(exc, CommandError) else exc
                if estop or isinstance(explained, commander_rule.DrivenByAnotherHost):
                    # Another host drives it now (ours ended, e.g. by its watchdog): e-stopping
                    # would cut that host's motion. Say so instead.
                    problems.append(str(explained))
                    continue
            try:
                controller.commands.send(protocol.MAV_CMD_TDCR_ESTOP, [], timeout=0.3, retries=2)
            except LinkError as exc:
                problems.append(str(exc))
        return problems

    # -- setpoints --------------------------------------------------------------------------------
    def send_setpoint(self, segment: int, controller_time_us: int, lengths: Sequence[float],
                      velocities: Sequence[float] | None = None, clear_queue: bool = False) -> int:
        """Queue cable lengths of one segment for a time on its controller's clock; returns the seq."""
        controller = self.controller_of(segment)
        with self._seq_lock:
            seq = self._seq.get(segment, 0) + 1
            self._seq[segment] = seq
        flags = SETPOINT_FLAG_CLEAR_QUEUE if clear_queue else 0
        if velocities is not None:
            flags |= SETPOINT_FLAG_VELOCITY_VALID
        else:
            velocities = (0.0,) * len(lengths)
        controller.channel.send("tdcr_cable_setpoint", controller_time_us, seq,
                                [float(x) for x in lengths], [float(v) for v in velocities],
                                controller.system_id, controller.component_id, segment, flags)
        return seq


def _controllers_on(channel: Channel, timeout: float) -> list[Controller]:
    """Every controller answering on one channel, identified."""
    found = discover(channel, timeout=timeout, send_heartbeat=lambda: _announce(channel), settle=0.15)
    if not found:
        if channel.unsigned_refused:
            raise LinkError(f"no signed heartbeat on {channel.connection} within {timeout:g} s, only unsigned "
                            f"frames: the controller has no signing key (or another robot's); install this "
                            f"robot's with `tdcr key install`")
        if channel.signed:
            raise LinkError(f"no controller heartbeat on {channel.connection} within {timeout:g} s: check the "
                            f"connection string, cable and power (or `tdcr sim status`); signing is on, so a "
                            f"controller keyed with another key stays silent (`tdcr key show`)")
        raise LinkError(f"no controller heartbeat on {channel.connection} within {timeout:g} s: "
                        f"check the connection string, cable and power (or `tdcr sim status`)")
    # One request a second for as long as the caller waits: on a lossy bus (CAN) the request, its
    # ack and the answer span many frames, and losing any one of them loses the try.
    retries = max(2, math.ceil(timeout) - 1)
    return [Controller(channel, system_id, component_id,
                       read_segment_infos(channel, system_id, component_id, timeout=1.0, retries=retries))
            for system_id, component_id in found]


def _announce(channel: Channel) -> None:
    """Our heartbeat plus a broadcast request for theirs, so controllers answer without waiting up to
    a second for their next periodic heartbeat."""
    send_gcs_heartbeat(channel)
    channel.send("command_long", 0, 0, MAV_CMD_REQUEST_MESSAGE, 0, MSG_ID_HEARTBEAT, 0, 0, 0, 0, 0, 0)


def _check_unique(controllers: list[Controller]) -> None:
    """Two controllers claiming one component id or one segment cannot be addressed apart."""
    seen_component: dict[tuple[int, int], Controller] = {}
    seen_segment: dict[int, Controller] = {}
    for controller in controllers:
        key = (controller.system_id, controller.component_id)
        if key in seen_component:
            other = seen_component[key]
            raise LinkError(f"two controllers answer as component {controller.component_id}: on "
                            f"{other.channel.connection} and {controller.channel.connection}; give one "
                            f"another identity with `tdcr flash --segment N`")
        seen_component[key] = controller
        for info in controller.segments:
            if info.segment == UNASSIGNED_SEGMENT:
                raise LinkError(f"{controller.name} on {controller.channel.connection} is unassigned "
                                f"(factory-fresh, SEG_INDEX 255): give it its identity with "
                                f"`tdcr flash --segment N` (`tdcr scan` lists every board)")
            if info.segment in seen_segment:
                other = seen_segment[info.segment]
                raise LinkError(f"segment {info.segment} is claimed by {other.name} on "
                                f"{other.channel.connection} and by {controller.name} on "
                                f"{controller.channel.connection}; reflash one with `tdcr flash --segment N`")
            seen_segment[info.segment] = controller
