"""A simulated CAN bus on 127.0.0.1 speaking socketcand's protocol, so python-can's `socketcand`
interface (and the sim firmware's bus client) can join it from any process.

Every frame a client sends is delivered to every other client on the same channel, one frame at
a time in arbitration order: whenever the bus is free, the lowest id among the frames at the
head of each client's transmit queue wins (a client is one CAN node: its own frames leave in
the order it sent them). The bus is paced at the bit rate with worst-case stuffing, so frames
offered while it is busy really compete. For tests: per-receiver drop and bit-flip corruption
with a seed, and pause()/resume() to line up frames for arbitration.

    python -m tdcr.can.busim --port 29536 [--drop-rate 0.01] [--corrupt-rate 0] [--seed 1]
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import random
import selectors
import signal
import socket
import threading
import time

from tdcr.can.framing import classic_frame_bits

DEFAULT_PORT = 29536
DEFAULT_BITRATE = 1_000_000
JOIN_DELAY = 0.05  # s after `< rawmode >` before frames flow (python-can reads the `< ok >` alone)
MAX_OUTPUT = 1 << 20  # bytes queued to one client before it is dropped as too slow


@dataclasses.dataclass
class BusStats:
    frames: int = 0      # frames that won arbitration and went on the bus
    delivered: int = 0   # copies handed to receivers
    dropped: int = 0     # copies not delivered (injected loss)
    corrupted: int = 0   # copies delivered with one data bit flipped


@dataclasses.dataclass
class _Frame:
    can_id: int
    extended: bool
    data: bytes

    def arbitration_key(self):
        """Lower wins: base 11 bits first, then a standard frame beats an extended one."""
        if self.extended:
            return (self.can_id >> 18, 1, self.can_id & 0x3FFFF)
        return (self.can_id, 0, 0)


class _Client:
    def __init__(self, sock: socket.socket, number: int):
        self.sock = sock
        self.number = number  # join order: breaks ties between identical ids
        self.inbuf = ""
        self.outbuf = bytearray()
        self.channel: str | None = None
        self.raw_since: float | None = None  # monotonic time of `< rawmode >`
        self.tx: collections.deque[_Frame] = collections.deque()
        self.want_write = False  # registered for EVENT_WRITE (output waiting for the socket)

    def on_bus(self, now: float) -> bool:
        return self.raw_since is not None and now - self.raw_since >= JOIN_DELAY


class BusSimulator:
    """The bus server; start() runs it in a daemon thread, stop() ends it."""

    def __init__(self, host: str = "127.0.0.1", port: int = 0, drop_rate: float = 0.0,
                 corrupt_rate: float = 0.0, seed: int | None = None, bitrate: int = DEFAULT_BITRATE):
        self.host = host
        self.drop_rate = drop_rate
        self.corrupt_rate = corrupt_rate
        self.bitrate = bitrate
        self.stats = BusStats()
        self._rng = random.Random(seed)
        self._listener = socket.create_server((host, port))
        self._listener.setblocking(False)
        self.port = self._listener.getsockname()[1]
        self._selector = selectors.DefaultSelector()
        self._selector.register(self._listener, selectors.EVENT_READ)
        self._clients: dict[socket.socket, _Client] = {}
        self._joined = 0
        self._bus_free_at = 0.0
        self._paused = threading.Event()
        self._stop = threading.Event()
        self._lock = threading.Lock()  # guards stats and client counts read by other threads
        self._thread: threading.Thread | None = None

    # -- control ----------------------------------------------------------------------------
    def start(self) -> "BusSimulator":
        self._thread = threading.Thread(target=self.serve_forever, name="busim", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread:
            self._thread.join(timeout=2.0)
        for client in list(self._clients.values()):
            client.sock.close()
        self._listener.close()

    def request_stop(self) -> None:
        """Make serve_forever() return (safe from a signal handler)."""
        self._stop.set()

    def __enter__(self) -> "BusSimulator":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def pause(self) -> None:
        """Hold every frame in its sender's queue (the bus is busy), to line frames up."""
        self._paused.set()

    def resume(self) -> None:
        self._paused.clear()

    def pending(self) -> int:
        """Frames waiting in transmit queues."""
        with self._lock:
            return sum(len(c.tx) for c in self._clients.values())

    def clients_on_bus(self) -> int:
        now = time.monotonic()
        with self._lock:
            return sum(1 for c in self._clients.values() if c.on_bus(now))

    def wait_clients(self, count: int, timeout: float = 5.0) -> bool:
        """Wait until count clients have joined the bus (rawmode and the join delay passed)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.clients_on_bus() >= count:
                return True
            time.sleep(0.01)
        return False

    # -- the loop ---------------------------------------------------------------------------
    def serve_forever(self) -> None:
        while not self._stop.is_set():
            for key, events in self._selector.select(timeout=self._wait_time()):
                if key.fileobj is self._listener:
                    self._accept()
                    continue
                client = self._clients.get(key.fileobj)
                if client is None:
                    continue
                if events & selectors.EVENT_READ:
                    self._read(client)
                if events & selectors.EVENT_WRITE and client.sock in self._clients:
                    self._flush(client)
            self._arbitrate()

    def _wait_time(self) -> float:
        if self._paused.is_set() or not any(c.tx for c in self._clients.values()):
            return 0.02
        return max(0.0, min(0.02, self._bus_free_at - time.monotonic()))

    def _accept(self) -> None:
        try:
            sock, _ = self._listener.accept()
        except BlockingIOError:
            return
        sock.setblocking(False)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        with self._lock:
            self._joined += 1
            client = self._clients[sock] = _Client(sock, self._joined)
        self._selector.register(sock, selectors.EVENT_READ)
        self._send(client, "< hi >")

    def _drop_client(self, client: _Client) -> None:
        """A node unplugged: its queued frames vanish with it."""
        with self._lock:
            self._clients.pop(client.sock, None)
        try:
            self._selector.unregister(client.sock)
        except (KeyError, ValueError):
            pass
        client.sock.close()

    def _read(self, client: _Client) -> None:
        try:
            chunk = client.sock.recv(65536)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            chunk = b""
        if not chunk:
            self._drop_client(client)
            return
        client.inbuf += chunk.decode("ascii", errors="replace")
        while True:
            start = client.inbuf.find("<")
            end = client.inbuf.find(">", start + 1)
            if start < 0 or end < 0:
                if start < 0:
                    client.inbuf = ""
                break
            command = client.inbuf[start + 1:end].split()
            client.inbuf = client.inbuf[end + 1:]
            self._command(client, command)

    def _command(self, client: _Client, words: list[str]) -> None:
        if not words:
            return
        verb = words[0]
        if verb == "open" and len(words) == 2 and client.channel is None:
            client.channel = words[1]
            self._send(client, "< ok >")
        elif verb == "rawmode" and client.channel is not None:
            client.raw_since = time.monotonic()
            self._send(client, "< ok >")
        elif verb == "echo":
            self._send(client, "< echo >")
        elif verb == "send" and client.raw_since is not None:
            frame = self._parse_send(words)
            if frame is None:
                self._send(client, "< error malformed send >")
            else:
                with self._lock:
                    client.tx.append(frame)
        else:
            self._send(client, f"< error unsupported command {verb} >")

    @staticmethod
    def _parse_send(words: list[str]) -> _Frame | None:
        """`send <id hex> <dlc> <byte hex>...`: 3 id digits mean an 11-bit id (as socketcand)."""
        try:
            can_id, dlc = int(words[1], 16), int(words[2], 16)
            data = bytes(int(b, 16) for b in words[3:])
        except (IndexError, ValueError):
            return None
        extended = len(words[1]) != 3
        if len(data) != dlc or dlc > 8 or can_id > (0x1FFFFFFF if extended else 0x7FF):
            return None
        return _Frame(can_id, extended, data)

    def _arbitrate(self) -> None:
        """Put frames on the bus while it is free: lowest head id first, each at its bit time."""
        if self._paused.is_set():
            return
        now = time.monotonic()
        while True:
            contenders = [c for c in self._clients.values() if c.tx]
            if not contenders:
                return
            if self.bitrate and self._bus_free_at > now:
                return
            winner = min(contenders, key=lambda c: (c.tx[0].arbitration_key(), c.number))
            with self._lock:
                frame = winner.tx.popleft()
            self._transmit(winner, frame, now)
            if self.bitrate:
                # Credit at most 1 ms of idle bus, so select() latency does not slow the bus
                # below its bit rate, yet a backlog still drains at the bit rate.
                start = max(self._bus_free_at, now - 0.001)
                self._bus_free_at = start + classic_frame_bits(len(frame.data), frame.extended) / self.bitrate

    def _transmit(self, sender: _Client, frame: _Frame, now: float) -> None:
        stamp = time.time()
        with self._lock:
            self.stats.frames += 1
        for client in list(self._clients.values()):
            if client is sender or client.channel != sender.channel or not client.on_bus(now):
                continue
            data = frame.data
            if self.drop_rate and self._rng.random() < self.drop_rate:
                with self._lock:
                    self.stats.dropped += 1
                continue
            if data and self.corrupt_rate and self._rng.random() < self.corrupt_rate:
                bit = self._rng.randrange(8 * len(data))
                data = bytearray(data)
                data[bit // 8] ^= 1 << (bit % 8)
                with self._lock:
                    self.stats.corrupted += 1
            id_text = f"{frame.can_id:08X}" if frame.extended else f"{frame.can_id:03X}"
            self._send(client, f"< frame {id_text} {stamp:.6f} {bytes(data).hex().upper()} >")
            with self._lock:
                self.stats.delivered += 1

    def _send(self, client: _Client, text: str) -> None:
        client.outbuf += text.encode("ascii")
        if len(client.outbuf) > MAX_OUTPUT:
            self._drop_client(client)
            return
        self._flush(client)

    def _flush(self, client: _Client) -> None:
        try:
            sent = client.sock.send(client.outbuf)
        except (BlockingIOError, InterruptedError):
            sent = 0
        except OSError:
            self._drop_client(client)
            return
        del client.outbuf[:sent]
        # Re-register only when that changes: an epoll_ctl per delivered frame was a third of
        # the simulator's time with a few nodes on a busy bus.
        if bool(client.outbuf) != client.want_write:
            client.want_write = bool(client.outbuf)
            events = selectors.EVENT_READ | (selectors.EVENT_WRITE if client.want_write else 0)
            try:
                self._selector.modify(client.sock, events)
            except (KeyError, ValueError):
                pass


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tdcr.can.busim", description=__doc__.splitlines()[0])
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--port", type=int, default=DEFAULT_PORT, help="TCP port (0: pick a free one)")
    parser.add_argument("--drop-rate", type=float, default=0.0, help="chance a receiver misses a frame")
    parser.add_argument("--corrupt-rate", type=float, default=0.0, help="chance a receiver gets one bit flipped")
    parser.add_argument("--seed", type=int, default=None)
    parser.add_argument("--bitrate", type=int, default=DEFAULT_BITRATE, help="bus pacing, 0 = as fast as possible")
    args = parser.parse_args(argv)
    sim = BusSimulator(args.host, args.port, args.drop_rate, args.corrupt_rate, args.seed, args.bitrate)
    signal.signal(signal.SIGTERM, lambda *_: sim.request_stop())
    print(f"busim: socketcand bus on {args.host}:{sim.port} (any channel name), "
          f"{args.bitrate} bit/s, drop {args.drop_rate}, corrupt {args.corrupt_rate}", flush=True)
    try:
        sim.serve_forever()
    except KeyboardInterrupt:
        pass
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
