"""Robot description: the [[controllers]] tables (which board drives which segments), every error."""

from __future__ import annotations

import pytest

from tdcr import sim
from tdcr.errors import RobotFileError
from tdcr.robot import ControllerConfig, load_robot, parse_robot

SEGMENT = """
[[segments]]
length = 0.22
tendon_radius = 0.035
sections = 7
max_curvature = 7.142857
"""

HEAD = """
[actuator]
stroke = 0.150
max_speed = 0.0057
home_position = 0.075
max_pull_force = 1500.0
max_push_force = 1200.0
"""


def _robot(segments: int, controllers: str = "") -> str:
    # Each segment's tendons turned 40 deg from the previous one's: they run through the same
    # disks and must not share holes.
    turned = [SEGMENT.replace("max_curvature", f"tendon_angles_deg = {[a + 40 * k for a in (90, 210, 330)]}\n"
                                               f"max_curvature") for k in range(segments)]
    return HEAD + "".join(turned) + controllers


def _error(text: str) -> str:
    with pytest.raises(RobotFileError) as info:
        parse_robot(text, "mine.toml")
    return str(info.value)


def test_without_controllers_one_3_actuator_board_per_segment():
    robot = load_robot("extended")
    assert robot.controllers == ()
    configs = robot.controller_configs()
    assert [(c.index, c.segments, c.actuators, c.connection, c.cable_pull) for c in configs] == [
        (0, (0,), 3, None, "retract"), (1, (1,), 3, None, "retract")]
    assert robot.controller_of(1).index == 1
    assert sim.controller_layout(robot) == [(3, (0,)), (3, (1,))]


def test_one_6_actuator_board_for_two_segments():
    text = _robot(3, """
[[controllers]]
segments = [0, 1]
actuators = 6
connection = "/dev/ttyACM0,115200"
cable_pull = "extend"
encoder_reversed = [false, false, true, false, false, false]

[[controllers]]   # the tip segment on a board of its own
segments = [2]
""")
    robot = parse_robot(text, "mine.toml")
    first, second = robot.controllers
    assert first == ControllerConfig(0, (0, 1), "/dev/ttyACM0,115200", "extend",
                                     (False, False, True, False, False, False))
    assert (second.index, second.segments, second.actuators, second.connection) == (1, (2,), 3, None)
    assert robot.controller_of(1) is first and robot.controller_of(2) is second
    # The sim launcher runs the boards the file describes.
    assert sim.controller_layout(robot) == [(6, (0, 1)), (3, (2,))]
    with pytest.raises(RobotFileError, match="no segment 3"):
        robot.controller_of(3)


@pytest.mark.parametrize("controllers, message", [
    ("[[controllers]]\nactuators = 3\n",
     "controller 0 ([[controllers]] table), key 'segments': expected a list of 1 to 2 consecutive segment numbers"),
    ("[[controllers]]\nsegments = [0, 2]\n", "consecutive segment numbers"),
    ("[[controllers]]\nsegments = [1, 0]\n", "consecutive segment numbers"),
    ("[[controllers]]\nsegments = [0, 1, 2]\n", "1 to 2 consecutive"),
    ("[[controllers]]\nsegments = [-1]\n", "consecutive segment numbers"),
    ("[[controllers]]\nsegments = [true]\n", "consecutive segment numbers"),
    ("[[controllers]]\nsegments = [0, 1]\n[[controllers]]\nsegments = [2]\n",
     "controller 1 ([[controllers]] table), key 'segments': expected segment numbers 0..1"),
    ("[[controllers]]\nsegments = [0, 1]\n[[controllers]]\nsegments = [1]\n",
     "segment 1 is already driven by controller 0 of [[controllers]]"),
    ("[[controllers]]\nsegments = [0]\n", "none drives segment 1"),
    ("[[controllers]]\nsegments = [0]\nactuators = 6\n[[controllers]]\nsegments = [1]\n",
     "key 'actuators': expected 3 for 1 segment(s)"),
    ("[[controllers]]\nsegments = [0, 1]\nactuators = 4\n", "key 'actuators': expected 3 (one segment) or 6"),
    ("[[controllers]]\nsegments = [0, 1]\nconnection = \"\"\n", "pymavlink connection string"),
    ("[[controllers]]\nsegments = [0, 1]\nconnection = 14561\n", "pymavlink connection string"),
    ("[[controllers]]\nsegments = [0, 1]\ncable_pull = \"push\"\n", "key 'cable_pull': expected \"retract\""),
    ("[[controllers]]\nsegments = [0, 1]\nencoder_reversed = [true]\n",
     "key 'encoder_reversed': expected 6 entries"),
    ("[[controllers]]\nsegments = [0, 1]\nencoder_reversed = [1, 0, 0, 0, 0, 0]\n",
     "key 'encoder_reversed': expected a list of true/false"),
    ("[[controllers]]\nsegments = [0, 1]\nboard = \"nucleo\"\n", "unknown key"),
    ("controllers = []\n", "key 'controllers': expected [[controllers]] tables"),
    ("controllers = [1]\n", "key 'controllers': expected an array of tables"),
])
def test_every_controllers_error_names_table_key_and_need(controllers, message):
    # A bare key belongs to the table above it in TOML: top-level keys go first.
    text = controllers + _robot(2) if controllers.startswith("controllers =") else _robot(2, controllers)
    error = _error(text)
    assert error.startswith("mine.toml: ") and message in error, error


def test_a_controller_needs_3_tendon_segments():
    text = HEAD + SEGMENT.replace("max_curvature", "tendon_angles_deg = [0, 90, 180, 270]\nmax_curvature")
    # Kinematics alone is fine with 4 tendons ...
    assert parse_robot(text).segments[0].tendon_count == 4
    # ... but no firmware board can drive them.
    assert "segments of 3 tendons" in _error(text + "[[controllers]]\nsegments = [0]\n")
