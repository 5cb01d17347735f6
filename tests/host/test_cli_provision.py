"""`tdcr provision`: a board already flashed gets its identity and the robot file's parameters, without building or uploading."""

from __future__ import annotations

import pytest

from param_fake import ParamTableController
from tdcr.cli import main
from tdcr.robot import builtin_robot_text


def _run(capsys, *argv) -> tuple[int, str, str]:
    code = main(list(argv))
    captured = capsys.readouterr()
    return code, captured.out, captured.err


@pytest.fixture
def robot_file(tmp_path):
    path = tmp_path / "robot.toml"
    path.write_text(builtin_robot_text("extended"))
    return path


def test_a_fresh_board_is_provisioned_rebooted_once_and_answers_under_its_new_index(capsys, robot_file):
    with ParamTableController(index=None) as board:  # factory fresh hardware: component 99
        conn = ["--connect", board.connection, "--robot", str(robot_file), "--timeout", "3"]
        code, out, err = _run(capsys, "provision", "--segment", "1", "--dry-run", *conn)
        assert code == 0, err
        assert "would set" in out and "SEG_INDEX: 255 -> 1" in out and "dry run: nothing was written" in out
        assert board.set_log == [] and board.saved_params is None and board.reboots == 0

        code, out, err = _run(capsys, "provision", "--segment", "1", *conn)
        assert code == 0, err
        assert "found controller ? (component 99)" in out and "CTRL_INDEX: 255 -> 1" in out
        assert "rebooted it so that CTRL_INDEX take effect" in out
        assert f"segment 1: controller 1 provisioned on {board.connection}" in out
        assert board.reboots == 1 and board.component == 26
        assert board.value("SEG_INDEX") == 1 and board.value("ACT1_CABLE0") == pytest.approx(365)
        assert board.saved_params is not None  # kept in flash
        assert board.set_log[-1] == "SEG_INDEX"  # last: never a half-configured board claiming a segment

        # Again: nothing to change, saved again, no reboot.
        code, out, _ = _run(capsys, "provision", "--segment", "1", *conn)
        assert code == 0 and "all 22 parameters already as the robot file says, saved to flash" in out
        assert board.reboots == 1
        code, out, _ = _run(capsys, "provision", "--segment", "1", "--dry-run", *conn)
        assert code == 0 and "all 22 parameters already as the robot file says\n" in out
        assert "dry run: nothing was written (0 parameter(s) differ)" in out


def test_no_reboot_leaves_the_new_index_for_the_next_power_up(capsys, robot_file):
    with ParamTableController(index=None) as board:
        code, out, _ = _run(capsys, "provision", "--segment", "0", "--no-reboot", "--connect", board.connection,
                            "--robot", str(robot_file), "--timeout", "3")
        assert code == 0 and "CTRL_INDEX take effect after a reboot" in out and "rebooted" not in out
        assert board.reboots == 0 and board.component == 99 and board.value("CTRL_INDEX") == 0


def test_a_board_of_another_dialect_is_refused_with_the_remedy(capsys, robot_file):
    with ParamTableController(index=0) as board:
        board.dialect_hash ^= 0x1234
        code, _, err = _run(capsys, "provision", "--segment", "0", "--connect", board.connection,
                            "--robot", str(robot_file), "--timeout", "3")
        assert code == 1 and "speaks another dialect" in err and "`tdcr flash --segment 0`" in err
        assert board.set_log == []


def test_without_a_connection_it_says_where_to_give_one(capsys):
    code, _, err = _run(capsys, "provision", "--segment", "0")
    assert code == 3 and "no connection for controller 0 (segment 0): give --connect CONN" in err


def test_a_silent_port_and_a_segment_the_robot_does_not_have(capsys, robot_file):
    code, _, err = _run(capsys, "provision", "--segment", "0", "--connect", "udpout:127.0.0.1:9",
                        "--robot", str(robot_file), "--timeout", "0.3")
    assert code == 3 and "no heartbeat on udpout:127.0.0.1:9" in err
    code, _, err = _run(capsys, "provision", "--segment", "5", "--robot", str(robot_file))
    assert code == 2 and "no segment 5" in err
