"""The serial ports of this computer (pyserial's list_ports) and what answers on each: a tdcr controller, other MAVLink, bytes, or nothing.

A port is opened only when it can be a controller's: a USB serial port (a board's ST-LINK
virtual port or a USB-UART adapter, which have a USB VID:PID) that no process has open. Legacy
and on-board UARTs (/dev/ttyS*, Bluetooth) are listed but not opened; a port in use (a running
`tdcr jog`, a terminal program) is not opened either, since reading from it would steal that
program's bytes. Probing sends our ground-station heartbeat and a broadcast request for
heartbeats, then listens: the same ping `tdcr scan` uses on every link.
"""

from __future__ import annotations

import os
import pathlib
import threading
import time
from dataclasses import dataclass

from tdcr import protocol
from tdcr.link.identity import MAV_CMD_REQUEST_MESSAGE, MAV_TYPE_GCS, is_controller

DEFAULT_BAUD = 115200  # the firmware's USART (docs/hardware.md)
PING_INTERVAL_S = 0.5
MAV_AUTOPILOT_INVALID = 8
MAV_STATE_ACTIVE = 4
MSG_ID_HEARTBEAT = 0


@dataclass(frozen=True)
class SerialPort:
    """One port as the operating system describes it."""

    device: str
    description: str = ""
    vid: int | None = None
    pid: int | None = None
    serial_number: str | None = None
    manufacturer: str | None = None

    @property
    def usb_id(self) -> str | None:
        """VID:PID in hex, e.g. 0483:374b (an ST-LINK/V2-1), None for a port that is not USB."""
        return None if self.vid is None else f"{self.vid:04x}:{self.pid or 0:04x}"

    @classmethod
    def from_pyserial(cls, info) -> "SerialPort":
        description = info.description if info.description not in (None, "n/a") else ""
        return cls(info.device, description, info.vid, info.pid, info.serial_number, info.manufacturer)


@dataclass(frozen=True)
class Answer:
    """What a port answered to our ping."""

    kind: str  # "controller", "mavlink", "bytes", "nothing", "skipped", "error"
    text: str
    controllers: tuple[tuple[int, int], ...] = ()  # (system, component) of each tdcr controller heard


@dataclass
class PortReport:
    port: SerialPort
    answer: Answer | None
    baud: int = DEFAULT_BAUD

    @property
    def connection(self) -> str:
        """The connection string every tdcr command takes for this port."""
        return f"{self.port.device},{self.baud}"


def list_ports() -> list[SerialPort]:
    """Every serial port the operating system lists, by device name."""
    from serial.tools import list_ports as pyserial_ports

    return sorted((SerialPort.from_pyserial(info) for info in pyserial_ports.comports()), key=lambda p: p.device)


def users_of(device: str) -> list[int]:
    """Pids of the processes that have `device` open (Linux /proc; those we may look at), [] elsewhere."""
    proc = pathlib.Path("/proc")
    if not proc.is_dir():
        return []
    try:
        target = os.path.realpath(device)
    except OSError:
        return []
    found = []
    for entry in proc.iterdir():
        if not entry.name.isdigit():
            continue
        try:
            for fd in (entry / "fd").iterdir():
                if os.readlink(fd) == target:
                    found.append(int(entry.name))
                    break
        except OSError:  # gone, or not ours to look at
            continue
    return sorted(found)


def _program(pid: int) -> str:
    try:
        return pathlib.Path(f"/proc/{pid}/comm").read_text().strip()
    except OSError:
        return "?"


def not_probed(port: SerialPort) -> str | None:
    """Why the port is not opened (None when it is a candidate)."""
    if port.vid is None:
        return "not a USB serial port"
    users = users_of(port.device)
    if users:
        return "in use by " + ", ".join(f"pid {pid} ({_program(pid)})" for pid in users)
    return None


def _ping() -> bytes:
    link = protocol.new_link()
    heartbeat = link.heartbeat_encode(MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID, 0, 0, MAV_STATE_ACTIVE)
    request = link.command_long_encode(0, 0, MAV_CMD_REQUEST_MESSAGE, 0, MSG_ID_HEARTBEAT, 0, 0, 0, 0, 0, 0)
    return protocol.encode(heartbeat) + protocol.encode(request, seq=1)


def probe(device: str, baud: int = DEFAULT_BAUD, timeout: float = 2.0) -> Answer:
    """Open the port, ping, and say what answered within `timeout` seconds."""
    import serial

    try:
        port = serial.Serial(device, baud, timeout=0.05, write_timeout=0.5)
    except (serial.SerialException, OSError, ValueError) as exc:
        return Answer("error", f"cannot open: {exc}")
    reader = protocol.FrameReader()
    received = 0
    controllers: dict[tuple[int, int], None] = {}
    others: dict[tuple[int, int, int], None] = {}
    try:
        ping = _ping()
        deadline = time.monotonic() + timeout
        next_ping = 0.0
        while time.monotonic() < deadline and not controllers:
            if time.monotonic() >= next_ping:
                port.write(ping)
                next_ping = time.monotonic() + PING_INTERVAL_S
            data = port.read(4096)
            received += len(data)
            for msg in reader.feed(data):
                if msg.get_type() != "HEARTBEAT" or msg.type == MAV_TYPE_GCS:
                    continue
                key = (msg.get_srcSystem(), msg.get_srcComponent())
                if is_controller(key[1]):
                    controllers[key] = None
                else:
                    others[(*key, msg.type)] = None
    except (serial.SerialException, OSError) as exc:  # unplugged while we listened, a write timed out
        return Answer("error", f"failed while probing: {exc}")
    finally:
        port.close()
    if controllers:
        heard = ", ".join(f"system {s} component {c}" for s, c in controllers)
        return Answer("controller", f"tdcr controller ({heard})", tuple(controllers))
    if others:
        heard = ", ".join(f"system {s} component {c} type {t}" for s, c, t in others)
        return Answer("mavlink", f"MAVLink, but no tdcr controller ({heard})")
    if received:
        return Answer("bytes", f"{received} bytes at {baud} baud, but no MAVLink 2 heartbeat (another device, "
                               f"or another baud rate)")
    return Answer("nothing", f"nothing within {timeout:g} s")


def survey(ports: list[SerialPort] | None = None, baud: int = DEFAULT_BAUD, timeout: float = 2.0) -> list[PortReport]:
    """Every port listed, each candidate probed (all at once, so this takes one timeout)."""
    ports = list_ports() if ports is None else ports
    reports = []
    for port in ports:
        reason = not_probed(port)
        reports.append(PortReport(port, Answer("skipped", f"not probed: {reason}") if reason else None, baud))

    def run(report: PortReport) -> None:
        report.answer = probe(report.port.device, baud, timeout)

    threads = [threading.Thread(target=run, args=(r,), daemon=True) for r in reports if r.answer is None]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    return reports
