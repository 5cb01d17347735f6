"""Jogging: held keys move the tip continuously, re-targeted on the fly; a planner thread, an OTG, a feed.

Three parts, three threads:
- JogCommand, the one synchronized object between the keys and the planner: what the keys want
  (mode, the motion of the newest key and how long it lasts, speed, requests). The key thread
  (a terminal UI, see tdcr.cli.jog_screen) only calls its methods.
- JogPlanner, a thread: advances the wanted pose along the active motion at the jog speed,
  solves IK locally from the previous solution (continuity: never a jump to another branch), slows
  the motion to what the actuators can follow, and lets a target beyond the workspace slide along
  its boundary (the wanted pose is reset to what was reached after every step, so only the motion
  along the boundary survives). It publishes cable targets with the velocity they move at.
- JogFeed, the streamer's Feed: each tick it steps a jerk-limited online trajectory generator
  (motion.otg, ruckig) toward the newest published target, extrapolated to the tick's time, within
  every actuator's speed, acceleration and jerk limit and the cable limits. It never waits for the
  planner, so setpoints stay on time whatever IK costs.

Key timing (terminals report presses, not releases; key auto-repeat is inferred from timing):
a press starts a motion of one step (a tap moves the tip one step); the same key again within
`repeat_gap` (0.75 s: auto-repeat's first delay is 250-660 ms on X11, GNOME, macOS and the Linux
console) is the key being held, and the motion goes on as long as repeats keep coming, until
`release_after` (0.15 s: repeats come every 30-90 ms) without one. So the tip stops at most one
step (a tap) or 0.15 s of motion plus braking (a hold) after the key is let go.
"""

from __future__ import annotations

import collections
import math
import sys
import threading
import time
from dataclasses import dataclass, replace
from typing import Callable

import numpy as np

from tdcr import protocol
from tdcr.errors import MotionError
from tdcr.kinematics.chain import bends_from_cables, flatten, home_bends, unflatten
from tdcr.motion.model import KinematicModel
from tdcr.motion.otg import CableGenerator
from tdcr.motion.streamer import Feed, Progress
from tdcr.motion.trajectory import SPEED_MARGIN

MODES = ("base", "tip", "tilt", "actuator")
MODE_TITLES = {
    "base": "translate in the base frame",
    "tip": "translate in the tip frame",
    "tilt": "tilt the tip direction (position held)",
    "actuator": "one actuator (bring-up)",
}
AXES = {"+x": (0, 1.0), "-x": (0, -1.0), "+y": (1, 1.0), "-y": (1, -1.0), "+z": (2, 1.0), "-z": (2, -1.0)}
MESSAGES_KEPT = 4
MIN_SPEED_FACTOR, MAX_SPEED_FACTOR = 1 / 16, 8.0
# The planner's beat on the robot's clock. A key wakes it at once; between keys the feed
# extrapolates its targets, so a slower beat only costs CPU the streaming thread needs more.
PLAN_PERIOD = 0.05  # s
# While jogging, a thread waiting for Python's GIL gets it within this (the default 5 ms is half a
# 4x sim's setpoint lead): the streamer must never wait for the planner's arithmetic.
GIL_SWITCH_INTERVAL = 0.001  # s
# How far ahead of a published target the feed extrapolates it, at most (robot s).
EXTRAPOLATE_MAX = 0.1
# Plan the wanted motion at most at this share of the actuators' limit: the generator keeps the
# rest to catch up after a change, so the tip speed follows the jog speed instead of lagging.
FOLLOW_SHARE = 0.8
# go_to accepts the nearest reachable tip this far from the point asked for (a 1-segment robot
# reaches only a curved surface).
GOTO_TOLERANCE = 0.002  # m


@dataclass(frozen=True)
class JogSettings:
    speed: float = 0.005  # m/s, tip speed while a translate key is held
    step: float = 0.005  # m, a tap
    tilt_speed: float = math.radians(3.0)  # rad/s
    tilt_step: float = math.radians(3.0)  # rad, a tap in tilt mode
    cable_speed: float = 0.002  # m/s, actuator mode
    cable_step: float = 0.002  # m, a tap in actuator mode
    repeat_gap: float = 0.75  # s (host): the same key this soon again is the key held
    release_after: float = 0.15  # s (host): no repeat for this long and the key is let go

    def check(self) -> "JogSettings":
        for name in ("speed", "step", "tilt_speed", "tilt_step", "cable_speed", "cable_step",
                     "repeat_gap", "release_after"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise MotionError(f"jog {name.replace('_', ' ')} must be > 0, got {value}")
        if self.release_after >= self.repeat_gap:
            raise MotionError("the release time must be shorter than the repeat gap")
        return self


@dataclass(frozen=True)
class Motion:
    """The motion the newest key asks for."""

    axis: str  # "+x" .. "-z" (translate, tilt: about the tip's x / y), "+"/"-" (actuator)
    mode: str
    pressed: float  # host s of the press that started it
    until: float  # host s: repeats keep it going until then
    budget: float  # m or rad still owed to the press (a tap moves one step)


@dataclass(frozen=True)
class CommandSnapshot:
    mode: str
    actuator: int
    motion: Motion | None
    speed_factor: float
    generation: int  # changes whenever the mode, a request or the motion's start changes
    home: bool
    stop: bool
    goto: tuple | None = None  # a tip position to go to (a dashboard's move-to-point), m


class JogCommand:
    """The wanted motion, shared by the key thread and the planner under one lock."""

    def __init__(self, settings: JogSettings, actuators: int, clock: Callable[[], float] = time.monotonic,
                 can_tilt: bool = True):
        """can_tilt: False for a robot that cannot turn its tip with the position held (one
        segment: its direction follows from its position); tilt mode is then refused, not silent."""
        self.settings = settings.check()
        self.actuators = actuators
        self.can_tilt = can_tilt
        self.clock = clock
        self._lock = threading.Condition()
        self._mode = "base"
        self._actuator = 0
        self._motion: Motion | None = None
        self._last_key: tuple[str, str, float] | None = None  # (mode, axis, host s)
        self._speed_factor = 1.0
        self._generation = 0
        self._home = False
        self._stop = False
        self._goto: tuple | None = None
        self.quit = False
        self.key_times: collections.deque = collections.deque(maxlen=64)  # (host s, generation)
        self.messages: collections.deque[str] = collections.deque(["ready"], maxlen=MESSAGES_KEPT)

    # --- for the key thread --------------------------------------------------------------------

    def press(self, axis: str, now: float | None = None) -> None:
        """A motion key: a new press, or the key held (auto-repeat)."""
        now = self.clock() if now is None else now
        with self._lock:
            mode = self._mode
            if mode == "actuator" and axis not in ("+", "-"):
                axis = "+" if axis.startswith("+") else "-"
            held = (self._last_key is not None and self._last_key[:2] == (mode, axis)
                    and now - self._last_key[2] <= self.settings.repeat_gap
                    and self._motion is not None and self._motion.axis == axis)
            self._last_key = (mode, axis, now)
            if held:
                self._motion = replace(self._motion, until=now + self.settings.release_after)
            else:
                self._motion = Motion(axis, mode, now, now, self._step(mode) * self._speed_factor)
                self._generation += 1
            self.key_times.append((now, self._generation))
            self._lock.notify_all()

    def hold(self, axis: str, now: float | None = None) -> None:
        """A motion that goes on until release(): for a UI that sees presses and releases (a
        button held with the mouse), where a terminal only sees auto-repeat. As press(), a hold
        let go at once still moves one step."""
        now = self.clock() if now is None else now
        with self._lock:
            mode = self._mode
            if mode == "actuator" and axis not in ("+", "-"):
                axis = "+" if axis.startswith("+") else "-"
            if axis not in (("+", "-") if mode == "actuator" else AXES):
                raise MotionError(f"unknown jog axis {axis!r} in {mode} mode "
                                  f"(one of {', '.join(('+', '-') if mode == 'actuator' else AXES)})")
            if self._motion is not None and self._motion.axis == axis and self._motion.mode == mode:
                self._motion = replace(self._motion, until=math.inf)  # already on: keep it going
            else:
                self._motion = Motion(axis, mode, now, math.inf, self._step(mode) * self._speed_factor)
                self._generation += 1
            self._last_key = None
            self.key_times.append((now, self._generation))
            self._lock.notify_all()

    def release(self, now: float | None = None) -> None:
        """The held motion ends: the tip stops once the step owed to the press is paid (braking
        within the actuators' limits). Nothing held: nothing happens."""
        now = self.clock() if now is None else now
        with self._lock:
            if self._motion is not None and self._motion.until > now:
                self._motion = replace(self._motion, until=now)
                self._lock.notify_all()

    def update_settings(self, **changes) -> JogSettings:
        """New speeds, steps or key timing (JogSettings field names, SI units), checked; a motion
        under way goes on at the new speed. MotionError naming the field for a bad value."""
        unknown = set(changes) - set(JogSettings.__dataclass_fields__)
        if unknown:
            raise MotionError(f"unknown jog setting(s) {', '.join(sorted(unknown))} "
                              f"(one of {', '.join(JogSettings.__dataclass_fields__)})")
        with self._lock:
            self.settings = replace(self.settings, **changes).check()
            return self.settings

    def set_speed_factor(self, factor: float) -> None:
        """The jog speed and step as a multiple of the settings' (clamped to 1/16 .. 8)."""
        if not math.isfinite(factor) or factor <= 0:
            raise MotionError(f"speed factor {factor} must be a positive number")
        with self._lock:
            self._speed_factor = min(max(factor, MIN_SPEED_FACTOR), MAX_SPEED_FACTOR)
            value = self._speed_factor
        self.say(f"speed x{value:g}")

    def set_mode(self, mode: str) -> None:
        if mode not in MODES:
            raise MotionError(f"unknown jog mode {mode!r} (one of {', '.join(MODES)})")
        if mode == "tilt" and not self.can_tilt:
            self.say("no tilt mode: one segment cannot turn its tip with the position held "
                     "(its direction follows from where the tip is)")
            return
        with self._lock:
            self._mode = mode
            self._motion = None
            self._generation += 1
            self._lock.notify_all()
        self.say(f"mode: {MODE_TITLES[mode]}")

    def next_mode(self) -> None:
        modes = [m for m in MODES if m != "tilt" or self.can_tilt]
        self.set_mode(modes[(modes.index(self.mode) + 1) % len(modes)])

    def select_actuator(self, step: int) -> None:
        with self._lock:
            self._actuator = (self._actuator + step) % self.actuators
            self._motion = None
            self._generation += 1
            number = self._actuator + 1
            self._lock.notify_all()
        self.say(f"actuator {number} selected")

    def scale_speed(self, factor: float) -> None:
        with self._lock:
            self._speed_factor = min(max(self._speed_factor * factor, MIN_SPEED_FACTOR), MAX_SPEED_FACTOR)
            value = self._speed_factor
        self.say(f"speed x{value:g}")

    def go_home(self) -> None:
        with self._lock:
            self._home = True
            self._motion = None
            self._generation += 1
            self._lock.notify_all()
        self.say("moving to straight")

    def go_to(self, position) -> None:
        """Head for a tip position (m, base frame): the planner solves it near the present shape
        and the feed gets there within the actuators' speed, acceleration and jerk."""
        target = tuple(float(v) for v in position)
        if len(target) != 3 or not all(math.isfinite(v) for v in target):
            raise MotionError(f"go to {position!r}: expected 3 finite coordinates in m")
        with self._lock:
            self._goto = target
            self._motion = None
            self._generation += 1
            self._lock.notify_all()

    def set_actuator(self, index: int) -> None:
        """The actuator that actuator mode moves (0-based)."""
        if not 0 <= index < self.actuators:
            raise MotionError(f"actuator {index}: the robot has actuators 0..{self.actuators - 1}")
        with self._lock:
            self._actuator = index
            self._motion = None
            self._generation += 1
            self._lock.notify_all()

    def stop(self) -> None:
        with self._lock:
            self._stop = True
            self._motion = None
            self._generation += 1
            self._lock.notify_all()

    def request_quit(self) -> None:
        with self._lock:
            self.quit = True
            self._motion = None
            self._lock.notify_all()

    def say(self, message: str) -> None:
        with self._lock:
            self.messages.append(message)

    # --- for the planner -----------------------------------------------------------------------

    def snapshot(self) -> CommandSnapshot:
        with self._lock:
            snap = CommandSnapshot(self._mode, self._actuator, self._motion, self._speed_factor, self._generation,
                                   self._home, self._stop, self._goto)
            self._home = self._stop = False
            self._goto = None
            return snap

    def consume(self, motion: Motion, amount: float, now: float) -> bool:
        """The planner moved `amount` (m or rad) for this motion: pay it from the tap's budget.
        Returns whether the motion is still on (budget left or the key still held)."""
        with self._lock:
            if self._motion is None or self._motion.pressed != motion.pressed or self._motion.axis != motion.axis:
                return False
            budget = max(self._motion.budget - amount, 0.0)
            self._motion = replace(self._motion, budget=budget)
            if budget <= 0.0 and now >= self._motion.until:
                self._motion = None  # let go (or a tap done)
                return False
            return True

    def wait(self, timeout: float) -> None:
        with self._lock:
            self._lock.wait(timeout)

    @property
    def mode(self) -> str:
        with self._lock:
            return self._mode

    @property
    def speed_factor(self) -> float:
        with self._lock:
            return self._speed_factor

    def _step(self, mode: str) -> float:
        return {"tilt": self.settings.tilt_step, "actuator": self.settings.cable_step}.get(mode, self.settings.step)

    def rate(self, mode: str, factor: float) -> float:
        s = self.settings
        return {"tilt": s.tilt_speed, "actuator": s.cable_speed}.get(mode, s.speed) * factor


@dataclass(frozen=True)
class PlannedTarget:
    """What the planner publishes: cables and their velocity at a robot time, and how it got there."""

    cables: np.ndarray
    velocity: np.ndarray
    robot_time: float
    generation: int
    position: np.ndarray  # tip position the cables give
    direction: np.ndarray  # tip z axis
    boundary: str = ""  # why the last step stopped short of the wanted pose ('' when it did not)
    slowed: bool = False  # the jog speed was more than the actuators can follow here


class RobotClock:
    """Robot time from host time, as the streamer last sampled it (robot s = scale x host s)."""

    def __init__(self, scale: float = 1.0, host_clock: Callable[[], float] = time.monotonic):
        self.scale = scale
        self.host_clock = host_clock
        self.robot = 0.0
        self.host = host_clock()
        self._lock = threading.Lock()

    def mark(self, robot_time: float) -> None:
        with self._lock:
            self.robot, self.host = robot_time, self.host_clock()

    def now(self) -> float:
        with self._lock:
            return self.robot + (self.host_clock() - self.host) * self.scale


class JogPlanner:
    """The planning thread: wanted pose -> IK -> cable targets (see the module docstring)."""

    def __init__(self, model: KinematicModel, command: JogCommand, start_cables: np.ndarray, clock: RobotClock,
                 speed_scale: float = 1.0):
        self.model = model
        self.command = command
        self.clock = clock
        self.solver = model.solver
        self.limits = self.solver.limits
        self.cable_speed_limit = model.speed_max * SPEED_MARGIN * speed_scale
        self.dof = len(self.limits.free)
        self.q = self._joints(start_cables)
        self.cables = np.array(self.solver.model.cables(self.q))
        self._set_wanted_from_q()
        self._published = PlannedTarget(self.cables.copy(), np.zeros(len(self.cables)), clock.now(), 0,
                                        self.position.copy(), self.direction.copy())
        self._lock = threading.Lock()
        self._generation = -1
        self._last_time = clock.now()
        self._thread: threading.Thread | None = None
        self._running = False
        self.error: BaseException | None = None
        self.solve_times: collections.deque = collections.deque(maxlen=200)  # host s per IK solve
        self.commanded: Callable[[], np.ndarray] = lambda: self.cables  # where the robot is told to be

    # --- state ---------------------------------------------------------------------------------

    def _joints(self, cables: np.ndarray) -> list[float]:
        try:
            q = flatten(bends_from_cables(self.model.robot, list(map(float, cables))))
        except ValueError:
            q = flatten(home_bends(self.model.robot))
        return self.solver._feasible_start(q)

    def _set_wanted_from_q(self) -> None:
        p, r, _, _ = self.solver.model.pose(self.q, with_jacobian=False)
        self.position = np.array(p)
        self.direction = np.array([r[2], r[5], r[8]])
        self.rotation = np.array(r).reshape(3, 3)
        self.wanted_position = self.position.copy()
        self.wanted_direction = self.direction.copy()

    @property
    def published(self) -> PlannedTarget:
        with self._lock:
            return self._published

    def _publish(self, velocity: np.ndarray, now: float, generation: int, boundary: str = "",
                 slowed: bool = False) -> None:
        target = PlannedTarget(self.cables.copy(), velocity, now, generation, self.position.copy(),
                               self.direction.copy(), boundary, slowed)
        with self._lock:
            self._published = target

    # --- thread --------------------------------------------------------------------------------

    def start(self) -> None:
        self._running = True
        self._thread = threading.Thread(target=self._run, name="jog-planner", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._running = False
        self.command.wait(0.0)
        with self.command._lock:
            self.command._lock.notify_all()
        if self._thread is not None:
            self._thread.join(timeout=2.0)

    def _run(self) -> None:
        try:
            while self._running and not self.command.quit:
                self.step()
                self.command.wait(PLAN_PERIOD / max(self.clock.scale, 1e-9))
        except BaseException as exc:  # the feed sees it and stops the stream
            self.error = exc

    # --- one planning step ---------------------------------------------------------------------

    def step(self) -> None:
        now = self.clock.now()
        dt = min(max(now - self._last_time, 0.0), 2 * PLAN_PERIOD)
        self._last_time = now
        snap = self.command.snapshot()
        if snap.generation != self._generation:
            self._generation = snap.generation
            if snap.mode != "tilt" or snap.motion is None:
                # A new key, mode or request starts from where the planner is now.
                self.wanted_position, self.wanted_direction = self.position.copy(), self.direction.copy()
        if snap.stop:
            # Stop where the robot is told to be now, not at the target it was heading for.
            self.cables = np.asarray(self.commanded(), dtype=float).copy()
            self.q = self._joints(self.cables)
            self._set_wanted_from_q()
            self._publish(np.zeros(len(self.cables)), now, snap.generation)
            return
        if snap.home:
            self.q = flatten(home_bends(self.model.robot))
            self.cables = np.array(self.solver.model.cables(self.q))
            self._set_wanted_from_q()
            self._publish(np.zeros(len(self.cables)), now, snap.generation)
            return
        if snap.goto is not None:
            outcome = self.model.solve(np.array(snap.goto), near_cables=self.cables)
            if not outcome.reachable and outcome.error > GOTO_TOLERANCE:
                self.command.say(outcome.reason(snap.goto))
            else:
                self.cables = outcome.cables.copy()
                self.q = self._joints(self.cables)
                self._set_wanted_from_q()
                self.command.say("moving to (" + ", ".join(f"{v:.4f}" for v in self.position) + ") m")
            self._publish(np.zeros(len(self.cables)), now, snap.generation)
            return
        motion = snap.motion
        if motion is None or dt <= 0.0:
            self._publish(np.zeros(len(self.cables)), now, snap.generation)
            return
        rate = self.command.rate(motion.mode, snap.speed_factor)
        host_now = self.command.clock()
        amount = rate * dt
        if host_now >= motion.until:  # not held (any more): only the tap's budget is left
            amount = min(amount, motion.budget)
        if amount <= 0.0:
            self.command.consume(motion, 0.0, host_now)
            self._publish(np.zeros(len(self.cables)), now, snap.generation)
            return
        started = time.perf_counter()
        if motion.mode == "actuator":
            moved, boundary, slowed = self._step_actuator(snap.actuator, motion.axis, amount)
        else:
            moved, boundary, slowed = self._step_pose(motion, amount, dt)
        self.solve_times.append(time.perf_counter() - started)
        velocity = (self.cables - self._published.cables) / dt if dt > 0 else np.zeros(len(self.cables))
        if boundary:
            velocity = np.where(np.abs(velocity) < 1e-12, 0.0, velocity)
        still_on = self.command.consume(motion, moved if not boundary else amount, host_now)
        if not still_on:
            velocity = np.zeros(len(self.cables))  # the last target of the motion: arrive at rest
        self._publish(velocity, now, snap.generation, boundary, slowed)

    def _step_actuator(self, actuator: int, axis: str, amount: float):
        """Actuator mode: one cable longer or shorter, within its limits (no IK: bring-up)."""
        cables = self.cables.copy()
        sign = 1.0 if axis == "+" else -1.0
        lo, hi = self.model.cable_min[actuator], self.model.cable_max[actuator]
        wanted = cables[actuator] - sign * amount  # "+" pulls: the cable gets shorter
        cables[actuator] = min(max(wanted, lo), hi)
        boundary = "" if lo <= wanted <= hi else f"actuator {actuator + 1} at the end of its stroke"
        moved = abs(cables[actuator] - self.cables[actuator])
        self.cables = cables
        try:
            self.q = self._joints(cables)
        except MotionError:
            pass
        p, r, _, _ = self.solver.model.pose(self.q, with_jacobian=False)
        self.position, self.direction = np.array(p), np.array([r[2], r[5], r[8]])
        self.rotation = np.array(r).reshape(3, 3)
        return moved, boundary, False

    def _step_pose(self, motion: Motion, amount: float, dt: float):
        index, sign = AXES[motion.axis]
        if motion.mode == "tilt":
            # Turn the wanted direction about the tip's own x or y axis (index 0 / 1).
            axis = self.rotation[:, 0 if index == 0 else 1] * sign
            wanted_position = self.wanted_position
            wanted_direction = _rotate(self.wanted_direction, axis, amount)
            exact = "position"
        else:
            unit = np.zeros(3)
            unit[index] = sign
            if motion.mode == "tip":
                unit = self.rotation @ unit
            wanted_position = self.wanted_position + amount * unit
            wanted_direction = self.wanted_direction
            exact = "position"
        q_new, reached, error = self._solve(wanted_position, wanted_direction, motion.mode, exact)
        cables_new = np.array(self.solver.model.cables(q_new))
        need = np.max(np.abs(cables_new - self.cables) / np.maximum(self.cable_speed_limit * FOLLOW_SHARE * dt, 1e-15))
        slowed = need > 1.0
        fraction = 1.0
        if slowed:
            # Faster than the actuators can follow: take the part of the step they can.
            fraction = 1.0 / need
            q_new = [a + fraction * (b - a) for a, b in zip(self.q, q_new)]
            if not self.limits.feasible(q_new):
                q_new = self.limits.toward_feasible(self.q, q_new)
            cables_new = np.array(self.solver.model.cables(q_new))
        self.q = q_new
        self.cables = cables_new
        p, r, _, _ = self.solver.model.pose(self.q, with_jacobian=False)
        self.position, self.direction = np.array(p), np.array([r[2], r[5], r[8]])
        self.rotation = np.array(r).reshape(3, 3)
        boundary = ""
        if error:
            boundary = error
        # Slide: what could not be reached is dropped, so only the motion along the boundary stays.
        if motion.mode == "tilt":
            self.wanted_direction = self.direction.copy() if (boundary or slowed) else wanted_direction
            if boundary and np.linalg.norm(self.position - self.wanted_position) > 1e-6:
                self.wanted_position = self.position.copy()
        else:
            self.wanted_position = self.position.copy() if (boundary or slowed) else wanted_position
        return amount * fraction, boundary, slowed

    def _solve(self, position, direction, mode, exact):
        """Local IK from the present joints; (q, reached, '' or why not reached)."""
        initial = unflatten(self.q)
        keep_direction = mode != "tilt" and self.dof >= 5
        if mode == "tilt" or keep_direction:
            result = self.solver.solve_pose(position, direction=direction, exact=exact, initial=initial,
                                            local=True, tolerance=1e-6, angle_tolerance=1e-6)
            if not result.reachable:
                if result.error_m > 1e-6:
                    why = "position out of reach: sliding along the workspace boundary"
                else:
                    why = "direction out of reach here: turning as far as the robot can"
                if mode != "tilt" and result.error_m <= 1e-6:
                    why = ""  # translating with the direction only as close as it gets: fine
                return flatten(result.bends), result, why
            return flatten(result.bends), result, ""
        result = self.solver.solve(position, initial=initial, local=True, tolerance=1e-6)
        why = "" if result.reachable else "out of reach: sliding along the workspace boundary"
        return flatten(result.bends), result, why


def _rotate(vector: np.ndarray, axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues: vector turned about a unit axis."""
    axis = axis / np.linalg.norm(axis)
    return (vector * math.cos(angle) + np.cross(axis, vector) * math.sin(angle)
            + axis * np.dot(axis, vector) * (1.0 - math.cos(angle)))


class JogFeed(Feed):
    """The setpoint feed of a jog: each tick the OTG steps toward the planner's newest target."""

    def __init__(self, model: KinematicModel, command: JogCommand, planner: JogPlanner, tick: float,
                 start_cables: np.ndarray, speed_scale: float = 1.0):
        self.model = model
        self.command = command
        self.planner = planner
        self.tick = tick
        self.generator = CableGenerator(
            np.clip(np.asarray(start_cables, dtype=float), model.cable_min, model.cable_max), tick,
            model.speed_max * SPEED_MARGIN * speed_scale, model.acceleration_max * speed_scale,
            model.cable_min, model.cable_max)
        self.measured: np.ndarray | None = None
        self.last_sent: np.ndarray = self.generator.state.position.copy()
        self.sent_log: collections.deque = collections.deque(maxlen=4096)  # (host s, robot s, cables)
        self._last_time: float | None = None

    def sample(self, robot_time: float):
        self.planner.clock.mark(robot_time)
        if self._last_time is not None and robot_time <= self._last_time:
            state = self.generator.state
            return state.position.copy(), state.velocity.copy()
        target = self.planner.published
        ahead = min(max(robot_time - target.robot_time, 0.0), EXTRAPOLATE_MAX)
        goal = target.cables + target.velocity * ahead
        if self._last_time is None:
            state = self.generator.state  # the first tick holds where the robot is
        else:
            state = self.generator.step(goal, target.velocity)
        self._last_time = robot_time
        self.last_sent = state.position.copy()
        self.sent_log.append((self.planner.clock.host_clock(), robot_time, self.last_sent))
        return state.position.copy(), state.velocity.copy()

    def done(self, robot_now: float, measured):
        self.measured = measured
        if self.planner.error is not None:
            raise MotionError(f"jog planner failed: {self.planner.error}")
        return self.command.quit

    def progress(self, robot_time, lengths, measured):
        return Progress(0.0, robot_time, lengths, measured, self.planner.published.position)

    @property
    def moving(self) -> bool:
        return self.generator.state.moving


@dataclass(frozen=True)
class JogView:
    """Everything the jog screen shows, gathered at once."""

    mode: str
    actuator: int
    speed_factor: float
    settings: JogSettings
    commanded_tip: np.ndarray | None
    commanded_direction: np.ndarray | None
    target_tip: np.ndarray
    target_direction: np.ndarray
    measured_tip: np.ndarray | None
    measured_direction: np.ndarray | None
    commanded_cables: np.ndarray
    measured_cables: np.ndarray | None
    moving: bool
    motion: str  # the active key's motion in words, '' when none
    boundary: str
    slowed: bool
    nearest_limit: str
    controllers: list[str]
    messages: list[str]


class JogSession:
    """A jog, as a library: the command object, the planner and the feed for one robot.

    Usage: session = JogSession(model, start_cables, tick=1/rate, time_scale=streamer.time_scale());
    session.start(); streamer.stream(session.feed); session.close(). Keys call session.command.
    """

    def __init__(self, model: KinematicModel, start_cables: np.ndarray, tick: float, time_scale: float = 1.0,
                 settings: JogSettings | None = None, speed_scale: float = 1.0,
                 controllers: Callable[[], list[str]] = lambda: [],
                 host_clock: Callable[[], float] = time.monotonic):
        if not (math.isfinite(speed_scale) and 0 < speed_scale <= 1):
            raise MotionError(f"speed scale {speed_scale} must be in (0, 1]: 1 = the actuators' rated speed")
        self.model = model
        self.settings = (settings or JogSettings()).check()
        self.command = JogCommand(self.settings, model.actuator_count, host_clock,
                                  can_tilt=model.segment_count >= 2)
        self.clock = RobotClock(time_scale, host_clock)
        # The seed table is built before streaming, not at the first key (0.5 s on 3 segments).
        model.prepare_ik()
        self.planner = JogPlanner(model, self.command, np.asarray(start_cables, dtype=float), self.clock, speed_scale)
        self.feed = JogFeed(model, self.command, self.planner, tick, start_cables, speed_scale)
        self.planner.commanded = lambda: self.feed.last_sent
        self.controllers = controllers

    def start(self) -> None:
        self._switch_interval = sys.getswitchinterval()
        sys.setswitchinterval(min(self._switch_interval, GIL_SWITCH_INTERVAL))
        self.planner.start()

    def close(self) -> None:
        self.command.request_quit()
        self.planner.stop()
        self.feed.generator.close()  # ruckig's objects go now, not at interpreter exit
        if getattr(self, "_switch_interval", None) is not None:
            sys.setswitchinterval(self._switch_interval)
            self._switch_interval = None

    def view(self) -> JogView:
        """A consistent picture for the screen (key thread: FK of the cables, no IK)."""
        target = self.planner.published
        commanded = self.feed.last_sent
        measured = self.feed.measured
        commanded_tip = commanded_direction = measured_tip = measured_direction = None
        try:
            frame = self.model.tip_frame_from_cables(commanded)
            commanded_tip, commanded_direction = frame[:3, 3], frame[:3, 2]
        except MotionError:
            pass
        if measured is not None:
            try:
                frame = self.model.tip_frame_from_cables(measured)
                measured_tip, measured_direction = frame[:3, 3], frame[:3, 2]
            except MotionError:
                pass
        with self.command._lock:
            motion = self.command._motion
            mode, actuator, factor = self.command._mode, self.command._actuator, self.command._speed_factor
            messages = list(self.command.messages)
        words = ""
        if motion is not None:
            held = self.command.clock() < motion.until
            what = (f"actuator {actuator + 1} {'pull' if motion.axis == '+' else 'release'}"
                    if motion.mode == "actuator" else
                    f"tilt about tip {motion.axis[1]} {motion.axis[0]}" if motion.mode == "tilt" else
                    f"{motion.axis} ({'tip' if motion.mode == 'tip' else 'base'} frame)")
            words = f"{what}, {'held' if held else 'one step'}"
        return JogView(mode, actuator, factor, self.command.settings, commanded_tip, commanded_direction,
                       target.position, target.direction, measured_tip, measured_direction, commanded,
                       measured, self.feed.moving, words, target.boundary, target.slowed,
                       nearest_limit(self.model, self.planner.solver, target.cables), self.controllers(), messages)


def nearest_limit(model: KinematicModel, solver, cables: np.ndarray) -> str:
    """The limit the commanded shape is closest to, in words: stroke margin or curvature share."""
    stroke_margin = np.minimum(cables - model.cable_min, model.cable_max - cables)
    j = int(np.argmin(stroke_margin))
    words = f"actuator {j + 1}: {stroke_margin[j] * 1000:.1f} mm from the end of its stroke"
    try:
        bends = bends_from_cables(model.robot, list(map(float, cables)))
    except ValueError:
        return words
    shares = [math.hypot(b.u, b.v) / (seg.max_curvature * b.s) for b, seg in zip(bends, model.robot.segments)]
    k = int(np.argmax(shares))
    # Compare like with like: the share of the stroke left against the share of curvature left.
    stroke = model.robot.actuator.stroke
    if 1.0 - shares[k] < stroke_margin[j] / (0.5 * stroke):
        words = f"segment {k + 1}: at {100 * shares[k]:.0f} % of its maximum curvature"
    return words


def controller_lines(link) -> list[str]:
    """One line per controller: name, state and fault names (for the jog screen and status)."""
    from tdcr.link import state_name
    lines = []
    for controller in link.controllers:
        flags = link.fault_flags(controller)
        faults = ", ".join(protocol.fault_names(flags)) or "none"
        lines.append(f"{controller.name}: {state_name(link.state(controller))}   faults: {faults}")
    return lines
