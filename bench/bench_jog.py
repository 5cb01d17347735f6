#!/usr/bin/env python3
"""Jog benchmark on SITL in real time: key-to-first-new-setpoint latency and a held key's tip speed.

Keys go through the real path: bytes written into a pipe, the key thread decoding them, the jog
command, the planner thread, the OTG feed, the streamer. A setpoint's time is when the link sends
it. Baseline in the same run: the jog before continuous jogging (bench/jog_previous.py, a key
plans a line move, then it is streamed), on the same sim, streamer and keys.
"""

from __future__ import annotations

import io
import os
import pathlib
import statistics
import sys
import tempfile
import threading
import time

import numpy as np
from rich.console import Console
from rich.table import Table

REPO = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / "host"))
sys.path.insert(0, str(REPO / "bench"))

from tdcr import protocol, sim  # noqa: E402
from tdcr.errors import TdcrError  # noqa: E402
from tdcr import robot as robot_description  # noqa: E402
from tdcr.cli.jog_screen import handle_key  # noqa: E402
from tdcr.session import JOG_LEAD_S as JOG_LEAD  # noqa: E402
from tdcr.kinematics import Arc  # noqa: E402
from tdcr.link import RobotLink  # noqa: E402
from tdcr.motion import KinematicModel, Streamer, joint_move  # noqa: E402
from tdcr.motion.jog import JogSession, JogSettings  # noqa: E402
from tdcr.motion.jog_keys import TerminalKeys  # noqa: E402

HOME_METHOD_CURRENT = 1
TAPS = 20
TAP_GAP = 1.4  # s between taps: a 5 mm tap at 5 mm/s takes 1 s, then the tip is still again
TICK_S = 1 / 50.0  # the setpoint period (50 Hz, real time)
HOLD = 3.0  # s a key is held, auto-repeating
REPEAT_DELAY, REPEAT_EVERY = 0.5, 1 / 30
TARGET_LATENCY_MS = 30.0
TARGET_SPEED_ERROR = 0.05
BENT = [Arc(0.22, 2.0, 0.3), Arc(0.22, 2.5, 1.2)]


class SentLog:
    """Every setpoint the link sends: (host s, segment, lengths)."""

    def __init__(self, link: RobotLink):
        self.rows: list[tuple[float, int, tuple[float, ...]]] = []
        self._send = link.send_setpoint
        link.send_setpoint = self._wrapped

    def _wrapped(self, segment, controller_time_us, lengths, velocities=None, clear_queue=False):
        seq = self._send(segment, controller_time_us, lengths, velocities, clear_queue)
        self.rows.append((time.monotonic(), segment, tuple(float(x) for x in lengths)))
        return seq

    def first_change_after(self, since: float) -> float | None:
        """Host time of the first setpoint after `since` that differs from its segment's previous one."""
        previous: dict[int, tuple[float, ...]] = {}
        for t, segment, lengths in self.rows:
            old = previous.get(segment)
            previous[segment] = lengths
            if t > since and old is not None and max(abs(a - b) for a, b in zip(lengths, old)) > 1e-9:
                return t
        return None


def _ready(state):
    link = RobotLink.connect(state.connections, timeout=5.0)
    link.telemetry.wait(lambda t: all(c.component_id in t.heartbeats for c in link.controllers), 2.0)
    link.stop_all(estop=False)
    link.clear_faults()  # a run before may have stopped on a starved host
    link.home(HOME_METHOD_CURRENT)
    link.telemetry.wait(lambda t: all(not link.fault_flags(c) & protocol.TDCR_FAULT_NOT_HOMED
                                      for c in link.controllers), 5.0)
    return link


def _measured(link, model):
    link.telemetry.wait(lambda t: all(k in t.cable_states for k in range(model.segment_count)), 2.0)
    states = link.telemetry.newest_cable_states()
    return np.concatenate([np.asarray(states[k].length) for k in range(model.segment_count)])


def _bend_and_arm(link, model):
    link.arm()
    Streamer(link, model.slices).run(joint_move(model, _measured(link, model), model.cables_from_arcs(BENT)))


def _type_taps(write_fd, presses: list[float]) -> None:
    """Taps at every phase of the 20 ms setpoint tick: spaced by a whole number of ticks they all
    landed at one phase, and the median was that phase's wait for the next tick (5 ms in one run,
    18 ms in another), not a key's typical latency."""
    time.sleep(1.0)
    for i in range(TAPS):
        presses.append(time.monotonic())
        os.write(write_fd, b"d" if i % 2 == 0 else b"a")
        time.sleep(TAP_GAP + ((i * 0.618034) % 1.0) * TICK_S)


def _latencies(log: SentLog, presses: list[float]) -> list[float]:
    found = [log.first_change_after(t) for t in presses]
    return [1000 * (f - t) for f, t in zip(found, presses) if f is not None]


def run_new_jog(state, robot) -> dict:
    link = _ready(state)
    try:
        model = KinematicModel(robot, link.segments)
        _bend_and_arm(link, model)
        log = SentLog(link)
        streamer = Streamer(link, model.slices, rate_hz=50.0, lead_time=JOG_LEAD)
        settings = JogSettings()
        session = JogSession(model, _measured(link, model), tick=1 / 50.0, time_scale=streamer.time_scale(),
                             settings=settings)
        read_fd, write_fd = os.pipe()
        keys = TerminalKeys(read_fd, on_key=lambda key: handle_key(session, key)).start()
        presses: list[float] = []
        hold_window: list[float] = []
        measured: list[tuple[float, np.ndarray]] = []

        def script():
            _type_taps(write_fd, presses)
            start = time.monotonic()
            hold_window.append(start)
            os.write(write_fd, b"d")
            t = start + REPEAT_DELAY
            while t < start + HOLD:
                time.sleep(max(0.0, t - time.monotonic()))
                os.write(write_fd, b"d")
                t += REPEAT_EVERY
            time.sleep(1.5)
            os.write(write_fd, b"q")

        def sample_measured():
            while not session.command.quit:
                states = link.telemetry.newest_cable_states()
                cables = np.concatenate([np.asarray(states[k].length) for k in range(model.segment_count)])
                measured.append((time.monotonic(), cables))
                time.sleep(0.02)

        threading.Thread(target=script, daemon=True).start()
        threading.Thread(target=sample_measured, daemon=True).start()
        session.start()
        problem = ""
        late = 0
        try:
            late = streamer.stream(session.feed).late_ticks
        except TdcrError as exc:  # a starved host: report it with what was measured up to then
            problem = str(exc)
        finally:
            session.close()
            keys.close()
            os.close(write_fd)
            os.close(read_fd)
        link.stop_all(estop=False)
        # The held key's tip speed, commanded and measured, in its steady part (after the first
        # auto-repeat has taken over from the tap, before the release).
        t0 = hold_window[0] if hold_window else float("inf")
        window = (t0 + 1.0, t0 + HOLD - 0.2)
        commanded = _commanded_tips(log, model, window)
        sensed = [(t, model.tip_from_cables(c)) for t, c in measured if window[0] <= t <= window[1]]
        return {
            "latencies": _latencies(log, presses),
            "speed_commanded": _speed(commanded),
            "speed_measured": _speed(sensed),
            "jog_speed": settings.speed,
            "late": late,
            "problem": problem,
            "solve_ms": 1000 * statistics.median(session.planner.solve_times) if session.planner.solve_times else 0.0,
        }
    finally:
        link.close()


def _commanded_tips(log: SentLog, model, window):
    """FK of the commanded cables at each tick (segments' setpoints of one tick joined)."""
    latest: dict[int, tuple[float, ...]] = {}
    tips = []
    for t, segment, lengths in log.rows:
        latest[segment] = lengths
        if segment == model.segment_count - 1 and len(latest) == model.segment_count and window[0] <= t <= window[1]:
            cables = np.concatenate([latest[k] for k in range(model.segment_count)])
            tips.append((t, model.tip_from_cables(cables)))
    return tips


def _speed(samples) -> float:
    """Mean speed over the window: a straight line fitted through the tip positions against time
    (the encoders resolve 0.05 mm of cable, a few tenths of a millimetre at the tip: summing the
    jitter of each sample as path would overstate the speed)."""
    if len(samples) < 3:
        return float("nan")
    times = np.array([t for t, _ in samples])
    tips = np.array([p for _, p in samples])
    slopes = np.polyfit(times - times[0], tips, 1)[0]  # m/s per axis
    return float(np.linalg.norm(slopes))


def run_previous_jog(state, robot) -> dict:
    import jog_previous
    link = _ready(state)
    try:
        model = KinematicModel(robot, link.segments)
        _bend_and_arm(link, model)
        log = SentLog(link)
        streamer = Streamer(link, model.slices, rate_hz=50.0, lead_time=0.1)
        read_fd, write_fd = os.pipe()
        keys = jog_previous.KeyReader(read_fd)
        feed = jog_previous.JogFeed(model, _measured(link, model), keys, io.StringIO(), status=lambda: [],
                                    step=0.005)
        presses: list[float] = []

        def script():
            _type_taps(write_fd, presses)
            os.write(write_fd, b"q")

        threading.Thread(target=script, daemon=True).start()
        problem = ""
        try:
            streamer.stream(feed)
        except TdcrError as exc:
            problem = str(exc)
        finally:
            os.close(write_fd)
            os.close(read_fd)
        link.stop_all(estop=False)
        return {"latencies": _latencies(log, presses), "problem": problem}
    finally:
        link.close()


def main() -> int:
    console = Console(width=120)
    robot = robot_description.load_robot("extended")
    with tempfile.TemporaryDirectory() as folder:
        os.environ["TDCR_SIM_DIR"] = folder
        state = sim.start(robot, "extended", time_scale=1.0, fresh=True, assign=True)
        try:
            new = run_new_jog(state, robot)
            old = run_previous_jog(state, robot)
        finally:
            sim.stop()
    new_median = statistics.median(new["latencies"]) if new["latencies"] else float("nan")
    old_median = statistics.median(old["latencies"]) if old["latencies"] else float("nan")
    table = Table(title=f"Jog on SITL (2 segments, real time, 50 Hz setpoints): {TAPS} taps, then a key held "
                        f"{HOLD:g} s with auto-repeat ({1 / REPEAT_EVERY:.0f} Hz after {REPEAT_DELAY:g} s)")
    for column in ("metric", "jog", "previous jog", "ratio", "target", "met"):
        table.add_column(column, justify="right")
    latency_ok = new_median <= TARGET_LATENCY_MS and len(new["latencies"]) == TAPS
    table.add_row("key -> first new setpoint, median", f"{new_median:.1f} ms", f"{old_median:.1f} ms",
                  f"{old_median / new_median:.1f}x", f"<= {TARGET_LATENCY_MS:g} ms",
                  "yes" if latency_ok else "[red]NO[/red]")
    table.add_row("key -> first new setpoint, max", f"{max(new['latencies'], default=float('nan')):.1f} ms",
                  f"{max(old['latencies'], default=float('nan')):.1f} ms", "", "", "")
    results = [latency_ok]
    for name, key in (("held key: commanded tip speed", "speed_commanded"),
                      ("held key: measured tip speed", "speed_measured")):
        speed = new[key]
        error = abs(speed / new["jog_speed"] - 1.0)
        ok = error <= TARGET_SPEED_ERROR
        results.append(ok)
        table.add_row(name, f"{speed * 1000:.2f} mm/s", "stop and go", f"{speed / new['jog_speed']:.3f} of "
                      f"{new['jog_speed'] * 1000:g} mm/s", f"within {TARGET_SPEED_ERROR:.0%}", "yes" if ok else "[red]NO[/red]")
    console.print(table)
    console.print(f"late setpoint ticks while jogging: {new['late']}; planner IK step median {new['solve_ms']:.2f} ms; "
                  f"the jog's setpoint lead {JOG_LEAD:g} s, the previous one's 0.1 s (latency is to the send, not "
                  f"to the motion)")
    for name, run in (("jog", new), ("previous jog", old)):
        if run["problem"]:
            console.print(f"[red]{name} stopped early[/red] ({len(run['latencies'])} of {TAPS} taps measured): "
                          f"{run['problem']}")
    if new["problem"]:
        results.append(False)
    return 0 if all(results) else 1


if __name__ == "__main__":
    sys.exit(main())
