"""Synthetic calibration data for the tests: robots with hidden parameters, the pulls a lab would record, what a tracker would see."""

from __future__ import annotations

import numpy as np

from tdcr.calibration import data as calibration_data
from tdcr.calibration.model import MODELS, CalibrationModel, predict_tips, rotation_matrix
from tdcr.kinematics.chain import cable_lengths, tendon_routing
from tdcr.kinematics.common import Bend


def calibrated(robot, seed: int = 3, stretch: float = 0.3, spec: str = "stretch+holes"):
    """A robot with hidden parameters: the nominal one perturbed by about a prior's width."""
    rng = np.random.default_rng(seed)
    model = CalibrationModel(robot, MODELS[spec], (rotation_matrix([0.02, -0.03, 0.4]), np.array([0.01, -0.02, 0.005])))
    x = model.x0.copy()
    for j, p in enumerate(model.parameters):
        if p.kind == "stretch":
            x[j] = stretch * (1.0 + 0.2 * rng.standard_normal())
        elif p.kind in ("rotation", "translation"):
            x[j] += 0.1 * p.prior * rng.standard_normal()
        else:
            x[j] += 0.8 * p.prior * rng.standard_normal()
    x = np.clip(x, *model.bounds)
    return model, x, model.robot(x)


def random_bends(robot, rng, count, size=0.8):
    return [[Bend(*rng.uniform(-size, size, 2), seg.length) for seg in robot.segments] for _ in range(count)]


def synthetic(hidden, rng, count=500, noise=0.0002):
    """Pulls a lab would record (taut motions and single-cable pulls with the rest released) and
    the tips a tracker sees, in mm like the ftdcr files."""
    routing = tendon_routing(hidden)
    home = np.array([t.home_length for t in routing])
    pulls = [home - cable_lengths(hidden, bends) for bends in random_bends(hidden, rng, count - count // 5)]
    for _ in range(count // 5):
        p = np.full(hidden.actuator_count, -0.006)
        p[rng.integers(hidden.actuator_count)] = rng.uniform(0.0, 0.004)
        pulls.append(p)
    pulls = np.array(pulls)
    tips = predict_tips(hidden, pulls) + rng.normal(0.0, noise, (len(pulls), 3))
    classes = ["taut_a", "taut_b", "taut_c"]
    labels = [f"rep1_{classes[i % 3]}{i}" for i in range(count - count // 5)] + ["rep1_tendon_pull"] * (count // 5)
    return calibration_data.Dataset("synthetic", np.arange(len(pulls)) * 0.1, pulls, tips, labels, 1000.0,
                                    ["synthetic"] * len(pulls))


def write_recording(tmp_path, robot, pulls, times):
    from tdcr.motion.files import RecordingWriter
    home = np.array([t.home_length for t in tendon_routing(robot)])
    writer = RecordingWriter(tmp_path / "rec.csv", robot.actuator_count, robot.name)
    for t, p in zip(times, pulls):
        cables = home - p
        writer.write(t, (0, 0, 0), (0, 0, 0), 3, 0, cables, cables)
    writer.close()
    return tmp_path / "rec.csv"
