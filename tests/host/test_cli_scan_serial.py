"""`tdcr scan` and the serial ports: each listed with what answers on it, over real pseudo-terminals; ports that cannot be a controller's are never opened."""

from __future__ import annotations

import subprocess

import pytest
import serial
from serial.tools.list_ports_common import ListPortInfo

from param_fake import ParamTableController
from pty_port import PtyPort
from tdcr import protocol
from tdcr.cli import main


@pytest.fixture
def listed(monkeypatch) -> list:
    """The ports pyserial's list_ports reports: exactly the ones a test puts here."""
    ports: list = []
    monkeypatch.setattr("serial.tools.list_ports.comports", lambda *args, **kwargs: list(ports))
    return ports


@pytest.fixture
def opened(monkeypatch) -> list[str]:
    """Every device opened as a serial port (by the probe and by pymavlink's link alike)."""
    devices: list[str] = []
    real = serial.Serial

    class Recording(real):
        def __init__(self, port=None, *args, **kwargs):
            devices.append(port)
            super().__init__(port, *args, **kwargs)

    monkeypatch.setattr(serial, "Serial", Recording)
    return devices


def _line(out: str, device: str) -> str:
    (line,) = [line for line in out.splitlines() if line.split()[:1] == [device]]
    return line


def test_the_controller_on_a_port_is_found_and_scanned_silent_and_non_usb_ports_listed(capsys, listed, opened):
    with ParamTableController(index=0, seg_index=0) as board, PtyPort(board) as live, PtyPort() as silent:
        listed += [live.list_port_info(),
                   silent.list_port_info(vid=0x10C4, pid=0xEA60, serial_number="0001", description="CP2102"),
                   ListPortInfo("/dev/ttyS-tdcr-test", skip_link_detection=True)]
        code = main(["scan", "--timeout", "1"])
        out = capsys.readouterr().out
    assert code == 0, out
    assert out.splitlines()[0] == "serial ports (probed at 115200 baud):"
    assert _line(out, live.device).split()[1:] == ["STM32", "STLink", "(pty)", "0483:374b", "SN", "PTY1", "tdcr",
                                                   "controller", "(system", "1", "component", "25)"]
    assert _line(out, silent.device).split()[1:] == ["CP2102", "10c4:ea60", "SN", "0001", "nothing", "within", "1", "s"]
    assert _line(out, "/dev/ttyS-tdcr-test").endswith(
        "not probed: not a USB serial port (probe it with --connect /dev/ttyS-tdcr-test,115200)")
    # The controller is then surveyed on its port like any link: a row of the table.
    row = _line(out, f"{live.device},115200").split()
    assert row[1:5] == ["0", "25", "0", "3"] and row[7] == "ok"
    assert "1 controller(s) on 1 connection(s), no problems" in out
    assert "/dev/ttyS-tdcr-test" not in opened
    assert silent.received[:1] == b"\xfd"  # the silent port was pinged (MAVLink 2), nothing answered


def test_a_device_that_is_not_a_controller_is_named_for_what_it_sends(capsys, listed):
    other = protocol.new_link(1, 1)
    quadrotor = protocol.encode(other.heartbeat_encode(2, 3, 0, 0, 4), srcsystem=1, srccomponent=1)  # an autopilot
    with PtyPort(answer=b"\r\nOK\r\n") as modem, PtyPort(answer=quadrotor) as autopilot:
        listed += [modem.list_port_info(), autopilot.list_port_info(serial_number="AP")]
        code = main(["scan", "--timeout", "0.6"])
        captured = capsys.readouterr()
    assert code == 3  # nothing to scan
    assert "bytes at 115200 baud, but no MAVLink 2 heartbeat" in _line(captured.out, modem.device)
    assert _line(captured.out, autopilot.device).endswith(
        "MAVLink, but no tdcr controller (system 1 component 1 type 2)")
    assert "no controller found: no serial port answered" in captured.err


def test_a_port_another_program_has_open_is_not_touched(capsys, listed, opened):
    with PtyPort() as busy:
        with open(busy.device, "rb") as held:
            holder = subprocess.Popen(["sleep", "30"], stdin=held)
        try:
            listed.append(busy.list_port_info())
            code = main(["scan", "--timeout", "0.5"])
        finally:
            holder.kill()
            holder.wait()
        out = capsys.readouterr().out
    assert code == 3
    assert _line(out, busy.device).endswith(f"not probed: in use by pid {holder.pid} (sleep) "
                                            f"(probe it with --connect {busy.device},115200)")
    assert opened == [] and busy.received == b""


def test_with_other_targets_serial_ports_are_probed_only_with_serial(capsys, listed, opened):
    with ParamTableController(index=0, seg_index=0) as board, ParamTableController(index=1, seg_index=1) as usb, \
            PtyPort(usb) as port:
        listed.append(port.list_port_info())
        code = main(["scan", "--timeout", "1", "--connect", board.connection])
        out = capsys.readouterr().out
        assert code == 0 and "serial ports" not in out and opened == []
        code = main(["scan", "--timeout", "1", "--connect", board.connection, "--serial"])
        out = capsys.readouterr().out
    assert code == 0, out
    assert "tdcr controller (system 1 component 26)" in _line(out, port.device)
    assert "2 controller(s) on 2 connection(s), no problems" in out


def test_a_port_given_with_connect_is_not_opened_twice(capsys, listed, opened):
    with ParamTableController(index=0, seg_index=0) as board, PtyPort(board) as port:
        listed.append(port.list_port_info())
        code = main(["scan", "--timeout", "1", "--connect", f"{port.device},115200", "--serial"])
        out = capsys.readouterr().out
    assert code == 0, out
    assert out.splitlines()[0] == "serial ports: none"  # the only port is already a target
    assert opened == [port.device]
