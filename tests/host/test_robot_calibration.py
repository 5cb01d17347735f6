"""A robot file's [calibration]: parsed and validated, written back with the file's comments, host only
(the boards keep the nominal [[segments]]), and used by status, move and tdcr chain."""

from __future__ import annotations

import math

import numpy as np
import pytest

from calibration_synthetic import calibrated
from fake_controller import DISARMED, FakeController
from tdcr.calibration.store import with_calibration
from tdcr.cli import main
from tdcr.errors import RobotFileError
from tdcr.kinematics import Arc
from tdcr.motion import KinematicModel
from tdcr.robot import builtin_robot_text, load_robot, parse_robot

CALIBRATION = """
[calibration]
model = "stretch"
frame_rotation_deg = [1.0, 0.0, 90.0]
frame_translation = [0.01, 0.0, -0.002]

[[calibration.segments]]
length = 0.2185
tendon_radius = 0.0342
tendon_angles_deg = [91, 209, 331]
tendon_offsets = [0.001, -0.0005, 0.0]
tendon_stretch = 0.2
"""


def test_calibration_replaces_the_kinematic_geometry_and_keeps_the_nominal():
    robot = parse_robot(builtin_robot_text("prototype") + CALIBRATION, "cal.toml")
    nominal = load_robot("prototype")
    assert robot.nominal_segments == nominal.segments
    seg = robot.segments[0]
    assert (seg.length, seg.length_min, seg.length_max, seg.tendon_radius) == (0.2185, 0.2185, 0.2185, 0.0342)
    assert [round(math.degrees(a), 9) for a in seg.tendon_angles] == [91, 209, 331]
    assert seg.sections == nominal.segments[0].sections and seg.max_curvature == nominal.segments[0].max_curvature
    cal = robot.calibration
    assert cal.tendon_offsets == (0.001, -0.0005, 0.0) and cal.tendon_stretch == (0.2,)
    assert cal.bending_stiffness == (1.0,) and cal.tip_marker == (0.0, 0.0, 0.0) and cal.model == "stretch"
    assert cal.frame_rotation == pytest.approx((math.radians(1.0), 0.0, math.radians(90.0)))
    # Without the table nothing changes.
    assert nominal.calibration is None and nominal.nominal_segments is nominal.segments


@pytest.mark.parametrize("old, new, expected", [
    ("[[calibration.segments]]\n", "[[calibration.segments]]\n[[calibration.segments]]\n",
     "1 [[calibration.segments]] tables, one per [[segments]]"),
    ("tendon_offsets = [0.001, -0.0005, 0.0]", "tendon_offsets = [0.001, 0.0]", "3 values, one per tendon"),
    ("tendon_radius = 0.0342", "tendon_radius = 0.15", "a radius below 1/max_curvature = 0.14 m"),
    ("tendon_stretch = 0.2", "tendon_stretch = -0.1", "a stretch ratio >= 0"),
    ("tendon_stretch = 0.2", "stretch = 0.2", "one of length, tendon_radius"),
    ("tendon_offsets = [0.001, -0.0005, 0.0]", "tendon_offsets = [0.2, 0.0, 0.0]", "offsets smaller than the stroke"),
    ("frame_translation = [0.01, 0.0, -0.002]", "frame_translation = [0.01, 0.0]", "a position [x, y, z] in m"),
    ("length = 0.2185", "length = 3.5", "a length below sections * pi / max_curvature = 3.07876 m"),
    ('model = "stretch"', "model = 3", "a string"),
])
def test_calibration_errors_name_the_table_and_key(old, new, expected):
    text = builtin_robot_text("prototype") + CALIBRATION.replace(old, new)
    with pytest.raises(RobotFileError) as info:
        parse_robot(text, "cal.toml")
    assert str(info.value).startswith("cal.toml: ") and expected in str(info.value)
    assert "calibration" in str(info.value)


def test_no_calibration_of_an_extensible_segment():
    text = builtin_robot_text("prototype").replace("extensible = false", "extensible = true\nlength_min = 0.2\n"
                                                                            "length_max = 0.24")
    assert "extensible = true" in text
    with pytest.raises(RobotFileError, match="inextensible segments only"):
        parse_robot(text + CALIBRATION, "cal.toml")
    with pytest.raises(RobotFileError, match="inextensible segments only"):
        parse_robot(text + CALIBRATION.replace("length = 0.2185\n", ""), "cal.toml")


def test_written_calibration_reads_back_and_keeps_the_file(tmp_path):
    _, _, hidden = calibrated(load_robot("extended"), seed=5)
    text = builtin_robot_text("extended")
    written = with_calibration(text, hidden, ["a header line"])
    assert written.startswith(text.rstrip("\n"))  # the user's file, comments and all, first
    assert "# a header line" in written
    back = parse_robot(written, "x.toml")
    assert back.nominal_segments == hidden.nominal_segments
    for ours, theirs in zip(back.segments, hidden.segments):
        assert ours.length == pytest.approx(theirs.length, rel=1e-6)
        assert ours.tendon_radius == pytest.approx(theirs.tendon_radius, rel=1e-6)
        turn = np.subtract(ours.tendon_angles, theirs.tendon_angles)
        np.testing.assert_allclose(np.angle(np.exp(1j * turn)), 0.0, atol=1e-7)  # the file wraps to +-180
    np.testing.assert_allclose(back.calibration.tendon_offsets, hidden.calibration.tendon_offsets, rtol=1e-6)
    np.testing.assert_allclose(back.calibration.tendon_stretch, hidden.calibration.tendon_stretch, rtol=1e-4)
    np.testing.assert_allclose(back.calibration.frame_rotation, hidden.calibration.frame_rotation, rtol=1e-6)
    # Written again, the old table goes.
    assert with_calibration(written, back).count("[calibration]") == 1


@pytest.fixture
def fake_and_file(tmp_path):
    """A fake prototype controller (nominal geometry, as `tdcr flash` left it) and a calibrated
    prototype robot file."""
    _, _, hidden = calibrated(load_robot("prototype"), seed=2, stretch=0.25, spec="stretch")
    path = tmp_path / "calibrated.toml"
    path.write_text(with_calibration(builtin_robot_text("prototype"), hidden))
    controller = FakeController(time_scale=3.0).start()
    yield controller, path
    controller.stop()


def test_status_and_move_drive_a_calibrated_robot_through_nominal_controllers(fake_and_file, capsys):
    fake, path = fake_and_file
    robot = load_robot(path)
    model = KinematicModel(robot)
    argv = ["--connect", fake.connection, "--timeout", "2", "--robot", str(path)]
    assert main(["home", *argv]) == 0
    assert main(["status", *argv]) == 0
    out = capsys.readouterr().out
    assert "tip unknown" not in out  # the boards' nominal geometry matches the file's [[segments]]
    straight_cables = np.full(3, 0.22)  # the fake holds every cable at its home length
    tip = model.tip_from_cables(straight_cables)
    assert "tip " + " ".join(f"{round(v, 4) + 0.0:+.4f}" for v in tip) + " m" in out
    assert not np.allclose(tip, [0, 0, 0.22], atol=1e-3)  # at home the calibrated robot is not straight
    # A move: the cables it commands are the calibrated model's (offsets, stretch included).
    target = model.tip_from_cables(model.cables_from_arcs([Arc(robot.segments[0].length, 2.0, 0.5)]))
    code = main(["move", *argv, "--position", ",".join(f"{v:.6f}" for v in target), "--arm", "--speed-scale", "0.9"])
    out = capsys.readouterr()
    assert code == 0, out.err
    assert float(out.out.split(" mm from the target")[0].split(", ")[-1]) < 1.0
    final = np.array(fake.segments[0].lengths)
    expected = model.solve(target).cables
    np.testing.assert_allclose(final, expected, atol=2e-4)
    nominal_cables = KinematicModel(load_robot("prototype")).solve(target).cables
    assert np.abs(final - nominal_cables).max() > 1e-3  # the calibration changed what was driven
    assert fake.state == DISARMED and not fake.faults


def test_chain_list_shows_both_and_editing_the_chain_drops_the_calibration(tmp_path, capsys):
    _, _, hidden = calibrated(load_robot("prototype"), seed=2, stretch=0.25, spec="stretch")
    path = tmp_path / "mine.toml"
    path.write_text(with_calibration(builtin_robot_text("prototype"), hidden))
    assert main(["chain", "list", "--robot", str(path)]) == 0
    out = capsys.readouterr().out
    assert "segment 0: length 0.22 m, tendon radius 0.035 m" in out
    assert f"calibrated (stretch, host only): length {hidden.segments[0].length:.5g} m" in out
    assert main(["chain", "add", "--robot", str(path)]) == 0
    out = capsys.readouterr().out
    assert "removed its [calibration]" in out and "tdcr calibrate fit" in out
    robot = load_robot(path)
    assert robot.calibration is None and len(robot.segments) == 2


# --- [plant]: the sim's hidden truth ---------------------------------------------------------------

PLANT = """
[plant]
frame_rotation_deg = [0.0, 0.0, 30.0]
frame_translation = [0.1, 0.0, 0.02]
tracker_noise = 0.0005
backlash = 0.0002
deadband = 0.1
encoder_noise = 2

[[plant.segments]]
length = 0.223
tendon_offsets = [0.002, 0.0, -0.001]
tendon_stretch = 0.15
"""


def test_plant_is_the_sims_alone_and_is_a_calibration_of_the_nominal_robot():
    robot = parse_robot(builtin_robot_text("prototype") + PLANT, "plant.toml")
    nominal = load_robot("prototype")
    # Every other command sees the file's robot: the plant is what the sim hides.
    assert robot.segments == nominal.segments and robot.calibration is None
    plant = robot.plant
    assert (plant.tracker_noise, plant.backlash, plant.deadband, plant.encoder_noise) == (0.0005, 0.0002, 0.1, 2.0)
    truth = plant.robot(robot)
    assert truth.segments[0].length == 0.223 and truth.segments[0].tendon_radius == nominal.segments[0].tendon_radius
    assert truth.nominal_segments == nominal.segments and truth.plant is None
    assert truth.calibration.tendon_offsets == (0.002, 0.0, -0.001)
    assert truth.calibration.tendon_stretch == (0.15,)
    assert np.degrees(truth.calibration.frame_rotation[2]) == pytest.approx(30.0)
    # No [[plant.segments]]: the drawing's geometry, only the frame and the sim's imperfections.
    bare = parse_robot(builtin_robot_text("prototype") + "[plant]\nbacklash = 0.001\n", "plant.toml").plant
    assert bare.segments == nominal.segments and bare.calibration.tendon_offsets == (0.0, 0.0, 0.0)
    assert bare.tracker_noise == 0.0003 and bare.deadband is None


@pytest.mark.parametrize("old, new, expected", [
    ("tracker_noise = 0.0005", "tracker_noise = 0.02", "[plant] key 'tracker_noise': expected a standard deviation in m, 0 to 0.01, got 0.02"),
    ("deadband = 0.1", "deadband = 0.95", "a fraction of full duty in [0, 0.9]"),
    ("backlash = 0.0002", "backlash = -0.001", "a backlash in m, 0 to 0.01"),
    ("encoder_noise = 2", "encoder_noise = 500", "0 to 100 counts"),
    ("tendon_stretch = 0.15", "tendon_stretch = -1", "segment 0 ([[plant.segments]] table), key 'tendon_stretch'"),
    ("encoder_noise = 2", "model = \"x\"", "[plant] key 'model': expected one of"),
    ("[[plant.segments]]", "[[plant.segments]]\n[[plant.segments]]", "1 [[plant.segments]] tables, one per [[segments]]"),
])
def test_plant_errors_name_the_table_and_key(old, new, expected):
    text = builtin_robot_text("prototype") + PLANT.replace(old, new)
    with pytest.raises(RobotFileError) as info:
        parse_robot(text, "plant.toml")
    message = str(info.value)
    assert message.startswith("plant.toml: ") and "plant" in message
    assert expected in message, message
