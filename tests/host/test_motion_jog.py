"""The jog off-line: key decoding, key timing, and the planner + OTG feed driven tick by tick on a simulated
clock: held keys, taps, reversal, tilt, the workspace boundary, one actuator, limits."""

from __future__ import annotations

import math
import pathlib

import numpy as np
import pytest

from tdcr.errors import MotionError
from tdcr.kinematics import Arc
from tdcr.kinematics.ik import seeds as seeds_module
from tdcr.motion import KinematicModel
from tdcr.motion.jog import JogCommand, JogSession, JogSettings
from tdcr.motion.jog_keys import KeyDecoder
from tdcr.motion.trajectory import SPEED_MARGIN
from tdcr.robot import load_robot

THREE_SEGMENTS = pathlib.Path(__file__).parents[1] / "system" / "three_segments.toml"
TICK = 0.02  # s, the streamer's default 50 Hz
REPEAT_DELAY, REPEAT_EVERY = 0.5, 1 / 30  # a typical terminal's auto-repeat


# --- keys --------------------------------------------------------------------------------------


def test_escape_sequences_decode_to_keys():
    d = KeyDecoder()
    assert d.feed(b"\x1b[A\x1b[B\x1b[C\x1b[D\x1bOA\x1b[5~\x1b[6~\x1b[1;5C\x1b[H\x1b[4~x", 0.0) == [
        "up", "down", "right", "left", "up", "pageup", "pagedown", "right", "home", "end", "x"]
    assert d.feed(b" \r\t\x7f", 0.0) == [" ", "enter", "tab", "backspace"]


def test_a_lone_escape_is_a_key_only_after_the_timeout_and_an_arrow_never_is():
    d = KeyDecoder(escape_timeout=0.1)
    assert d.feed(b"\x1b", 1.0) == [] and d.flush(1.05) == [] and d.deadline() == pytest.approx(1.1)
    assert d.flush(1.1) == ["esc"]
    # An arrow split over two reads inside the timeout is an arrow.
    assert d.feed(b"\x1b", 2.0) == [] and d.feed(b"[", 2.03) == [] and d.feed(b"A", 2.06) == ["up"]
    assert d.flush(3.0) == []
    # A sequence whose end never comes is dropped, not taken for ESC.
    assert d.feed(b"\x1b[1;", 4.0) == [] and d.flush(4.2) == ["unknown"]
    # ESC then an arrow at once; Alt+key; UTF-8 split across reads.
    assert d.feed(b"\x1b\x1b[D", 5.0) == ["esc", "left"]
    assert d.feed(b"\x1bq", 6.0) == ["alt-q"]
    assert d.feed("é".encode()[:1], 7.0) == [] and d.feed("é".encode()[1:], 7.0) == ["é"]


def test_key_timing_tap_hold_and_release():
    host = [0.0]
    command = JogCommand(JogSettings(), 3, clock=lambda: host[0])
    command.press("+x")
    tap = command.snapshot().motion
    assert tap.axis == "+x" and tap.budget == pytest.approx(0.005) and tap.until == 0.0
    host[0] = 0.5  # the first auto-repeat
    command.press("+x")
    held = command.snapshot()
    assert held.motion.pressed == 0.0 and held.motion.until == pytest.approx(0.65)
    generation = held.generation
    host[0] = 0.53
    command.press("+x")
    assert command.snapshot().generation == generation  # a repeat is not a new motion
    # Let go: no repeat for release_after; the motion ends once its budget is paid.
    assert command.consume(command.snapshot().motion, 0.005, now=0.6)  # still held until 0.68
    assert not command.consume(command.snapshot().motion, 0.0, now=0.7)
    assert command.snapshot().motion is None
    # Another key starts a new motion at once; a key again after the repeat gap is a new tap.
    command.press("-y")
    assert command.snapshot().motion.axis == "-y"
    host[0] = 2.0
    command.press("-y")
    assert command.snapshot().motion.pressed == 2.0


# --- the jog on a simulated clock ------------------------------------------------------------------


class Sim:
    """The streamer's loop without a link: each tick the feed is sampled and the planner steps."""

    def __init__(self, robot, arcs=None, settings=None, speed_scale=1.0):
        self.host = 0.0
        self.model = KinematicModel(robot)
        start = self.model.cables_from_arcs(arcs) if arcs else self.model.home_cables()
        self.session = JogSession(self.model, start, TICK, settings=settings, speed_scale=speed_scale,
                                  host_clock=lambda: self.host)
        self.command = self.session.command
        self.t = 0.0
        self.sent = [start.copy()]
        self.times = [0.0]
        self.session.feed.sample(0.0)

    def run(self, seconds, key=None, hold=0.0, presses=()):
        """Run `seconds`; `key` pressed at the start and auto-repeated for `hold` s; extra (time, key)."""
        events = []
        if key is not None:
            events.append((self.t, key))
            t = self.t + REPEAT_DELAY
            while t < self.t + hold:
                events.append((t, key))
                t += REPEAT_EVERY
        events += [(self.t + dt, k) for dt, k in presses]
        events.sort()
        end = self.t + seconds
        while self.t < end - 1e-9:
            self.t += TICK
            self.host = self.t
            while events and events[0][0] <= self.t:
                self.command.press(events.pop(0)[1], now=events and events[0][0] or self.t)
            self.session.planner.step()
            lengths, _ = self.session.feed.sample(self.t)
            self.sent.append(lengths.copy())
            self.times.append(self.t)

    def tips(self):
        return np.array([self.model.tip_from_cables(c) for c in self.sent])

    def tip(self):
        return self.model.tip_from_cables(self.sent[-1])

    def direction(self):
        return self.model.tip_frame_from_cables(self.sent[-1])[:3, 2]


def _check_actuator_limits(sim):
    sent = np.array(sim.sent)
    velocity = np.diff(sent, axis=0) / TICK
    acceleration = np.diff(velocity, axis=0) / TICK
    assert np.all(np.abs(velocity) <= sim.model.speed_max * SPEED_MARGIN * (1 + 1e-6))
    # Finite differences of a jerk-limited profile stay within the limit (a tick of jerk at most).
    assert np.all(np.abs(acceleration) <= sim.model.acceleration_max * 1.05)
    assert np.all(sent >= sim.model.cable_min - 1e-12) and np.all(sent <= sim.model.cable_max + 1e-12)


BENT = [Arc(0.22, 2.0, 0.3), Arc(0.22, 2.5, 1.2)]


def test_a_held_key_moves_the_tip_at_the_jog_speed_and_release_stops_it_within_a_step():
    sim = Sim(load_robot("extended"), BENT)
    start = sim.tip()
    sim.run(4.0, "+x", hold=3.0)
    tips = sim.tips()
    times = np.array(sim.times)
    steady = (times > 1.0) & (times < 2.9)
    speeds = np.linalg.norm(np.diff(tips[steady], axis=0), axis=1) / TICK
    assert np.mean(speeds) == pytest.approx(0.005, rel=0.05), np.mean(speeds)
    # Along +x while it moves: the targets keep y and z; the generator's cable-space path between
    # them and its start bend the line by a fraction of a millimetre.
    assert np.max(np.abs(tips[:, 1:] - start[1:])) < 5e-4
    released = tips[np.searchsorted(times, 3.0 - REPEAT_EVERY)]
    final = tips[-1]
    assert 0 < final[0] - released[0] <= 0.005  # within one step of where the key was let go
    assert np.linalg.norm(tips[-1] - tips[-10]) < 1e-6  # and still
    assert not sim.session.feed.moving
    _check_actuator_limits(sim)


def test_a_tap_moves_one_step():
    sim = Sim(load_robot("extended"), BENT)
    start = sim.tip()
    sim.run(2.5, "-y")
    moved = sim.tip() - start
    assert moved[1] == pytest.approx(-0.005, abs=2e-4) and abs(moved[0]) < 1e-4


def test_a_new_key_retargets_without_stopping():
    sim = Sim(load_robot("extended"), BENT)
    sim.run(1.5, "+x", hold=1.5)
    sim.run(1.5, "+y", hold=1.5)
    tips = sim.tips()
    switch = int(1.5 / TICK)
    speeds = np.linalg.norm(np.diff(tips, axis=0), axis=1) / TICK
    # Around the switch the tip keeps moving (no stop between the keys), turning a 90 degree corner
    # within the actuators' acceleration: it slows there, it does not stop.
    assert np.min(speeds[switch - 3:switch + 10]) > 0.001
    assert tips[-1][1] - tips[switch][1] > 0.004
    _check_actuator_limits(sim)


def test_tilt_turns_the_direction_by_the_step_keeping_the_position():
    sim = Sim(load_robot(str(THREE_SEGMENTS)), [Arc(0.22, 1.0, 0.3)] * 3)
    sim.command.set_mode("tilt")
    position, direction = sim.tip(), sim.direction()
    sim.run(2.5, "+x")  # a tap: one tilt step about the tip's x axis
    turned = math.acos(np.clip(np.dot(sim.direction(), direction), -1, 1))
    assert turned == pytest.approx(math.radians(3.0), rel=0.02)
    assert np.max(np.linalg.norm(sim.tips() - position, axis=1)) < 1e-3
    _check_actuator_limits(sim)


def test_a_key_toward_the_boundary_slides_along_it():
    # 1 inextensible segment: the tip lives on a curved surface; +x from straight is off it at once.
    sim = Sim(load_robot("prototype"))
    sim.run(4.0, "+x", hold=4.0)
    tips = sim.tips()
    assert tips[-1][0] > 0.01  # it went along the surface, toward +x
    assert abs(tips[-1][1]) < 1e-4
    view = sim.session.view()
    assert "boundary" in view.boundary
    # Every target stays on the reachable surface: a cable set of the model.
    _check_actuator_limits(sim)


def test_a_key_into_a_stroke_limit_stops_there():
    sim = Sim(load_robot("prototype"), settings=JogSettings(cable_speed=0.005))
    sim.command.set_mode("actuator")
    sim.command.select_actuator(1)  # actuator 2
    start = sim.sent[-1].copy()
    sim.run(20.0, "+", hold=20.0)  # pull until the stroke ends (75 mm from home at 5 mm/s)
    end = sim.sent[-1]
    assert end[1] == pytest.approx(sim.model.cable_min[1], abs=1e-9)
    assert np.allclose(end[[0, 2]], start[[0, 2]])
    assert "stroke" in sim.session.view().boundary
    _check_actuator_limits(sim)


def test_stop_and_home():
    sim = Sim(load_robot("extended"), BENT)
    sim.run(1.2, "+x", hold=5.0)
    sim.command.stop()
    before = sim.tip()
    sim.run(0.5)
    assert np.linalg.norm(sim.tip() - before) < 0.0015  # braking only
    sim.command.go_home()
    sim.run(30.0)
    assert np.allclose(sim.sent[-1], sim.model.home_cables(), atol=1e-9)
    _check_actuator_limits(sim)


def test_the_ik_seed_table_is_built_before_streaming_not_at_the_first_key(monkeypatch):
    built = []
    original = seeds_module.SeedTable.__init__

    def counting_init(self, *args, **kwargs):
        built.append(1)
        original(self, *args, **kwargs)

    monkeypatch.setattr(seeds_module.SeedTable, "__init__", counting_init)
    sim = Sim(load_robot(str(THREE_SEGMENTS)))
    assert built == [1]
    sim.run(0.5, "+x")
    assert built == [1]


def test_a_calibrated_robot_jogs_in_its_calibrated_model():
    # A calibration (tdcr.calibration: other lengths, cable offsets, stretch) changes every cable
    # length a tip needs; the jog plans, limits and stops in that model, not the nominal one.
    from calibration_synthetic import calibrated

    nominal = load_robot("extended")
    robot = calibrated(nominal, seed=2, stretch=0.25, spec="stretch")[2]
    sim = Sim(robot, [Arc(seg.length, arc.kappa, arc.phi) for seg, arc in zip(robot.segments, BENT)])
    start = sim.tip()
    sim.run(4.0, "+x", hold=2.0)
    moved = sim.tip() - start
    assert moved[0] > 0.008 and np.max(np.abs(moved[1:])) < 1e-5  # along +x in the calibrated model
    planner = sim.session.planner
    assert np.linalg.norm(sim.tip() - planner.position) < 1e-6  # the cables sent are the planned ones
    assert not sim.session.feed.moving
    # The nominal model would put the same cables centimetres away: the calibration was used.
    assert np.linalg.norm(KinematicModel(nominal).tip_from_cables(sim.sent[-1]) - sim.tip()) > 0.01
    _check_actuator_limits(sim)


def test_a_ui_holds_and_releases_a_motion_explicitly():
    # A dashboard button sees its release, where a terminal only sees auto-repeat: hold() goes on
    # until release(), with no repeats; a click (released at once) still moves one step.
    sim = Sim(load_robot("extended"), BENT)
    start = sim.tip()
    sim.command.hold("+x", now=sim.t)
    sim.run(2.0)
    sim.command.release(now=sim.t)
    released = sim.tip()
    sim.run(1.5)
    assert released[0] - start[0] == pytest.approx(0.005 * 2.0, rel=0.1)  # no repeats needed
    assert 0 <= sim.tip()[0] - released[0] < 0.002  # braking only: the step was paid long ago
    assert not sim.session.feed.moving
    sim.command.set_speed_factor(0.5)
    before = sim.tip()
    sim.command.hold("-y", now=sim.t)
    sim.command.release(now=sim.t)
    sim.run(2.5)
    assert sim.tip()[1] - before[1] == pytest.approx(-0.0025, abs=2e-4)  # one step, at half the factor
    with pytest.raises(MotionError, match="unknown jog axis"):
        sim.command.hold("+q")
    with pytest.raises(MotionError, match="speed factor"):
        sim.command.set_speed_factor(0.0)
    # Settings change on the fly (a UI's step field): a click now moves the new step.
    sim.command.set_speed_factor(1.0)
    assert sim.command.update_settings(step=0.002).step == 0.002
    before = sim.tip()
    sim.command.hold("+y", now=sim.t)
    sim.command.release(now=sim.t)
    sim.run(2.0)
    assert sim.tip()[1] - before[1] == pytest.approx(0.002, abs=2e-4)
    assert sim.session.view().settings.step == 0.002
    with pytest.raises(MotionError, match="unknown jog setting"):
        sim.command.update_settings(sped=1.0)
    with pytest.raises(MotionError, match="jog speed must be > 0"):
        sim.command.update_settings(speed=-1.0)
    assert sim.command.settings.speed == 0.005  # a refused change changes nothing
    _check_actuator_limits(sim)


def test_tilt_mode_is_refused_aloud_on_a_robot_that_cannot_tilt():
    """One segment's direction follows from its tip position: tilt with the position held cannot
    be done, so the mode is refused with a message (1-4 keys) and skipped by Tab, never a silent
    mode whose keys do nothing."""
    command = JogCommand(JogSettings(), 3, clock=lambda: 0.0, can_tilt=False)
    command.set_mode("tilt")
    assert command.mode == "base" and "no tilt mode" in command.messages[-1]
    seen = []
    for _ in range(4):
        command.next_mode()
        seen.append(command.mode)
    assert "tilt" not in seen and set(seen) == {"base", "tip", "actuator"}
    two_segments = JogCommand(JogSettings(), 6, clock=lambda: 0.0)
    two_segments.set_mode("tilt")
    assert two_segments.mode == "tilt"
