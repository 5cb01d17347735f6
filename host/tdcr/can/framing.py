"""MAVLink 2 over CAN framing (docs/can.md), byte-compatible with firmware/core/can_transport.c.

The 29-bit id, the fragmentation of one MAVLink 2 frame into CAN frames, reassembly per
(source, priority) with loss statistics, and the node-identity service frames. Pure Python, no
I/O: link.py and busim.py put it on a bus, tests/vectors/can_frames.json pins it to the C side.
"""

from __future__ import annotations

import binascii
import dataclasses
import time
from typing import NamedTuple

CLASSIC_MAX_DATA = 8
FD_MAX_DATA = 64
FD_LENGTHS = (8, 12, 16, 20, 24, 32, 48, 64)
MAVLINK_FRAME_MAX = 280
MAVLINK_FRAME_MIN = 12
RX_TIMEOUT_DEFAULT = 0.100  # s without a fragment before a partial frame is dropped

NODE_HOST = 0
NODE_FIRST = 1
NODE_LAST = 125
NODE_UNASSIGNED = 126
NODE_BROADCAST = 127

PRIORITY_SHIFT, SERVICE_SHIFT, SOURCE_SHIFT, DEST_SHIFT, KIND_SHIFT, COUNTER_SHIFT = 26, 25, 18, 11, 9, 4
NODE_MASK, COUNTER_MASK, RESERVED_MASK, TAG_MASK, ID_MASK = 0x7F, 0x1F, 0xF, 0x7FF, 0x1FFFFFFF

KIND_MIDDLE, KIND_START, KIND_END, KIND_SINGLE = 0, 1, 2, 3

PRIORITY_COMMAND = 0    # COMMAND_LONG/INT: e-stop, arm, home
PRIORITY_SETPOINT = 1   # TDCR_CABLE_SETPOINT
PRIORITY_TIMING = 2     # COMMAND_ACK, TIMESYNC
PRIORITY_LIVENESS = 3   # HEARTBEAT, STATUSTEXT
PRIORITY_TELEMETRY = 4  # TDCR_CABLE_STATE, TDCR_CONTROLLER_STATUS
PRIORITY_CONFIG = 5     # PARAM_*, TDCR_SEGMENT_INFO, AUTOPILOT_VERSION
PRIORITY_OTHER = 6      # every other message
PRIORITY_SERVICE = 7    # node-identity service frames

# By message name, so the table reads like docs/can.md; ids are resolved from the dialect.
PRIORITY_BY_NAME = {
    "COMMAND_LONG": PRIORITY_COMMAND, "COMMAND_INT": PRIORITY_COMMAND,
    "TDCR_CABLE_SETPOINT": PRIORITY_SETPOINT,
    "COMMAND_ACK": PRIORITY_TIMING, "TIMESYNC": PRIORITY_TIMING,
    "HEARTBEAT": PRIORITY_LIVENESS, "STATUSTEXT": PRIORITY_LIVENESS,
    "TDCR_CABLE_STATE": PRIORITY_TELEMETRY, "TDCR_CONTROLLER_STATUS": PRIORITY_TELEMETRY,
    "PARAM_REQUEST_READ": PRIORITY_CONFIG, "PARAM_REQUEST_LIST": PRIORITY_CONFIG,
    "PARAM_VALUE": PRIORITY_CONFIG, "PARAM_SET": PRIORITY_CONFIG,
    "TDCR_SEGMENT_INFO": PRIORITY_CONFIG, "AUTOPILOT_VERSION": PRIORITY_CONFIG,
}
# The same table by id (ids are fixed by common.xml and protocol/tdcr.xml; test_can_framing
# checks these against the generated dialect).
MSGID_BY_NAME = {
    "HEARTBEAT": 0, "PARAM_REQUEST_READ": 20, "PARAM_REQUEST_LIST": 21, "PARAM_VALUE": 22,
    "PARAM_SET": 23, "COMMAND_INT": 75, "COMMAND_LONG": 76, "COMMAND_ACK": 77, "TIMESYNC": 111,
    "AUTOPILOT_VERSION": 148, "STATUSTEXT": 253, "TDCR_CABLE_SETPOINT": 31100,
    "TDCR_CABLE_STATE": 31101, "TDCR_SEGMENT_INFO": 31102, "TDCR_CONTROLLER_STATUS": 31103,
}
PRIORITY_BY_MSGID = {MSGID_BY_NAME[name]: prio for name, prio in PRIORITY_BY_NAME.items()}

_STX = 0xFD
_IFLAG_SIGNED = 0x01


class CanId(NamedTuple):
    """The fields of one 29-bit id (kind/counter for MAVLink fragments, tag for service frames)."""
    priority: int
    source: int
    destination: int
    kind: int = 0
    counter: int = 0
    service: bool = False
    tag: int = 0

    def pack(self) -> int:
        can_id = ((self.priority & 7) << PRIORITY_SHIFT | int(self.service) << SERVICE_SHIFT
                  | (self.source & NODE_MASK) << SOURCE_SHIFT | (self.destination & NODE_MASK) << DEST_SHIFT)
        if self.service:
            return can_id | (self.tag & TAG_MASK)
        return can_id | (self.kind & 3) << KIND_SHIFT | (self.counter & COUNTER_MASK) << COUNTER_SHIFT

    @classmethod
    def unpack(cls, can_id: int) -> "CanId | None":
        """The fields, or None if the id is not one of ours (above 29 bits, reserved bits set)."""
        if can_id & ~ID_MASK:
            return None
        common = dict(priority=can_id >> PRIORITY_SHIFT & 7, source=can_id >> SOURCE_SHIFT & NODE_MASK,
                      destination=can_id >> DEST_SHIFT & NODE_MASK)
        if can_id >> SERVICE_SHIFT & 1:
            return cls(service=True, tag=can_id & TAG_MASK, **common)
        if can_id & RESERVED_MASK:
            return None
        return cls(kind=can_id >> KIND_SHIFT & 3, counter=can_id >> COUNTER_SHIFT & COUNTER_MASK, **common)


class CanFrame(NamedTuple):
    """One CAN frame: 29-bit id and 0..8 (CAN FD: up to 64) data bytes."""
    can_id: int
    data: bytes


def classic_frame_bits(dlc: int, extended: bool = True) -> int:
    """Bits one classic CAN data frame occupies on the bus, worst-case bit stuffing, with the
    3-bit interframe space (docs/can.md, "Bus load"). 8 data bytes: 160 (extended), 135 (standard)."""
    stuffed = (54 if extended else 34) + 8 * dlc  # SOF .. CRC: the part bit stuffing applies to
    return stuffed + (stuffed - 1) // 4 + 13       # + CRC delimiter, ACK slot+delimiter, EOF, IFS


def priority_for_msgid(msgid: int) -> int:
    return PRIORITY_BY_MSGID.get(msgid, PRIORITY_OTHER)


def fd_round_up(n: int) -> int:
    """A payload length rounded up to one CAN FD can carry; 0..8 stay as they are."""
    if n <= CLASSIC_MAX_DATA:
        return n
    return next((length for length in FD_LENGTHS if n <= length), FD_MAX_DATA)


def mavlink_frame_length(buf: bytes) -> int:
    """Total length a MAVLink 2 frame declares in its first 3 bytes, 0 if it is none."""
    if len(buf) < 3 or buf[0] != _STX or buf[2] & ~_IFLAG_SIGNED:
        return 0
    return 12 + buf[1] + (13 if buf[2] & _IFLAG_SIGNED else 0)


def msgid_of(frame: bytes) -> int:
    return frame[7] | frame[8] << 8 | frame[9] << 16


def fragment(frame: bytes, source: int, destination: int, max_data: int = CLASSIC_MAX_DATA) -> list[CanFrame]:
    """The CAN frames carrying one whole MAVLink 2 frame, in sending order."""
    if max_data != CLASSIC_MAX_DATA and (max_data not in FD_LENGTHS or max_data < CLASSIC_MAX_DATA):
        raise ValueError(f"max_data {max_data}: use 8 (classic CAN) or a CAN FD length {FD_LENGTHS}")
    if not MAVLINK_FRAME_MIN <= len(frame) <= MAVLINK_FRAME_MAX or mavlink_frame_length(frame) != len(frame):
        raise ValueError(f"not one whole MAVLink 2 frame ({len(frame)} bytes)")
    priority = priority_for_msgid(msgid_of(frame))
    chunks = [frame[i:i + max_data] for i in range(0, len(frame), max_data)]
    out = []
    for index, chunk in enumerate(chunks):
        if len(chunks) == 1:
            kind = KIND_SINGLE
        elif index == 0:
            kind = KIND_START
        elif index == len(chunks) - 1:
            kind = KIND_END
        else:
            kind = KIND_MIDDLE
        if max_data > CLASSIC_MAX_DATA:  # CAN FD: pad to a valid length; the header length trims it
            chunk = chunk + bytes(fd_round_up(len(chunk)) - len(chunk))
        can_id = CanId(priority, source, destination, kind, index & COUNTER_MASK).pack()
        out.append(CanFrame(can_id, bytes(chunk)))
    return out


@dataclasses.dataclass
class ReassemblyStats:
    """What reassembly saw; the names match can_rx_stats_t in firmware/core/can_transport.h."""
    fragments: int = 0
    frames_delivered: int = 0
    frames_lost: int = 0
    dropped_gap: int = 0
    dropped_restart: int = 0
    dropped_timeout: int = 0
    dropped_overlong: int = 0
    dropped_bad_start: int = 0
    orphans: int = 0
    duplicates: int = 0
    ignored: int = 0

    @property
    def loss_rate(self) -> float:
        """Fraction of MAVLink frames lost on the bus (0 before any frame was seen)."""
        total = self.frames_delivered + self.frames_lost
        return self.frames_lost / total if total else 0.0


@dataclasses.dataclass
class _Slot:
    state: str = "idle"  # idle | assembling | discarding
    data: bytearray = dataclasses.field(default_factory=bytearray)
    expected: int = 0
    last_counter: int = 0
    last_kind: int = 0
    last_raw: bytes = b""  # data bytes of the newest fragment (duplicate detection)
    last_time: float = 0.0


class Reassembler:
    """Per-(source, priority) reassembly with the rules of can_rx_feed() in can_transport.c.

    Unlike the firmware there is no slot limit: the host hears every node. accept(source,
    destination) decides which fragments are ours.
    """

    def __init__(self, node_id: int = NODE_HOST, timeout: float = RX_TIMEOUT_DEFAULT,
                 sources: set[int] | None = None, promiscuous: bool = False):
        self.node_id = node_id
        self.timeout = timeout
        self.sources = sources  # None: every source
        self.promiscuous = promiscuous
        self.stats = ReassemblyStats()
        self._slots: dict[tuple[int, int], _Slot] = {}

    def feed(self, frame: CanFrame, now: float | None = None) -> tuple[int, bytes] | None:
        """Take one CAN frame; returns (source, MAVLink frame) when it completes one."""
        now = time.monotonic() if now is None else now
        fields = CanId.unpack(frame.can_id)
        if (fields is None or fields.service or len(frame.data) > FD_MAX_DATA
                or (self.sources is not None and fields.source not in self.sources)
                or (not self.promiscuous and fields.destination not in (self.node_id, NODE_BROADCAST))):
            self.stats.ignored += 1
            return None
        self.stats.fragments += 1
        key = (fields.source, fields.priority)
        slot = self._slots.get(key)
        data = bytes(frame.data)

        if slot and slot.state == "assembling" and now - slot.last_time > self.timeout:
            self._drop(slot, "dropped_timeout")
            slot.last_time = now
        if slot and slot.state == "discarding" and now - slot.last_time > self.timeout:
            slot.state = "idle"
        if slot and slot.state != "discarding" and self._is_duplicate(slot, fields, data):
            self.stats.duplicates += 1
            return None

        if fields.kind in (KIND_START, KIND_SINGLE):
            if slot is None:
                slot = self._slots[key] = _Slot()
            elif slot.state == "assembling":
                self._drop(slot, "dropped_restart")
            return self._begin(slot, fields, data, now)
        if slot and slot.state == "assembling":
            return self._continue(slot, fields, data, now)
        if slot and slot.state == "discarding":
            slot.last_time = now
            if fields.kind == KIND_END:
                slot.state = "idle"
            return None
        # A middle or end without a start: the start was lost. Count that frame once.
        if slot is None:
            slot = self._slots[key] = _Slot()
        self.stats.orphans += 1
        self.stats.frames_lost += 1
        slot.last_time, slot.last_raw = now, b""
        slot.data.clear()
        slot.state = "idle" if fields.kind == KIND_END else "discarding"
        return None

    def expire(self, now: float | None = None) -> None:
        """Drop partial frames older than the timeout."""
        now = time.monotonic() if now is None else now
        for slot in self._slots.values():
            if slot.state == "assembling" and now - slot.last_time > self.timeout:
                self._drop(slot, "dropped_timeout")

    def _drop(self, slot: _Slot, reason: str) -> None:
        setattr(self.stats, reason, getattr(self.stats, reason) + 1)
        self.stats.frames_lost += 1
        slot.state = "discarding"

    @staticmethod
    def _is_duplicate(slot: _Slot, fields: CanId, data: bytes) -> bool:
        return bool(slot.last_raw) and fields.counter == slot.last_counter and fields.kind == slot.last_kind \
            and data == slot.last_raw

    @staticmethod
    def _remember(slot: _Slot, fields: CanId, data: bytes, now: float) -> None:
        slot.last_counter, slot.last_kind, slot.last_raw, slot.last_time = fields.counter, fields.kind, data, now

    def _begin(self, slot: _Slot, fields: CanId, data: bytes, now: float):
        expected = mavlink_frame_length(data)
        slot.data.clear()
        slot.last_raw, slot.last_time = b"", now
        if expected == 0 or fields.counter != 0:
            self._drop(slot, "dropped_bad_start")
            if fields.kind == KIND_SINGLE:
                slot.state = "idle"
            return None
        slot.expected = expected
        if fields.kind == KIND_START and len(data) >= expected:
            self._drop(slot, "dropped_overlong")  # the whole frame is here, yet more is announced
            return None
        slot.data += data[:expected]
        self._remember(slot, fields, data, now)
        if fields.kind == KIND_SINGLE:
            if len(data) < expected:
                self._drop(slot, "dropped_overlong")
                slot.state = "idle"
                return None
            return self._deliver(slot, fields)
        slot.state = "assembling"
        return None

    def _continue(self, slot: _Slot, fields: CanId, data: bytes, now: float):
        if fields.counter != (slot.last_counter + 1) & COUNTER_MASK:
            self._drop(slot, "dropped_gap")
            slot.last_time = now
            return None
        missing = slot.expected - len(slot.data)
        if fields.kind == KIND_MIDDLE:
            if len(data) >= missing:  # only an end may complete the frame
                self._drop(slot, "dropped_overlong")
                slot.last_time = now
                return None
            slot.data += data
            self._remember(slot, fields, data, now)
            return None
        if len(data) < missing or len(data) not in (missing, fd_round_up(missing)):
            self._drop(slot, "dropped_overlong")
            slot.state = "idle"
            return None
        slot.data += data[:missing]
        self._remember(slot, fields, data, now)
        return self._deliver(slot, fields)

    def _deliver(self, slot: _Slot, fields: CanId) -> tuple[int, bytes]:
        slot.state = "idle"
        self.stats.frames_delivered += 1
        return fields.source, bytes(slot.data)


# ---- node identity service frames --------------------------------------------------------------
UID_BYTES = 12
SERVICE_QUERY, SERVICE_ANNOUNCE_LO, SERVICE_ANNOUNCE_HI, SERVICE_ASSIGN_LO, SERVICE_ASSIGN_HI = 1, 2, 3, 4, 5


def uid_tag(uid: bytes) -> int:
    """11-bit tag of a 96-bit uid (CRC-16/CCITT-FALSE, low 11 bits) carried in announce ids."""
    return binascii.crc_hqx(bytes(uid), 0xFFFF) & TAG_MASK


def _host_service_id(destination: int = NODE_BROADCAST) -> int:
    return CanId(PRIORITY_SERVICE, NODE_HOST, destination, service=True).pack()


def service_query(all_nodes: bool = False) -> CanFrame:
    """Host -> every node: unassigned nodes (or all nodes) announce themselves."""
    return CanFrame(_host_service_id(), bytes([SERVICE_QUERY, int(all_nodes)]))


def service_assign(uid: bytes, node_id: int) -> list[CanFrame]:
    """Host -> every node: the node with this uid takes node_id (1..125, 126 = unassign)."""
    if len(uid) != UID_BYTES or not (NODE_FIRST <= node_id <= NODE_LAST or node_id == NODE_UNASSIGNED):
        raise ValueError("a 12-byte uid and a node id 1..125 (or 126 to unassign) are needed")
    return [CanFrame(_host_service_id(), bytes([SERVICE_ASSIGN_LO]) + bytes(uid[:7])),
            CanFrame(_host_service_id(), bytes([SERVICE_ASSIGN_HI]) + bytes(uid[7:]) + bytes([node_id]))]


def service_announce(uid: bytes, node_id: int) -> list[CanFrame]:
    """Node -> host: the two announce frames of a node (what can_service_announce() sends)."""
    can_id = CanId(PRIORITY_SERVICE, node_id, NODE_HOST, service=True, tag=uid_tag(uid)).pack()
    return [CanFrame(can_id, bytes([SERVICE_ANNOUNCE_LO]) + bytes(uid[:7])),
            CanFrame(can_id, bytes([SERVICE_ANNOUNCE_HI]) + bytes(uid[7:]) + bytes([node_id, 0]))]


class AnnounceCollector:
    """Host side of a scan: pairs ANNOUNCE_LO/HI frames (by id) into {uid: node id}."""

    def __init__(self):
        self._lo: dict[int, bytes] = {}
        self.nodes: dict[bytes, int] = {}

    def feed(self, frame: CanFrame) -> tuple[bytes, int] | None:
        """Take one CAN frame; returns (uid, node id) when it completes an announcement."""
        fields = CanId.unpack(frame.can_id)
        if fields is None or not fields.service or fields.destination != NODE_HOST or len(frame.data) < 8:
            return None
        if frame.data[0] == SERVICE_ANNOUNCE_LO:
            self._lo[frame.can_id] = bytes(frame.data[1:8])
        elif frame.data[0] == SERVICE_ANNOUNCE_HI and frame.can_id in self._lo:
            uid = self._lo.pop(frame.can_id) + bytes(frame.data[1:6])
            if uid_tag(uid) != fields.tag:  # halves of two nodes whose tags collided
                return None
            self.nodes[uid] = frame.data[6]
            return uid, frame.data[6]
        return None
