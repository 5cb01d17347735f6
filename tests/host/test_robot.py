"""Robot description: the shipped files load, and every validation error names file, key, need."""

from __future__ import annotations

import math
import re

import pytest

from tdcr.errors import RobotFileError
from tdcr.robot import builtin_robot_names, load_robot, parse_robot

VALID = """
name = "test"
[actuator]
stroke = 0.150
max_speed = 0.0057
home_position = 0.075
max_pull_force = 1500.0
max_push_force = 1200.0

[[segments]]
length = 0.22
tendon_radius = 0.035
sections = 7
tendon_angles_deg = [90, 210, 330]
extensible = false
max_curvature = 7.142857
"""


def _with(text: str, old: str, new: str) -> str:
    assert old in text
    return text.replace(old, new, 1)


def test_builtin_robots_are_the_seed_designs():
    assert set(builtin_robot_names()) >= {"prototype", "extended"}
    prototype = load_robot()  # the default
    assert prototype.name == "prototype"
    (seg,) = prototype.segments
    assert (seg.length, seg.sections, seg.tendon_count, seg.extensible) == (0.22, 7, 3, False)
    assert seg.max_curvature == pytest.approx(1 / 0.14, rel=1e-15)
    assert seg.tendon_radius < 0.04  # inside the 0.08 m body
    assert [round(math.degrees(a)) for a in seg.tendon_angles] == [90, 210, 330]
    assert prototype.actuator.stroke == 0.150 and prototype.actuator.max_speed == 0.0057
    extended = load_robot("extended")
    assert len(extended.segments) == 2 and extended.actuator_count == 6
    assert sum(s.sections for s in extended.segments) == 14


def test_load_from_a_path(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text(VALID)
    robot = load_robot(path)
    assert robot.name == "test" and robot.source == str(path)
    assert load_robot(str(path)).segments == robot.segments


def test_defaults_for_optional_keys():
    text = _with(_with(VALID, "tendon_angles_deg = [90, 210, 330]\n", ""), "extensible = false\n", "")
    robot = parse_robot(text, "x.toml")
    assert [round(math.degrees(a)) for a in robot.segments[0].tendon_angles] == [90, 210, 330]
    assert robot.segments[0].extensible is False
    assert robot.segments[0].length_min == robot.segments[0].length_max == 0.22
    assert parse_robot(_with(VALID, 'name = "test"\n', ""), "dir/file.toml").name == "file"


def test_extensible_segment_keeps_its_range():
    text = _with(VALID, "extensible = false", "extensible = true\nlength_min = 0.2\nlength_max = 0.25")
    seg = parse_robot(text).segments[0]
    assert (seg.extensible, seg.length_min, seg.length_max) == (True, 0.2, 0.25)


BAD_CASES = [
    # (description, old, new, key, fragment of what is expected)
    ("unknown top key", 'name = "test"', 'name = "test"\ncolour = "red"', "colour", "one of"),
    ("unknown segment key", "sections = 7", "sections = 7\ntendon_count = 3", "tendon_count", "one of"),
    ("unknown actuator key", "stroke = 0.150", "stroke = 0.150\nvoltage = 12", "voltage", "one of"),
    ("missing length", "length = 0.22\n", "", "length", "length > 0"),
    ("missing max_curvature", "max_curvature = 7.142857\n", "", "max_curvature", "curvature > 0"),
    ("missing actuator stroke", "stroke = 0.150\n", "", "stroke", "stroke > 0"),
    ("length as string", "length = 0.22", 'length = "0.22"', "length", "length > 0"),
    ("length as bool", "length = 0.22", "length = true", "length", "length > 0"),
    ("zero length", "length = 0.22", "length = 0.0", "length", "length > 0"),
    ("negative length", "length = 0.22", "length = -0.22", "length", "length > 0"),
    ("nan radius", "tendon_radius = 0.035", "tendon_radius = nan", "tendon_radius", "radius > 0"),
    ("radius beyond bend", "tendon_radius = 0.035", "tendon_radius = 0.15", "tendon_radius", "below 1/max_curvature"),
    ("fractional sections", "sections = 7", "sections = 7.5", "sections", "integer >= 0"),
    ("negative sections", "sections = 7", "sections = -1", "sections", "integer >= 0"),
    ("two tendons", "[90, 210, 330]", "[90, 210]", "tendon_angles_deg", "at least 3"),
    ("tendons in a half plane", "[90, 210, 330]", "[0, 60, 120]", "tendon_angles_deg", "half-plane"),
    ("duplicate tendons", "[90, 210, 330]", "[90, 90, 210, 330]", "tendon_angles_deg", "distinct"),
    ("angles not numbers", "[90, 210, 330]", '["a", "b", "c"]', "tendon_angles_deg", "angles in degrees"),
    ("extensible not bool", "extensible = false", "extensible = 0", "extensible", "true or false"),
    ("range on inextensible", "extensible = false", "extensible = false\nlength_min = 0.2", "length_min", "extensible = true"),
    ("length_min above length", "extensible = false", "extensible = true\nlength_min = 0.3", "length_min", "at most length"),
    ("length_max below length", "extensible = false", "extensible = true\nlength_max = 0.2", "length_max", "at least length"),
    ("folding sections", "sections = 7", "sections = 1\nlength_max = 0.5\nextensible = true", "max_curvature", "sections * pi"),
    ("home beyond stroke", "home_position = 0.075", "home_position = 0.2", "home_position", "below stroke"),
    ("zero speed", "max_speed = 0.0057", "max_speed = 0", "max_speed", "speed > 0"),
    ("name not string", 'name = "test"', "name = 5", "name", "a string"),
]


@pytest.mark.parametrize("label,old,new,key,expected", BAD_CASES, ids=[c[0] for c in BAD_CASES])
def test_every_validation_error_names_file_key_and_expectation(label, old, new, key, expected):
    text = _with(VALID, old, new)
    if label == "folding sections":  # the extensible line must replace the existing one
        text = _with(text, "extensible = false\n", "")
    with pytest.raises(RobotFileError) as info:
        parse_robot(text, "robots/bad.toml")
    message = str(info.value)
    assert message.startswith("robots/bad.toml: ")
    assert f"'{key}'" in message
    assert expected in message
    assert "\n" not in message


def test_structural_errors():
    head, segment = VALID.split("[[segments]]")  # top keys + [actuator], and one segment body
    top_only, _ = head.split("[actuator]")
    for text, key in [
        (head, "segments"),  # no segments at all
        ("segments = []\n" + head, "segments"),
        ("segments = [1, 2]\n" + head, "segments"),
        (VALID.replace("[actuator]", "[other]"), "other"),
        (top_only + "actuator = 3\n[[segments]]" + segment, "actuator"),
    ]:
        with pytest.raises(RobotFileError, match=re.escape(f"'{key}'")):
            parse_robot(text, "f.toml")


def test_invalid_toml_and_missing_files(tmp_path):
    with pytest.raises(RobotFileError, match=r"^f\.toml: not valid TOML"):
        parse_robot("length = = 1", "f.toml")
    with pytest.raises(RobotFileError, match="no such robot file"):
        load_robot(tmp_path / "absent.toml")
    binary = tmp_path / "binary.toml"
    binary.write_bytes(b"\xff\xfe\x00")
    with pytest.raises(RobotFileError, match="cannot read"):
        load_robot(binary)


SECOND = """
[[segments]]
length = 0.22
tendon_radius = 0.035
sections = 7
tendon_angles_deg = ANGLES
extensible = false
max_curvature = 7.142857
"""


def _two_segments(distal_angles: str, top: str = "") -> str:
    return _with(VALID, 'name = "test"', f'name = "test"\n{top}') + SECOND.replace("ANGLES", distal_angles)


def test_tendon_angles_are_kept_as_directions_0_to_360():
    robot = parse_robot(_with(VALID, "[90, 210, 330]", "[90, 210, -30]"))
    assert [round(math.degrees(a), 9) for a in robot.segments[0].tendon_angles] == [90, 210, 330]


def test_distal_tendons_in_the_proximal_holes_are_refused():
    # The distal cables run through the proximal disks: at the same angles they share holes.
    with pytest.raises(RobotFileError) as info:
        parse_robot(_two_segments("[90, 210, 330]"), "robots/two.toml")
    message = str(info.value)
    assert message.startswith("robots/two.toml: [[segments]] tendon holes collide: tendon 0 of segment 1")
    assert "0.00 mm from tendon 0 of segment 0" in message and "tendon_angles_deg" in message
    # -30 is 330: the same hole, however it is written.
    with pytest.raises(RobotFileError, match="tendon holes collide"):
        parse_robot(_two_segments("[90, 210, -30]"))


def test_the_cable_diameter_sets_how_far_apart_holes_must_be():
    # 8 deg apart at 35 mm: 4.9 mm between centres. Fine for unknown (thin) cables, not for 3 mm ones.
    parse_robot(_two_segments("[98, 218, 338]"))
    with pytest.raises(RobotFileError, match="holes need 6 mm between centres"):
        parse_robot(_two_segments("[98, 218, 338]", top="tendon_diameter = 0.003"))
    parse_robot(_two_segments("[30, 150, 270]", top="tendon_diameter = 0.003"))
    with pytest.raises(RobotFileError, match="'tendon_diameter'"):
        parse_robot(_two_segments("[30, 150, 270]", top="tendon_diameter = -1"))
