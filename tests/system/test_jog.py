"""`tdcr jog` in a pseudo-terminal against SITL, keys typed as a terminal sends them (auto-repeat included):
a held key moves continuously and stops on release, arrows do not quit, a tilt key turns the tip
direction keeping the position (3 segments), a key toward the workspace boundary slides along it."""

from __future__ import annotations

import math
import os
import pathlib
import pty
import select
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from tdcr import protocol
from tdcr import robot as robot_description
from tdcr.kinematics import Arc
from tdcr.motion import KinematicModel, Streamer, joint_move

from helpers import STATE, connect, home_and_arm, wait_for

TDCR = [sys.executable, "-m", "tdcr"]
THREE_SEGMENTS = str(pathlib.Path(__file__).parent / "three_segments.toml")
COUNT = 0.05e-3  # m, one encoder count at the sim controllers' 20 counts/mm (ENC_CPM)
# A terminal's auto-repeat: the first repeat after 0.5 s, then 30 per second (GNOME, X11 alike).
REPEAT_DELAY, REPEAT_EVERY = 0.5, 1 / 30


def _ctrl_c_as_at_a_terminal() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


class JogInPty:
    """`tdcr jog` with a pseudo-terminal for stdin and stdout, as a user's terminal would be."""

    def __init__(self, *args: str):
        self.master, slave = pty.openpty()
        self.process = subprocess.Popen([*TDCR, "jog", *args], stdin=slave, stdout=slave,
                                        stderr=subprocess.PIPE, env=dict(os.environ),
                                        preexec_fn=_ctrl_c_as_at_a_terminal)
        os.close(slave)
        self.output = bytearray()
        self._reader = threading.Thread(target=self._drain, daemon=True)
        self._reader.start()

    def _drain(self) -> None:  # a full pty would block tdcr's screen writes
        while True:
            try:
                ready = select.select([self.master], [], [], 0.1)[0]
                if ready:
                    chunk = os.read(self.master, 65536)
                    if not chunk:
                        return
                    self.output += chunk
            except OSError:
                return
            if self.process.poll() is not None and not select.select([self.master], [], [], 0)[0]:
                return

    def text(self) -> str:
        return self.output.decode("utf-8", "replace")

    def wait_ready(self, timeout: float = 30.0) -> None:
        wait_for(lambda: "keys:" in self.text() or self.process.poll() is not None, timeout, "the jog screen")
        assert self.process.poll() is None, self.finish()

    def send(self, keys: bytes) -> None:
        os.write(self.master, keys)

    def hold(self, key: bytes, seconds: float) -> None:
        """Press, then auto-repeat as a terminal does while the key is down, then let go."""
        start = time.monotonic()
        self.send(key)
        next_repeat = start + REPEAT_DELAY
        while next_repeat < start + seconds:
            time.sleep(max(0.0, next_repeat - time.monotonic()))
            self.send(key)
            next_repeat += REPEAT_EVERY

    def finish(self, timeout: float = 30.0) -> str:
        try:
            _, err = self.process.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.process.kill()
            _, err = self.process.communicate()
        self._reader.join(timeout=2.0)
        os.close(self.master)
        return f"exit {self.process.returncode}\nstderr: {err.decode()}\nscreen: {self.text()[-3000:]}"


def _tip(link, model, commanded: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Tip position and direction from the newest cable telemetry: what the encoders measure, or
    (commanded) the controllers' setpoint at that moment."""
    states = link.telemetry.newest_cable_states()
    cables = np.concatenate([np.asarray(states[k].length_setpoint if commanded else states[k].length)
                             for k in range(model.segment_count)])
    frame = model.tip_frame_from_cables(cables)
    return frame[:3, 3].copy(), frame[:3, 2].copy()


def _fresh_tip(link, model):
    after = time.monotonic()
    wait_for(lambda: all(s.received > after for s in link.telemetry.newest_cable_states().values()), 5.0,
             "fresh cable telemetry")
    return _tip(link, model)


def _cables(link, model) -> tuple[np.ndarray, np.ndarray]:
    """(measured, commanded) cable lengths (m) of every segment, from the newest telemetry."""
    states = link.telemetry.newest_cable_states()
    return tuple(np.concatenate([np.asarray(getattr(states[k], field)) for k in range(model.segment_count)])
                 for field in ("length", "length_setpoint"))


def _bend(state, robot, arcs) -> None:
    """Home, arm and move to a bent pose with the library, then disarm: where the jog starts."""
    model = KinematicModel(robot)
    with connect(state) as link:
        home_and_arm(link)
        start = np.concatenate([np.asarray(link.telemetry.cable_states[k].length) for k in range(len(robot.segments))])
        Streamer(link, model.slices).run(joint_move(model, start, model.cables_from_arcs(arcs)))
        link.disarm()


def _no_faults(link, jog: JogInPty) -> None:
    for controller in link.controllers:
        flags = link.fault_flags(controller) & ~protocol.TDCR_FAULT_NOT_HOMED
        if flags:
            log = " | ".join(f"[{e.component_id}] {e.text}" for e in link.telemetry.log)
            raise AssertionError(f"{controller.name}: {protocol.fault_names(flags)}; controllers said: {log}; "
                                 f"{jog.finish(5.0)}")


def test_a_held_key_moves_continuously_and_stops_on_release(start_sim):
    state = start_sim("extended", fresh=True, assign=True)
    robot = robot_description.load_robot("extended")
    model = KinematicModel(robot)
    _bend(state, robot, [Arc(0.22, 2.0, 0.3), Arc(0.22, 2.5, 1.2)])
    jog = JogInPty("--arm", "--step", "5", "--speed", "5")
    try:
        jog.wait_ready()
        with connect(state) as link:
            time.sleep(0.5)
            start, _ = _fresh_tip(link, model)
            samples = []
            holder = threading.Thread(target=jog.hold, args=(b"d", 2.0))
            holder.start()
            while holder.is_alive():
                samples.append((time.monotonic(), _tip(link, model)[0]))
                time.sleep(0.05)
            holder.join()
            released, _ = _tip(link, model)
            time.sleep(1.0)
            stopped, _ = _fresh_tip(link, model)
            stopped_cables = _cables(link, model)
            time.sleep(0.5)
            _fresh_tip(link, model)
            still_cables = _cables(link, model)
            _no_faults(link, jog)
            assert all(link.state(c) == STATE["ARMED"] for c in link.controllers)
        jog.send(b"q")
        summary = jog.finish()
        assert jog.process.returncode == 0, summary
    finally:
        if jog.process.poll() is None:
            jog.process.kill()
    # Continuous: after the first 0.6 s (the tap's step, then the auto-repeat), x grows in every
    # 0.25 s window until the key is let go: no stop-and-go.
    times = np.array([t for t, _ in samples]) - samples[0][0]
    xs = np.array([p[0] for _, p in samples])
    for t0 in np.arange(0.6, 1.75, 0.25):
        window = (times >= t0) & (times < t0 + 0.25)
        assert window.sum() >= 2 and xs[window][-1] > xs[window][0] + 1e-4, (t0, list(zip(times, xs)))
    # At 5 mm/s on a robot clock 4x fast, 2 s held is 40 mm of travel; it went most of it.
    moved = released[0] - start[0]
    assert moved > 0.025, moved
    # Let go: it stops within one step (5 mm) of where it was, and stays.
    assert stopped[0] - released[0] < 0.005 + 0.001, (released, stopped)
    # Stays: nothing new commanded, and every cable within a holding controller's one-count
    # jitter either way (one count moves this tip up to ~0.2 mm, so the tip is no measure here).
    np.testing.assert_allclose(still_cables[1], stopped_cables[1], atol=1e-9)
    assert np.abs(still_cables[0] - stopped_cables[0]).max() <= 2 * COUNT + 1e-9, (stopped_cables, still_cables)


def test_arrows_and_page_keys_move_and_do_not_quit_but_escape_does(start_sim):
    state = start_sim("extended", fresh=True, assign=True)
    robot = robot_description.load_robot("extended")
    model = KinematicModel(robot)
    _bend(state, robot, [Arc(0.22, 2.0, 0.3), Arc(0.22, 2.5, 1.2)])
    jog = JogInPty("--arm", "--step", "3")
    try:
        jog.wait_ready()
        with connect(state) as link:
            start, _ = _fresh_tip(link, model)
            for key in (b"\x1b[C", b"\x1b[A", b"\x1bOC", b"\x1b[5~", b"\x1b[6~", b"\x1b[D"):
                jog.send(key)
                time.sleep(0.4)
                assert jog.process.poll() is None, jog.finish()
            time.sleep(1.0)
            moved, _ = _fresh_tip(link, model)
            assert jog.process.poll() is None, jog.finish()
            # right, up, right (SS3 form), page up, page down, left: net +x and +y by 3 mm each.
            assert moved[0] - start[0] == pytest.approx(0.003, abs=0.0015), (start, moved)
            assert moved[1] - start[1] == pytest.approx(0.003, abs=0.0015), (start, moved)
        jog.send(b"\x1b")  # a lone ESC quits, after the escape timeout
        summary = jog.finish()
        assert jog.process.returncode == 0, summary
        assert "quit" in jog.text()
    finally:
        if jog.process.poll() is None:
            jog.process.kill()


def test_a_tilt_key_turns_the_direction_by_the_step_keeping_the_position(start_sim):
    state = start_sim(THREE_SEGMENTS, fresh=True, assign=True)
    robot = robot_description.load_robot(THREE_SEGMENTS)
    model = KinematicModel(robot)
    _bend(state, robot, [Arc(0.22, 1.5, 0.3), Arc(0.22, 1.0, 2.0), Arc(0.22, 1.2, -1.0)])
    jog = JogInPty("--arm", "--tilt-step", "3")
    try:
        jog.wait_ready()
        with connect(state) as link:
            position, direction = _fresh_tip(link, model)
            jog.send(b"3")  # tilt mode
            time.sleep(0.3)
            positions, commanded = [], []
            jog.send(b"w")  # one tap: about the tip's own x axis
            deadline = time.monotonic() + 3.0
            while time.monotonic() < deadline:
                positions.append(_tip(link, model)[0])
                commanded.append(_tip(link, model, commanded=True)[0])
                time.sleep(0.05)
            turned_position, turned = _fresh_tip(link, model)
            _no_faults(link, jog)
        jog.send(b"q")
        summary = jog.finish()
        assert jog.process.returncode == 0, summary
    finally:
        if jog.process.poll() is None:
            jog.process.kill()
    angle = math.degrees(math.acos(np.clip(np.dot(direction, turned), -1.0, 1.0)))
    assert angle == pytest.approx(3.0, abs=0.3), angle
    drift = max(np.linalg.norm(p - position) for p in positions + [turned_position])
    commanded_drift = max(np.linalg.norm(p - position) for p in commanded)
    # The position stays within 1 mm all the way (measured; the commanded drift says how much of
    # any excess is the controllers' tracking).
    assert drift < 0.001, (drift, commanded_drift)


def test_a_key_toward_the_boundary_slides_along_it(start_sim):
    # One inextensible segment reaches only a curved surface: from straight, +x is off it at once,
    # so the tip slides along the surface toward +x (and down), never stopping at the first step.
    state = start_sim("prototype", fresh=True, assign=True)
    robot = robot_description.load_robot("prototype")
    model = KinematicModel(robot)
    with connect(state) as link:
        home_and_arm(link)
        link.disarm()
    jog = JogInPty("--arm", "--speed", "5")
    try:
        jog.wait_ready()
        with connect(state) as link:
            start, _ = _fresh_tip(link, model)
            jog.hold(b"d", 2.0)
            time.sleep(1.0)
            end, _ = _fresh_tip(link, model)
            _no_faults(link, jog)
        jog.send(b"q")
        summary = jog.finish()
        assert jog.process.returncode == 0, summary
    finally:
        if jog.process.poll() is None:
            jog.process.kill()
    assert end[0] - start[0] > 0.02, (start, end)  # slid a long way along the surface
    assert end[2] < start[2] - 0.001  # down the curved surface, as a 2-DOF segment must
    assert abs(end[1]) < 5e-4
    on_surface = model.solver.solve(end)  # every point it reached is on the workspace surface
    assert on_surface.error_m < 5e-4
    assert "sliding along the workspace boundary" in jog.text()
