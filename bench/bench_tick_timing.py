#!/usr/bin/env python3
"""Control tick start lateness (how long after its due time a tick starts) and missed ticks, as
TDCR_CONTROLLER_STATUS reports them, while the link is busy (the full parameter list streamed
over and over, cable state at 500 Hz, TIMESYNC at 20 Hz): the STM32 image in QEMU with the tick
in the SysTick interrupt (this design) against the same image with the tick run by the main loop
between link passes (the previous design, env qemu_main_loop_tick), and SITL (one thread in
lockstep with its plant: the main loop runs the tick, and its 100 us simulation steps land on the
period grid, so it reads 0 there by construction). QEMU's SysTick
is a host timer, so its absolute numbers are the host's; the two QEMU rows run back to back in
the same conditions, and their ratio is the point."""

from __future__ import annotations

import os
import pathlib
import statistics
import subprocess
import sys
import time

REPO = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / "host"))
sys.path.insert(0, str(REPO / "tests" / "qemu"))

from pymavlink import mavutil  # noqa: E402

from tdcr import protocol, sim  # noqa: E402
from tdcr import robot as robot_description  # noqa: E402

MEASURE_S = 8.0
SETTLE_S = 2.0         # boot, first translations under QEMU
MAV_CMD_SET_MESSAGE_INTERVAL = 511


def build_images() -> dict[str, pathlib.Path]:
    env = dict(os.environ)
    if env.get("PIO_ONLINE") != "1":
        env.setdefault("PLATFORMIO_CORE_DIR", str(REPO / ".pio-core"))
        subprocess.run([sys.executable, str(REPO / "tools" / "pio_offline.py")], env=env, check=True)
    pio = pathlib.Path(sys.executable).with_name("pio")
    envs = {"interrupt": "qemu", "main loop": "qemu_main_loop_tick"}
    for name in envs.values():
        result = subprocess.run([str(pio), "run", "-s", "-e", name, "-d", str(REPO)], env=env,
                                capture_output=True, text=True)
        if result.returncode != 0:
            raise RuntimeError(f"building {name} failed:\n{result.stdout}{result.stderr}")
    return {k: REPO / ".pio" / "build" / v / "firmware.elf" for k, v in envs.items()}


def measure(connection: str) -> dict:
    """Load the link for MEASURE_S and read the controller's own timing figures."""
    mav = protocol.load_dialect()
    mavutil.mavlink = mav
    m = mavutil.mavlink_connection(connection, source_system=255, source_component=190)
    m.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    statuses = []
    start = time.monotonic()
    next_list = next_sync = start
    interval_set = False
    while time.monotonic() - start < SETTLE_S + MEASURE_S:
        now = time.monotonic()
        if now - start >= SETTLE_S:
            if not interval_set:
                m.mav.command_long_send(0, 0, MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                        mav.MAVLINK_MSG_ID_TDCR_CABLE_STATE, 2000, 0, 0, 0, 0, 0)
                interval_set = True
            if now >= next_list:
                m.mav.param_request_list_send(0, 0)
                next_list = now + 1.0
            if now >= next_sync:
                m.mav.timesync_send(0, int(now * 1e9))
                next_sync = now + 0.05
        msg = m.recv_match(type="TDCR_CONTROLLER_STATUS", blocking=True, timeout=0.02)
        if msg is not None and time.monotonic() - start >= SETTLE_S + 1.0:
            statuses.append(msg)
    m.close()
    if len(statuses) < 3:
        raise RuntimeError(f"only {len(statuses)} TDCR_CONTROLLER_STATUS received from {connection}")
    first, last = statuses[0], statuses[-1]
    ticks = last.tick - first.tick
    return {
        "p99_median": statistics.median(s.tick_late_p99 for s in statuses[1:]),
        "p99_worst": max(s.tick_late_p99 for s in statuses[1:]),
        "max": last.tick_late_max,
        "missed_per_1000": 1000.0 * (last.ticks_missed - first.ticks_missed) / max(1, ticks + last.ticks_missed - first.ticks_missed),
        "tick_max": last.loop_time_max,
        "seconds": len(statuses),
    }


def qemu_row(image: pathlib.Path) -> dict:
    from conftest import Qemu  # tests/qemu: boots the image with its USART on a TCP port
    board = Qemu(image)
    try:
        return measure(board.connection)
    finally:
        board.stop()


def sitl_row() -> dict:
    sim.build_sim_binary()
    robot = robot_description.load_robot("prototype")
    state = sim.start(robot, "bench", time_scale=1.0, fresh=True)
    try:
        return measure(state.connections[0])
    finally:
        sim.stop()


def main() -> int:
    images = build_images()
    rows = [("QEMU, tick in SysTick interrupt (now)", qemu_row(images["interrupt"])),
            ("QEMU, tick in main loop (before)", qemu_row(images["main loop"])),
            ("SITL, tick in main loop (lockstep)", sitl_row())]
    print(f"Tick start lateness under link load ({MEASURE_S:g} s: parameter list streamed, cable state "
          "at 500 Hz, TIMESYNC at 20 Hz)")
    print(f"{'where':<40} {'p99 us (median/worst s)':>24} {'max us':>8} {'missed/1000':>12} {'tick max us':>12}")
    for name, r in rows:
        print(f"{name:<40} {r['p99_median']:>12.0f} / {r['p99_worst']:<9.0f} {r['max']:>8} "
              f"{r['missed_per_1000']:>12.1f} {r['tick_max']:>12}")
    now, before = rows[0][1], rows[1][1]
    ratio = before["p99_median"] / now["p99_median"] if now["p99_median"] else float("inf")
    print(f"ratio before/now (QEMU, median of the per-second p99): {ratio:.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
