"""MAVLink over CAN as a pymavlink connection: `can:` connection strings on any python-can interface.

mavcan is a mavutil.mavfile like mavserial or mavtcp: write() gets whole MAVLink 2 frames from
pymavlink and fragments them onto the bus (docs/can.md), recv() hands back the byte stream of
the frames reassembled from one peer node, so pymavlink and everything above it work unchanged.
Connection strings (docs/can.md, "Connection strings"):

    can:socketcand:127.0.0.1:29536:vcan0:node=3      the bus simulator, or a real socketcand
    can:socketcan:can0:node=3                        Linux SocketCAN
    can:slcan:/dev/ttyACM0:node=3:bitrate=1000000    serial-line CAN adapters (CANable, ...)
    can:gs_usb:0:node=3                              candleLight / gs_usb adapters
"""

from __future__ import annotations

import collections
import dataclasses
import logging
import queue
import threading
import time

from pymavlink import mavutil

from tdcr.can import framing
from tdcr.can.framing import CanFrame, CanId, Reassembler

# python-can's socketcand client warns "Got incomplete message" whenever a TCP read ends inside a
# frame line, which is ordinary stream behaviour; on stderr it would bury the messages that matter.
logging.getLogger("can.interfaces.socketcand.socketcand").setLevel(logging.ERROR)

PREFIX = "can:"
INTERFACES = ("socketcand", "socketcan", "slcan", "gs_usb")
DEFAULT_BITRATE = 1_000_000
_EXPIRE_EVERY = 0.05  # s between sweeps for stalled partial frames
_DRAIN_LIMIT = 512    # CAN frames taken per receive call, so a flood cannot starve the caller
# python-can's socketcand client reads the handshake's `< ok >` with one recv() and fails on
# anything glued to it, so a server must not forward frames at once (the bus simulator waits
# busim.JOIN_DELAY). A reply to a frame sent in that time is not delivered: a freshly opened bus
# waits it out before anything is sent (seen: every new connection's first request went
# unanswered).
_SOCKETCAND_JOIN_S = 0.06


class CanConnectionError(ValueError):
    """A `can:` connection string that cannot be understood."""


@dataclasses.dataclass
class CanConnectionSpec:
    interface: str
    bus_kwargs: dict            # passed to can.Bus
    node: int | None            # peer node id; None: every node (send to broadcast)
    local: int = framing.NODE_HOST
    fd: bool = False
    timeout: float = framing.RX_TIMEOUT_DEFAULT


def _option_value(text: str):
    try:
        return int(text, 0)
    except ValueError:
        return text


def parse_connection(connection: str) -> CanConnectionSpec:
    """Split a `can:` connection string into python-can arguments and our node ids."""
    if not connection.startswith(PREFIX):
        raise CanConnectionError(f"{connection}: a CAN connection starts with '{PREFIX}'")
    fields = connection[len(PREFIX):].split(":")
    interface = fields[0]
    positional = [f for f in fields[1:] if "=" not in f]
    options = dict(f.split("=", 1) for f in fields[1:] if "=" in f)
    if interface not in INTERFACES:
        raise CanConnectionError(f"{connection}: interface '{interface}' is not one of {', '.join(INTERFACES)}")
    if interface == "socketcand":
        if len(positional) != 3 or not positional[1].isdigit():
            raise CanConnectionError(f"{connection}: write can:socketcand:HOST:PORT:CHANNEL[:node=N]")
        # tcp_tune: TCP_NODELAY + QUICKACK. Without it Nagle holds each fragment after the first
        # until the previous one is acknowledged, and delayed ACKs make that up to 200 ms: a
        # setpoint's 7 fragments would arrive late (seen on the bus simulator).
        bus_kwargs = {"interface": interface, "host": positional[0], "port": int(positional[1]),
                      "channel": positional[2], "tcp_tune": True}
    else:
        if len(positional) != 1:
            raise CanConnectionError(f"{connection}: write can:{interface}:CHANNEL[:node=N]")
        bus_kwargs = {"interface": interface, "channel": _option_value(positional[0])}

    node_text = options.pop("node", None)
    if node_text is None:
        raise CanConnectionError(f"{connection}: say which controller with node=N (1..125) or node=all")
    node = None if node_text == "all" else _option_value(node_text)
    local = _option_value(options.pop("local", str(framing.NODE_HOST)))
    for name, value in (("node", node), ("local", local)):
        if value is not None and (not isinstance(value, int) or not 0 <= value <= framing.NODE_LAST):
            raise CanConnectionError(f"{connection}: {name}={value} is not a node id 0..125")
    fd = options.pop("fd", "0") in ("1", "true", "yes")
    timeout = float(options.pop("timeout", framing.RX_TIMEOUT_DEFAULT))
    bitrate = _option_value(options.pop("bitrate", str(DEFAULT_BITRATE)))
    if interface in ("slcan", "gs_usb"):  # these adapters are configured by python-can
        bus_kwargs["bitrate"] = bitrate
    if fd:
        bus_kwargs["fd"] = True
    bus_kwargs.update({key: _option_value(value) for key, value in options.items()})
    return CanConnectionSpec(interface, bus_kwargs, node, local, fd, timeout)


class _SharedBus:
    """One python-can bus per interface, channel and local node id in this process, shared by the
    connections to every controller on it.

    A host talks to several controllers on one bus: opened once per controller, a USB adapter
    (slcan, gs_usb) cannot be opened a second time, and on socketcand every connection receives
    and parses every frame of the bus (three controllers cost three times the host's CPU, and a
    loaded host fell half a second behind). Here one reader thread receives each frame once and
    hands it to the connections of its source node (and to those listening to the whole bus).
    """

    _open: dict[tuple, "_SharedBus"] = {}
    _registry_lock = threading.Lock()

    def __init__(self, key: tuple, bus):
        self.key = key
        self.bus = bus
        self._send_lock = threading.Lock()
        self._subscribers: list[tuple[int | None, queue.SimpleQueue]] = []
        self._subscribers_lock = threading.Lock()
        self.error: Exception | None = None  # why the reader stopped, if it did
        self._closed = threading.Event()
        self._reader = threading.Thread(target=self._read, name=f"can {key[0]}", daemon=True)
        self._reader.start()

    @classmethod
    def acquire(cls, spec: CanConnectionSpec, make_bus) -> tuple["_SharedBus", queue.SimpleQueue]:
        """The shared bus of spec (opened with make_bus() if needed) and a queue of its frames from
        spec.node (every frame for node=all)."""
        key = (tuple(sorted(spec.bus_kwargs.items(), key=lambda kv: kv[0])), spec.local)
        with cls._registry_lock:
            shared = cls._open.get(key)
            if shared is None or shared._closed.is_set():
                shared = cls._open[key] = cls(key, make_bus())
                if spec.interface == "socketcand":
                    time.sleep(_SOCKETCAND_JOIN_S)
            frames: queue.SimpleQueue = queue.SimpleQueue()
            with shared._subscribers_lock:
                shared._subscribers = shared._subscribers + [(spec.node, frames)]
        return shared, frames

    def release(self, frames: queue.SimpleQueue) -> None:
        with self._registry_lock:
            with self._subscribers_lock:
                self._subscribers = [s for s in self._subscribers if s[1] is not frames]
                last = not self._subscribers
            if last:
                self._closed.set()
                if self._open.get(self.key) is self:
                    del self._open[self.key]
        if last:
            self._reader.join(timeout=1.0)
            self.bus.shutdown()

    def send(self, msg) -> None:
        with self._send_lock:
            self.bus.send(msg)

    def _read(self) -> None:
        while not self._closed.is_set():
            try:
                msg = self.bus.recv(timeout=0.05)
            except Exception as exc:  # python-can's CanError, an adapter unplugged
                self.error = exc
                for _, frames in self._subscribers:
                    frames.put(exc)
                return
            if msg is None:
                continue
            source = msg.arbitration_id >> framing.SOURCE_SHIFT & framing.NODE_MASK
            service = msg.arbitration_id >> framing.SERVICE_SHIFT & 1
            for node, frames in self._subscribers:  # a snapshot: subscribing replaces the list
                if node is None or node == source or service:
                    frames.put(msg)


class _OwnBus:
    """A bus handed in by the caller (tests, tools): used by this connection alone, as given."""

    def __init__(self, bus):
        self.bus = bus

    def send(self, msg) -> None:
        self.bus.send(msg)

    def recv(self, timeout: float):
        return self.bus.recv(timeout=timeout)

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        if self._shared is not None:
            self._shared.release(self._frames)
        else:
            self._own.close()


class mavcan(mavutil.mavfile):
    """A MAVLink connection to one controller (or all, node=all) over a python-can bus."""

    def __init__(self, connection: str, source_system: int = 255, source_component: int = 0,
                 use_native: bool = False, bus=None):
        import can

        self.spec = parse_connection(connection)
        self._can = can
        peer = self.spec.node
        if bus is None:
            self._shared, self._frames = _SharedBus.acquire(self.spec, lambda: can.Bus(**self.spec.bus_kwargs))
            self.bus = self._shared.bus
        else:
            self._shared, self._frames = None, None
            self._own = _OwnBus(bus)
            self.bus = bus
        self._closed = False
        self.destination = framing.NODE_BROADCAST if peer is None else peer
        self.max_data = framing.FD_MAX_DATA if self.spec.fd else framing.CLASSIC_MAX_DATA
        self.reassembler = Reassembler(node_id=self.spec.local, timeout=self.spec.timeout,
                                       sources=None if peer is None else {peer})
        self.service_frames: collections.deque[CanFrame] = collections.deque(maxlen=256)
        self.can_frames_sent = 0
        self._rx = bytearray()
        self._tx_pending = bytearray()
        self._tx_lock = threading.Lock()
        self._last_expire = time.monotonic()
        mavutil.mavfile.__init__(self, None, connection, source_system=source_system,
                                 source_component=source_component, use_native=use_native)

    # -- statistics ----------------------------------------------------------------------------
    @property
    def can_stats(self) -> framing.ReassemblyStats:
        return self.reassembler.stats

    @property
    def loss_rate(self) -> float:
        """Fraction of MAVLink frames from the peer lost on the bus, as reassembly saw it."""
        return self.reassembler.stats.loss_rate

    # -- pymavlink's file interface --------------------------------------------------------------
    def write(self, buf) -> int:
        """Send MAVLink bytes; whole frames go out at once, a partial one waits for its rest."""
        with self._tx_lock:
            self._tx_pending += buf
            for frame in self._take_frames():
                for part in framing.fragment(frame, self.spec.local, self.destination, self.max_data):
                    self.send_can(part)
        return len(buf)

    def _take_frames(self):
        pending = self._tx_pending
        while pending:
            start = pending.find(0xFD)
            if start < 0:
                pending.clear()
                return
            del pending[:start]
            if len(pending) < 3:
                return
            length = framing.mavlink_frame_length(pending)
            if length == 0:  # not a MAVLink 2 header (a MAVLink 1 frame): cannot be carried
                del pending[:1]
                continue
            if len(pending) < length:
                return
            frame = bytes(pending[:length])
            del pending[:length]
            yield frame

    def send_can(self, frame: CanFrame) -> None:
        """Put one CAN frame on the bus (MAVLink fragments and node-identity service frames)."""
        msg = self._can.Message(arbitration_id=frame.can_id, data=frame.data, is_extended_id=True,
                                is_fd=self.spec.fd)
        try:
            (self._shared or self._own).send(msg)
        except self._can.CanError as exc:
            raise OSError(f"{self.address}: CAN send failed: {exc}") from None
        self.can_frames_sent += 1

    def recv(self, n=None) -> bytes:
        self._pump(0.0)
        if n is None:
            n = len(self._rx)
        out = bytes(self._rx[:n])
        del self._rx[:n]
        return out

    def select(self, timeout) -> bool:
        """Wait up to timeout seconds for a whole MAVLink frame (mavutil calls this when idle)."""
        deadline = time.monotonic() + timeout
        while not self._rx:
            left = deadline - time.monotonic()
            if left <= 0:
                break
            self._pump(left)
        return bool(self._rx)

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        if self._shared is not None:
            self._shared.release(self._frames)
        else:
            self._own.close()

    # -- receiving ----------------------------------------------------------------------------
    def _pump(self, timeout: float) -> None:
        """Feed received CAN frames to reassembly: wait up to timeout for the first, then drain."""
        msg = self._recv_can(timeout)
        taken = 0
        while msg is not None and taken < _DRAIN_LIMIT:
            self._take(msg)
            taken += 1
            msg = self._recv_can(0.0)
        now = time.monotonic()
        if now - self._last_expire > _EXPIRE_EVERY:
            self.reassembler.expire(now)
            self._last_expire = now

    def _recv_can(self, timeout: float):
        try:
            if self._shared is None:
                return self._own.recv(timeout)
            msg = self._frames.get(timeout=timeout) if timeout > 0 else self._frames.get_nowait()
        except queue.Empty:
            return None
        except self._can.CanError as exc:
            raise OSError(f"{self.address}: CAN receive failed: {exc}") from None
        if isinstance(msg, Exception):  # the shared reader stopped: tell every caller from now on
            self._frames.put(msg)
            raise OSError(f"{self.address}: CAN receive failed: {msg}")
        return msg

    def _take(self, msg) -> None:
        if msg.is_error_frame or msg.is_remote_frame or not msg.is_extended_id:
            return
        frame = CanFrame(msg.arbitration_id, bytes(msg.data))
        fields = CanId.unpack(frame.can_id)
        if fields is not None and fields.service:
            self.service_frames.append(frame)
            return
        done = self.reassembler.feed(frame)
        if done is not None:
            self._rx += done[1]


def open_connection(connection: str, source_system: int = 255, source_component: int = 0,
                    dialect: str | None = None, **kwargs) -> mavcan:
    """What mavutil.mavlink_connection() is for the other transports (it knows no `can:`)."""
    if dialect is not None:
        mavutil.set_dialect(dialect)
    return mavcan(connection, source_system=source_system, source_component=source_component, **kwargs)
