"""The sim runs long without clock drift or memory growth (here: a quarter hour of robot time in ~10 s)."""

from __future__ import annotations

import pathlib
import time

from helpers import connect

SCALE = 100.0
SOAK_S = 9.0


def rss_kib(pid: int) -> int:
    for line in pathlib.Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    raise AssertionError(f"no VmRSS for pid {pid}")


def test_sim_clock_keeps_its_rate_and_memory_stays_flat(start_sim):
    state = start_sim("prototype", time_scale=SCALE, assign=True)
    pid = state.controllers[0].pid
    with connect(state) as link:
        clock = link.controllers[0].clock
        clock.sync(rounds=10)
        rss_start = rss_kib(pid)
        ctrl_start, host_start = clock.map.to_controller(time.monotonic()), time.monotonic()
        # Keep it busy like a session: parameter reads and telemetry flowing all along.
        deadline = time.monotonic() + SOAK_S
        while time.monotonic() < deadline:
            assert link.controllers[0].params.get("WDG_TIMEOUT_MS").value == 200
            time.sleep(0.2)
        clock.sync(rounds=10)
        host_end = time.monotonic()
        ctrl_end = clock.map.to_controller(host_end)
        rss_end = rss_kib(pid)
    robot_seconds = ctrl_end - ctrl_start
    rate = robot_seconds / (host_end - host_start)
    assert robot_seconds > 0.8 * SCALE * SOAK_S
    # The sim paces itself on the wall clock: at this scale it must neither lag nor run away.
    assert abs(rate / SCALE - 1.0) < 0.02, f"sim clock ran at {rate:.1f}x, asked for {SCALE:g}x"
    # No allocation after start: the resident set does not grow (a few pages of slack for libc).
    assert rss_end - rss_start <= 64, f"RSS grew from {rss_start} to {rss_end} KiB"
