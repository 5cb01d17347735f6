"""`tdcr param` against a fake board with the firmware's parameter table: by name, backup, restore, diff."""

from __future__ import annotations

import pytest

from param_fake import ParamTableController
from tdcr.cli import main


@pytest.fixture
def two_boards():
    with ParamTableController(index=0, seg_index=0) as first, ParamTableController(index=1, seg_index=1) as second:
        yield first, second


def _run(capsys, *argv) -> tuple[int, str, str]:
    code = main(list(argv))
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def _connect(*boards) -> list[str]:
    return [arg for board in boards for arg in ("--connect", board.connection)]


def test_list_get_set_by_name_and_segment(capsys, two_boards):
    first, second = two_boards
    conn = _connect(first, second)
    code, out, _ = _run(capsys, "param", "list", "--segment", "1", *conn)
    assert code == 0
    lines = out.splitlines()
    assert len(lines) == len(second.params) and lines[0].split() == ["SYSID", "1"]
    assert "ACT1_HOME        220" in out
    code, out, _ = _run(capsys, "param", "set", "WDG_TIMEOUT_MS", "300", "PID_KP", "0.75", "--segment", "1", *conn)
    assert code == 0 and "WDG_TIMEOUT_MS   300" in out and "PID_KP           0.75" in out
    assert "set in RAM only" in out
    assert second.value("WDG_TIMEOUT_MS") == 300 and first.value("WDG_TIMEOUT_MS") == 200
    assert second.saved_params is None  # set never saves, never reboots
    code, out, _ = _run(capsys, "param", "get", "PID_KP", "--controller", "1", *conn)
    assert out.split() == ["PID_KP", "0.75"]
    # NAME=VALUE, as most tools write it, also works, mixed with pairs.
    code, out, _ = _run(capsys, "param", "set", "PID_KP=0.5", "WDG_TIMEOUT_MS", "250", "--segment", "1", *conn)
    assert code == 0 and "PID_KP           0.5" in out and second.value("WDG_TIMEOUT_MS") == 250


def test_refusals_and_ambiguity_are_one_line_errors(capsys, two_boards):
    first, second = two_boards
    conn = _connect(first, second)
    # Outside the documented range: refused before any board is asked.
    code, _, err = _run(capsys, "param", "set", "WDG_TIMEOUT_MS", "1e9", "--segment", "0", *conn)
    assert code == 2 and "WDG_TIMEOUT_MS takes 20..10000: 1e+09 is outside" in err and "nothing was set" in err
    code, _, err = _run(capsys, "param", "set", "SEG1_SECTIONS", "2.5", "--segment", "0", *conn)
    assert code == 2 and "SEG1_SECTIONS is an integer parameter: 2.5 is not an integer" in err
    assert first.set_log == [] and second.set_log == []
    # Inside it, but a board whose firmware keeps a narrower range refuses: the board has the last word.
    first.table["WDG_TIMEOUT_MS"] = (first.table["WDG_TIMEOUT_MS"][0], 20.0, 1000.0)
    code, _, err = _run(capsys, "param", "set", "WDG_TIMEOUT_MS", "5000", "--segment", "0", *conn)
    assert code == 3 and "WDG_TIMEOUT_MS = 5000 was not taken; the controller keeps 200" in err
    code, _, err = _run(capsys, "param", "set", "WDG_TIMEOUT_MS", "--segment", "0", *conn)
    assert code == 2 and "NAME VALUE pairs" in err
    code, _, err = _run(capsys, "param", "list", *conn)
    assert code == 2 and "say which with --segment N or --controller K" in err
    code, _, err = _run(capsys, "param", "get", "SYSID", "--segment", "5", *conn)
    assert code == 3 and "no controller answers for segment 5" in err


def test_save_backs_up_per_segment_and_load_restores(capsys, two_boards, tmp_path, monkeypatch):
    first, second = two_boards
    conn = _connect(first, second)
    monkeypatch.chdir(tmp_path)
    code, out, _ = _run(capsys, "param", "save", "--segment", "1", *conn)
    assert code == 0 and "stored in flash (no reboot)" in out and second.reboots == 0
    assert second.saved_params is not None and first.saved_params is None
    backup = tmp_path / "segment1.params"
    text = backup.read_text()
    assert text.startswith("# tdcr parameters of controller 1") and "\nSEG_INDEX        1\n" in text
    assert "\nSPEED_MAX        5.69999981\n" in text  # the float32 the board keeps, exactly

    # Same as the backup: no difference.
    assert _run(capsys, "param", "diff", str(backup), "--segment", "1", *conn)[0] == 0
    _run(capsys, "param", "set", "ACT2_HOME", "400", "PID_KI", "0.5", "--segment", "1", *conn)
    code, out, _ = _run(capsys, "param", "diff", str(backup), "--segment", "1", *conn)
    assert code == 1 and "2 parameter(s) differ" in out
    assert out.splitlines()[0].split() == ["PID_KI", "controller", "0.5", str(backup), "0.2"]

    code, out, _ = _run(capsys, "param", "load", str(backup), "--segment", "1", *conn)
    assert code == 0 and "restored 2 parameter(s)" in out and "in RAM only" in out
    assert second.value("ACT2_HOME") == 220 and second.value("PID_KI") == pytest.approx(0.2)
    # Onto a replacement board (a fresh one), identity included, saved on request.
    with ParamTableController(index=1) as spare:
        code, out, _ = _run(capsys, "param", "load", str(backup), "--save", *_connect(spare))
        assert code == 0 and "SEG_INDEX: 255 -> 1" in out and "stored in flash" in out
        assert spare.saved_params["SEG_INDEX"][0] == 1


def test_diff_against_the_robot_file(capsys, two_boards):
    first, second = two_boards
    conn = _connect(first, second)
    # Segment 0 of the extended robot is the prototype's segment: the firmware defaults.
    assert _run(capsys, "param", "diff", "--segment", "0", "--robot", "extended", *conn)[0] == 0
    code, out, _ = _run(capsys, "param", "diff", "--segment", "1", "--robot", "extended", *conn)
    assert code == 1 and "9 parameter(s) differ from extended.toml (built in)" in out
    assert "ACT1_HOME        controller          220   extended.toml (built in) 440" in out


def test_a_malformed_backup_names_file_and_line(capsys, two_boards, tmp_path):
    first, _ = two_boards
    bad = tmp_path / "bad.params"
    bad.write_text("# comment\nSYSID 1\nPID_KP\n")
    code, _, err = _run(capsys, "param", "load", str(bad), *_connect(first))
    assert code == 2 and f"{bad}:3: expected NAME VALUE, got 'PID_KP'" in err
