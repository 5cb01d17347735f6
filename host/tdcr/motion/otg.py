"""Online trajectory generation in cable space: jerk-limited, re-targetable every tick (ruckig).

A jog changes its target whenever a key does, with no notice. Each tick the generator takes the
newest target (cable lengths and the velocity they move at) and steps the commanded state
(position, velocity, acceleration per actuator) toward it along a time-optimal profile within
every actuator's speed, acceleration and jerk limit (ruckig: Berscheid & Kroeger, RSS 2021,
pypi.org/project/ruckig), so a target that jumps or reverses is followed smoothly and never
faster than the actuators may go. Phase synchronization keeps the actuators on one straight line
in cable space where it can, so the tip follows the intended path between targets.

The output is clamped into the cable limits: a limit is never crossed on the way to a target
just inside it (braking there is the planner's job: it stops a target's velocity at a limit).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from ruckig import InputParameter, OutputParameter, Result, Ruckig, Synchronization

from tdcr.errors import MotionError

# Jerk: acceleration is reached in this time. Small enough not to slow a jog (0.05 s at
# 0.057 m/s^2 is 0.07 mm of cable), large enough to take the edge off every start and stop.
JERK_TIME = 0.05  # s
# Braking before a cable limit plans with this share of the deceleration (the rest absorbs the
# jerk-limited ramps of the stop).
_BRAKING_SHARE = 0.5


@dataclass
class CableState:
    position: np.ndarray  # m
    velocity: np.ndarray  # m/s
    acceleration: np.ndarray  # m/s^2

    @property
    def moving(self) -> bool:
        return bool(np.any(np.abs(self.velocity) > 1e-9) or np.any(np.abs(self.acceleration) > 1e-9))


class CableGenerator:
    """Steps a cable-space state toward a moving target, one fixed tick (robot seconds) at a time."""

    def __init__(self, start: np.ndarray, tick: float, speed_max: np.ndarray, acceleration_max: np.ndarray,
                 cable_min: np.ndarray, cable_max: np.ndarray, jerk_time: float = JERK_TIME):
        start = np.asarray(start, dtype=float)
        count = len(start)
        if not tick > 0:
            raise MotionError("the generator needs a positive tick")
        if np.any(np.asarray(speed_max) <= 0) or np.any(np.asarray(acceleration_max) <= 0):
            raise MotionError("actuator speed and acceleration limits must be positive")
        self.tick = tick
        self.cable_min = np.asarray(cable_min, dtype=float)
        self.cable_max = np.asarray(cable_max, dtype=float)
        self.speed_max = np.asarray(speed_max, dtype=float)
        self.acceleration_max = np.asarray(acceleration_max, dtype=float)
        self._otg = Ruckig(count, tick)
        self._input = InputParameter(count)
        self._output = OutputParameter(count)
        self._input.max_velocity = self.speed_max.tolist()
        self._input.max_acceleration = self.acceleration_max.tolist()
        self._input.max_jerk = (self.acceleration_max / jerk_time).tolist()
        self._input.synchronization = Synchronization.Phase
        self.state = CableState(start.copy(), np.zeros(count), np.zeros(count))
        self._set_current(self.state)

    def _set_current(self, state: CableState) -> None:
        self._input.current_position = state.position.tolist()
        self._input.current_velocity = state.velocity.tolist()
        self._input.current_acceleration = state.acceleration.tolist()

    def step(self, target: np.ndarray, target_velocity: np.ndarray | None = None) -> CableState:
        """The state one tick later, on the way to target (reached with target_velocity)."""
        target = np.clip(np.asarray(target, dtype=float), self.cable_min, self.cable_max)
        velocity = np.zeros_like(target) if target_velocity is None else np.asarray(target_velocity, dtype=float)
        # A target velocity at or above the limit cannot be planned to; keep a little headroom.
        velocity = np.clip(velocity, -0.9 * self.speed_max, 0.9 * self.speed_max)
        # Toward a cable limit, no faster than what can still stop there: this ruckig has no
        # position limits, and a target at a limit moving on would be reached and overrun.
        room = np.where(velocity > 0, self.cable_max - target, self.cable_min - target)
        cap = np.sqrt(np.maximum(2.0 * self.acceleration_max * _BRAKING_SHARE * np.abs(room), 0.0))
        velocity = np.sign(velocity) * np.minimum(np.abs(velocity), cap)
        self._input.target_position = target.tolist()
        self._input.target_velocity = velocity.tolist()
        self._input.target_acceleration = [0.0] * len(target)
        result = self._otg.update(self._input, self._output)
        if result not in (Result.Working, Result.Finished):
            raise MotionError(f"online trajectory generation failed ({result}) toward {target.tolist()}")
        position = np.array(self._output.new_position)
        new_velocity = np.array(self._output.new_velocity)
        new_acceleration = np.array(self._output.new_acceleration)
        clamped = (position < self.cable_min) | (position > self.cable_max)
        if np.any(clamped):
            position = np.clip(position, self.cable_min, self.cable_max)
            new_velocity[clamped] = 0.0
            new_acceleration[clamped] = 0.0
        self.state = CableState(position, new_velocity, new_acceleration)
        self._set_current(self.state)
        return self.state

    def close(self) -> None:
        """Drop the ruckig objects (the state stays readable)."""
        self._otg = self._input = self._output = None

    def hold(self, position: np.ndarray) -> None:
        """Restart at rest at position (after the controllers were told to hold there)."""
        self.state = CableState(np.asarray(position, dtype=float).copy(), np.zeros(len(position)),
                                np.zeros(len(position)))
        self._set_current(self.state)
