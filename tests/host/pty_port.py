"""A pseudo-terminal serial port for host tests, with a fake controller (its UDP socket) or nothing at its far end.

The host opens the pty's slave side by its path as it opens /dev/ttyACM0; a relay thread
carries the bytes between the master side and the fake controller's UDP port, so the
controller answers over a real serial line discipline. Like a UART nobody reads, the relay
drops what the host side does not take (the fake streams telemetry at 50 Hz).
"""

from __future__ import annotations

import errno
import os
import select
import socket
import threading
import tty

from serial.tools.list_ports_common import ListPortInfo


class PtyPort:
    def __init__(self, controller=None, answer: bytes | None = None):
        """controller: a started FakeController to relay to; answer: bytes to send back for every
        chunk received instead (a device that is not a controller); neither: a silent port."""
        self.master, slave = os.openpty()
        self.device = os.ttyname(slave)
        tty.setraw(slave)  # no echo or line editing before the host opens (and sets) it
        os.close(slave)  # the host's open is then the only one: not "in use" by this test
        os.set_blocking(self.master, False)
        self.answer = answer
        self.received = bytearray()  # everything the host sent
        self._sock = None
        if controller is not None:
            self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self._sock.connect(("127.0.0.1", controller.port))
            self._sock.setblocking(False)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._relay, name=f"pty {self.device}", daemon=True)
        self._thread.start()

    def list_port_info(self, vid: int | None = 0x0483, pid: int | None = 0x374B, serial_number: str | None = "PTY1",
                       description: str = "STM32 STLink (pty)") -> ListPortInfo:
        """How pyserial's list_ports would list this port (a USB port by default)."""
        info = ListPortInfo(self.device, skip_link_detection=True)
        info.vid, info.pid, info.serial_number, info.description = vid, pid, serial_number, description
        return info

    def _to_host(self, data: bytes) -> None:
        try:
            os.write(self.master, data)
        except OSError as exc:
            if exc.errno not in (errno.EAGAIN, errno.EIO):  # full, or no one has the port open
                raise

    def _relay(self) -> None:
        sources = [self.master] + ([self._sock] if self._sock is not None else [])
        while not self._stop.is_set():
            ready, _, _ = select.select(sources, [], [], 0.02)
            if self.master in ready:
                try:
                    data = os.read(self.master, 4096)
                except OSError as exc:
                    if exc.errno != errno.EIO:  # EIO: the host has not opened it (or closed it)
                        return
                    self._stop.wait(0.01)
                    data = b""
                if data:
                    self.received += data
                    if self._sock is not None:
                        self._sock.send(data)
                    elif self.answer is not None:
                        self._to_host(self.answer)
            if self._sock is not None and self._sock in ready:
                try:
                    self._to_host(self._sock.recv(65536))
                except (BlockingIOError, ConnectionRefusedError):
                    pass

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=1.0)
        os.close(self.master)
        if self._sock is not None:
            self._sock.close()

    def __enter__(self) -> "PtyPort":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
