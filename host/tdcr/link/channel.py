"""One MAVLink connection (serial, UDP, TCP or CAN): a receive thread that fans messages out to listeners."""

from __future__ import annotations

import contextlib
import io
import queue
import socket
import threading
import time
from typing import Any, Callable

from tdcr import protocol
from tdcr.errors import LinkError

Listener = Callable[[Any], None]

# Connection-string prefixes pymavlink opens as sockets. Anything else is taken for a serial
# port, written PORT or PORT,BAUD (a ':' would make pymavlink read it as a UDP address).
_SOCKET_PREFIXES = ("tcp:", "tcpin:", "udp:", "udpin:", "udpout:", "udpbcast:")
DEFAULT_BAUD = 115200
_CAN_PREFIX = "can:"  # MAVLink over CAN (docs/can.md): tdcr.can.link, which mavutil does not know


CONNECTION_FORMS = ("tcp:HOST:PORT, udpout:HOST:PORT, udpin:HOST:PORT, can:... (docs/can.md) "
                    "or a serial port PORT[,BAUD] such as /dev/ttyACM0,115200")


def _check_socket(connection: str) -> None:
    """tcp:/udp*: forms need HOST:PORT after the prefix; mavutil would fail on int('...') instead."""
    _, _, address = connection.partition(":")
    host, _, port = address.rpartition(":")
    if not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise LinkError(f"{connection}: expected {connection.split(':')[0]}:HOST:PORT with a port "
                        f"number 1-65535")


def hear_only_the_destination(conn) -> None:
    """Make a pymavlink udpout: connection receive only datagrams from the address it sends to.

    pymavlink reads whatever arrives at its socket's port. A controller (a sim, a UDP bridge)
    streams to every host that spoke to it recently, including one whose socket has closed; when
    the kernel hands that port to a new socket aimed at another controller, the new socket hears
    both, and two controllers seem to answer on one connection. A connected UDP socket gets only
    its peer's datagrams (and ECONNREFUSED while nothing listens there, which pymavlink's recv
    reads as no data)."""
    host, port = conn.destination_addr
    address = (socket.gethostbyname(host), port)
    conn.destination_addr = address
    conn.resolved_destination_addr = address[0]  # pymavlink's own cache: no lookup per packet
    conn.port.connect(address)


def _split_serial(connection: str) -> tuple[str, int]:
    kind, colon, _ = connection.partition(":")
    if colon and not connection.startswith(("/", ".")) and not kind.upper().startswith("COM"):
        # Not a path: mavutil would read "name:thing" as a UDP address and fail on int('thing').
        raise LinkError(f"{connection}: unknown connection kind '{kind}:'; use {CONNECTION_FORMS}")
    port, _, baud = connection.partition(",")
    if not baud:
        return port, DEFAULT_BAUD
    try:
        return port, int(baud)
    except ValueError:
        raise LinkError(f"{connection}: baud rate '{baud}' is not an integer (write PORT,BAUD)") from None


def _open_can(connection: str, source_system: int, source_component: int):
    from tdcr.can.link import CanConnectionError, open_connection  # python-can only when used

    try:
        return open_connection(connection, source_system=source_system,
                               source_component=source_component, dialect="tdcr")
    except CanConnectionError as exc:
        raise LinkError(str(exc)) from None


class Waiter:
    """Collects the messages a predicate accepts from the moment it is created (so no reply is missed
    between sending a request and starting to wait for it)."""

    def __init__(self, channel: "Channel", predicate: Callable[[Any], bool]):
        self._channel = channel
        self._predicate = predicate
        self._queue: queue.Queue = queue.Queue()
        channel.add_listener(self._offer)

    def _offer(self, msg: Any) -> None:
        if self._predicate(msg):
            self._queue.put(msg)

    def get(self, timeout: float) -> Any | None:
        """The next accepted message, or None after timeout seconds."""
        try:
            return self._queue.get(timeout=max(timeout, 0.0))
        except queue.Empty:
            return None

    def close(self) -> None:
        self._channel.remove_listener(self._offer)

    def __enter__(self) -> "Waiter":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


class Channel:
    """A mavutil connection speaking the tdcr dialect as the ground station.

    Sending is serialized by a lock (pymavlink's encoder and sequence counter are not thread
    safe); received messages go to every listener from the receive thread, so listeners must be
    quick and must not block.
    """

    def __init__(self, connection: str, source_system: int | None = None,
                 source_component: int | None = None, signing_key: bytes | None = None):
        """source_system/source_component default to this process's own host identity
        (tdcr.link.host_identity: one component id per process, so controllers tell two `tdcr`
        processes apart). With signing_key (tdcr.link.signing) every frame is signed and only
        correctly signed frames are received."""
        from pymavlink import mavutil

        if source_system is None or source_component is None:
            from tdcr.link.host_identity import host_identity
            system, component = host_identity()
            source_system = system if source_system is None else source_system
            source_component = component if source_component is None else source_component
        self.connection = connection
        self.source_system = source_system
        self.source_component = source_component
        protocol.use_with_mavutil()
        try:
            if connection.startswith(_CAN_PREFIX):
                self._conn = _open_can(connection, source_system, source_component)
            elif connection.startswith(_SOCKET_PREFIXES):
                _check_socket(connection)
                # pymavlink prints "Connection refused sleeping" on stdout while it retries a
                # tcp: connection; the LinkError below says it once, with the connection.
                with contextlib.redirect_stdout(io.StringIO()):
                    self._conn = mavutil.mavlink_connection(
                        connection, source_system=source_system, source_component=source_component,
                        dialect="tdcr", autoreconnect=False)
                if connection.startswith("udpout:"):
                    hear_only_the_destination(self._conn)
            else:
                port, baud = _split_serial(connection)
                self._conn = mavutil.mavlink_connection(
                    port, baud=baud, source_system=source_system,
                    source_component=source_component, dialect="tdcr")
        except LinkError:
            raise
        except ConnectionRefusedError:
            raise LinkError(f"cannot open {connection}: connection refused (nothing listens there; "
                            f"is the controller or its bridge running?)") from None
        except Exception as exc:  # pymavlink raises OSError, SerialException, socket errors...
            raise LinkError(f"cannot open {connection}: {exc}") from None
        # Frames are MAVLink 2 from the first byte; stop mavutil from re-selecting a dialect.
        self._conn.WIRE_PROTOCOL_VERSION = "2.0"
        self._conn.first_byte = False
        self.mav = self._conn.mav
        self.signed = signing_key is not None
        self._unsigned_counter = None
        if signing_key is not None:
            from tdcr.link import signing
            self._unsigned_counter = signing.sign_connection(self.mav, signing_key)
        self.dialect = protocol.load_dialect()
        self._send_lock = threading.Lock()
        self._listeners: list[Listener] = []
        self._listeners_lock = threading.Lock()
        self._closed = threading.Event()
        self.received = 0  # valid messages so far
        self.last_receive = 0.0  # time.monotonic() of the newest valid message
        self.error: str | None = None  # why the receive thread stopped, if it did
        self._thread = threading.Thread(target=self._receive_loop, name=f"mavlink {connection}",
                                        daemon=True)
        self._thread.start()

    # -- sending -------------------------------------------------------------------------------
    def send(self, message_name: str, *args: Any, **kwargs: Any) -> None:
        """Send one message by its pymavlink name, e.g. send("command_long", ...)."""
        if self._closed.is_set():
            raise LinkError(f"{self.connection}: link is closed")
        encode = getattr(self.mav, f"{message_name}_send")
        try:
            with self._send_lock:
                encode(*args, **kwargs)
        except OSError as exc:
            raise LinkError(f"{self.connection}: cannot send {message_name}: {exc}") from None

    # -- receiving -----------------------------------------------------------------------------
    def add_listener(self, listener: Listener) -> None:
        with self._listeners_lock:
            self._listeners = self._listeners + [listener]

    def remove_listener(self, listener: Listener) -> None:
        with self._listeners_lock:
            self._listeners = [item for item in self._listeners if item is not listener]

    def waiter(self, predicate: Callable[[Any], bool]) -> Waiter:
        return Waiter(self, predicate)

    def _receive_loop(self) -> None:
        while not self._closed.is_set():
            try:
                msg = self._conn.recv_match(blocking=True, timeout=0.05)
            except Exception as exc:  # a serial port unplugged, a TCP peer gone
                if self._closed.is_set():
                    return
                self.error = str(exc) or type(exc).__name__
                time.sleep(0.05)
                continue
            if msg is None or msg.get_type() == "BAD_DATA":
                continue
            self.received += 1
            self.last_receive = time.monotonic()
            for listener in self._listeners:  # a snapshot: add/remove replace the list
                try:
                    listener(msg)
                except Exception as exc:  # a broken listener must not stop the link for all
                    self.error = f"listener {listener!r} failed on {msg.get_type()}: {exc!r}"

    def close(self) -> None:
        if self._closed.is_set():
            return
        self._closed.set()
        self._thread.join(timeout=1.0)
        if self.signed:
            from tdcr.link import signing
            with self._send_lock:
                signing.finish_connection(self.mav)
        try:
            self._conn.close()
        except Exception:
            pass  # closing a dead port must not hide the error that made us close it

    @property
    def unsigned_refused(self) -> int:
        """Unsigned frames refused so far on a signed channel (a controller without the key)."""
        return 0 if self._unsigned_counter is None else self._unsigned_counter.count

    @property
    def closed(self) -> bool:
        return self._closed.is_set()

    @property
    def loss_rate(self) -> float | None:
        """Fraction of frames from the controller lost in transport, where the transport knows it
        (CAN reassembly); None for serial/UDP/TCP."""
        return getattr(self._conn, "loss_rate", None)
