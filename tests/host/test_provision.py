"""Provisioning: parameters computed from the robot file match the host kinematics; set, read back, saved."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fake_controller import FakeController
from param_fake import ParamTableController, firmware_param_table
from tdcr.errors import ParamError, RobotFileError
from tdcr.kinematics import Bend, cable_lengths
from tdcr.kinematics.limits import JointLimits
from tdcr.link import Channel, CommandClient, ParamClient
from tdcr.provision import controller_parameters, provision
from tdcr.robot import ControllerConfig, load_robot

FIRMWARE_NAMES = {row[0] for row in firmware_param_table()}


def _firmware_cable(values: dict, channel: int, position_mm: float) -> float:
    """actuator_cable_from_position() of firmware/core/actuator.c, in m."""
    sign = -1.0 if values[f"ACT{channel}_REV"] else 1.0
    return (values[f"ACT{channel}_CABLE0"] + sign * position_mm) * 1e-3


def _firmware_position(values: dict, channel: int, cable_m: float) -> float:
    """actuator_position_from_cable(), mm."""
    offset = cable_m * 1e3 - values[f"ACT{channel}_CABLE0"]
    return -offset if values[f"ACT{channel}_REV"] else offset


def test_prototype_parameters_are_the_firmware_defaults_plus_identity():
    values = controller_parameters(load_robot("prototype"), 0)
    assert set(values) <= FIRMWARE_NAMES  # every name exists in params.h
    # The firmware's factory defaults were chosen for the seed prototype (retract-pull mount).
    defaults = {name: default for name, _t, default, _l, _h in firmware_param_table()}
    for name, value in values.items():
        if name not in ("CTRL_INDEX", "SEG_INDEX"):
            assert value == pytest.approx(defaults[name], abs=1e-4), name
    assert (values["CTRL_INDEX"], values["SEG_INDEX"], values["ACT_COUNT"]) == (0, 0, 3)


@pytest.mark.parametrize("pull", ["retract", "extend"])
@pytest.mark.parametrize("layout", ["per-segment", "one-board"])
@pytest.mark.parametrize("home_mm", [75.0, 40.0])  # mid-stroke, and nearer the retracted stop
def test_firmware_cable_lengths_equal_the_host_kinematics(pull, layout, home_mm):
    robot = load_robot("extended")
    robot = dataclasses.replace(robot, actuator=dataclasses.replace(robot.actuator, home_position=home_mm / 1000))
    if layout == "one-board":
        configs = (ControllerConfig(0, (0, 1), cable_pull=pull),)
    else:
        configs = (ControllerConfig(0, (0,), cable_pull=pull), ControllerConfig(1, (1,), cable_pull=pull))
    robot = dataclasses.replace(robot, controllers=configs)
    limits = JointLimits(robot)
    stroke_mm = robot.actuator.stroke * 1e3
    rng = np.random.default_rng(3)
    bends = [[Bend(*rng.uniform(-0.8, 0.8, 2), 0.22), Bend(*rng.uniform(-0.8, 0.8, 2), 0.22)] for _ in range(20)]
    for config in configs:
        values = controller_parameters(robot, config)
        assert values["ACT_COUNT"] == 3 * len(config.segments) and values["SEG_INDEX"] == config.segments[0]
        for j, k in enumerate(config.segments):
            for t in range(3):
                channel = 3 * j + t + 1
                cable = 3 * k + t  # host actuator order: segment by segment
                # The stroke ends are the host's cable limits (the distal cable runs through segment 0).
                ends = sorted(_firmware_cable(values, channel, p) for p in (0.0, stroke_mm))
                assert ends == pytest.approx([limits.cable_min[cable], limits.cable_max[cable]], abs=1e-12)
                # Retracted (position 0) is the shortest cable when retracting pulls.
                assert (_firmware_cable(values, channel, 0.0) == pytest.approx(ends[0])) == (pull == "retract")
                # Home: the straight pose, home_position from the retracted stop, for either pull.
                home = _firmware_position(values, channel, values[f"ACT{channel}_HOME"] * 1e-3)
                assert home == pytest.approx(home_mm)
                assert values[f"ACT{channel}_HOME"] * 1e-3 == pytest.approx(limits.straight[cable])
                # Any pose: the host's lengths map to a firmware position that gives them back, in stroke.
                for pose in bends:
                    length = cable_lengths(robot, pose)[cable]
                    x_host = limits.actuator_positions(cable_lengths(robot, pose))[cable] * 1e3
                    p = _firmware_position(values, channel, length)
                    assert p == pytest.approx(x_host)  # one definition of position
                    assert _firmware_cable(values, channel, p) == pytest.approx(length, abs=1e-12)


def test_geometry_and_encoder_direction():
    robot = load_robot("extended")
    robot = dataclasses.replace(robot, controllers=(ControllerConfig(
        0, (0, 1), encoder_reversed=(False, True, False, False, False, True)),))
    values = controller_parameters(robot, 0)
    assert values["SEG1_LENGTH"] == pytest.approx(220) and values["SEG2_RADIUS"] == pytest.approx(35)
    assert [round(values[f"SEG2_ANG{t}"]) for t in (1, 2, 3)] == [30, 150, 270]
    wrapped = dataclasses.replace(robot, segments=(dataclasses.replace(
        robot.segments[0], tendon_angles=tuple(np.radians([-90.0, 30.0, 510.0]))), robot.segments[1]))
    assert [round(controller_parameters(wrapped, 0)[f"SEG1_ANG{t}"]) for t in (1, 2, 3)] == [270, 30, 150]
    assert values["SEG1_SECTIONS"] == 7 and values["SPEED_MAX"] == pytest.approx(5.7)
    assert [values[f"ACT{n}_ENC_REV"] for n in range(1, 7)] == [0, 1, 0, 0, 0, 1]
    assert "ACT1_ENC_REV" not in controller_parameters(load_robot("extended"), 0)  # left as the board has it
    with pytest.raises(RobotFileError, match="no controller 2"):
        controller_parameters(load_robot("extended"), 2)


@pytest.fixture
def board():
    with ParamTableController(index=1) as fake:
        channel = Channel(fake.connection)
        params = ParamClient(channel, 1, fake.component, commands=CommandClient(channel, 1, fake.component))
        yield fake, params
        channel.close()


def test_provision_a_fresh_board_sets_verifies_saves_without_reboot(board):
    fake, params = board
    robot = load_robot("extended")
    report = provision(params, robot, 1)
    names = [c.name for c in report.changes]
    assert "SEG_INDEX" in names and fake.set_log[-1] == "SEG_INDEX"  # identity last
    assert fake.set_log == names
    # The distal cables run through segment 0: 440 mm straight.
    assert fake.value("ACT1_HOME") == pytest.approx(440) and fake.value("ACT1_CABLE0") == pytest.approx(365)
    assert fake.value("SEG1_ANG1") == pytest.approx(30)
    assert fake.value("SEG_INDEX") == 1 and fake.saved_params["SEG_INDEX"][0] == 1
    assert fake.reboots == 0 and report.saved and report.reboot_needed == ()
    assert report.verified == len(controller_parameters(robot, 1))
    text = "\n".join(report.lines())
    assert "controller 1 (segment 1): set" in text and "SEG_INDEX: 255 -> 1" in text
    assert "saved to flash (no reboot)" in text
    # Provisioning again changes nothing but still saves.
    fake.saved_params = None
    again = provision(params, robot, 1)
    assert again.changes == () and fake.saved_params is not None
    assert "already as the robot file says, saved" in again.lines()[0]
    # A power cycle keeps it.
    CommandClient(params.channel, 1, fake.component).send(246, [1])
    assert fake.value("SEG_INDEX") == 1


def test_dry_run_changes_nothing_and_identity_changes_name_the_reboot(board):
    fake, params = board
    report = provision(params, load_robot("extended"), 0, dry_run=True)
    assert fake.set_log == [] and fake.saved_params is None
    assert "CTRL_INDEX: 1 -> 0" in "\n".join(report.lines()) and report.reboot_needed == ("CTRL_INDEX",)
    assert "would set" in report.lines()[0]
    provision(params, load_robot("extended"), 0, save=False)
    assert fake.saved_params is None and fake.value("CTRL_INDEX") == 0


def test_a_value_the_board_refuses_is_an_error(board):
    fake, params = board
    robot = load_robot("prototype")
    long_stroke = dataclasses.replace(robot, actuator=dataclasses.replace(robot.actuator, stroke=3.0))
    with pytest.raises(ParamError, match="STROKE_MAX = 3000.0 was not taken.*only change while disarmed.*cross-checks"):
        provision(params, long_stroke, 0)
    assert fake.saved_params is None and fake.value("SEG_INDEX") == 255  # identity never half-set


@pytest.mark.parametrize("speed", [0.004, 0.008])
def test_writes_the_firmware_refuses_in_one_order_are_retried_in_another(board, speed):
    """Slower actuators: SPEED_RATED 4 is refused while SPEED_MAX is 5.7 (SPEED_MAX <= SPEED_RATED),
    so it is tried again after SPEED_MAX; faster ones work in the first pass."""
    fake, params = board
    robot = load_robot("prototype")
    changed = dataclasses.replace(robot, actuator=dataclasses.replace(robot.actuator, max_speed=speed))
    report = provision(params, changed, 0)
    assert fake.value("SPEED_RATED") == pytest.approx(speed * 1e3) and fake.value("SPEED_MAX") == pytest.approx(speed * 1e3)
    assert report.saved and fake.set_log[-1] == "SEG_INDEX"  # identity still last


def test_an_older_firmware_without_the_parameters_is_told_to_reflash():
    with FakeController() as fake:
        channel = Channel(fake.connection)
        try:
            params = ParamClient(channel, 1, fake.component)
            with pytest.raises(ParamError, match="has no parameter CTRL_INDEX.*tdcr flash --segment 0"):
                provision(params, load_robot("prototype"), 0)
        finally:
            channel.close()
