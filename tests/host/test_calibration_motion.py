"""The calibration motion (`tdcr calibrate motion`): its release patterns leave only the pulled cables taut, its play file gives back its pulls, its ramps keep the speed limit."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from tdcr.calibration import motion
from tdcr.calibration.model import shape_of
from tdcr.cli import main
from tdcr.errors import UsageError
from tdcr.kinematics.chain import cable_lengths, tendon_routing
from tdcr.kinematics.common import Arc, arc_to_bend
from tdcr.kinematics.mechanics import TendonMechanics, shortening
from tdcr.motion.files import read_play_file
from tdcr.robot import Calibration, load_robot

EXTENDED = load_robot("extended")


def _taut(robot, pulls: np.ndarray, offsets, stretch) -> np.ndarray:
    """Which cables carry load in a robot with these hidden offsets and stretch ratios."""
    hidden = dataclasses.replace(robot, calibration=Calibration(tuple(offsets), tuple(stretch),
                                                                (1.0,) * len(robot.segments)))
    b, _ = shape_of(hidden, pulls)
    past = pulls - np.array(offsets)[None, :]
    return past - shortening(TendonMechanics.of(hidden), b)[0] > 1e-9


def test_release_patterns_leave_only_the_pulled_cables_taut():
    patterns = motion.patterns(EXTENDED)
    families = [p.label.split(":")[0] for p in patterns]
    assert families.count("pull") == 6 and families.count("pair") == 6
    assert families.count("bend") == 12 and families.count("combined") == 6
    pulls = np.array([p.pulls for p in patterns])
    # A lab's robot: a mm of slack or preload per cable, cables that stretch.
    offsets = np.array([0.001, -0.001, 0.0005, -0.0005, 0.001, 0.0])
    taut = _taut(EXTENDED, pulls, offsets, (0.2, 0.3))
    for p, row in zip(patterns, taut):
        # Single pulls and pairs: only the pulled cables; bends: the bent segment's and its
        # proximal ones' (radius and stretch show apart from the pulls only so); combined: all.
        np.testing.assert_array_equal(row, p.taut, err_msg=p.label)
    assert sum(p.taut.all() for p in patterns) == 6 + 6  # combined, and bends of the distal segment


def test_play_file_gives_back_the_pulls_and_keeps_the_speed_limit(tmp_path, capsys):
    out = tmp_path / "motion.csv"
    assert main(["calibrate", "motion", "--robot", "extended", "--out", str(out), "--directions", "4",
                 "--combinations", "3", "--hold", "0.5"]) == 0
    printed = capsys.readouterr().out
    assert "23 patterns (6 pull, 6 pair, 8 bend, 3 combined)" in printed and "tdcr play" in printed
    text = out.read_text()
    assert text.count("\n# pull: tendon") == 12 and "# made by: tdcr calibrate motion --robot extended" in text
    play = read_play_file(out, [s.length for s in EXTENDED.segments])
    header = next(line for line in text.splitlines() if line.startswith("t,"))
    columns = header.split(",")
    rows = np.array([[float(c) for c in line.split(",")] for line in text.splitlines()
                     if line and line[0].isdigit()])
    pulls = rows[:, [columns.index(f"pull{i}_mm") for i in range(6)]] / 1e3
    home = np.array([t.home_length for t in tendon_routing(EXTENDED)])
    for arcs, expected in zip(play.arcs, pulls):
        bends = [arc_to_bend(Arc(kappa=k, phi=phi, s=s)) for s, k, phi in arcs]
        np.testing.assert_allclose(home - np.array(cable_lengths(EXTENDED, bends)), expected, atol=2e-7)
    speeds = np.abs(np.diff(pulls, axis=0)) / np.diff(play.times)[:, None]
    assert speeds.max() <= EXTENDED.actuator.max_speed * motion.RAMP_SPEED * (1 + 1e-9)
    assert speeds.max() > 0.8 * EXTENDED.actuator.max_speed * motion.RAMP_SPEED  # not needlessly slow
    # It starts and ends straight, and holds every pattern.
    assert not pulls[0].any() and not pulls[-1].any()
    holds = np.flatnonzero(np.all(np.diff(pulls, axis=0) == 0, axis=1))
    assert len(holds) == 23 and np.allclose(np.diff(play.times)[holds], 0.5)


@pytest.mark.parametrize("args, message", [
    (["--bend", "80"], "beyond the actuators' 75.0 mm either way: use a smaller --bend"),
    (["--bend", "0"], "expected a bend in (0, 90] degrees"),
    (["--bend", "95"], "expected a bend in (0, 90] degrees"),
    (["--families", "pull,twist"], "unknown pattern family 'twist'"),
    (["--speed-scale", "1.5"], "expected a fraction in (0, 1]"),
    (["--hold", "-1"], "expected 0 to 600 s"),
    (["--families", "combined", "--combinations", "0"], "no patterns"),
])
def test_bad_motion_options_are_refused(tmp_path, capsys, args, message):
    assert main(["calibrate", "motion", "--robot", "extended", "--out", str(tmp_path / "m.csv"), *args]) != 0
    assert message in capsys.readouterr().err
    assert not (tmp_path / "m.csv").exists()


def test_patterns_beyond_the_stroke_are_refused():
    short = dataclasses.replace(EXTENDED, actuator=dataclasses.replace(EXTENDED.actuator, stroke=0.016,
                                                                        home_position=0.008))
    with pytest.raises(UsageError, match="beyond the actuators' 8.0 mm either way: use a smaller --bend"):
        motion.timed(short, motion.patterns(short))
