"""Time-parameterized cable trajectories within every actuator's speed limit; the slowest sets the pace.

Every trajectory maps time t (s on the robot's clock, 0..duration) to all cable lengths at once,
so all segments start and finish together. Paths (a joint-space move, or a straight tip line
through IK) are time-scaled by a smooth profile; recorded waypoints keep their own times.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from tdcr.errors import MotionError
from tdcr.motion.model import KinematicModel

# Plan at this fraction of the rated speed: the controller rejects setpoints above its limit,
# and clock-rate estimates and interpolation may add a little.
SPEED_MARGIN = 0.95
LINE_STEP = 0.002  # m between IK points along a straight tip line
# Largest cable change between neighbouring line points, per m of tip step: well above what a
# smooth path needs (about tendon radius / bend radius), well below a branch switch.
JUMP_FACTOR = 5.0


class Profile:
    """A time scaling s(tau) from 0 to 1 over tau in [0, 1], with its peak ds/dtau and |d2s/dtau2|."""

    name = "profile"
    peak_rate = 1.0
    peak_accel = 1.0

    def position(self, tau: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def rate(self, tau: np.ndarray) -> np.ndarray:
        raise NotImplementedError


class MinimumJerk(Profile):
    """s = 10 tau^3 - 15 tau^4 + 6 tau^5: zero velocity and acceleration at both ends."""

    name = "min-jerk"
    peak_rate = 1.875
    peak_accel = 10.0 / math.sqrt(3.0)  # at tau = (3 - sqrt 3) / 6

    def position(self, tau):
        return tau ** 3 * (10 - 15 * tau + 6 * tau ** 2)

    def rate(self, tau):
        return 30 * tau ** 2 * (1 - tau) ** 2


class Trapezoid(Profile):
    """Constant acceleration for a fraction of the time, cruise, constant deceleration."""

    name = "trapezoid"

    def __init__(self, ramp: float = 0.25):
        if not 0 < ramp <= 0.5:
            raise ValueError("ramp must be in (0, 0.5]")
        self.ramp = ramp
        self.peak_rate = 1.0 / (1.0 - ramp)
        self.peak_accel = self.peak_rate / ramp

    def position(self, tau):
        a, v = self.ramp, self.peak_rate
        tau = np.asarray(tau, dtype=float)
        rising = v * tau ** 2 / (2 * a)
        cruise = v * (a / 2 + (tau - a))
        falling = 1.0 - v * (1 - tau) ** 2 / (2 * a)
        return np.where(tau < a, rising, np.where(tau <= 1 - a, cruise, falling))

    def rate(self, tau):
        a, v = self.ramp, self.peak_rate
        tau = np.asarray(tau, dtype=float)
        return np.where(tau < a, v * tau / a, np.where(tau <= 1 - a, v, v * (1 - tau) / a))


PROFILES = {"min-jerk": MinimumJerk, "trapezoid": Trapezoid}


def make_profile(name: str) -> Profile:
    try:
        return PROFILES[name]()
    except KeyError:
        raise MotionError(f"unknown profile '{name}' (choose from {', '.join(PROFILES)})") from None


@dataclass
class Trajectory:
    """Cable lengths at knots, visited at knot times; between knots either linear in time (waypoints)
    or along a time-scaled path (profile). `tips` are the task-space targets at the knots, if any."""

    knots: np.ndarray  # (K, actuators) cable lengths
    knot_param: np.ndarray  # (K,) path parameter 0..1 (profile) or times in s (no profile)
    duration: float
    profile: Profile | None = None
    tips: np.ndarray | None = None  # (K, 3)
    pace: str = ""  # what limited the duration, for messages
    line_deviation: float = 0.0  # m, largest distance of the planned tip from a requested line
    _cache: dict = field(default_factory=dict, repr=False)

    def _param(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Path parameter at t and its time derivative."""
        t = np.clip(t, 0.0, self.duration)
        if self.profile is None:
            return t, np.ones_like(t)
        if self.duration <= 0:
            return np.ones_like(t), np.zeros_like(t)
        tau = t / self.duration
        return self.profile.position(tau), self.profile.rate(tau) / self.duration

    def sample(self, t: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(lengths, velocities) at time(s) t: (actuators,) for a scalar t, else (len(t), actuators)."""
        scalar = np.ndim(t) == 0
        times = np.atleast_1d(np.asarray(t, dtype=float))
        param, param_rate = self._param(times)
        x = self.knot_param
        index = np.clip(np.searchsorted(x, param, side="right") - 1, 0, len(x) - 2) if len(x) > 1 else \
            np.zeros(len(times), dtype=int)
        if len(x) == 1:
            lengths = np.repeat(self.knots[:1], len(times), axis=0)
            velocity = np.zeros_like(lengths)
        else:
            span = x[index + 1] - x[index]
            frac = np.where(span > 0, (param - x[index]) / np.where(span > 0, span, 1), 0.0)
            a, b = self.knots[index], self.knots[index + 1]
            lengths = a + frac[:, None] * (b - a)
            slope = np.where(span[:, None] > 0, (b - a) / np.where(span > 0, span, 1)[:, None], 0.0)
            velocity = slope * param_rate[:, None]
            # Outside the time range the trajectory holds still.
            still = (times <= 0) | (times >= self.duration)
            velocity[still] = 0.0
        return (lengths[0], velocity[0]) if scalar else (lengths, velocity)

    def tip_at(self, t: float) -> np.ndarray | None:
        """Task-space target at t (interpolated between knots), when planned in task space."""
        if self.tips is None:
            return None
        param, _ = self._param(np.array([t]))
        return np.array([np.interp(param[0], self.knot_param, self.tips[:, i]) for i in range(3)])

    @property
    def start(self) -> np.ndarray:
        return self.knots[0]

    @property
    def end(self) -> np.ndarray:
        return self.knots[-1]

    def peak_speed(self, samples: int = 2000) -> np.ndarray:
        """Largest |velocity| per actuator over the trajectory (for checks and reports)."""
        _, velocity = self.sample(np.linspace(0.0, self.duration, samples))
        return np.abs(velocity).max(axis=0)


def _check_speed_scale(speed_scale: float) -> float:
    if not (math.isfinite(speed_scale) and 0 < speed_scale <= 1):
        raise MotionError(f"speed scale {speed_scale} must be in (0, 1]: 1 = the actuators' rated speed")
    return speed_scale


def _check_limits(model: KinematicModel, knots: np.ndarray, what: str) -> None:
    for i, cables in enumerate(knots):
        if not np.all(np.isfinite(cables)):
            raise MotionError(f"{what}: point {i} has non-finite cable lengths")
        problem = model.limit_problem(cables)
        if problem:
            raise MotionError(f"{what}: point {i}: {problem}")


def time_scaled_path(model: KinematicModel, knots: np.ndarray, speed_scale: float = 1.0,
                     profile: Profile | None = None, tips: np.ndarray | None = None) -> Trajectory:
    """A path through cable-length knots, as fast as the slowest actuator allows.

    Knots are spaced along the path parameter by their largest cable step (so the parameter
    advances evenly in cable space); the duration makes the profile's peak rate times the
    steepest dl/dparam of any actuator equal that actuator's limit.
    """
    speed_scale = _check_speed_scale(speed_scale)
    profile = profile or MinimumJerk()
    knots = np.atleast_2d(np.asarray(knots, dtype=float))
    _check_limits(model, knots, "path")
    limit = model.speed_max * speed_scale * SPEED_MARGIN
    steps = np.abs(np.diff(knots, axis=0))  # (K-1, actuators)
    if len(knots) < 2 or not np.any(steps > 0):
        return Trajectory(knots[:1].copy(), np.array([0.0]), 0.0, profile,
                          None if tips is None else tips[:1], pace="no motion")
    # Time each piece would take at full speed with a constant rate: its slowest actuator's.
    piece_time = (steps / limit).max(axis=1)
    param = np.concatenate([[0.0], np.cumsum(piece_time)])
    param /= param[-1]
    slope = steps / np.maximum(np.diff(param)[:, None], 1e-300)  # |dl/dparam| per piece
    worst_piece, worst_actuator = np.unravel_index(np.argmax(slope / limit), slope.shape)
    duration = profile.peak_rate * float(slope[worst_piece, worst_actuator] / limit[worst_actuator])
    pace = (f"actuator {worst_actuator} at {limit[worst_actuator] * 1000:.2f} mm/s "
            f"({speed_scale:.0%} of rated, {SPEED_MARGIN:.0%} margin), {profile.name} profile")
    # A short move at full speed would need more acceleration than the actuator has: the
    # profile's acceleration is slope * s'' / T^2, so T grows until the worst actuator's fits.
    accel_limit = model.acceleration_max * SPEED_MARGIN
    need = np.sqrt(slope.max(axis=0) * profile.peak_accel / accel_limit)
    if need.max() > duration:
        duration = float(need.max())
        worst = int(np.argmax(need))
        pace = (f"actuator {worst} at {accel_limit[worst] * 1000:.0f} mm/s^2 ({SPEED_MARGIN:.0%} of its "
                f"max_acceleration), {profile.name} profile")
    trajectory = Trajectory(knots, param, duration, profile, tips, pace=pace)
    _slow_for_corners(model, trajectory, SPEED_MARGIN)
    return trajectory


def _slow_for_corners(model: KinematicModel, trajectory: Trajectory, margin: float) -> None:
    """Lengthen a multi-knot path whose corners (a cable turning around between knots) change an
    actuator's speed faster than max_acceleration allows: a velocity step shrinks as 1/duration."""
    from tdcr.motion.limits import speed_changes
    if len(trajectory.knots) < 3 or trajectory.duration <= 0:
        return
    for _ in range(4):
        _, _, change, allowed, _ = speed_changes(model, trajectory)
        ratio = float((change / (allowed * margin)).max())
        if ratio <= 1.0:
            return
        trajectory.duration *= ratio * 1.01
        trajectory.pace += f"; slowed {ratio:.2f}x for corners within max_acceleration"


def joint_move(model: KinematicModel, start: Sequence[float], goal: Sequence[float],
               speed_scale: float = 1.0, profile: Profile | None = None) -> Trajectory:
    """Straight line in cable space from start to goal."""
    return time_scaled_path(model, np.array([start, goal], dtype=float), speed_scale, profile)


def line_move(model: KinematicModel, start_cables: Sequence[float], goal: Sequence[float],
              speed_scale: float = 1.0, profile: Profile | None = None,
              step: float = LINE_STEP, goal_tolerance: float = 0.0) -> Trajectory:
    """Straight tip line from where start_cables put it to goal, through IK at points `step` apart.

    The goal must be reachable, or its nearest reachable point at most goal_tolerance (m) away,
    which then becomes the goal (MotionError with the nearest reachable tip otherwise). A point on
    the way that is not (a 2-DOF segment's workspace is a curved surface, so no straight line
    between two of its points stays on it) is replaced by its nearest reachable point: the tip
    follows the line as closely as the robot can; `line_deviation` says how closely. A path whose
    cables jump between neighbouring points (IK switching branch) is refused.
    """
    start_cables = np.asarray(start_cables, dtype=float)
    goal = np.asarray(goal, dtype=float)
    if goal.shape != (3,) or not np.all(np.isfinite(goal)):
        raise MotionError(f"target {goal.tolist()} must be 3 finite coordinates in m")
    start_tip = model.tip_from_cables(start_cables)
    final = model.solve(goal, near_cables=start_cables)
    if not final.reachable and final.error > goal_tolerance:
        raise MotionError(final.reason(goal))
    goal = final.position
    count = max(1, int(math.ceil(np.linalg.norm(goal - start_tip) / step)))
    tips = [start_tip]
    knots = [start_cables]
    deviation = 0.0
    for i in range(1, count + 1):
        point = start_tip + (goal - start_tip) * (i / count)
        outcome = model.solve(point, near_cables=knots[-1])
        jump = float(np.max(np.abs(outcome.cables - knots[-1])))
        if jump > JUMP_FACTOR * step + 1e-4:
            raise MotionError(f"no smooth path along the straight line: the cables would jump by "
                              f"{jump * 1000:.1f} mm near ({point[0]:.4f}, {point[1]:.4f}, {point[2]:.4f}) m; "
                              f"move in joint space instead (--path joint) or through a point in between")
        deviation = max(deviation, outcome.error)
        tips.append(outcome.position)
        knots.append(outcome.cables)
    trajectory = time_scaled_path(model, np.array(knots), speed_scale, profile, tips=np.array(tips))
    trajectory.line_deviation = deviation
    return trajectory


def waypoints(model: KinematicModel, times: Sequence[float], cables: Sequence[Sequence[float]],
              speed_scale: float = 1.0, stretch: bool = False,
              tips: np.ndarray | None = None) -> Trajectory:
    """Cable lengths at given times (s, increasing), linear in between.

    A step faster than the speed limit is refused naming the row, or with stretch=True slowed
    to the limit (later rows shift by the time added).
    """
    speed_scale = _check_speed_scale(speed_scale)
    times = np.asarray(times, dtype=float)
    knots = np.atleast_2d(np.asarray(cables, dtype=float))
    if len(times) != len(knots) or len(times) == 0:
        raise MotionError("waypoints need one time per row of cable lengths")
    if not np.all(np.isfinite(times)) or np.any(np.diff(times) <= 0):
        raise MotionError("waypoint times must be finite and strictly increasing")
    _check_limits(model, knots, "waypoints")
    limit = model.speed_max * speed_scale * SPEED_MARGIN
    times = times - times[0]
    needed = (np.abs(np.diff(knots, axis=0)) / limit).max(axis=1) if len(knots) > 1 else np.zeros(0)
    given = np.diff(times)
    too_fast = np.nonzero(needed > given * (1 + 1e-9))[0]
    if len(too_fast) and not stretch:
        i = int(too_fast[0])
        raise MotionError(f"rows {i + 2} -> {i + 3}: {given[i]:.3f} s given, the slowest actuator needs "
                          f"{needed[i]:.3f} s at {speed_scale:.0%} speed; slow the file down or pass --stretch")
    durations = np.maximum(given, needed)
    times = np.concatenate([[0.0], np.cumsum(durations)])
    pace = "file times" + (f", {len(too_fast)} steps stretched to the speed limit" if len(too_fast) else "")
    trajectory = Trajectory(knots, times, float(times[-1]), None, tips, pace=pace)
    if stretch:
        _stretch_corners(model, trajectory)
    return trajectory


def _stretch_corners(model: KinematicModel, trajectory: Trajectory) -> None:
    """Slow the steps around corners where an actuator changes speed faster than its
    max_acceleration allows (a reversal between two rows, a start from rest): a step slowed by a
    factor f changes its velocity by 1/f. Later rows shift by the time added."""
    from tdcr.motion.limits import speed_changes
    slowed: set[int] = set()
    for _ in range(60):
        times, _, change, allowed, window = speed_changes(model, trajectory)
        ratio = (change / allowed).max(axis=1)
        worst = int(np.argmax(ratio))
        if ratio[worst] <= 1.0:
            break
        knot_times = trajectory.knot_param
        first = int(np.clip(np.searchsorted(knot_times, times[worst], side="right") - 1, 0, len(knot_times) - 2))
        last = int(np.clip(np.searchsorted(knot_times, times[worst] + window, side="left"), first + 1,
                           len(knot_times) - 1))
        steps = np.diff(knot_times)
        steps[first:last] *= min(float(ratio[worst]), 4.0) * 1.02
        slowed.update(range(first, last))
        trajectory.knot_param = np.concatenate([[0.0], np.cumsum(steps)])
        trajectory.duration = float(trajectory.knot_param[-1])
    if slowed:
        trajectory.pace += f", {len(slowed)} steps slowed for max_acceleration"


def concatenate(parts: Sequence[Trajectory]) -> Trajectory:
    """One trajectory running the parts back to back (each must start where the previous ends)."""
    parts = [p for p in parts if p is not None]
    times, knots, tips = [], [], []
    offset = 0.0
    has_tips = all(p.tips is not None for p in parts)
    for n, part in enumerate(parts):
        if n and not np.allclose(part.start, knots[-1], atol=1e-7):
            raise MotionError("trajectory pieces do not join")
        # Sample profiled parts finely so the whole becomes one piecewise-linear, timed path.
        count = max(2, int(math.ceil(part.duration / 0.02)) + 1) if part.profile else len(part.knot_param)
        local = np.linspace(0, part.duration, count) if part.profile else part.knot_param - part.knot_param[0]
        lengths, _ = part.sample(local)
        if part.duration == 0:
            local, lengths = np.array([0.0]), part.knots[:1]
        start = 1 if n else 0
        times.extend(offset + local[start:])
        knots.extend(lengths[start:])
        if has_tips:
            tips.extend(part.tip_at(t) for t in local[start:])
        offset += part.duration
    if len(times) > 1:
        keep = np.concatenate([[True], np.diff(times) > 1e-12])
    else:
        keep = np.ones(len(times), dtype=bool)
    return Trajectory(np.array(knots)[keep], np.array(times)[keep], offset, None,
                      np.array(tips)[keep] if has_tips else None,
                      pace="; ".join(p.pace for p in parts if p.pace))
