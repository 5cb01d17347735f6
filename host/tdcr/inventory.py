"""Who is on the links: every controller found and identified, and what is wrong (duplicates, unassigned, dialect).

Unlike RobotLink.connect, which refuses a robot it cannot drive, a survey lists whatever
answers, so `tdcr scan`, `tdcr flash` and `tdcr chain verify` can say what to fix.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from typing import Sequence

from tdcr import protocol
from tdcr.errors import LinkError
from tdcr.link import Channel, CommandClient, ParamClient, SegmentInfo, discover, read_segment_infos, state_name
from tdcr.link.heartbeat import send_gcs_heartbeat
from tdcr.link.identity import MAV_CMD_REQUEST_MESSAGE, controller_index, is_controller

# The firmware's identity parameters read this until the host assigns them (params.h); an
# unassigned CTRL_INDEX makes the board answer as component 99, which no assigned one uses.
UNASSIGNED = 255
UNASSIGNED_COMPONENT = protocol.CONTROLLER_COMPONENT_LAST
MSG_ID_HEARTBEAT = 0


def flash_hint(segment: int | str = "N", sim: bool = False, robot: str | None = None) -> str:
    """The command that gives a board its identity (the remedy in most messages here)."""
    return f"`tdcr flash {'--env sim ' if sim else ''}--segment {segment}{f' --robot {robot}' if robot else ''}`"


@dataclass
class FoundController:
    """One controller that answered on a connection, with what it says about itself."""

    connection: str
    channel: Channel
    system_id: int
    component_id: int
    segments: list[SegmentInfo] = field(default_factory=list)
    identity_error: str | None = None  # why it gave no TDCR_SEGMENT_INFO
    state: int | None = None  # TDCR_CONTROLLER_STATE from its newest heartbeat
    faults: int | None = None  # TDCR_FAULT flags from TDCR_CONTROLLER_STATUS
    uids: set = field(default_factory=set)  # distinct board uids heard under this address

    @property
    def index(self) -> int | None:
        """CTRL_INDEX, None while unassigned (component 99)."""
        return None if self.component_id == UNASSIGNED_COMPONENT else controller_index(self.component_id)

    @property
    def unassigned(self) -> bool:
        """No segment index yet (SEG_INDEX 255): a factory-fresh board."""
        return bool(self.segments) and self.segments[0].segment == UNASSIGNED

    @property
    def segment_numbers(self) -> tuple[int, ...]:
        """The robot segments it drives; () while unassigned (its reports then say 255)."""
        if self.unassigned or not self.segments:
            return ()
        return tuple(info.segment for info in self.segments)

    @property
    def actuator_count(self) -> int | None:
        return self.segments[0].actuator_count if self.segments else None

    @property
    def dialect_ok(self) -> bool | None:
        if not self.segments:
            return None
        return all(info.dialect_hash == protocol.dialect_hash() for info in self.segments)

    @property
    def label(self) -> str:
        who = "controller ?" if self.index is None else f"controller {self.index}"
        return f"{who} (component {self.component_id}) on {self.connection}"

    @property
    def is_sim(self) -> bool:
        return bool(self.segments) and self.segments[0].board == "sim"

    def commands(self) -> CommandClient:
        return CommandClient(self.channel, self.system_id, self.component_id, who=self.label)

    def params(self) -> ParamClient:
        return ParamClient(self.channel, self.system_id, self.component_id, commands=self.commands(),
                           who=self.label)

    def describe_state(self) -> str:
        return state_name(self.state)

    def describe_faults(self) -> str:
        if self.faults is None:
            return "?"
        return ",".join(protocol.fault_names(self.faults)) or "none"


@dataclass(frozen=True)
class Problem:
    """Something that keeps the robot from running, and the remedy."""

    kind: str  # "duplicate-id", "duplicate-segment", "unassigned", "dialect", "no-identity"
    message: str


class _Listener:
    """Records heartbeats, statuses and board uids per (system, component) on one channel."""

    def __init__(self):
        self.lock = threading.Lock()
        self.state: dict[tuple[int, int], int] = {}
        self.faults: dict[tuple[int, int], int] = {}
        self.uids: dict[tuple[int, int], set] = {}

    def __call__(self, msg) -> None:
        if not is_controller(msg.get_srcComponent()):
            return
        key = (msg.get_srcSystem(), msg.get_srcComponent())
        kind = msg.get_type()
        with self.lock:
            if kind == "HEARTBEAT" and msg.type != 6:  # not another ground station
                self.state[key] = msg.custom_mode
            elif kind == "TDCR_CONTROLLER_STATUS":
                self.faults[key] = msg.fault_flags
            elif kind == "TDCR_SEGMENT_INFO":
                self.uids.setdefault(key, set()).add(tuple(msg.uid))


def announce(channel: Channel) -> None:
    """Our heartbeat plus a broadcast request for theirs (Dynamixel-style ping of everyone)."""
    send_gcs_heartbeat(channel)
    channel.send("command_long", 0, 0, MAV_CMD_REQUEST_MESSAGE, 0, MSG_ID_HEARTBEAT, 0, 0, 0, 0, 0, 0)


class Inventory:
    """The controllers found on some connections; close() it (or use `with`) to close the ports."""

    def __init__(self, channels: list[Channel], controllers: list[FoundController]):
        self.channels = channels
        self.controllers = controllers

    def close(self) -> None:
        for channel in self.channels:
            channel.close()

    def __enter__(self) -> "Inventory":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def of_segment(self, segment: int) -> list[FoundController]:
        return [c for c in self.controllers if segment in c.segment_numbers]

    def of_index(self, index: int) -> list[FoundController]:
        return [c for c in self.controllers if c.index == index]

    def problems(self) -> list[Problem]:
        """Duplicates, unassigned boards, dialect mismatches and silent identities, with remedies."""
        found: list[Problem] = []
        sim = any(c.is_sim for c in self.controllers)
        by_address: dict[tuple[int, int], list[FoundController]] = {}
        for c in self.controllers:
            by_address.setdefault((c.system_id, c.component_id), []).append(c)
        for (system, component), same in by_address.items():
            boards = set().union(*(c.uids for c in same))
            if len(same) > 1 or len(boards) > 1:
                where = ", ".join(sorted({c.connection for c in same}))
                count = max(len(same), len(boards))
                if component == UNASSIGNED_COMPONENT:
                    remedy = (f"they are factory-fresh: connect one board at a time and give each its "
                              f"identity with {flash_hint(sim=sim)}")
                else:
                    remedy = (f"give one of them another controller index: "
                              f"{flash_hint(sim=sim)} for the segment it should drive")
                found.append(Problem("duplicate-id", f"{count} controllers answer as system {system} "
                                     f"component {component} ({where}): {remedy}"))
        by_segment: dict[int, list[FoundController]] = {}
        for c in self.controllers:
            for segment in c.segment_numbers:
                by_segment.setdefault(segment, []).append(c)
        for segment, same in sorted(by_segment.items()):
            if len(same) > 1:
                names = " and ".join(c.label for c in same)
                found.append(Problem("duplicate-segment", f"segment {segment} is claimed by {names}: "
                                     f"reassign the wrong one with {flash_hint(sim=sim)} "
                                     f"(N = the segment it really drives)"))
        for c in self.controllers:
            if c.identity_error is not None:
                found.append(Problem("no-identity", f"{c.label}: {c.identity_error}"))
                continue
            if c.unassigned or c.index is None:
                what = "no segment index (SEG_INDEX 255)" if c.unassigned else "no controller index"
                found.append(Problem("unassigned", f"{c.label} is unassigned ({what}, factory default): "
                                     f"give it its identity with {flash_hint(sim=c.is_sim)}"))
            if c.dialect_ok is False:
                info = next(i for i in c.segments if i.dialect_hash != protocol.dialect_hash())
                found.append(Problem("dialect", f"{c.label} (board '{info.board or '?'}', firmware "
                                     f"{info.firmware_version_text}) speaks dialect 0x{info.dialect_hash:08x}, "
                                     f"this host 0x{protocol.dialect_hash():08x}: rebuild and reflash it from "
                                     f"this checkout with {flash_hint(info.segment if not c.unassigned else 'N', c.is_sim)}"))
        return found


def survey(connections: Sequence[str], timeout: float = 2.0, settle: float | None = None,
           signing_key: bytes | None = None) -> Inventory:
    """Open every connection, ping everyone, identify each controller that answers.

    Waits up to `timeout` s on each connection (all at once) for a first heartbeat, then `settle`
    s (default a quarter of timeout, at most 0.3 s) for others on a shared bus. A connection where nobody answers is no error here (the listing shows it
    empty); one that cannot be opened is. signing_key: sign everything and hear only signed frames
    (tdcr.link.signing).
    """
    if settle is None:
        settle = min(0.3, timeout / 4)
    channels: list[Channel] = []
    controllers: list[FoundController] = []
    try:
        listeners = []
        for connection in connections:
            channel = Channel(connection, signing_key=signing_key)
            channels.append(channel)
            listener = _Listener()
            channel.add_listener(listener)
            listeners.append(listener)
        for channel in channels:
            announce(channel)  # every controller starts answering at once
        # Every connection at once: a survey takes as long as the slowest link, not their sum.
        heard: dict[int, list[tuple[int, int]]] = {}
        threads = [threading.Thread(target=lambda i=i, c=channel: heard.__setitem__(
                       i, discover(c, timeout=timeout, send_heartbeat=lambda: announce(c), settle=settle)),
                       daemon=True)
                   for i, channel in enumerate(channels)]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join()
        for i, (channel, listener) in enumerate(zip(channels, listeners)):
            for system_id, component_id in heard.get(i, []):
                found = FoundController(channel.connection, channel, system_id, component_id)
                try:
                    found.segments = read_segment_infos(channel, system_id, component_id)
                except LinkError as exc:
                    found.identity_error = str(exc)
                _request_status(found)
                key = (system_id, component_id)
                with listener.lock:
                    found.state = listener.state.get(key)
                    found.faults = listener.faults.get(key)
                    found.uids = set(listener.uids.get(key, set()))
                controllers.append(found)
        return Inventory(channels, controllers)
    except BaseException:
        for channel in channels:
            channel.close()
        raise


def _request_status(found: FoundController, timeout: float = 0.5) -> None:
    """Ask for TDCR_CONTROLLER_STATUS (fault flags) and wait briefly for it."""
    def is_status(msg) -> bool:
        return (msg.get_type() == "TDCR_CONTROLLER_STATUS" and msg.get_srcSystem() == found.system_id
                and msg.get_srcComponent() == found.component_id)

    with found.channel.waiter(is_status) as statuses:
        try:
            found.commands().send(MAV_CMD_REQUEST_MESSAGE, [protocol.MAVLINK_MSG_ID_TDCR_CONTROLLER_STATUS],
                                  timeout=timeout, retries=1)
        except LinkError:
            return  # an older firmware: the faults column shows "?"
        # The channel's _Listener was added before this waiter, so it has the status when we do.
        statuses.get(timeout)
