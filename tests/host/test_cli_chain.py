"""`tdcr chain`: editing the robot file keeps comments and order; verify checks boards against it."""

from __future__ import annotations

import math

import pytest
import tomlkit

from param_fake import ParamTableController
from tdcr.cli import main
from tdcr.link import Channel, CommandClient, ParamClient
from tdcr.provision import provision
from tdcr.robot import builtin_robot_text, load_robot


def _run(capsys, *argv) -> tuple[int, str, str]:
    code = main(list(argv))
    captured = capsys.readouterr()
    return code, captured.out, captured.err


@pytest.fixture
def mine(tmp_path, capsys):
    path = tmp_path / "mine.toml"
    assert _run(capsys, "chain", "init", str(path))[0] == 0
    return path


def test_init_copies_a_shipped_robot_with_its_comments_under_the_files_name(capsys, tmp_path, mine):
    shipped, copied = builtin_robot_text("prototype").splitlines(), mine.read_text().splitlines()
    changed = [(a, b) for a, b in zip(shipped, copied) if a != b]
    assert len(shipped) == len(copied) and [b for _, b in changed] == [
        'name = "mine"', 'description = "started from the built-in prototype with `tdcr chain init`"']
    assert load_robot(mine).name == "mine"
    code, _, err = _run(capsys, "chain", "init", str(mine))
    assert code == 2 and "exists (add --force" in err
    assert _run(capsys, "chain", "init", str(mine), "--from", "extended", "--force")[0] == 0
    assert len(load_robot(mine).segments) == 2


def test_add_a_segment_keeps_comments_and_matches_the_extended_design(capsys, mine):
    before = mine.read_text()
    code, out, _ = _run(capsys, "chain", "add", "--robot", str(mine))
    assert code == 0 and "added segment 1 (tendons at 30, 150, 270 deg), driven by controller 1" in out
    assert "tdcr flash --segment 1" in out and "tdcr chain verify" in out
    after = mine.read_text()
    assert after.startswith(before.rstrip("\n"))  # everything that was there, unchanged
    assert "# segment 1, added by `tdcr chain add`" in after
    robot, extended = load_robot(mine), load_robot("extended")
    assert robot.segments == extended.segments  # the seed's extended design, holes 60 deg apart
    assert [c.segments for c in robot.controller_configs()] == [(0,), (1,)]
    code, out, _ = _run(capsys, "chain", "list", "--robot", str(mine))
    assert "segment 1: length 0.22 m" in out and "tendons at 30, 150, 270 deg; controller 1 channels 1-3" in out


def test_add_with_options_and_a_connection_writes_out_the_controllers(capsys, mine):
    code, _, _ = _run(capsys, "chain", "add", "--robot", str(mine), "--length", "0.18", "--angles", "0,120,240",
                      "--sections", "6", "--connect", "/dev/ttyACM1,115200")
    assert code == 0
    robot = load_robot(mine)
    seg = robot.segments[1]
    assert (seg.length, seg.sections) == (0.18, 6)
    assert [round(math.degrees(a)) for a in seg.tendon_angles] == [0, 120, 240]
    configs = robot.controller_configs()
    assert [(c.segments, c.connection) for c in configs] == [((0,), None), ((1,), "/dev/ttyACM1,115200")]
    assert mine.read_text().count("[[controllers]]") == 2


def test_add_validates_before_writing(capsys, mine):
    before = mine.read_text()
    code, _, err = _run(capsys, "chain", "add", "--robot", str(mine), "--tendon-radius", "0.5")
    assert code == 2 and "segment 1 ([[segments]] table), key 'tendon_radius': expected a radius below" in err
    assert mine.read_text() == before
    code, _, err = _run(capsys, "chain", "add", "--robot", str(mine), "--angles", "a,b")
    assert code == 2 and "--angles 'a,b'" in err


def test_remove_the_tip_and_shrink_a_two_segment_board(capsys, tmp_path):
    path = tmp_path / "three.toml"
    path.write_text(builtin_robot_text("extended") + """
[[controllers]]   # proximal pair on one board
segments = [0, 1]
actuators = 6
encoder_reversed = [false, false, false, true, true, true]
""")
    assert _run(capsys, "chain", "add", "--robot", str(path))[0] == 0
    assert [c.segments for c in load_robot(path).controllers] == [(0, 1), (2,)]
    code, _, err = _run(capsys, "chain", "remove", "--robot", str(path), "--segment", "1")
    assert code == 2 and "only the tip segment (2) can be removed" in err
    assert _run(capsys, "chain", "remove", "--robot", str(path))[0] == 0
    assert [c.segments for c in load_robot(path).controllers] == [(0, 1)]
    code, out, _ = _run(capsys, "chain", "remove", "--robot", str(path))
    assert code == 0 and "1 segment(s) left, 1 controller(s)" in out
    robot = load_robot(path)
    (board,) = robot.controllers
    assert (board.segments, board.actuators, board.encoder_reversed) == ((0,), 3, (False, False, False))
    assert "# proximal pair on one board" in path.read_text()
    code, _, err = _run(capsys, "chain", "remove", "--robot", str(path))
    assert code == 2 and "at least one segment" in err


def test_built_in_robots_are_read_only(capsys):
    code, _, err = _run(capsys, "chain", "add", "--robot", "prototype")
    assert code == 2 and "built-in robots are read-only: start your own with `tdcr chain init prototype.toml" in err


def _provision(board: ParamTableController, robot, index: int) -> None:
    channel = Channel(board.connection)
    try:
        provision(ParamClient(channel, 1, board.component, commands=CommandClient(channel, 1, board.component)),
                  robot, index)
    finally:
        channel.close()


def test_verify_names_what_is_wrong_and_passes_once_provisioned(capsys, tmp_path):
    with ParamTableController(index=0) as first, ParamTableController(index=1) as second:
        path = tmp_path / "two.toml"
        path.write_text(builtin_robot_text("extended")
                        + f'\n[[controllers]]\nsegments = [0]\nconnection = "{first.connection}"\n'
                        + f'\n[[controllers]]\nsegments = [1]\nconnection = "{second.connection}"\n')
        robot = load_robot(path)
        code, out, _ = _run(capsys, "chain", "verify", "--robot", str(path))
        assert code == 1
        assert "FAIL controller 1 (segment 1)" in out and "drives segments none (unassigned)" in out
        assert "10 parameter(s) differ: SEG_INDEX: 255 -> 1; SEG1_ANG1: 90 -> 30" in out
        assert f"Fix: `tdcr flash --segment 1 --robot {path}`" in out
        _provision(first, robot, 0)
        _provision(second, robot, 1)
        code, out, _ = _run(capsys, "chain", "verify", "--robot", str(path))
        assert code == 0, out
        assert out.splitlines()[1].startswith("ok   controller 1 (segment 1)")
        assert "all 2 controller(s) verified" in out

        # A parameter changed by hand since, and a board the file does not know.
        second.params["ACT2_CABLE0"] = (300.0, 9)
        with ParamTableController(index=2, seg_index=2) as stray:
            code, out, _ = _run(capsys, "chain", "verify", "--robot", str(path), "--connect", first.connection,
                                "--connect", second.connection, "--connect", stray.connection)
        assert code == 1
        assert "FAIL controller 1 (segment 1)" in out and "ACT2_CABLE0: 300 -> 365" in out
        assert "cable 1: the controller's shortest length 300.000 mm, the host kinematics' 365.000 mm" in out
        assert f"FAIL controller 2 (component 27) on {stray.connection}: not in {path} (unaccounted for)" in out


def test_verify_when_a_board_is_missing(capsys, tmp_path):
    with ParamTableController(index=0, seg_index=0) as only:
        code, out, _ = _run(capsys, "chain", "verify", "--robot", "extended", "--connect", only.connection)
    assert code == 1
    assert "ok   controller 0 (segment 0)" in out
    assert "FAIL controller 1 (segment 1): no controller answers as it" in out


def test_tomlkit_round_trip_is_exact():
    # The premise of editing in place: parsing and dumping changes nothing.
    text = builtin_robot_text("extended")
    assert tomlkit.dumps(tomlkit.parse(text)) == text


def test_each_added_segment_gets_holes_clear_of_every_other_segment(capsys, mine):
    for _ in range(3):
        assert _run(capsys, "chain", "add", "--robot", str(mine))[0] == 0
    robot = load_robot(mine)  # loading checks every pair of holes (docs/robot.md)
    angles = [sorted(round(math.degrees(a)) % 360 for a in seg.tendon_angles) for seg in robot.segments]
    assert angles == [[90, 210, 330], [30, 150, 270], [60, 180, 300], [0, 120, 240]]
