"""The calibration motion: cable pull patterns under which every calibrated parameter shows in the tip, written as a play file that `tdcr play` runs on any robot, simulated or real.

What each family of patterns makes visible (docs/calibration.md):
- pull: one tendon pulled, every other cable released so it goes slack (given the length the
  nominal shape needs plus RELEASE of a pull: one across from the bend lengthens by as much
  as the pulled one shortens). The tip then depends
  on that tendon alone: its own offset (a segment's common offset is invisible whenever all its
  cables are taut) and its radius times (1 + stretch ratio).
- pair: two tendons of a segment pulled, the third and every other cable released.
- bend: one segment bent in several directions with every one of its cables taut and
  pretensioned: radius and stretch now enter as radius x (1 + stretch / 1.5), which, with the
  pulls, separates the two; the directions show the tendon angles.
- combined: several segments bent at once (every cable taut): how distal cables load the
  proximal segments, and the frame and lengths over a wide workspace.
Each pattern is reached with a ramp within the actuators' speed limit (a trapezoid of speeds:
half, full, half) and held, so a tracker also sees it at rest.

Play files name arcs, not cables (motion/files.py: t,kappa1,phi1,s1,...), and an arc of a
segment with 3 tendons (s, kappa, phi) sets its 3 cable lengths freely: s beyond the segment's
length releases all its cables, a shorter one pulls them all. So every pattern is the arcs that
give its cable lengths in the nominal model (kinematics.bend_from_cables, proximal paths taken
off segment by segment), and `tdcr play` sends exactly those lengths. The pulls themselves are
in the file too (pull<i>_mm columns, which play ignores), and every pattern has a comment.
"""

from __future__ import annotations

import dataclasses
import math
import pathlib

import numpy as np

from tdcr.errors import UsageError
from tdcr.kinematics import Arc, Bend, bend_to_arc, cable_lengths, tendon_routing
from tdcr.kinematics.chain import free_length_bends
from tdcr.robot import Robot

FAMILIES = ("pull", "pair", "bend", "combined")
DEFAULT_BEND_DEG = 25.0  # the bend of a segment in "bend" patterns; pulls are 0.6 of it
DEFAULT_HOLD = 1.0  # s at each pattern
RAMP_SPEED = 0.9  # of the allowed speed: play's own margin is 0.95
RELEASE = 0.75  # of a tendon's pull: the slack a released cable gets beyond what the nominal shape needs
PRETENSION = 0.5  # of a pull, added to every taut cable of a bend: none goes slack with stretch ratios up to 0.3


@dataclasses.dataclass
class Pattern:
    """One pose of the motion: cable pulls past home (m, actuator order) and what it is."""

    pulls: np.ndarray
    label: str
    taut: np.ndarray | None = None  # (actuators,) bool: the cables meant to carry load; None = every one


@dataclasses.dataclass
class Motion:
    """The patterns and the timed rows that visit them."""

    robot: Robot  # the nominal robot the arcs are for
    patterns: list[Pattern]
    times: np.ndarray  # (K,) s
    pulls: np.ndarray  # (K, actuators) m
    labels: list[str]  # (K,) the pattern of each row ('' on a ramp)

    @property
    def duration(self) -> float:
        return float(self.times[-1])


def _nominal(robot: Robot) -> Robot:
    return dataclasses.replace(robot, segments=robot.nominal_segments, calibration=None, nominal=None, plant=None)


def patterns(robot: Robot, bend_deg: float = DEFAULT_BEND_DEG, directions: int = 6, combinations: int = 6,
             families: tuple[str, ...] = FAMILIES, seed: int = 1) -> list[Pattern]:
    """The patterns of the motion, in the order they are visited."""
    robot = _nominal(robot)
    unknown = sorted(set(families) - set(FAMILIES))
    if unknown:
        raise UsageError(f"unknown pattern family {unknown[0]!r} (families: {', '.join(FAMILIES)})")
    if not 0 < bend_deg <= 90:
        raise UsageError(f"--bend {bend_deg}: expected a bend in (0, 90] degrees")
    theta = math.radians(bend_deg)
    for k, seg in enumerate(robot.segments):
        if theta / seg.length > seg.max_curvature:
            raise UsageError(f"--bend {bend_deg}: segment {k} would bend beyond its max_curvature "
                             f"({math.degrees(seg.max_curvature * seg.length):.1f} deg)")
    routing = tendon_routing(robot)
    count = len(routing)
    # A tendon's pull: the pull that alone bends its segment by 0.6 theta.
    pull = np.array([0.6 * theta * t.radius for t in routing])
    segment_of = np.array([t.segment for t in routing])
    angle_of = np.array([t.angle for t in routing])
    home = np.array(cable_lengths(robot, [Bend(0.0, 0.0, s.length) for s in robot.segments]))

    def bent(bends_: list[Bend], taut: np.ndarray, pretension: float = PRETENSION) -> np.ndarray:
        """Pulls of the nominal model's cables for these bends, pretensioned where taut, else
        released: RELEASE of a pull more than the shape's own path needs (a distal cable
        across from the bend lengthens by as much as the pulled one shortens)."""
        p = home - np.array(cable_lengths(robot, bends_))
        return np.where(taut, p + pretension * pull, p - RELEASE * pull)

    def toward(k: int, direction: float, amount: float) -> list[Bend]:
        bends_ = [Bend(0.0, 0.0, s.length) for s in robot.segments]
        bends_[k] = Bend(amount * math.cos(direction), amount * math.sin(direction), robot.segments[k].length)
        return bends_

    out: list[Pattern] = []
    if "pull" in families:
        for i in range(count):
            taut = np.arange(count) == i
            p = bent(toward(int(segment_of[i]), float(angle_of[i]), 0.6 * theta), taut, 0.0)
            out.append(Pattern(p, f"pull: tendon {i} pulled {p[i] * 1e3:.1f} mm, every other cable released", taut))
    if "pair" in families:
        for k, seg in enumerate(robot.segments):
            own = np.flatnonzero(segment_of == k)
            for a in range(len(own)):
                i, j = own[a], own[(a + 1) % len(own)]
                middle = math.atan2(math.sin(angle_of[i]) + math.sin(angle_of[j]),
                                    math.cos(angle_of[i]) + math.cos(angle_of[j]))
                taut = np.isin(np.arange(count), [i, j])
                p = bent(toward(k, middle, 0.6 * theta), taut, 0.0)
                out.append(Pattern(p, f"pair: tendons {i} and {j} pulled {p[i] * 1e3:.1f} and {p[j] * 1e3:.1f} mm, "
                                      f"every other cable released", taut))

    if "bend" in families and directions > 0:
        for k, seg in enumerate(robot.segments):
            for d in range(directions):
                phi = 2 * math.pi * d / directions + seg.tendon_angles[0]
                # The distal segments' cables are released: those segments hang straight, and
                # their cables do not hold this one.
                out.append(Pattern(bent(toward(k, phi, theta), segment_of <= k),
                                   f"bend: segment {k} bent {bend_deg:g} deg toward {math.degrees(phi) % 360:.0f} "
                                   f"deg, its cables taut", segment_of <= k))
    if "combined" in families and combinations > 0 and len(robot.segments) > 1:
        rng = np.random.default_rng(seed)
        for _ in range(combinations):
            bends_, text = [], []
            for k, seg in enumerate(robot.segments):
                amount = theta * rng.uniform(0.3, 1.0)
                phi = rng.uniform(0.0, 2 * math.pi)
                bends_.append(Bend(amount * math.cos(phi), amount * math.sin(phi), seg.length))
                text.append(f"{math.degrees(amount):.0f} deg toward {math.degrees(phi):.0f}")
            out.append(Pattern(bent(bends_, np.ones(count, dtype=bool)),
                               "combined: segments bent " + ", ".join(text) + ", every cable taut",
                               np.ones(count, dtype=bool)))
    if not out:
        raise UsageError("no patterns: choose at least one family (and directions or combinations > 0)")
    return out


def timed(robot: Robot, patterns_: list[Pattern], hold: float = DEFAULT_HOLD, speed_scale: float = 1.0) -> Motion:
    """Rows from home through every pattern and back: each reached by a ramp of speeds half, full,
    half (RAMP_SPEED of the rated speed times speed_scale on the busiest cable), then held."""
    robot = _nominal(robot)
    if not 0 < speed_scale <= 1:
        raise UsageError(f"--speed-scale {speed_scale}: expected a fraction in (0, 1]")
    if not 0 <= hold <= 600:
        raise UsageError(f"--hold {hold}: expected 0 to 600 s")
    speed = robot.actuator.max_speed * speed_scale * RAMP_SPEED
    stops = [Pattern(np.zeros(robot.actuator_count), "home")] + list(patterns_) + \
            [Pattern(np.zeros(robot.actuator_count), "home")]
    times, pulls, labels = [0.0], [stops[0].pulls], [stops[0].label]
    for previous, pattern in zip(stops, stops[1:]):
        step = pattern.pulls - previous.pulls
        distance = float(np.abs(step).max())
        if distance > 0:
            # A quarter of the ramp at half speed, half of it at full, a quarter at half: 0.75 of
            # the ramp at full speed covers the distance, a sixth of it in each quarter.
            ramp = math.ceil(distance / speed / 0.75 / 0.05) * 0.05
            start = times[-1]
            times += [start + 0.25 * ramp, start + 0.75 * ramp, start + ramp]
            pulls += [previous.pulls + step / 6.0, previous.pulls + step * 5.0 / 6.0, pattern.pulls]
            labels += ["", "", pattern.label]
        if hold > 0 and pattern is not stops[-1]:
            times.append(times[-1] + hold)
            pulls.append(pattern.pulls)
            labels.append(pattern.label)
    _check_stroke(robot, np.array(pulls))
    return Motion(robot, list(patterns_), np.array(times), np.array(pulls), labels)


def _check_stroke(robot: Robot, pulls: np.ndarray) -> None:
    act = robot.actuator
    # Pull past home p: the actuator moves p toward its pulling end, from home_position.
    most, least = float(pulls.max()), float(pulls.min())
    room_pull, room_release = act.stroke - act.home_position, act.home_position
    if most > min(room_pull, room_release) or -least > min(room_pull, room_release):
        raise UsageError(f"the patterns need pulls from {least * 1e3:.1f} to {most * 1e3:.1f} mm past home, "
                         f"beyond the actuators' {min(room_pull, room_release) * 1e3:.1f} mm either way: "
                         f"use a smaller --bend")


def arcs_of(robot: Robot, pulls: np.ndarray) -> list[Arc]:
    """The arcs (one per segment; s free) whose nominal cable lengths are home - pulls."""
    robot = _nominal(robot)
    routing = tendon_routing(robot)
    lengths = np.array([t.home_length for t in routing]) - pulls
    bends = free_length_bends(robot, lengths)
    return [bend_to_arc(b) for b in bends]


def write(motion: Motion, path: str | pathlib.Path, command: str = "") -> None:
    """The play file: t, then kappa<k>, phi<k>, s<k> per segment, then pull<i>_mm per cable."""
    robot = motion.robot
    segments = len(robot.segments)
    header = ["t"] + [f"{name}{k + 1}" for k in range(segments) for name in ("kappa", "phi", "s")] + \
             [f"pull{i}_mm" for i in range(robot.actuator_count)]
    lines = [f"# tdcr calibration motion for robot {robot.name} (nominal geometry): {len(motion.patterns)} "
             f"patterns, {motion.duration:.1f} s",
             "# Each row holds the arcs whose cable lengths are the row's pulls past home (pull<i>_mm, which "
             "`tdcr play` ignores);",
             "# an s beyond a segment's length releases its cables. Play it with a robot file without "
             "[calibration] (a calibrated one",
             "# changes the cable lengths): tdcr play FILE --record REC.csv, with a tracker recording "
             "the tip (docs/calibration.md)."]
    if command:
        lines.append(f"# made by: {command}")
    lines.append(",".join(header))
    for t, p, label in zip(motion.times, motion.pulls, motion.labels):
        if label:
            lines.append(f"# {label}")
        arcs = arcs_of(robot, p)
        cells = [f"{t:.3f}"]
        for arc in arcs:
            cells += [f"{arc.kappa:.9g}", f"{arc.phi:.9g}", f"{arc.s:.9g}"]
        cells += [f"{v * 1e3:.4f}" for v in p]
        lines.append(",".join(cells))
    try:
        pathlib.Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")
    except OSError as exc:
        raise UsageError(f"{path}: cannot write: {exc}") from None
