"""Fixtures of the QEMU tests: the stm32f4 firmware image built for netduinoplus2, booted in qemu-system-arm."""

from __future__ import annotations

import os
import pathlib
import re
import shutil
import socket
import subprocess
import sys
import tempfile
import time

import pytest

REPO = pathlib.Path(__file__).resolve().parents[2]
ENV = "qemu"
IMAGE = REPO / ".pio" / "build" / ENV / "firmware.elf"
BOOT_TIMEOUT_S = 10.0


@pytest.fixture(scope="session")
def qemu_image() -> pathlib.Path:
    """The QEMU env's firmware.elf, (re)built once per session through the project's PlatformIO setup."""
    if shutil.which("qemu-system-arm") is None:
        pytest.fail("qemu-system-arm is not installed: apt-get install -y qemu-system-arm")
    env = dict(os.environ)
    pio = pathlib.Path(sys.executable).with_name("pio")
    if env.get("PIO_ONLINE") != "1":
        env.setdefault("PLATFORMIO_CORE_DIR", str(REPO / ".pio-core"))
        subprocess.run([sys.executable, str(REPO / "tools" / "pio_offline.py")], check=True, env=env)
    build = subprocess.run([str(pio), "run", "-s", "-d", str(REPO), "-e", ENV], env=env,
                           capture_output=True, text=True)
    assert build.returncode == 0, f"`pio run -e {ENV}` failed:\n{build.stdout}{build.stderr}"
    assert IMAGE.is_file()
    return IMAGE


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Qemu:
    """One emulated board: its USART1 is a TCP server on 127.0.0.1, or a pseudo-terminal that the
    host opens as a serial port ("/dev/pts/N,115200", pyserial's path, as for a USB board).

    The guest runs on the host's clock (no -icount): the controller's clock is then the host's
    plus an offset, as the host's TIMESYNC fit assumes. With -icount shift=auto the guest's clock
    lagged while QEMU waited for a CPU and then ran fast to catch up, and setpoints stamped from
    the fit arrived "in the past" (docs/hardware.md). QEMU's output goes to a file, not a pipe
    nobody reads: a full pipe would stop the emulator.
    """

    def __init__(self, image: pathlib.Path, link: str = "tcp"):
        self.log = tempfile.TemporaryFile(mode="w+")
        if link == "tcp":
            self.port = free_port()
            serial = f"tcp:127.0.0.1:{self.port},server,nowait"
        elif link == "pty":
            serial = "pty"  # a pseudo-terminal: the host's serial-port path, as with a USB board
        else:
            raise ValueError(f"unknown QEMU serial link {link!r}")
        self.process = subprocess.Popen(
            ["qemu-system-arm", "-M", "netduinoplus2", "-nographic", "-monitor", "none",
             "-serial", serial, "-kernel", str(image)],
            stdin=subprocess.DEVNULL, stdout=self.log, stderr=subprocess.STDOUT)
        try:
            if link == "tcp":
                self._wait_listening()
                self.connection = f"tcp:127.0.0.1:{self.port}"
            else:
                self.connection = f"{self._wait_pty()},115200"
        except BaseException:
            self.stop()  # no emulator left running behind a failed start
            raise

    def _wait_listening(self) -> None:
        deadline = time.monotonic() + BOOT_TIMEOUT_S
        while time.monotonic() < deadline:
            if self.process.poll() is not None:
                raise RuntimeError(f"qemu-system-arm exited with {self.process.returncode}: {self.output()}")
            try:
                socket.create_connection(("127.0.0.1", self.port), timeout=0.2).close()
                return
            except OSError:
                time.sleep(0.05)
        raise RuntimeError(f"qemu-system-arm did not open 127.0.0.1:{self.port}")

    def _wait_pty(self) -> str:
        """The pty QEMU opened: it prints 'char device redirected to /dev/pts/N (label serial0)'."""
        deadline = time.monotonic() + BOOT_TIMEOUT_S
        while time.monotonic() < deadline:
            found = re.search(r"redirected to (/dev/pts/\d+)", self.output())
            if found:
                return found.group(1)
            if self.process.poll() is not None:
                raise RuntimeError(f"qemu-system-arm exited with {self.process.returncode}: {self.output()}")
            time.sleep(0.05)
        raise RuntimeError(f"qemu-system-arm named no pty: {self.output()}")

    def output(self) -> str:
        self.log.seek(0)
        return self.log.read()

    def stop(self) -> None:
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        self.log.close()


@pytest.fixture
def qemu(qemu_image):
    board = Qemu(qemu_image)
    yield board
    board.stop()


@pytest.fixture(params=["tcp", "pty"])
def qemu_any_link(request, qemu_image):
    """The board on a TCP socket, then on a pseudo-terminal (the host's serial-port code)."""
    board = Qemu(qemu_image, link=request.param)
    yield board
    board.stop()
