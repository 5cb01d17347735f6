"""Calibration in SITL: a sim robot whose [plant] differs from its drawing, the calibration motion recorded under the simulated tracker, `tdcr calibrate fit` finding the hidden parameters."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np

from tdcr import sim
from tdcr.calibration import data, fit, model, recovery, report
from tdcr.calibration.model import predict_tips
from tdcr.robot import builtin_robot_text, load_robot
from tdcr.sim_tracker import SimTracker

TDCR = [sys.executable, "-m", "tdcr"]

# The prototype as built: slack and preload, holes off, a longer backbone, stretchy cables, a
# tracker elsewhere.
PLANT = """
[plant]
frame_rotation_deg = [3.0, 2.0, -40.0]
frame_translation = [-0.08, 0.15, 0.05]
tracker_noise = 0.0003

[[plant.segments]]
length = 0.226
tendon_radius = 0.0338
tendon_angles_deg = [94, 207, 333]
tendon_offsets = [0.002, -0.001, 0.0005]
tendon_stretch = 0.15
"""


def tdcr(*args: str, timeout: float = 120.0) -> subprocess.CompletedProcess:
    result = subprocess.run([*TDCR, *args], capture_output=True, text=True, timeout=timeout, env=dict(os.environ))
    assert result.returncode == 0, f"tdcr {' '.join(args)}: {result.stderr}"
    return result


def test_calibration_recovers_the_hidden_plant(start_sim, tmp_path):
    robot_file = tmp_path / "as_built.toml"
    robot_file.write_text(builtin_robot_text("prototype") + PLANT)
    start_sim(str(robot_file), fresh=True, assign=True)
    nominal = load_robot("prototype")
    truth = load_robot(robot_file).plant.robot(nominal)
    tdcr("home", "--method", "current")
    # Straight at home: the tracker sees the plant's straight tip, which its offsets (one cable
    # slack, one preloaded) already bend a little.
    now = json.loads(tdcr("sim", "track", "--now", "--json").stdout)
    np.testing.assert_allclose(now["tip"], predict_tips(truth, np.zeros((1, 3)))[0], atol=2e-4)
    motion, recording, track = tmp_path / "motion.csv", tmp_path / "rec.csv", tmp_path / "track.csv"
    tdcr("calibrate", "motion", "--robot", "prototype", "--out", str(motion), "--directions", "8", "--hold", "1.5")
    tdcr("play", str(motion), "--arm", "--record", str(recording), timeout=300)
    tdcr("sim", "track", str(track))
    # The tracker's samples are the plant's truth: its pulls are what the plant log says.
    tracker = SimTracker()
    samples = tracker.record(noise=False)
    log = sim.read_plant_log(sim.read_state().controllers[0].plant_log)
    np.testing.assert_allclose(samples.pulls[-1], 0.075 - log.output_mm[-1] / 1e3, atol=2e-4)
    calibrated = tmp_path / "calibrated.toml"
    out = tdcr("calibrate", "fit", str(recording), "--tracker", str(track), "--time-offset", "auto", "--at-rest",
               "--robot", "prototype", "--model", "stretch+holes", "--out", str(calibrated), "--json")
    summary = json.loads(out.stdout)
    # One per hold: 3 pulls, 3 pairs, 8 bends, and straight before and after if the recording
    # caught 0.5 s of either.
    assert 14 <= summary["samples"] <= 16
    assert summary["nominal"]["mean_mm"] > 5 * summary["fit"]["mean_mm"]
    # The same fit in this process, for its covariance: the file holds what it found.
    dataset = data.load([str(recording)], nominal, [str(track)], "auto", rest_only=True)
    result = fit.fit(nominal, dataset, model.MODELS["stretch+holes"])
    np.testing.assert_allclose(load_robot(calibrated).calibration.tendon_offsets,
                               result.robot.calibration.tendon_offsets, atol=1e-8)
    # Recovered within the fit's own uncertainty: every quantity and all of them together, by
    # tests that fail a fit with a right covariance once in a thousand runs (recovery.verdict).
    # The actuators rest a quarter count past their readings in the direction they moved: the fit
    # carries that as an unknown of the data (data.py); without it the errors came out 1.2-1.3x
    # the sigmas, and the old "80 % within 2 sigma" failed 3 of 13 runs beside other tests.
    assert result.overshoot_sigma > 0, "the recording's count readings were not seen"
    problems = recovery.verdict(result, truth)
    assert not problems, "\n".join(problems + recovery.table(recovery.compare(result, truth)))
    assert np.mean(report.nominal_errors(nominal, dataset)) > 5 * np.mean(result.errors)
