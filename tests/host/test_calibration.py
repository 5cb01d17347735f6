"""Calibration library: tendon mechanics, the calibrated robot in every kinematic path, recovery of hidden parameters, model choice, data loading."""

from __future__ import annotations

import dataclasses
import math
import pathlib

import numpy as np
import pytest

from tdcr.calibration import data as calibration_data
from tdcr.calibration import fit as calibration_fit
from tdcr.calibration import model as calibration_model
from tdcr.calibration.model import MODELS, predict_tips, rotation_matrix
from tdcr.errors import UsageError
from tdcr.kinematics import IKSolver, JointLimits, forward, home_bends
from tdcr.kinematics.chain import (
    ChainModel,
    batch_cable_lengths,
    bends_from_cables,
    cable_lengths,
    flatten,
    tendon_routing,
)
from tdcr.kinematics.common import Bend
from tdcr.kinematics.mechanics import ShapeStretch, TendonMechanics, solve_shapes, stretches, tensions
from tdcr.motion.model import KinematicModel
from tdcr.provision import controller_parameters
from tdcr.robot import Calibration, load_robot

from calibration_synthetic import calibrated, random_bends, synthetic, write_recording

DATA = pathlib.Path(__file__).resolve().parents[1] / "data" / "ftdcr_v4"
FTDCR = load_robot(DATA / "nominal.toml")
EXTENDED = load_robot("extended")


# --- mechanics ----------------------------------------------------------------------------------

@pytest.mark.parametrize("robot", [FTDCR, EXTENDED], ids=["continuous", "7 sections"])
def test_cables_the_ik_asks_for_give_back_its_shape(robot):
    # The IK's cable map (path + offset - stretch under the least tensions) and the forward
    # mechanics (energy minimum, slack tendons carry nothing) are inverses.
    _, _, hidden = calibrated(robot, stretch=0.4)
    rng = np.random.default_rng(0)
    for bends in random_bends(hidden, rng, 25, 0.5 if robot is EXTENDED else 0.8):
        back = bends_from_cables(hidden, cable_lengths(hidden, bends))
        np.testing.assert_allclose(flatten(back), flatten(bends), atol=2e-9)


def test_a_released_cable_carries_nothing_and_changes_nothing():
    _, _, hidden = calibrated(FTDCR)
    bends = [Bend(0.6, 0.2, s.length) for s in hidden.segments]
    lengths = cable_lengths(hidden, bends)
    q = np.array(flatten(bends)).reshape(1, -1, 3)[:, :, :2]
    tension = tensions(TendonMechanics.of(hidden), q)[0]
    slack = int(np.flatnonzero(tension == 0)[0])
    loose = list(lengths)
    loose[slack] += 0.004  # 4 mm more cable than the shape needs
    np.testing.assert_allclose(flatten(bends_from_cables(hidden, loose)), flatten(bends), atol=1e-9)
    # ... while the same release of a loaded cable lets the robot move.
    loaded = int(np.argmax(tension))
    loose = list(lengths)
    loose[loaded] += 0.004
    assert np.abs(np.subtract(flatten(bends_from_cables(hidden, loose)), flatten(bends))).max() > 1e-3


def test_inextensible_taut_cables_are_the_kinematic_model():
    # No offsets, no stretch, nominal geometry: the mechanics reproduces the least-squares inverse.
    cal = Calibration(tendon_offsets=(0.0,) * 9, tendon_stretch=(0.0,) * 3, bending_stiffness=(1.0,) * 3)
    robot = dataclasses.replace(FTDCR, calibration=cal, nominal=FTDCR.segments)
    rng = np.random.default_rng(1)
    for bends in random_bends(FTDCR, rng, 20):
        lengths = cable_lengths(FTDCR, bends)
        np.testing.assert_allclose(flatten(bends_from_cables(robot, lengths)),
                                   flatten(bends_from_cables(FTDCR, lengths)), atol=1e-8)


def test_scalar_and_batch_stretch_agree():
    for robot in (FTDCR, EXTENDED):
        _, _, hidden = calibrated(robot, stretch=0.5)
        mech = TendonMechanics.of(hidden)
        rng = np.random.default_rng(2)
        b = rng.uniform(-0.7, 0.7, (40, len(robot.segments), 2))
        batch = stretches(mech, b)
        scalar = ShapeStretch(mech)
        for row, shape in zip(batch, b):
            q = [x for (u, v), seg in zip(shape, hidden.segments) for x in (u, v, seg.length)]
            np.testing.assert_allclose(scalar(q), row, atol=1e-15)
        assert batch.min() >= 0.0 and batch.max() > 1e-4  # tensions only pull, and they do stretch
        # batch_cable_lengths (the IK's seed table) is cable_lengths, row by row.
        lengths = batch_cable_lengths(hidden, b[:, :, 0], b[:, :, 1], [s.length for s in hidden.segments])
        for row, shape in zip(lengths, b):
            bends = [Bend(u, v, seg.length) for (u, v), seg in zip(shape, hidden.segments)]
            np.testing.assert_allclose(row, cable_lengths(hidden, bends), atol=1e-14)


def test_solver_handles_every_slack_pattern():
    mech = TendonMechanics.of(calibrated(FTDCR)[2])
    rng = np.random.default_rng(4)
    pulls = rng.uniform(-0.01, 0.008, (300, 9))
    b, hessian = solve_shapes(mech, pulls)
    from tdcr.kinematics.mechanics import energy_gradient
    assert np.abs(energy_gradient(mech, b, pulls)).max() < 1e-9 * np.abs(hessian).max()
    assert np.all(np.isfinite(b))
    released = solve_shapes(mech, np.full((1, 9), -0.005))[0]
    assert np.abs(released).max() == 0.0  # every cable slack: straight


# --- the calibrated robot everywhere ------------------------------------------------------------

def test_calibration_is_host_only():
    _, _, hidden = calibrated(EXTENDED)
    for config in range(len(EXTENDED.segments)):
        assert controller_parameters(hidden, config) == controller_parameters(EXTENDED, config)
    assert hidden.nominal_segments == EXTENDED.segments
    assert hidden.segments != EXTENDED.segments
    limits, nominal_limits = JointLimits(hidden), JointLimits(EXTENDED)
    assert limits.cable_min == nominal_limits.cable_min and limits.cable_max == nominal_limits.cable_max
    # Straight needs each actuator at home plus its tendon's offset (the slack to take up).
    home = cable_lengths(hidden, home_bends(hidden))
    # Each tendon pulled its offset past home; with cable_pull "retract" pulling is retracting.
    np.testing.assert_allclose(limits.actuator_positions(home),
                               EXTENDED.actuator.home_position - np.array(hidden.calibration.tendon_offsets),
                               atol=1e-15)


def test_ik_and_motion_drive_the_calibrated_robot():
    _, _, hidden = calibrated(EXTENDED, stretch=0.3)
    model = KinematicModel(hidden)
    solver = IKSolver(hidden)
    rng = np.random.default_rng(5)
    reached = 0
    for bends in random_bends(hidden, rng, 20, 0.5):
        target = forward(bends)[:3, 3]
        outcome = model.solve(target)
        if not outcome.reachable:
            continue
        reached += 1
        # What the mechanics says those cables do is where the IK aimed.
        np.testing.assert_allclose(model.tip_from_cables(outcome.cables), target, atol=1e-6)
        assert model.within_limits(outcome.cables)
    assert reached >= 18
    # The IK's limit projection sees the stretch too: its cable gradient matches differences.
    chain = ChainModel(hidden)
    q = flatten(random_bends(hidden, rng, 1, 0.5)[0])
    for cable in range(hidden.actuator_count):
        grad = chain.cable_gradient(q, cable)
        for i in (0, 1, 3, 4):
            up, down = list(q), list(q)
            up[i] += 1e-6
            down[i] -= 1e-6
            numeric = (chain.cables(up)[cable] - chain.cables(down)[cable]) / 2e-6
            assert grad[i] == pytest.approx(numeric, abs=1e-6)
    assert solver.limits.straight == [t.home_length for t in tendon_routing(EXTENDED)]


# --- the fit ------------------------------------------------------------------------------------

def test_fit_recovers_hidden_parameters_within_their_uncertainty():
    truth, x_true, hidden = calibrated(FTDCR, seed=7)
    rng = np.random.default_rng(8)
    dataset = synthetic(hidden, rng)
    result = calibration_fit.fit(FTDCR, dataset, MODELS["stretch+holes"])
    true = {p.name: v for p, v in zip(truth.parameters, x_true)}
    z = []
    for p, value, sigma in zip(result.model.parameters, result.x, result.sigma):
        if p.kind in ("rotation", "translation"):
            continue  # relative to each fit's own start frame: compared as a whole below
        z.append((value - true[p.name]) / sigma)
        assert abs(z[-1]) < 3.5, f"{p.name}: {p.shown(value)} vs true {p.shown(true[p.name])} +- {p.shown(sigma)}"
        assert sigma < 0.5 * p.prior, f"{p.name}: the data should pin it ({sigma} vs prior {p.prior})"
    assert 0.3 < np.sqrt(np.mean(np.square(z))) < 2.0  # the uncertainty is neither far too small nor too big
    fitted = result.robot.calibration
    # The base's axis in the tracker frame (a turn about it is the gauge every tendon angle shares).
    axis = rotation_matrix(fitted.frame_rotation)[:, 2] @ rotation_matrix(hidden.calibration.frame_rotation)[:, 2]
    assert np.degrees(np.arccos(min(axis, 1.0))) < 0.2
    np.testing.assert_allclose(fitted.frame_translation, hidden.calibration.frame_translation, atol=3e-4)
    assert np.mean(result.errors) < 0.0004  # about the noise
    # The fitted robot file predicts what the fit predicted.
    np.testing.assert_allclose(predict_tips(result.robot, dataset.pulls), result.model.predict(result.x, dataset.pulls),
                               atol=1e-12)


def test_model_choice_follows_the_data():
    rng = np.random.default_rng(9)
    candidates = (MODELS["geometry"], MODELS["stretch"])
    _, _, stiff_cables = calibrated(FTDCR, seed=1, stretch=0.0, spec="stretch")
    chosen = calibration_fit.calibrate(FTDCR, synthetic(stiff_cables, rng, 240), candidates)
    assert chosen.fit.spec.name == "geometry"  # stretch adds nothing the held-out motions show
    _, _, stretchy = calibrated(FTDCR, seed=1, stretch=0.35, spec="stretch")
    chosen = calibration_fit.calibrate(FTDCR, synthetic(stretchy, rng, 240), candidates)
    assert chosen.fit.spec.name == "stretch"
    by_model = {v.spec.name: v.mean for v in chosen.validations}
    assert by_model["stretch"] < 0.5 * by_model["geometry"]
    assert set(chosen.validations[0].by_group()) == {"taut", "tendon"}


def test_choose_prefers_the_simplest_within_tolerance():
    def validation(name, mean):
        return calibration_fit.CrossValidation(MODELS[name], ["a"], np.array([mean]), {}, 0.0)
    picks = [validation("geometry", 5.0), validation("stretch", 4.0), validation("stretch+holes", 3.95)]
    assert calibration_fit.choose(picks).spec.name == "stretch"
    picks[2] = validation("stretch+holes", 3.0)
    assert calibration_fit.choose(picks).spec.name == "stretch+holes"


def test_motion_classes_and_folds():
    assert [calibration_data.motion_class(label) for label in (
        "rep1_tendon0_id4_pull", "rep1_tendon0_id4_pull_hold", "rep1_seg2_dir60", "rep1_seg3_circle",
        "rep1_pair12_same_dir0_hold", "rep2_pair13_opp_dir300")] == ["tendon", "tendon", "seg", "circle", "pair", "pair"]
    dataset = calibration_data.read_ftdcr(DATA / "train.csv", 9)
    folds = calibration_fit.folds(dataset)
    assert {f: folds.count(f) for f in set(folds)} == {"tendon": 134, "seg": 474, "circle": 109, "pair": 903}
    unlabelled = dataclasses.replace(dataset, labels=[""] * len(dataset))
    blocks = calibration_fit.folds(unlabelled)
    assert len(set(blocks)) == calibration_fit.TIME_BLOCKS and blocks[0] != blocks[-1]


# --- data ---------------------------------------------------------------------------------------

def test_ftdcr_file_in_metres_and_mm(tmp_path):
    dataset = calibration_data.read_ftdcr(DATA / "train.csv", 9)
    assert len(dataset) == 1620 and dataset.unit == 1000.0
    assert dataset.pulls[0, 0] == pytest.approx(-0.061359e-3)
    assert dataset.tips[0] == pytest.approx([-2.085078e-3, 8.168024e-3, 187.961009e-3])
    metres = tmp_path / "m.csv"
    metres.write_text("timestamp,a_m,b_m,c_m,tip_x,tip_y,tip_z\n0,0.001,0,0,0,0,0.2\n")
    one = calibration_data.read_ftdcr(metres, 3)
    assert one.unit == 1.0 and one.pulls[0, 0] == 0.001


@pytest.mark.parametrize("text, message", [
    ("timestamp,a_mm,b_mm,c_mm,tip_x,tip_y\n0,1,2,3,4,5\n", "missing column tip_z"),
    ("timestamp,a_mm,b_mm,tip_x,tip_y,tip_z\n0,1,2,3,4,5\n", "2 pull columns (a_mm, b_mm) but the robot has 3 tendons"),
    ("timestamp,a_mm,b_mm,c_mm,tip_x,tip_y,tip_z\n", "a header but no rows"),
    ("timestamp,a_mm,b_mm,c_mm,tip_x,tip_y,tip_z\n0,1,nan,3,4,5,6\n", "row 2, column b_mm: nan"),
    ("timestamp,a_mm,b_mm,c_mm,tip_x,tip_y,tip_z\n0,1,x,3,4,5,6\n", "row 2, column b_mm: not a number"),
    ("timestamp,a_mm,b_mm,c_mm,tip_x,tip_y,tip_z\n0,1,2,3,4,5\n", "row 2 has 6 cells, the header 7"),
    ("timestamp,a_mm,b_m,c_mm,tip_x,tip_y,tip_z\n0,1,2,3,4,5,6\n", "pull columns mix units"),
    ("", "empty file"),
])
def test_broken_ftdcr_files_are_named(tmp_path, text, message):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(UsageError, match=message.replace("(", r"\(").replace(")", r"\)")):
        calibration_data.read_ftdcr(path, 3)


def test_recording_joined_with_a_tracker_export(tmp_path):
    robot = load_robot("prototype")
    times = np.arange(0.0, 10.0, 0.05)
    pulls = np.stack([0.002 * np.sin(times), -0.001 * np.sin(times), 0.0005 * np.cos(times)], axis=1)
    recording = write_recording(tmp_path, robot, pulls, times)
    # The tracker started 2.5 s after the recording, samples at 30 Hz, misses a frame, and
    # runs past the recording's end.
    track_t = np.arange(0.0, 9.0, 1 / 30)
    lines = ["t,x,y,z"] + [f"{t:.4f},{0.01 * t:.6f},{-0.02:.6f},{0.2:.6f}" for t in track_t]
    lines[40] = f"{track_t[39]:.4f},,,"
    tracker = tmp_path / "track.csv"
    tracker.write_text("\n".join(lines) + "\n")
    dataset = calibration_data.load([str(recording)], robot, [str(tracker)], time_offset=-2.5)
    inside = track_t + 2.5 <= times[-1]  # recording t = tracker t + 2.5
    assert len(dataset) == inside.sum() - 1  # less the frame the tracker missed
    row = 10
    t = dataset.times[row]
    assert dataset.tips[row] == pytest.approx([0.01 * t, -0.02, 0.2], abs=1e-6)
    assert dataset.pulls[row] == pytest.approx(np.array([0.002 * np.sin(t + 2.5), -0.001 * np.sin(t + 2.5),
                                                         0.0005 * np.cos(t + 2.5)]), abs=2e-6)
    # A 2-D Tracker export: its x, y are the robot's x, z; y is not measured.
    tracker2 = tmp_path / "tracker.txt"
    tracker2.write_text("mass A\nt\tx\ty\n" + "".join(f"{t:.3f}\t{0.01 * t:.5f}\t0.2\n" for t in track_t))
    flat = calibration_data.load([str(recording)], robot, [str(tracker2)], tracker_axes="x,z")
    assert np.all(np.isnan(flat.tips[:, 1])) and flat.tips[5, 2] == pytest.approx(0.2)
    with pytest.raises(UsageError, match="1 tdcr recording.*but 0 --tracker"):
        calibration_data.load([str(recording)], robot)
    with pytest.raises(UsageError, match="not a tdcr recording of this robot: missing columns l0, l1, l2"):
        calibration_data.load([str(tracker)], robot, [str(tracker)])
    with pytest.raises(UsageError, match="no tracker sample within"):
        calibration_data.load([str(recording)], robot, [str(tracker)], time_offset=100.0)


def test_two_axis_data_fits_on_what_is_measured():
    _, _, hidden = calibrated(FTDCR, seed=11)
    dataset = synthetic(hidden, np.random.default_rng(12), 300)
    dataset.tips[:, 1] = np.nan  # a camera that sees x and z only
    result = calibration_fit.fit(FTDCR, dataset, MODELS["geometry"])
    assert np.all(np.isfinite(result.x)) and np.all(np.isfinite(result.sigma))
    assert result.errors.shape == (300,)
    assert not math.isnan(float(result.errors.mean()))


# --- a tracker on its own clock, holds, and a fit judged against a known truth -----------------

def _hold_and_ramp(times, robot):
    """Pulls of a motion of ramps and 2 s holds between random poses (what `calibrate motion` plays)."""
    rng = np.random.default_rng(4)
    knots_t = np.arange(0.0, times[-1] + 4.0, 2.0)
    poses = rng.uniform(-0.004, 0.004, (len(knots_t) // 2 + 1, robot.actuator_count))
    poses[0] = 0.0  # from straight, where a robot starts
    knots = np.repeat(poses, 2, axis=0)[1:len(knots_t) + 1]  # hold, ramp, hold, ...
    return np.stack([np.interp(times, knots_t, knots[:, i]) for i in range(robot.actuator_count)], axis=1)


def test_time_offset_auto_finds_the_trackers_clock_and_at_rest_keeps_one_sample_per_hold(tmp_path):
    robot = load_robot("prototype")
    times = np.arange(0.0, 60.0, 0.05)  # the recording: 20 Hz from its own start
    pulls = _hold_and_ramp(times, robot)
    recording = write_recording(tmp_path, robot, pulls, times)
    # The tracker: 30 Hz, its clock 17.31 s ahead, started before the recording, noisy.
    offset = 17.31
    track_t = np.arange(10.0, 80.0, 1 / 30)
    tips = predict_tips(robot, _hold_and_ramp(track_t - offset, robot))
    tips += np.random.default_rng(5).normal(0.0, 0.0003, tips.shape)
    tracker = tmp_path / "track.csv"
    tracker.write_text("t,x,y,z\n" + "".join(f"{t:.4f},{x:.6f},{y:.6f},{z:.6f}\n" for t, (x, y, z) in zip(track_t, tips)))
    found, correlation = calibration_data.estimate_time_offset(times, pulls, track_t, tips)
    assert found == pytest.approx(offset, abs=0.02) and correlation > 0.6  # tip and cable speeds: alike, not equal
    dataset = calibration_data.load([str(recording)], robot, [str(tracker)], "auto")
    assert "found by motion" in dataset.source
    # Within what the offset's 20 ms tolerance allows on the ramps (at most 4 mm/s).
    assert np.abs(dataset.pulls - _hold_and_ramp(dataset.times - offset, robot)).max() < 0.004 * 0.02
    held = calibration_data.load([str(recording)], robot, [str(tracker)], "auto", rest_only=True)
    # 2 s holds less 0.25 s at either end: one averaged sample each, the tracker's noise averaged down.
    assert 12 <= len(held) <= 15 and "holds, each averaged" in held.source
    truth = predict_tips(robot, _hold_and_ramp(held.times - offset, robot))
    assert np.linalg.norm(held.tips - truth, axis=1).max() < 0.0003
    # Another motion's tracker export: nothing lines up, and it says so.
    other = tmp_path / "other.csv"
    shuffled = tips[np.random.default_rng(6).permutation(len(tips))]
    other.write_text("t,x,y,z\n" + "".join(f"{t:.4f},{x:.6f},{y:.6f},{z:.6f}\n" for t, (x, y, z) in zip(track_t, shuffled)))
    with pytest.raises(UsageError, match="cannot line its clock up with .* is it the same motion"):
        calibration_data.load([str(recording)], robot, [str(other)], "auto")
    # A recording without holds has nothing at rest.
    moving = write_recording(tmp_path, robot, 0.003 * np.sin(3 * times)[:, None] * np.ones(3), times)
    with pytest.raises(UsageError, match="no tracker sample .* at rest"):
        calibration_data.load([str(moving)], robot, [str(tracker)], 17.31, rest_only=True)


def test_a_hold_jittering_one_encoder_count_either_way_is_at_rest_throughout():
    # A holding controller's readings (0.05 mm counts) wander a count either side; readings 2
    # counts apart differ by 1.0000000000000167e-4 m here, just beyond a 0.1 mm limit, which
    # split holds into two samples of one measurement (seen in the SITL calibration under load).
    times = np.arange(0.0, 2.0, 0.05)
    readings = np.resize([0.23150, 0.23155, 0.23150, 0.23145], len(times))  # as recorded
    lengths = readings[:, None] * np.ones(3)
    at = np.arange(0.3, 1.7, 0.01)
    assert calibration_data.at_rest(times, lengths, at).all()
    moved = lengths.copy()
    moved[20:, 0] += 0.00015  # three counts: a move, not jitter
    assert not calibration_data.at_rest(times, moved, np.array([1.0])).any()


def test_recovery_compares_what_the_data_can_see():
    from tdcr.calibration import recovery
    truth, x_true, hidden = calibrated(EXTENDED, seed=5, stretch=0.2)
    dataset = synthetic(hidden, np.random.default_rng(6), 300)
    result = calibration_fit.fit(EXTENDED, dataset, MODELS["stretch+holes"])
    quantities = recovery.compare(result, hidden)
    z = np.array([q.z for q in quantities])
    assert len(quantities) == 6 + 2 * (2 + 3 + 1) + 6
    assert np.abs(z).max() < 3.5 and 0.3 < np.sqrt(np.mean(z ** 2)) < 2.0
    # The turn about the base axis is no quantity: a truth turned so, with its frame turned back,
    # is the same robot to the tracker and compares the same.
    turn = math.radians(7.0)
    turned = dataclasses.replace(
        hidden, segments=tuple(dataclasses.replace(s, tendon_angles=tuple(a + turn for a in s.tendon_angles))
                               for s in hidden.segments),
        calibration=dataclasses.replace(hidden.calibration, frame_rotation=tuple(
            calibration_model.rotation_vector(rotation_matrix(hidden.calibration.frame_rotation)
                                              @ rotation_matrix([0.0, 0.0, -turn])))))
    np.testing.assert_allclose(predict_tips(turned, dataset.pulls), predict_tips(hidden, dataset.pulls), atol=1e-9)
    again = recovery.compare(result, turned)
    for a, b in zip(quantities, again):
        assert b.z == pytest.approx(a.z, abs=1e-3), a.name
    # And a fit that is off is seen to be: a truth with one offset moved by 10 sigma.
    shifted = dataclasses.replace(hidden, calibration=dataclasses.replace(
        hidden.calibration, tendon_offsets=(hidden.calibration.tendon_offsets[0] + 10 * quantities[-6].sigma / 1e3,)
        + hidden.calibration.tendon_offsets[1:]))
    off = {q.name: q.z for q in recovery.compare(result, shifted)}
    assert off["tendon 0 offset"] == pytest.approx(quantities[-6].z - 10, abs=1e-6)
    # The verdict: nothing wrong with the fit against its truth; the moved one named.
    assert recovery.verdict(result, hidden) == []
    assert 0.001 < recovery.consistency(result, hidden).p
    problems = recovery.verdict(result, shifted)
    assert any(p.startswith("tendon 0 offset is") for p in problems), problems
    assert any(p.startswith("the errors together") for p in problems), problems


def test_count_readings_give_their_step_and_each_cables_last_move():
    q = 5e-5
    # Cable 0 pulled (length falls) 1 mm, overshooting a count and settling back two, then a
    # holding controller's one-count jitter; cable 1 released by 0.5 mm; cable 2 never moves.
    c0 = 0.22 - q * np.array([0, 5, 10, 15, 20, 21, 19, 20, 19, 19, 20, 19])
    c1 = 0.22 + q * np.array([0, 0, 0, 4, 8, 10, 10, 9, 10, 10, 9, 10])
    c2 = np.full(len(c0), 0.22)
    lengths = np.stack([c0, c1, c2], axis=1)
    assert calibration_data.reading_step(lengths) == pytest.approx(q, abs=1e-12)
    moves = calibration_data.last_move(lengths, q)
    np.testing.assert_array_equal(moves[:, 0], [0] + [1] * 11)  # settling back is no release
    np.testing.assert_array_equal(moves[:, 1], [0, 0, 0] + [-1] * 9)  # 4 counts: more than jitter
    np.testing.assert_array_equal(moves[:, 2], [0] * 12)
    # Readings that change by no recurring step (continuous, or every row a new value) have none.
    assert calibration_data.reading_step(np.linspace(0.2, 0.21, 50)[:, None] ** 2) == 0.0


def test_the_fit_finds_the_actuators_overshoot_past_their_count_readings():
    # Holds whose actuators rest a count past their readings in the direction they last moved
    # (a controller stopping on the count and coasting), read in counts, with a tracker better
    # than a count's effect on the tip: the fit finds the overshoot and stays within its own
    # uncertainty; taking the readings as exact, it does not.
    from tdcr.calibration import recovery
    _, _, hidden = calibrated(EXTENDED, seed=5, stretch=0.2)
    rng = np.random.default_rng(9)
    q, overshoot = 5e-5, 5e-5
    home = np.array([t.home_length for t in tendon_routing(hidden)])
    true = np.array([home - cable_lengths(hidden, bends) for bends in random_bends(hidden, rng, 60)])
    approach = np.sign(true)  # each hold reached from straight, as `calibrate motion` mostly does
    readings = np.round((true - overshoot * approach) / q) * q
    tips = predict_tips(hidden, true)
    tips = tips + rng.normal(0.0, 3e-5, tips.shape)
    counted = calibration_data.Dataset("holds", np.arange(60.0), readings, tips, [""] * 60, 1.0, ["holds"] * 60,
                                       np.full(60, q / math.sqrt(12.0)), approach)
    result = calibration_fit.fit(EXTENDED, counted, MODELS["stretch+holes"])
    assert abs(result.overshoot - overshoot) < 3 * result.overshoot_sigma < overshoot
    assert recovery.verdict(result, hidden) == []
    exact = dataclasses.replace(counted, pull_sigma=np.zeros(60), approach=np.zeros(true.shape))
    naive = calibration_fit.fit(EXTENDED, exact, MODELS["stretch+holes"])
    assert naive.overshoot_sigma == 0.0
    assert recovery.verdict(naive, hidden) != []
