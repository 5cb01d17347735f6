"""The one limit check every commanded motion passes before anything is armed.

Whatever planned it (a position, a pose, arcs from a file, cable lengths, one actuator, jog, the
Python API), a motion reaches the controllers as timed cable lengths, so that is where it is
checked: each knot must be a shape the robot can take (curvature, fixed or ranged length, cables
consistent with that shape) with every actuator inside its stroke, and the steps between knots
within the actuators' speed and acceleration. A refusal names the source, the row and the limit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from tdcr.errors import MotionError
from tdcr.kinematics import Arc, bends_from_cables, cable_lengths
from tdcr.motion.model import KinematicModel
from tdcr.motion.trajectory import Trajectory

# Cables more than this off the lengths of the shape they imply are slack or crushing the
# backbone (an inextensible segment cannot shorten): a bad plan, never rounding or encoder noise.
CONSISTENCY_TOLERANCE = 0.5e-3  # m
# Relative slack for limits given as exact numbers (kappa = 1/0.14 comes back a few ulps larger).
_SLACK = 1e-6
# Motions are sampled this often (robot s) for speed and acceleration.
_SAMPLE_S = 0.01
# The window over which a change of speed is judged: about an actuator's response time (the
# sim plant's time constant is 0.05 s; robot.DEFAULT_ACCELERATION_TIME assumes 0.1 s to full speed).
ACCELERATION_WINDOW_S = 0.1


@dataclass(frozen=True)
class Where:
    """How a refusal names the knots: `source` (a file, "move", "jog") and the row label of each
    knot (data row numbers of a file: the header is row 1, the first data row 2; None = point i)."""

    source: str
    rows: Sequence[int] | None = None

    def of(self, i: int) -> str:
        if self.rows is None:
            return f"{self.source}: point {i}"
        return f"{self.source}: row {self.rows[min(i, len(self.rows) - 1)]}"


def check_arcs(model: KinematicModel, arcs: Sequence[Sequence[Arc]], where: Where) -> None:
    """Arcs as a file gives them, before they become cables: each segment's curvature and length.
    (Cables of a too-short inextensible segment are a consistent-looking set 30 mm short: only the
    arc says what was meant.)"""
    for i, row in enumerate(arcs):
        for k, (arc, seg) in enumerate(zip(row, model.robot.segments)):
            if not all(math.isfinite(v) for v in (arc.s, arc.kappa, arc.phi)):
                raise MotionError(f"{where.of(i)}: segment {k}: s, kappa and phi must be finite numbers")
            if arc.kappa > seg.max_curvature * (1 + _SLACK):
                raise MotionError(f"{where.of(i)}: segment {k}: curvature {arc.kappa:.4g} 1/m exceeds "
                                  f"max_curvature {seg.max_curvature:.4g} 1/m")
            if not seg.length_min * (1 - _SLACK) <= arc.s <= seg.length_max * (1 + _SLACK):
                rule = (f"is fixed at {seg.length:.4g} m (inextensible)" if not seg.extensible
                        else f"must be within [{seg.length_min:.4g}, {seg.length_max:.4g}] m")
                raise MotionError(f"{where.of(i)}: segment {k}: length s = {arc.s:.4g} m, but its length {rule}")


def check_knots(model: KinematicModel, knots: np.ndarray, where: Where, consistent: bool = True) -> None:
    """Every knot a shape the robot can take with every actuator inside its stroke. consistent=False
    skips the cables-against-shape check, for bring-up moves of one actuator that the user asked
    for knowing it is off every shape (stroke, curvature and length are still checked)."""
    robot = model.robot
    for i, cables in enumerate(np.atleast_2d(knots)):
        if not np.all(np.isfinite(cables)):
            raise MotionError(f"{where.of(i)}: non-finite cable lengths")
        problem = model.limit_problem(cables)
        if problem:
            raise MotionError(f"{where.of(i)}: {problem} (the actuator stroke)")
        try:
            bends = bends_from_cables(robot, list(map(float, cables)))
        except ValueError as exc:
            raise MotionError(f"{where.of(i)}: the cable lengths give no shape: {exc}") from None
        for k, (bend, seg) in enumerate(zip(bends, robot.segments)):
            kappa = math.hypot(bend.u, bend.v) / bend.s if bend.s > 0 else math.inf
            if kappa > seg.max_curvature * (1 + _SLACK) + 1e-9:
                raise MotionError(f"{where.of(i)}: segment {k}: curvature {kappa:.4g} 1/m exceeds "
                                  f"max_curvature {seg.max_curvature:.4g} 1/m")
            if not seg.length_min * (1 - _SLACK) <= bend.s <= seg.length_max * (1 + _SLACK):
                raise MotionError(f"{where.of(i)}: segment {k}: length {bend.s:.4g} m outside "
                                  f"[{seg.length_min:.4g}, {seg.length_max:.4g}] m")
        if consistent and robot.calibration is None:
            # A calibration's mechanics allow slack cables by design; the nominal model does not.
            implied = np.array(cable_lengths(robot, bends))
            off = np.abs(implied - cables)
            worst = int(np.argmax(off))
            if off[worst] > CONSISTENCY_TOLERANCE:
                way = "slack" if cables[worst] > implied[worst] else "crushing the backbone"
                raise MotionError(f"{where.of(i)}: cable {worst} would be {(cables[worst] - implied[worst]) * 1000:+.1f} mm "
                                  f"off the length of the shape the others give ({way}): no shape of the robot "
                                  f"has these cable lengths")


def speed_changes(model: KinematicModel, trajectory: Trajectory):
    """(times, velocity, change, allowed, window): velocities sampled every _SAMPLE_S from rest to
    rest, each sample's change of speed over the next window, and the change max_acceleration
    allows in it, per actuator."""
    count = max(3, int(math.ceil(trajectory.duration / _SAMPLE_S)) + 1)
    times = np.linspace(0.0, trajectory.duration, count)
    # Velocity of the piece each sample starts (a file's step, not the average around a knot).
    _, velocity = trajectory.sample(np.minimum(times + 1e-9, trajectory.duration))
    velocity[-1] = 0.0  # it ends at rest, as it starts
    velocity = np.vstack([np.zeros((1, velocity.shape[1])), velocity])
    times = np.concatenate([[0.0], times])
    step = times[2] - times[1]
    lag = max(1, int(round(ACCELERATION_WINDOW_S / step)))
    padded = np.vstack([velocity, np.repeat(velocity[-1:], lag, axis=0)])
    change = np.abs(padded[lag:] - padded[:-lag])[:len(velocity)]
    window = lag * step
    allowed = model.acceleration_max * window * (1 + 1e-6) + 1e-9
    return times, velocity, change, allowed, window


def check_timing(model: KinematicModel, trajectory: Trajectory, where: Where) -> None:
    """Speed and acceleration of every actuator along the trajectory as the controllers follow it.

    Acceleration is judged over the actuator's response window (ACCELERATION_WINDOW_S): a change
    of speed it can make within that window is followed, so the kinks of a path linear between
    knots (a velocity step the PID rounds off) pass when they are small, and a jump from rest to
    full speed passes only when max_acceleration allows full speed within the window."""
    if trajectory.duration <= 0 or len(trajectory.knots) < 2:
        return
    times, velocity, change, allowed, window = speed_changes(model, trajectory)

    def at(i: int, middle: float = 0.0) -> str:
        """Where sample i is: a file's row (the knot nearest the middle of the judged window,
        i.e. the corner), else the time."""
        if trajectory.profile is None and where.rows is not None:
            knots = np.asarray(trajectory.knot_param)
            return where.of(int(np.argmin(np.abs(knots - (times[i] + middle)))))
        return f"{where.source}: at t = {times[i] + middle:.2f} s"

    speed_limit = model.speed_max * (1 + 1e-6) + 1e-12
    too_fast = np.abs(velocity) > speed_limit
    if too_fast.any():
        i, actuator = np.argwhere(too_fast)[0]
        raise MotionError(f"{at(int(i))}: actuator {actuator} would move at "
                          f"{abs(velocity[i, actuator]) * 1000:.2f} mm/s, above its "
                          f"{model.speed_max[actuator] * 1000:.2f} mm/s")
    too_sharp = change > allowed
    if too_sharp.any():
        i, actuator = np.argwhere(too_sharp)[0]
        raise MotionError(f"{at(int(i), window / 2)}: actuator {actuator} would change speed by "
                          f"{change[i, actuator] * 1000:.2f} mm/s within {window:.2f} s, "
                          f"{change[i, actuator] / window * 1000:.0f} mm/s^2 against its max_acceleration "
                          f"{model.acceleration_max[actuator] * 1000:.0f} mm/s^2; slow the motion down "
                          f"(a file: --stretch slows the steps at such corners)")


def check_motion(model: KinematicModel, trajectory: Trajectory, where: Where, consistent: bool = True) -> None:
    """The whole check: shapes and strokes at every knot, then speed and acceleration."""
    check_knots(model, trajectory.knots, where, consistent)
    check_timing(model, trajectory, where)
