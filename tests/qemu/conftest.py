"""Fixtures of the QEMU tests: the stm32f4 firmware image built for netduinoplus2, booted in qemu-system-arm."""

from __future__ import annotations

import fcntl
import os
import pathlib
import re
import shutil
import socket
import struct
import subprocess
import sys
import tempfile
import time

import pytest

from tdcr.sim import HARDWARE_NICENESS

REPO = pathlib.Path(__file__).resolve().parents[2]
ENV = "qemu"
IMAGE = REPO / ".pio" / "build" / ENV / "firmware.elf"
BOOT_TIMEOUT_S = 10.0


# Each test boots its own emulator, on the host's clock at the sims' priority, so `make
# qemu-test` runs two at once, handed out a test at a time in this order (longest first: 34, 28
# and 20 s of the 94): with a busy loop beside them 69 s instead of 98.
LONGEST_FIRST = ("test_provision_reboot_home_arm_and_move",
                 "test_a_stack_overflow_hits_the_guard_cuts_the_outputs_and_resets_with_its_cause")


def pytest_collection_modifyitems(items) -> None:
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.originalname, len(rank)))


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
    # One build at a time (`make qemu-test` runs two workers, each building once): two PlatformIO
    # runs in one build folder would overwrite each other's files.
    lock_path = REPO / ".pio" / "qemu-build.lock"
    lock_path.parent.mkdir(exist_ok=True)
    with open(lock_path, "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        build = subprocess.run([str(pio), "run", "-s", "-d", str(REPO), "-e", ENV], env=env,
                               capture_output=True, text=True)
    assert build.returncode == 0, f"`pio run -e {ENV}` failed:\n{build.stdout}{build.stderr}"
    assert IMAGE.is_file()
    return IMAGE


def _run_as_hardware() -> None:
    """In the child before exec, so QEMU's threads (its vCPU, its event loop) all inherit it: the
    emulated board stands in for hardware with a CPU of its own, as the sim boards do
    (tdcr.sim.HARDWARE_NICENESS). At the default priority, on a loaded 2-core host its serial
    port, a byte per event-loop turn, fell to a few hundred bytes a second, below the setpoint
    stream, and its SysTick missed most ticks (docs/hardware.md, "QEMU's serial throughput")."""
    try:
        os.setpriority(os.PRIO_PROCESS, 0, HARDWARE_NICENESS)
    except OSError:
        pass  # not root: as the sims, left at the default priority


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
        self.image = image
        self.log = tempfile.TemporaryFile(mode="w+")
        self._scratch = tempfile.TemporaryDirectory(prefix="tdcr-qemu-")
        self.monitor_path = os.path.join(self._scratch.name, "monitor.sock")
        if link == "tcp":
            self.port = free_port()
            # nodelay: the guest writes its frames a byte at a time; with Nagle's algorithm each
            # reply waited for the host's delayed ACK, and TIMESYNC round trips took 50 ms.
            serial = f"tcp:127.0.0.1:{self.port},server,nowait,nodelay"
        elif link == "pty":
            serial = "pty"  # a pseudo-terminal: the host's serial-port path, as with a USB board
        else:
            raise ValueError(f"unknown QEMU serial link {link!r}")
        self.process = subprocess.Popen(
            ["qemu-system-arm", "-M", "netduinoplus2", "-nographic",
             "-monitor", f"unix:{self.monitor_path},server,nowait",
             "-serial", serial, "-kernel", str(image)],
            stdin=subprocess.DEVNULL, stdout=self.log, stderr=subprocess.STDOUT,
            preexec_fn=_run_as_hardware)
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

    def read_memory(self, address: int, size: int) -> bytes:
        """size bytes of the guest's memory at address, through QEMU's monitor (pmemsave)."""
        dump = os.path.join(self._scratch.name, "memory.bin")
        with socket.socket(socket.AF_UNIX) as monitor:
            monitor.settimeout(5.0)
            monitor.connect(self.monitor_path)
            _monitor_prompt(monitor)
            monitor.sendall(f'pmemsave {address:#x} {size} "{dump}"\n'.encode())
            _monitor_prompt(monitor)
        with open(dump, "rb") as f:
            return f.read()

    def stack_use(self) -> tuple[int, int]:
        """(deepest stack use since the last reset, stack size) in bytes: startup.c paints the
        stack with STACK_PAINT; the lowest words still holding it were never used."""
        symbols = elf_symbols(self.image)
        start, size = symbols["_sstack"], symbols["STACK_BYTES"]
        words = struct.unpack(f"<{size // 4}I", self.read_memory(start, size))
        untouched = next((i for i, w in enumerate(words) if w != STACK_PAINT), len(words))
        return size - 4 * untouched, size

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
        self._scratch.cleanup()


STACK_PAINT = 0x5354414B  # firmware/ports/stm32f4/startup.c


def elf_symbols(image: pathlib.Path) -> dict[str, int]:
    """Symbol values of the firmware image, from arm-none-eabi-nm (installed with the toolchain)."""
    nm = subprocess.run(["arm-none-eabi-nm", str(image)], capture_output=True, text=True, check=True)
    symbols = {}
    for line in nm.stdout.splitlines():
        parts = line.split()
        if len(parts) == 3:
            symbols[parts[2]] = int(parts[0], 16)
    return symbols


def _monitor_prompt(monitor: socket.socket) -> bytes:
    """Read QEMU's monitor output up to its next prompt."""
    received = b""
    while not received.endswith(b"(qemu) "):
        chunk = monitor.recv(4096)
        if not chunk:
            raise RuntimeError(f"QEMU's monitor closed: {received!r}")
        received += chunk
    return received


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
