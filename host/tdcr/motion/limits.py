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
from tdcr.kinematics import Arc, bends_from_cables
from tdcr.kinematics.chain import free_length_bends
from tdcr.motion.model import KinematicModel
from tdcr.motion.trajectory import Trajectory

# An inextensible segment cannot shorten: a segment's own cables all shorter (on average) than
# its shape needs pull it together. A little of that is pretension, which the calibration
# motion uses to take up stretch (docs/calibration.md: bends pretension by half a pull, at most
# 4.6 mm); more crushes the backbone (a file's s = 0.19 m on a 0.22 m segment: 30 mm). Cables
# longer than the shape are slack and hold nothing, harmless until they leave their guides.
PRETENSION_MAX = 0.005  # m
SLACK_MAX = 0.015  # m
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
            if seg.extensible and not seg.length_min * (1 - _SLACK) <= arc.s <= seg.length_max * (1 + _SLACK):
                raise MotionError(f"{where.of(i)}: segment {k}: length s = {arc.s:.4g} m, but its length "
                                  f"must be within [{seg.length_min:.4g}, {seg.length_max:.4g}] m")
            if not seg.extensible:
                # s of an inextensible segment moves all its cables together: release or pretension.
                _check_common_mode(arc.s - seg.length, where.of(i), k, seg.length, f"length s = {arc.s:.4g} m")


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
            for k, common in enumerate(_common_modes(robot, cables)):
                if common is not None:
                    _check_common_mode(common, where.of(i), k, robot.segments[k].length, "its cable lengths")


def _common_modes(robot, cables: np.ndarray) -> list[float | None]:
    """Per inextensible segment, how much longer (> 0) or shorter its own cables are on average
    than its shape needs: the length they alone say less the real one."""
    return [None if seg.extensible else bend.s - seg.length
            for seg, bend in zip(robot.segments, free_length_bends(robot, cables))]


def _check_common_mode(common: float, where: str, k: int, length: float, what: str) -> None:
    if common < -PRETENSION_MAX:
        raise MotionError(f"{where}: segment {k}: {what} pull its inextensible {length:.4g} m backbone "
                          f"{-common * 1000:.1f} mm short: crushing it (at most {PRETENSION_MAX * 1000:g} mm of "
                          f"pretension)")
    if common > SLACK_MAX:
        raise MotionError(f"{where}: segment {k}: {what} leave its cables {common * 1000:.1f} mm slack "
                          f"(at most {SLACK_MAX * 1000:g} mm)")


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
