"""MAVLink parameter protocol client: list, get, set and save the parameters of one component."""

from __future__ import annotations

import math
import struct
import time
from dataclasses import dataclass

from tdcr.errors import ParamError
from tdcr.link.channel import Channel
from tdcr.link.commands import CommandClient

MAV_CMD_PREFLIGHT_STORAGE = 245

# MAV_PARAM_TYPE -> struct format of the integer it holds (REAL32/REAL64 are floats).
_INT_FORMATS = {1: "<B", 2: "<b", 3: "<H", 4: "<h", 5: "<I", 6: "<i"}
MAV_PARAM_TYPE_REAL32 = 9
MAV_PARAM_TYPE_INT32 = 6

# How an integer travels in PARAM_VALUE.param_value (a float), announced by the component in
# AUTOPILOT_VERSION.capabilities: its bytes copied into the float (PX4, the spec's default) or
# converted by a C cast (ArduPilot).
ENCODE_BYTEWISE = "bytewise"
ENCODE_C_CAST = "c_cast"
MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE = 16
MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST = 131072


def encoding_from_capabilities(capabilities: int, default: str = ENCODE_C_CAST) -> str:
    if capabilities & MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE:
        return ENCODE_BYTEWISE
    if capabilities & MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST:
        return ENCODE_C_CAST
    return default


_TYPE_NAMES = {1: "UINT8", 2: "INT8", 3: "UINT16", 4: "INT16", 5: "UINT32", 6: "INT32", 7: "UINT64",
               8: "INT64", 9: "REAL32", 10: "REAL64"}


def type_name(param_type: int) -> str:
    """A MAV_PARAM_TYPE as people say it: 'an integer (INT32)'."""
    name = _TYPE_NAMES.get(param_type, f"type {param_type}")
    return f"a floating-point number ({name})" if param_type in (9, 10) else f"an integer ({name})"


def encode_value(value: float | int, param_type: int, encoding: str) -> float:
    """The float to put in PARAM_SET.param_value for a value of this MAV_PARAM_TYPE."""
    fmt = _INT_FORMATS.get(param_type)
    if fmt is None:
        if param_type not in (MAV_PARAM_TYPE_REAL32, 10):
            raise ParamError(f"parameter type {param_type} (64-bit integer) does not fit PARAM_SET")
        return float(value)
    if isinstance(value, float) and not value.is_integer():
        raise ParamError(f"{value} is not an integer: the parameter is {type_name(param_type)}")
    number = int(value)
    try:
        raw = struct.pack(fmt, number)
    except struct.error:
        raise ParamError(f"{number} is out of range for {type_name(param_type)}") from None
    if encoding == ENCODE_C_CAST:
        return float(number)
    return struct.unpack("<f", raw.ljust(4, b"\0"))[0]


def decode_value(param_value: float, param_type: int, encoding: str) -> float | int:
    """The value a PARAM_VALUE carries: an int for integer types, a float otherwise."""
    fmt = _INT_FORMATS.get(param_type)
    if fmt is None:
        return float(param_value)
    if encoding == ENCODE_C_CAST:
        return int(round(param_value)) if math.isfinite(param_value) else 0
    raw = struct.pack("<f", param_value)
    return struct.unpack(fmt, raw[:struct.calcsize(fmt)])[0]


def _same_float32(a: float, b: float) -> bool:
    return struct.pack("<f", a) == struct.pack("<f", b)


@dataclass(frozen=True)
class Param:
    name: str
    value: float | int
    type: int  # MAV_PARAM_TYPE
    index: int
    count: int


class _InFlight:
    """When answers to our own earlier requests may still arrive, so that a PARAM_VALUE carrying an
    older value is not taken for the answer to a newer request.

    PARAM_VALUE carries no request id: on a slow or lossy link (serial at 57600, a busy USB-CAN
    adapter, a loaded host) the answer to a repeated PARAM_REQUEST_READ, or a second list stream
    started by a repeated PARAM_REQUEST_LIST, can arrive after the PARAM_SET that changed the value.
    Each request that may still be answered holds its name (or every name, for a list stream) open
    until `late` seconds after it was sent (plus the length of a stream).
    """

    def __init__(self, late: float):
        self.late = late
        self._every_name = 0.0  # time.monotonic() until which a list stream may still arrive
        self._names: dict[str, float] = {}

    def request(self, name: str, sent: float) -> None:
        """A request for `name` went out at `sent` and was not answered (or we stopped waiting)."""
        self._names[name] = max(self._names.get(name, 0.0), sent + self.late)

    def stream(self, until: float) -> None:
        self._every_name = max(self._every_name, until)

    def until(self, name: str) -> float:
        """Answers received before this time may belong to an older request for `name`."""
        return max(self._every_name, self._names.get(name, 0.0))


class ParamClient:
    """Parameters of one component; names are at most 16 characters (the PARAM_* field size).

    Every request is tried `retries` + 1 times, `timeout` s each. An answer counts only when it
    names what was asked (name, and index where known), and a value that may be the late answer to
    an earlier request of ours is never taken as a confirmation or a rejection (see _InFlight).
    """

    def __init__(self, channel: Channel, target_system: int, target_component: int,
                 commands: CommandClient | None = None, encoding: str = ENCODE_C_CAST,
                 timeout: float = 0.5, retries: int = 5, who: str | None = None):
        self.channel = channel
        self.target_system = target_system
        self.target_component = target_component
        self.commands = commands or CommandClient(channel, target_system, target_component)
        self.encoding = encoding
        self.timeout = timeout
        self.retries = retries
        self.who = who or f"component {target_component}"
        self._types: dict[str, int] = {}  # name -> MAV_PARAM_TYPE, learned from PARAM_VALUE
        self._indices: dict[str, int] = {}  # name -> param_index, learned from PARAM_VALUE
        # A reply later than this after its request is taken for lost: retries are `timeout`
        # apart, so this covers the answers of the two tries before the current one.
        self._in_flight = _InFlight(late=3 * timeout)

    def _from_target(self, msg) -> bool:
        return (msg.get_type() == "PARAM_VALUE" and msg.get_srcSystem() == self.target_system
                and msg.get_srcComponent() == self.target_component)

    def _param(self, msg) -> Param:
        self._types[msg.param_id] = msg.param_type
        self._indices[msg.param_id] = msg.param_index
        return Param(msg.param_id, decode_value(msg.param_value, msg.param_type, self.encoding),
                     msg.param_type, msg.param_index, msg.param_count)

    def _names(self, name: str):
        """The test that a PARAM_VALUE answers a request for `name` (and its index, once known)."""
        index = self._indices.get(name)
        return lambda m: m.param_id == name and (index is None or m.param_index == index)

    @staticmethod
    def _check_name(name: str) -> bytes:
        raw = name.encode("ascii", "replace")
        if not name or len(raw) > 16:
            raise ParamError(f"parameter name '{name}' must be 1 to 16 ASCII characters")
        return raw

    def list(self, timeout: float = 5.0) -> dict[str, Param]:
        """Every parameter, by name. Missing indices are re-read one by one, as the protocol advises;
        the values of repeated streams are counted once."""
        found: dict[int, Param] = {}
        count = None
        with self.channel.waiter(self._from_target) as values:
            deadline = time.monotonic() + timeout
            quiet = self.timeout  # a pause this long ends the stream
            requests = 0
            first_value = last_request = None
            while time.monotonic() < deadline:
                if count is None and requests <= self.retries:
                    # Until the first PARAM_VALUE, a silence means the request (or the start of
                    # the answer) was lost, e.g. one CAN fragment: ask again.
                    self.channel.send("param_request_list", self.target_system, self.target_component)
                    last_request = time.monotonic()
                    requests += 1
                msg = values.get(min(quiet, deadline - time.monotonic()))
                if msg is None:
                    if count is None and requests <= self.retries:
                        continue
                    break
                first_value = first_value or time.monotonic()
                param = self._param(msg)
                count = param.count
                if 0 <= param.index < param.count:
                    found[param.index] = param
                if count is not None and len(found) >= count:
                    break
            if count is None:
                raise ParamError(f"{self.who}: no PARAM_VALUE answered {requests} PARAM_REQUEST_LIST "
                                 f"on {self.channel.connection} ({self.timeout:g} s each)")
            if requests > 1:
                # An earlier request may have been slow, not lost: its whole stream can still come.
                stream_s = max(time.monotonic() - first_value, 0.0)
                self._in_flight.stream(last_request + stream_s + self._in_flight.late)
            for index in range(count):
                if index in found:
                    continue
                for _ in range(self.retries + 1):
                    self.channel.send("param_request_read", self.target_system, self.target_component,
                                      b"", index)
                    msg = self._wait(values, lambda m: m.param_index == index)
                    if msg is not None:
                        found[index] = self._param(msg)
                        break
                    self._in_flight.stream(time.monotonic() + self._in_flight.late)
                else:
                    raise ParamError(f"{self.who}: parameter #{index} of {count} never arrived")
        return {param.name: param for param in sorted(found.values(), key=lambda p: p.index)}

    def _wait(self, values, accept, until: float | None = None) -> object | None:
        """The next message `accept` takes, or None at `until` (default: `timeout` from now)."""
        deadline = time.monotonic() + self.timeout if until is None else until
        while True:
            msg = values.get(deadline - time.monotonic())
            if msg is None or accept(msg):
                return msg

    def get(self, name: str) -> Param:
        """The value in force now. An answer that may be a late one to an older request of ours is
        confirmed by asking again: two answers that agree, or one nothing older can precede."""
        raw = self._check_name(name)
        accept = self._names(name)
        with self.channel.waiter(self._from_target) as values:
            previous = None
            for _ in range(self.retries + 1):
                sent = time.monotonic()
                self.channel.send("param_request_read", self.target_system, self.target_component, raw, -1)
                msg = self._wait(values, accept)
                if msg is None:
                    self._in_flight.request(name, sent)
                    continue
                if time.monotonic() > self._in_flight.until(name) or (
                        previous is not None and _same_float32(previous.param_value, msg.param_value)):
                    return self._param(msg)
                previous = msg
            if previous is not None:
                return self._param(previous)
        raise ParamError(f"{self.who}: no parameter '{name}' (no PARAM_VALUE after "
                         f"{self.retries + 1} requests; `tdcr param list` shows the names)")

    def set(self, name: str, value: float | int, param_type: int | None = None) -> Param:
        """Write one parameter and return the value the component reports back (PARAM_VALUE).

        The type is the one the component announced (read first if not known yet), so an integer
        parameter is never written as a float. Confirmed only by a PARAM_VALUE carrying the new
        value. Raises ParamError when the component keeps a different value (it refused or clamped
        it): known from an answer that arrived when no older answer of ours could still be in
        flight, or else from the answer to the last try.
        """
        raw = self._check_name(name)
        if not isinstance(value, int) and not math.isfinite(value):
            raise ParamError(f"{name}: {value} is not a finite number")
        if param_type is None:
            param_type = self._types.get(name)
        if param_type is None:
            param_type = self.get(name).type
        wire = encode_value(value, param_type, self.encoding)
        accept = self._names(name)
        # Earlier tries of this same write need no care: whatever they are answered with, the
        # component kept it after a write of this value, so it is this write's outcome too.
        older_until = self._in_flight.until(name)
        with self.channel.waiter(self._from_target) as values:
            kept = None  # the newest differing answer received after the newest try went out
            for _ in range(self.retries + 1):
                sent = time.monotonic()
                self.channel.send("param_set", self.target_system, self.target_component, raw, wire,
                                  param_type)
                kept = None
                while (msg := self._wait(values, accept, until=sent + self.timeout)) is not None:
                    if _same_float32(msg.param_value, wire):
                        return self._param(msg)
                    kept = msg
                    if time.monotonic() > older_until:
                        self._refused(name, value, msg)
                self._in_flight.request(name, sent)  # a late echo of this value may still come
            if kept is not None:
                self._refused(name, value, kept)
        raise ParamError(f"{self.who}: no PARAM_VALUE confirmed {name} = {value} after "
                         f"{self.retries + 1} tries")

    def _refused(self, name: str, value: float | int, msg) -> None:
        param = self._param(msg)
        raise ParamError(f"{self.who}: {name} = {value} was not taken; the controller "
                         f"keeps {param.value} (out of range or read-only?)")

    def save(self) -> None:
        """Store the parameters in the controller's flash (MAV_CMD_PREFLIGHT_STORAGE, param1 = 1); no reboot."""
        self.commands.send(MAV_CMD_PREFLIGHT_STORAGE, [1], timeout=2.0)
