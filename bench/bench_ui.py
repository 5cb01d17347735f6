#!/usr/bin/env python3
"""Dashboard benchmark: telemetry-to-page latency and the `tdcr ui` server's CPU, 2 segments at 20 Hz.

The real sim firmware (2 controllers, real time), `tdcr ui --rate 20 --telemetry-rate 20` in its
own process, and headless chromium showing the page. Latency: from the host receiving a cable
state (the server's stamp) to the page having drawn the frame that shows it (the page's stamp
after rendering; both on this machine's wall clock). CPU: the server process's user + system
time over each window, per second of wall time. Baseline, in the same run: the same server with
no page open (only its link to the robot).
"""

from __future__ import annotations

import os
import pathlib
import statistics
import subprocess
import sys
import tempfile
import threading
import time

import numpy as np
from rich.console import Console
from rich.table import Table

REPO = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / "host"))
sys.path.insert(0, str(REPO / "tests" / "system"))

from browser import Browser, UiServer  # noqa: E402
from tdcr import robot as robot_description  # noqa: E402
from tdcr import sim  # noqa: E402
from tdcr.kinematics import Arc  # noqa: E402
from tdcr.link import RobotLink  # noqa: E402
from tdcr.motion import KinematicModel, Streamer, joint_move  # noqa: E402

RATE_HZ = 20.0
WINDOW_S = 12.0
TARGET_LATENCY_MS = 100.0
TARGET_CPU_PERCENT = 10.0
TICKS = os.sysconf("SC_CLK_TCK")


def cpu_seconds(pid: int) -> float:
    fields = pathlib.Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICKS  # utime, stime


def window(server: UiServer, browser: Browser | None = None) -> dict:
    """CPU of the server over WINDOW_S, and what the page measured meanwhile."""
    if browser is not None:
        browser.driver.execute_script("tdcr.stats.rendered.length = 0; tdcr.stats.arrival.length = 0;"
                                      "tdcr.stats.server.length = 0;"
                                      "tdcr.stats.frames0 = tdcr.stats.frames;")
    cpu0, wall0 = cpu_seconds(server.pid), time.monotonic()
    time.sleep(WINDOW_S)
    cpu, wall = cpu_seconds(server.pid) - cpu0, time.monotonic() - wall0
    row = {"cpu_percent": 100.0 * cpu / wall}
    if browser is not None:
        stats = browser.driver.execute_script(
            "return {rendered: tdcr.stats.rendered, arrival: tdcr.stats.arrival, server: tdcr.stats.server,"
            " frames: tdcr.stats.frames - tdcr.stats.frames0}")
        row.update(frames_per_s=stats["frames"] / wall,
                   rendered_median_ms=statistics.median(stats["rendered"]),
                   rendered_p95_ms=float(np.percentile(stats["rendered"], 95)),
                   arrival_median_ms=statistics.median(stats["arrival"]), samples=len(stats["rendered"]),
                   server_median_ms=statistics.median(stats["server"]))
    return row


class Mover:
    """A second host (this process, as `tdcr move` would) moving the robot back and forth between
    two poses meanwhile, so that every frame carries a new shape; the dashboard only watches."""

    def __init__(self, state, robot, cables: list[np.ndarray]):
        self.link = RobotLink.connect(state.connections, timeout=5.0)
        self.model = KinematicModel(robot, self.link.segments)
        self.cables = cables
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.link.arm()
        self.thread.start()

    def _run(self) -> None:
        # A short lead: the automatic one (most of the controllers' queue) overflowed it here
        # under load ("queue full"); this is only the motion the page watches.
        streamer = Streamer(self.link, self.model.slices, lead_time=0.2)
        i = 0
        while not self.stop.is_set():
            start = np.concatenate([np.asarray(self.link.telemetry.cable_states[k].length) for k in range(2)])
            streamer.run(joint_move(self.model, start, self.cables[i % 2]))
            i += 1

    def close(self) -> None:
        self.stop.set()
        self.thread.join(timeout=30)
        self.link.disarm()
        self.link.close()


def main() -> int:
    sim.build_sim_binary()
    robot = robot_description.load_robot("extended")
    model = KinematicModel(robot)
    poses = [model.cables_from_arcs([Arc(0.22, k, 0.3), Arc(0.22, k, 1.2)]) for k in (0.8, 2.0)]
    with tempfile.TemporaryDirectory() as tmp:
        os.environ["TDCR_SIM_DIR"] = str(pathlib.Path(tmp) / "sim")
        state = sim.start(robot, "extended", time_scale=1.0, fresh=True)
        server = None
        try:
            subprocess.run([sys.executable, "-m", "tdcr", "home", "--method", "current"], check=True,
                           capture_output=True, env=dict(os.environ))
            server = UiServer("--rate", f"{RATE_HZ:g}", "--telemetry-rate", f"{RATE_HZ:g}", "--record-dir", tmp)
            time.sleep(2.0)
            baseline = window(server)
            with Browser() as browser:
                browser.driver.get(server.url)
                time.sleep(5.0)  # the page loads three.js and settles
                still = window(server, browser)
                moving_host = Mover(state, robot, poses)
                try:
                    time.sleep(2.0)
                    moving = window(server, browser)
                finally:
                    moving_host.close()
                errors = browser.errors()
        finally:
            if server is not None:
                server.stop()
            sim.stop()

    console = Console(width=140)
    rows = Table(title=f"tdcr ui, 2 segments, telemetry and page frames at {RATE_HZ:g} Hz, real time "
                       f"({WINDOW_S:g} s windows)")
    for column in ("case", "server CPU", "vs no page", "frames/s", "latency median", "p95", "arrival median",
                   "in server"):
        rows.add_column(column, justify="right")
    rows.add_row("link only, no page (baseline)", f"{baseline['cpu_percent']:.1f} %", "1.00x", "-", "-", "-", "-", "-")
    for label, r in (("1 page, robot still", still), ("1 page, robot moving", moving)):
        rows.add_row(label, f"{r['cpu_percent']:.1f} %", f"{r['cpu_percent'] / baseline['cpu_percent']:.2f}x",
                     f"{r['frames_per_s']:.1f}", f"{r['rendered_median_ms']:.1f} ms", f"{r['rendered_p95_ms']:.1f} ms",
                     f"{r['arrival_median_ms']:.1f} ms", f"{r['server_median_ms']:.1f} ms")
    console.print(rows)
    targets = Table(title="Against the targets (robot moving: every frame a new shape)")
    for column in ("metric", "measured", "target", "met"):
        targets.add_column(column, justify="right")
    checks = [
        ("telemetry-to-page latency, median", f"{moving['rendered_median_ms']:.1f} ms", f"<= {TARGET_LATENCY_MS:g} ms",
         moving["rendered_median_ms"] <= TARGET_LATENCY_MS),
        ("server CPU at 20 Hz, 2 segments", f"{moving['cpu_percent']:.1f} % of a core", f"<= {TARGET_CPU_PERCENT:g} %",
         moving["cpu_percent"] <= TARGET_CPU_PERCENT),
        ("page updates", f"{moving['frames_per_s']:.1f} /s", f">= {RATE_HZ * 0.95:g} /s",
         moving["frames_per_s"] >= RATE_HZ * 0.95),
        ("console errors on the page", str(len(errors)), "0", not errors),
    ]
    for metric, measured, target, met in checks:
        targets.add_row(metric, measured, target, "yes" if met else "[red]NO[/red]")
    console.print(targets)
    console.print(f"load average during the run: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; "
                  "latency: host receipt of a TDCR_CABLE_STATE -> the page has rendered the frame showing it; "
                  "arrival: -> the page's WebSocket handler; samples "
                  f"{moving['samples']}; CPU is utime + stime of the server process (/proc)")
    return 0 if all(check[3] for check in checks) else 1


if __name__ == "__main__":
    sys.exit(main())
