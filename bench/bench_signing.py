#!/usr/bin/env python3
"""What MAVLink 2 signing costs the Cortex-M4 build: receiving a signed setpoint (SHA-256 of key,
frame and signature, then the stream's replay check) against an unsigned one (baseline), and
packing a signed frame against an unsigned one, per frame; and the signature check in control
ticks (TDCR_CONTROLLER_STATUS.loop_time_avg, same clock).

The image is the QEMU one built with TDCR_BENCH_SIGNING (env qemu_bench_signing), which times
200 frames of each with the board's own clock once a host has talked to it. QEMU runs it with
-icount shift=0: the guest's clock then advances 1 ns per executed instruction, so its
microseconds are thousands of Thumb-2 instructions, independent of the host's load. A real
STM32F4 at 168 MHz with flash wait states and the ART accelerator needs about 1 to 1.5 cycles per
instruction: cycles are an estimate here (a board's DWT cycle counter would confirm them).
"""

from __future__ import annotations

import os
import pathlib
import re
import socket
import subprocess
import sys
import tempfile
import time

REPO = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / "host"))

from pymavlink import mavutil  # noqa: E402

from tdcr import protocol  # noqa: E402

ENV = "qemu_bench_signing"
IMAGE = REPO / ".pio" / "build" / ENV / "firmware.elf"
CLOCK_MHZ = 168
WAIT_S = 60.0


def build() -> None:
    env = dict(os.environ)
    if env.get("PIO_ONLINE") != "1":
        env.setdefault("PLATFORMIO_CORE_DIR", str(REPO / ".pio-core"))
        subprocess.run([sys.executable, str(REPO / "tools" / "pio_offline.py")], check=True, env=env,
                       stdout=subprocess.DEVNULL)
    pio = pathlib.Path(sys.executable).parent / "pio"
    subprocess.run([str(pio), "run", "-s", "-e", ENV], check=True, cwd=REPO, env=env)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def measure() -> tuple[dict[str, int], float | None]:
    """The bench's lines (name -> us) and the mean control tick (us) on the same clock."""
    port = free_port()
    log = tempfile.TemporaryFile(mode="w+")
    qemu = subprocess.Popen(["qemu-system-arm", "-M", "netduinoplus2", "-nographic", "-monitor", "none",
                             "-icount", "shift=0", "-serial", f"tcp:127.0.0.1:{port},server,nowait",
                             "-kernel", str(IMAGE)], stdin=subprocess.DEVNULL, stdout=log,
                            stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 10
        while True:
            try:
                socket.create_connection(("127.0.0.1", port), timeout=0.2).close()
                break
            except OSError:
                if time.monotonic() > deadline or qemu.poll() is not None:
                    log.seek(0)
                    raise RuntimeError(f"qemu-system-arm did not start: {log.read()}")
                time.sleep(0.05)
        protocol.use_with_mavutil()
        link = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=255, source_component=190,
                                          dialect="tdcr", autoreconnect=False)
        results: dict[str, int] = {}
        tick_avg = None
        deadline = time.monotonic() + WAIT_S
        next_beat = 0.0
        while time.monotonic() < deadline and (len(results) < 5 or tick_avg is None):
            if time.monotonic() >= next_beat:
                link.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID,
                                        0, 0, 0)
                next_beat = time.monotonic() + 0.5
            msg = link.recv_match(blocking=True, timeout=0.2)
            if msg is None:
                continue
            if msg.get_type() == "STATUSTEXT" and msg.text.startswith("bench:"):
                found = re.match(r"bench: (.+?) (\d+)( us)?$", msg.text)
                if found:
                    results[found.group(1)] = int(found.group(2))
            elif msg.get_type() == "TDCR_CONTROLLER_STATUS" and results:
                tick_avg = float(msg.loop_time_avg)
        link.close()
        if len(results) < 5:
            raise RuntimeError(f"the bench image reported {results} within {WAIT_S:g} s")
        return results, tick_avg
    finally:
        qemu.kill()
        qemu.wait()


def main() -> int:
    try:
        build()
    except (subprocess.CalledProcessError, FileNotFoundError) as exc:
        print(f"bench_signing: cannot build env {ENV}: {exc}", file=sys.stderr)
        return 1
    results, tick_avg = measure()
    rounds = results.pop("rounds")
    per = {name: us * 1000.0 / rounds for name, us in results.items()}  # instructions per frame
    print("MAVLink 2 signing on the Cortex-M4 build (QEMU -icount shift=0: 1 ns per instruction; "
          f"{rounds} TDCR_CABLE_SETPOINT frames each)")
    print(f"{'per frame':<34} {'unsigned':>10} {'signed':>10} {'ratio':>7} {'extra instr':>12} "
          f"{'~us @168MHz':>12}")
    for what, key in (("receive (parse + signature check)", "rx"), ("pack and serialize (sign)", "tx")):
        plain, signed = per[f"{key} unsigned"], per[f"{key} signed"]
        extra = signed - plain
        low, high = extra / CLOCK_MHZ, 1.5 * extra / CLOCK_MHZ
        print(f"{what:<34} {plain:>10.0f} {signed:>10.0f} {signed / plain:>6.2f}x {extra:>12.0f} "
              f"{low:>5.0f}-{high:<5.0f}")
    if tick_avg:
        tick_instr = tick_avg * 1000.0
        extra_rx = per["rx signed"] - per["rx unsigned"]
        print(f"control tick (loop_time_avg, same clock): {tick_instr:.0f} instructions; a signature check "
              f"costs {extra_rx / tick_instr:.2f} ticks' worth, in the main loop (never in the tick's interrupt)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
