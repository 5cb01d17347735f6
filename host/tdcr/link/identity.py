"""Who is on a link: discovery by heartbeat, TDCR_SEGMENT_INFO identity and the dialect check."""

from __future__ import annotations

import time
from dataclasses import dataclass

from tdcr import protocol
from tdcr.errors import DialectMismatchError, LinkError
from tdcr.link.channel import Channel
from tdcr.link.commands import CommandClient, CommandError

MAV_CMD_REQUEST_MESSAGE = 512
MAV_TYPE_GCS = 6


def is_controller(component: int) -> bool:
    return protocol.CONTROLLER_COMPONENT_FIRST <= component <= protocol.CONTROLLER_COMPONENT_LAST


def controller_index(component: int) -> int:
    return component - protocol.CONTROLLER_COMPONENT_FIRST


@dataclass(frozen=True)
class SegmentInfo:
    """One segment as its controller describes it (TDCR_SEGMENT_INFO)."""

    segment: int
    system_id: int
    component_id: int
    uid: tuple[int, int, int]
    firmware_version: int
    dialect_hash: int
    length: float
    tendon_radius: float
    tendon_angles: tuple[float, ...]
    length_min: tuple[float, ...]
    length_max: tuple[float, ...]
    speed_max: float
    segment_count: int
    actuator_count: int
    sections: int
    build_flags: int
    board: str
    queue_capacity: int = 0  # setpoints queued per segment at most; 0: not reported
    lead_max: float = 0.0  # s on the controller's clock; setpoints further ahead are refused

    @classmethod
    def from_message(cls, msg) -> "SegmentInfo":
        board = msg.board
        if isinstance(board, bytes):
            board = board.decode("ascii", "replace")
        return cls(
            segment=msg.segment, system_id=msg.get_srcSystem(), component_id=msg.get_srcComponent(),
            uid=tuple(msg.uid), firmware_version=msg.firmware_version, dialect_hash=msg.dialect_hash,
            length=msg.length, tendon_radius=msg.tendon_radius, tendon_angles=tuple(msg.tendon_angle),
            length_min=tuple(msg.length_min), length_max=tuple(msg.length_max),
            speed_max=msg.speed_max, segment_count=msg.segment_count,
            actuator_count=msg.actuator_count, sections=msg.sections, build_flags=msg.build_flags,
            board=board.rstrip("\0"), queue_capacity=getattr(msg, "queue_capacity", 0),
            lead_max=getattr(msg, "lead_max", 0) * 1e-3,
        )

    @property
    def firmware_version_text(self) -> str:
        v = self.firmware_version
        return f"{v >> 24 & 0xFF}.{v >> 16 & 0xFF}.{v >> 8 & 0xFF}"


def discover(channel: Channel, timeout: float = 3.0, send_heartbeat=None,
             settle: float = 0.0) -> list[tuple[int, int]]:
    """(system id, component id) of the segment controllers heard on a channel, in order of first
    heartbeat. Returns once one is heard and `settle` more seconds passed (to catch others on a
    shared bus), or after timeout with whatever was heard.

    send_heartbeat is called about every 0.5 s while waiting: a UDP controller only learns where
    to answer once the ground station has sent something.
    """
    heard: list[tuple[int, int]] = []
    with channel.waiter(lambda m: m.get_type() == "HEARTBEAT" and is_controller(m.get_srcComponent())
                        and m.type != MAV_TYPE_GCS) as beats:
        start = time.monotonic()
        deadline = start + timeout
        next_beat = start
        while True:
            now = time.monotonic()
            if send_heartbeat is not None and now >= next_beat:
                send_heartbeat()
                next_beat = now + 0.5
            msg = beats.get(min(deadline, next_beat) - now)
            if msg is not None:
                key = (msg.get_srcSystem(), msg.get_srcComponent())
                if key not in heard:
                    heard.append(key)
                    deadline = min(deadline, time.monotonic() + settle)
            if time.monotonic() >= deadline:
                return heard


def read_segment_infos(channel: Channel, system_id: int, component_id: int,
                       timeout: float = 1.0, retries: int = 2) -> list[SegmentInfo]:
    """Every segment a controller drives, asked with MAV_CMD_REQUEST_MESSAGE (param2 = -1: all)."""
    commands = CommandClient(channel, system_id, component_id,
                             who=f"controller {controller_index(component_id)}")

    def from_target(msg) -> bool:
        return (msg.get_type() == "TDCR_SEGMENT_INFO" and msg.get_srcSystem() == system_id
                and msg.get_srcComponent() == component_id)

    infos: dict[int, SegmentInfo] = {}
    with channel.waiter(from_target) as answers:
        for _ in range(retries + 1):
            try:
                commands.send(MAV_CMD_REQUEST_MESSAGE,
                              [protocol.MAVLINK_MSG_ID_TDCR_SEGMENT_INFO, -1], timeout=timeout, retries=0)
            except CommandError as exc:
                # A refusal signed by the controller, to this unsigned link: it has a key. (Its
                # STATUSTEXT saying so comes at most once a second, so it may be missing.)
                keyed = exc.signed_reply and not channel.signed
                if exc.result is not None and (keyed or any("unsigned" in r for r in exc.reasons)):
                    raise LinkError(f"controller {controller_index(component_id)} on {channel.connection} "
                                    f"has a signing key and refuses unsigned commands: this robot's key "
                                    f"is not here (`tdcr key show`; docs/signing.md)") from None
                if exc.result is not None:  # a real refusal, not a lost packet
                    raise LinkError(f"{exc}: the controller cannot describe itself "
                                    f"(firmware too old? reflash it with `tdcr flash`)") from None
            deadline = time.monotonic() + timeout
            expected = None
            while time.monotonic() < deadline:
                msg = answers.get(deadline - time.monotonic())
                if msg is None:
                    break
                info = SegmentInfo.from_message(msg)
                infos[info.segment] = info
                expected = info.segment_count
                if len(infos) >= expected:
                    return sorted(infos.values(), key=lambda i: i.segment)
            if expected is not None and len(infos) >= expected:
                break
    if not infos:
        raise LinkError(f"controller {controller_index(component_id)} (component {component_id}) on "
                        f"{channel.connection} sent no TDCR_SEGMENT_INFO: is it a tdcr controller?")
    return sorted(infos.values(), key=lambda i: i.segment)


def check_dialect(info: SegmentInfo) -> None:
    """Refuse a controller built from another protocol/tdcr.xml; say which board and how to fix it."""
    ours = protocol.dialect_hash()
    if info.dialect_hash == ours:
        return
    board = info.board or "unknown board"
    raise DialectMismatchError(
        f"segment {info.segment} (controller {controller_index(info.component_id)}, board '{board}', "
        f"firmware {info.firmware_version_text}) speaks dialect 0x{info.dialect_hash:08x}, this host "
        f"0x{ours:08x}: reflash it from this checkout with `tdcr flash --segment {info.segment}`")

