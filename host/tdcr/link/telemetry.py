"""Telemetry store: latest TDCR_CABLE_STATE per segment, heartbeat and status per controller, STATUSTEXT log."""

from __future__ import annotations

import threading
import time
from collections import deque
from dataclasses import dataclass
from typing import Any, Callable

from tdcr.link.channel import Channel
from tdcr.link.identity import is_controller


@dataclass(frozen=True)
class CableState:
    segment: int
    component_id: int
    received: float  # host time.monotonic()
    time_usec: int  # controller clock
    length: tuple[float, ...]
    length_setpoint: tuple[float, ...]
    velocity: tuple[float, ...]
    encoder_count: tuple[int, ...]
    pwm: tuple[int, ...]
    fault_flags: int
    state: int  # TDCR_CONTROLLER_STATE
    setpoint_seq: int
    queue_depth: int


@dataclass(frozen=True)
class Heartbeat:
    component_id: int
    system_id: int
    received: float
    state: int  # TDCR_CONTROLLER_STATE (custom_mode)
    base_mode: int
    system_status: int


@dataclass(frozen=True)
class ControllerStatus:
    component_id: int
    received: float
    time_usec: int
    fault_flags: int
    state: int
    setpoints_accepted: int
    setpoints_rejected: int
    loop_time_max: int
    loop_time_avg: int
    loop_period: int
    reset_cause: int
    setpoints_dropped: int = 0  # late or queue full: ignored by the controller, not a fault
    # Loss accounting since boot (docs/protocol.md): what the link lost on the way in and out.
    rx_crc_errors: int = 0
    rx_parser_drops: int = 0
    rx_overruns: int = 0
    can_errors: int = 0
    events_dropped: int = 0
    tx_dropped: int = 0
    commander_system: int = 0  # the host driving the controller, 0/0 when none
    commander_component: int = 0
    # Control tick start after its timer event: worst since boot, 99th percentile of the last
    # second; periods that had no tick at all since boot.
    tick_late_max: int = 0
    tick_late_p99: int = 0
    ticks_missed: int = 0
    # MAVLink 2 signing (docs/signing.md): the controller has a key; frames refused since boot for
    # lacking a signature (state changes only) or for a bad, replayed or too old one.
    signing: int = 0
    rx_unsigned_refused: int = 0
    rx_signature_refused: int = 0


@dataclass(frozen=True)
class StatusText:
    component_id: int
    received: float
    severity: int  # MAV_SEVERITY: 0 emergency .. 7 debug
    text: str


Subscriber = Callable[[Any], None]


class Telemetry:
    """What the controllers last said, updated from the receive threads of every channel."""

    def __init__(self, log_length: int = 200):
        # Re-entrant: a wait() predicate may call the accessors below.
        self._lock = threading.RLock()
        self.cable_states: dict[int, CableState] = {}
        self.heartbeats: dict[int, Heartbeat] = {}
        self.statuses: dict[int, ControllerStatus] = {}
        self.log: deque[StatusText] = deque(maxlen=log_length)
        self._subscribers: list[Subscriber] = []
        self._channels: list[Channel] = []
        self._changed = threading.Condition(self._lock)

    def attach(self, channel: Channel) -> None:
        channel.add_listener(self._on_message)
        self._channels.append(channel)

    def detach_all(self) -> None:
        for channel in self._channels:
            channel.remove_listener(self._on_message)
        self._channels = []

    def subscribe(self, subscriber: Subscriber) -> None:
        """subscriber(record) for every CableState, Heartbeat, ControllerStatus and StatusText."""
        self._subscribers = self._subscribers + [subscriber]

    def unsubscribe(self, subscriber: Subscriber) -> None:
        self._subscribers = [s for s in self._subscribers if s is not subscriber]

    def _on_message(self, msg) -> None:
        component = msg.get_srcComponent()
        if not is_controller(component):
            return
        record = self._record(msg, component, time.monotonic())
        if record is None:
            return
        with self._lock:
            if isinstance(record, CableState):
                self.cable_states[record.segment] = record
            elif isinstance(record, Heartbeat):
                self.heartbeats[component] = record
            elif isinstance(record, ControllerStatus):
                self.statuses[component] = record
            else:
                self.log.append(record)
            self._changed.notify_all()
        for subscriber in self._subscribers:
            subscriber(record)

    @staticmethod
    def _record(msg, component: int, now: float):
        kind = msg.get_type()
        if kind == "TDCR_CABLE_STATE":
            return CableState(
                segment=msg.segment, component_id=component, received=now, time_usec=msg.time_usec,
                length=tuple(msg.length), length_setpoint=tuple(msg.length_setpoint),
                velocity=tuple(msg.velocity), encoder_count=tuple(msg.encoder_count),
                pwm=tuple(msg.pwm), fault_flags=msg.fault_flags, state=msg.state,
                setpoint_seq=msg.setpoint_seq, queue_depth=msg.queue_depth)
        if kind == "HEARTBEAT":
            return Heartbeat(component_id=component, system_id=msg.get_srcSystem(), received=now,
                             state=msg.custom_mode, base_mode=msg.base_mode,
                             system_status=msg.system_status)
        if kind == "TDCR_CONTROLLER_STATUS":
            return ControllerStatus(
                component_id=component, received=now, time_usec=msg.time_usec,
                fault_flags=msg.fault_flags, state=msg.state,
                setpoints_accepted=msg.setpoints_accepted, setpoints_rejected=msg.setpoints_rejected,
                setpoints_dropped=msg.setpoints_dropped, loop_time_max=msg.loop_time_max, loop_time_avg=msg.loop_time_avg,
                loop_period=msg.loop_period, reset_cause=msg.reset_cause,
                rx_crc_errors=msg.rx_crc_errors, rx_parser_drops=msg.rx_parser_drops,
                rx_overruns=msg.rx_overruns, can_errors=msg.can_errors,
                events_dropped=msg.events_dropped, tx_dropped=msg.tx_dropped,
                commander_system=msg.commander_system, commander_component=msg.commander_component,
                tick_late_max=msg.tick_late_max, tick_late_p99=msg.tick_late_p99,
                ticks_missed=msg.ticks_missed, signing=msg.signing,
                rx_unsigned_refused=msg.rx_unsigned_refused, rx_signature_refused=msg.rx_signature_refused)
        if kind == "STATUSTEXT":
            text = msg.text
            if isinstance(text, bytes):
                text = text.decode("utf-8", "replace")
            return StatusText(component_id=component, received=now, severity=msg.severity,
                              text=text.rstrip("\0"))
        return None

    def wait(self, predicate: Callable[["Telemetry"], bool], timeout: float) -> bool:
        """Block until predicate(self) is true (checked on every update) or timeout; returns it."""
        deadline = time.monotonic() + timeout
        with self._lock:
            while not predicate(self):
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._changed.wait(left)
            return True

    def newest_cable_states(self) -> dict[int, CableState]:
        with self._lock:
            return dict(self.cable_states)

    def messages_since(self, since: float) -> list[StatusText]:
        with self._lock:
            return [entry for entry in self.log if entry.received >= since]
