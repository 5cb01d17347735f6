"""`tdcr calibrate fit / evaluate` on the real ftdcr v4 motion-capture data: the written robot file, the predictions file, the errors."""

from __future__ import annotations

import csv
import json
import pathlib

import numpy as np
import pytest

from tdcr.calibration import data as calibration_data
from tdcr.calibration import fit as calibration_fit
from tdcr.calibration.model import MODELS, predict_tips, robot_length
from tdcr.cli import main
from tdcr.robot import load_robot

from calibration_synthetic import calibrated, write_recording

DATA = pathlib.Path(__file__).resolve().parents[1] / "data" / "ftdcr_v4"
TRAIN = str(DATA / "train.csv")
NOMINAL = str(DATA / "nominal.toml")


def run(capsys, *argv):
    code = main(["calibrate", *argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def calibrated_file(tmp_path_factory):
    """One fit of the real data with the model cross-validation chooses (the auto choice runs in
    test_cross_validated_error_on_real_data's budget; this fixture is about the files)."""
    folder = tmp_path_factory.mktemp("calibrated")
    nominal = folder / "nominal.toml"
    nominal.write_text(pathlib.Path(NOMINAL).read_text() + "\n# the lab's own note, kept\n")
    out = folder / "calibrated.toml"
    code = main(["calibrate", "fit", TRAIN, "--robot", str(nominal), "--out", str(out), "--model", "stretch+holes",
                 "--json", "--plot", str(folder / "residuals.png")])
    assert code == 0
    return folder, nominal, out


def test_fit_writes_a_calibrated_copy_that_keeps_the_file(calibrated_file, capsys):
    folder, nominal, out = calibrated_file
    text = out.read_text()
    assert "# Nominal geometry of the ftdcr v4 robot" in text and "# the lab's own note, kept" in text
    assert text.count("[calibration]") == 1 and text.count("[[calibration.segments]]") == 3
    robot, original = load_robot(out), load_robot(nominal)
    assert robot.nominal_segments == original.segments  # what the controllers keep
    assert robot.calibration.model == "stretch+holes"
    assert (folder / "residuals.png").stat().st_size > 10000
    # Fitting again from the calibrated file starts from its [[segments]] and replaces the table.
    code, _, err = run(capsys, "fit", TRAIN, "--robot", str(out), "--out", str(out), "--model", "geometry")
    assert code == 0, err
    again = out.read_text()
    assert again.count("[calibration]") == 1 and "# the lab's own note, kept" in again
    assert load_robot(out).calibration.model == "geometry"
    out.write_text(text)


def test_evaluate_predicts_every_row_in_the_data_frame_and_units(calibrated_file, capsys, tmp_path):
    _, nominal, out = calibrated_file
    predictions = tmp_path / "out.csv"
    code, printed, err = run(capsys, "evaluate", TRAIN, "--robot", str(out), "--predictions", str(predictions), "--json")
    assert code == 0, err
    stats = json.loads(printed)
    robot = load_robot(out)
    data = calibration_data.read_ftdcr(TRAIN, 9)
    with open(predictions, newline="") as handle:
        rows = list(csv.reader(handle))
    assert rows[0] == ["timestamp", "tip_x", "tip_y", "tip_z"]
    assert len(rows) == 1 + 1620
    assert [float(r[0]) for r in rows[1:]] == list(data.times)  # the data's own timestamps, to the digit
    tips = np.array([[float(v) for v in r[1:]] for r in rows[1:]])
    np.testing.assert_allclose(tips, predict_tips(robot, data.pulls) * 1000.0, atol=1e-6)  # mm, like the data
    errors = np.linalg.norm(tips - data.tips * 1000.0, axis=1)
    assert stats["n"] == 1620
    assert stats["mean_mm"] == pytest.approx(errors.mean(), abs=1e-5)
    assert stats["median_mm"] == pytest.approx(np.median(errors), abs=1e-5)
    assert stats["max_mm"] == pytest.approx(errors.max(), abs=1e-5)
    assert stats["mean_percent"] == pytest.approx(100 * errors.mean() / 186.5, abs=1e-5)
    # The calibration predicts the data it was fitted on far better than the nominal model.
    assert stats["mean_percent"] < 2.5
    code, printed, _ = run(capsys, "evaluate", TRAIN, "--robot", str(nominal), "--predictions", str(predictions))
    assert code == 0 and "has no [calibration]" in printed


def test_cross_validated_error_on_real_data():
    """The issue's bar: fitted on all motion classes but one, predicting the one left out, the
    mean tip error is at most 4 % of the length (the nominal model: 7.5 % on the whole file)."""
    robot = load_robot(NOMINAL)
    data = calibration_data.read_ftdcr(TRAIN, 9)
    validation = calibration_fit.cross_validate(robot, data, MODELS["stretch+holes"])
    length = robot_length(robot)
    assert set(validation.by_group()) == {"tendon", "seg", "pair", "circle"}
    assert validation.mean / length <= 0.04
    assert all(np.mean(e) / length < 0.07 for e in validation.by_group().values())


@pytest.mark.parametrize("text, message", [
    ("timestamp,a_mm,tip_x,tip_y,tip_z\n0,1,2,3,4\n", "1 pull columns (a_mm) but the robot has 9 tendons"),
    ("timestamp," + ",".join(f"s{i}_mm" for i in range(9)) + ",tip_x,tip_y\n", "missing column tip_z"),
    ("timestamp," + ",".join(f"s{i}_mm" for i in range(9)) + ",tip_x,tip_y,tip_z\n", "a header but no rows"),
    ("timestamp," + ",".join(f"s{i}_mm" for i in range(9)) + ",tip_x,tip_y,tip_z\n0," + "0," * 9 + "nan,1,2\n",
     "row 2, column tip_x: nan"),
    ("# nothing but a comment\n", "empty file"),
])
def test_broken_data_files_give_one_clear_line(capsys, tmp_path, text, message):
    bad = tmp_path / "bad.csv"
    bad.write_text(text)
    for argv in (["fit", str(bad), "--robot", NOMINAL, "--out", str(tmp_path / "o.toml")],
                 ["evaluate", str(bad), "--robot", NOMINAL, "--predictions", str(tmp_path / "o.csv")]):
        code, _, err = run(capsys, *argv)
        assert code == 2
        assert err.startswith("tdcr: error: ") and message in err and err.count("\n") == 1
    assert not (tmp_path / "o.toml").exists()


def test_usage_errors(capsys, tmp_path):
    code, _, err = run(capsys, "fit", TRAIN, "--robot", NOMINAL, "--out", str(tmp_path / "o.toml"), "--model", "magic")
    assert code == 2 and "--model 'magic': expected auto or one of geometry, stretch" in err
    code, _, err = run(capsys, "fit", str(tmp_path / "none.csv"), "--robot", NOMINAL, "--out", str(tmp_path / "o.toml"))
    assert code == 2 and "none.csv: no such file" in err
    recording = tmp_path / "rec.csv"
    recording.write_text("# tdcr recording\nt,x,y,z,l0,l1,l2\n0,0,0,0,0.2,0.2,0.2\n")
    code, _, err = run(capsys, "fit", str(recording), "--robot", "prototype", "--out", str(tmp_path / "o.toml"))
    assert code == 2 and "1 tdcr recording(s)" in err and "0 --tracker file(s)" in err
    code, _, err = run(capsys, "fit", TRAIN, "--robot", "nosuchrobot", "--out", str(tmp_path / "o.toml"))
    assert code == 2 and "nosuchrobot: no such robot file" in err
    few = tmp_path / "few.csv"
    few.write_text("\n".join(pathlib.Path(TRAIN).read_text().splitlines()[:6]) + "\n")
    code, _, err = run(capsys, "fit", str(few), "--robot", NOMINAL, "--out", str(tmp_path / "o.toml"), "--model", "stretch")
    assert code == 2 and "5 samples; a calibration needs at least 10" in err


def test_recording_and_tracker_export_round_trip(capsys, tmp_path):
    """A tdcr recording joined with a tracker's t,x,y,z export (how a lab records its own robot,
    and what the SITL demo will do): fit, then evaluate the same pair; predictions are in the
    tracker's time and metres."""
    _, _, hidden = calibrated(load_robot("extended"), seed=21, stretch=0.2, spec="stretch")
    times = np.arange(0.0, 40.0, 0.05)
    rng = np.random.default_rng(22)
    phases = rng.uniform(0, 2 * np.pi, (4, 1))
    from tdcr.kinematics import Bend, cable_lengths, tendon_routing
    home = np.array([t.home_length for t in tendon_routing(hidden)])
    # A slow spiral of both segments, like a calibration motion (amplitudes in rad).
    bends = [[Bend(0.5 * np.sin(0.3 * t + phases[0, 0]) * np.sin(0.05 * t), 0.5 * np.cos(0.3 * t + phases[1, 0]),
                   0.22),
              Bend(0.4 * np.sin(0.21 * t + phases[2, 0]), 0.4 * np.cos(0.17 * t + phases[3, 0]), 0.22)] for t in times]
    pulls = np.array([home - cable_lengths(hidden, b) for b in bends])
    recording = write_recording(tmp_path, hidden, pulls, times)
    tracker_t = np.arange(0.0, 38.0, 1 / 12)
    recording_t = tracker_t + 1.0  # the tracker started 1 s late
    joined = np.stack([np.interp(recording_t, times, pulls[:, i]) for i in range(6)], axis=1)
    tips = predict_tips(hidden, joined) + rng.normal(0, 3e-4, (len(tracker_t), 3))
    tracker = tmp_path / "tracker.csv"
    tracker.write_text("t,x,y,z\n" + "".join(f"{t:.4f},{x:.6f},{y:.6f},{z:.6f}\n" for t, (x, y, z) in zip(tracker_t, tips)))
    out = tmp_path / "calibrated.toml"
    common = ["--tracker", str(tracker), "--time-offset", "-1.0"]
    code, printed, err = run(capsys, "fit", str(recording), *common, "--robot", "extended", "--out", str(out),
                             "--model", "stretch", "--json")
    assert code == 0, err
    report = json.loads(printed)
    assert report["samples"] == len(tracker_t) and report["fit"]["mean_mm"] < 0.6  # about the tracker noise
    assert report["nominal"]["mean_mm"] > 5 * report["fit"]["mean_mm"]
    fitted = load_robot(out)
    for k, seg in enumerate(hidden.segments):
        assert fitted.segments[k].length == pytest.approx(seg.length, abs=2e-3)
        assert fitted.calibration.tendon_stretch[k] == pytest.approx(hidden.calibration.tendon_stretch[k], abs=0.05)
    # Offsets differ within a segment as the hidden ones do. Their common mode per segment only
    # changes the pretension of taut cables, which a motion that never lets them go slack cannot
    # see: the prior holds it, and the report says so.
    fitted_offsets = np.array(fitted.calibration.tendon_offsets).reshape(2, 3)
    hidden_offsets = np.array(hidden.calibration.tendon_offsets).reshape(2, 3)
    np.testing.assert_allclose(fitted_offsets - fitted_offsets.mean(axis=1, keepdims=True),
                               hidden_offsets - hidden_offsets.mean(axis=1, keepdims=True), atol=3e-4)
    names = {f"tendon {t} offset" for t in (3, 4, 5)}  # the tip segment's (the base's is seen through
    assert any(set(direction) == names and np.ptp(list(direction.values())) < 0.1  # the distal cables' load)
               for direction in report["unseen"]), report["unseen"]
    predictions = tmp_path / "out.csv"
    code, printed, err = run(capsys, "evaluate", str(recording), *common, "--robot", str(out),
                             "--predictions", str(predictions), "--json")
    assert code == 0, err
    assert json.loads(printed)["mean_mm"] == pytest.approx(report["fit"]["mean_mm"], abs=1e-3)
    rows = list(csv.reader(open(predictions)))
    assert rows[0] == ["timestamp", "tip_x", "tip_y", "tip_z"] and len(rows) == 1 + len(tracker_t)
    assert float(rows[1][0]) == pytest.approx(tracker_t[0]) and float(rows[1][3]) == pytest.approx(tips[0, 2], abs=2e-3)
