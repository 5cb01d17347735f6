"""`tdcr scan` against fake controllers: the listing, and each problem flagged with its remedy."""

from __future__ import annotations

import socket
from contextlib import ExitStack

import pytest

from param_fake import ParamTableController
from tdcr.cli import main

FAST = ["--timeout", "0.4"]


def _scan(capsys, boards, *extra) -> tuple[int, str]:
    argv = ["scan", *FAST, *extra]
    for board in boards:
        argv += ["--connect", board.connection]
    code = main(argv)
    return code, capsys.readouterr().out


@pytest.fixture(autouse=True)
def no_serial_ports(monkeypatch):
    """This machine's own serial ports stay out of these tests (test_cli_scan_serial.py has its own)."""
    monkeypatch.setattr("serial.tools.list_ports.comports", lambda *args, **kwargs: [])


@pytest.fixture
def boards():
    with ExitStack() as stack:
        def make(**kwargs) -> ParamTableController:
            return stack.enter_context(ParamTableController(**kwargs))
        yield make


def _row(out: str, connection: str) -> list[str]:
    (line,) = [line for line in out.splitlines() if line.startswith(connection)]
    return line.split()


def test_fresh_boards_are_listed_as_unassigned_with_the_remedy(capsys, boards):
    first, second = boards(index=0), boards(index=1)
    code, out = _scan(capsys, [first, second])
    assert code == 1
    assert out.splitlines()[0].split() == ["CONNECTION", "ID", "COMP", "SEGMENTS", "ACT", "FIRMWARE", "BOARD",
                                           "DIALECT", "STATE", "FAULTS"]
    assert _row(out, first.connection) == [first.connection, "0", "25", "unassigned", "3", "1.0.0", "fake",
                                           "ok", "DISARMED", "NOT_HOMED"]
    assert _row(out, second.connection)[1:4] == ["1", "26", "unassigned"]
    problems = [line for line in out.splitlines() if line.startswith("problem:")]
    assert len(problems) == 2
    assert "controller 1 (component 26)" in problems[1] and "`tdcr flash --segment N`" in problems[1]


def test_assigned_boards_and_a_two_segment_board_scan_clean(capsys, boards):
    first = boards(index=0, seg_index=0)
    second = boards(index=1, actuators=6, seg_index=1)
    code, out = _scan(capsys, [first, second])
    assert code == 0, out
    assert _row(out, second.connection)[1:5] == ["1", "26", "1,2", "6"]
    assert "2 controller(s) on 2 connection(s), no problems" in out


def test_a_factory_fresh_hardware_board_has_no_controller_index(capsys, boards):
    fresh = boards(index=None)
    code, out = _scan(capsys, [fresh])
    assert code == 1 and _row(out, fresh.connection)[1:4] == ["-", "99", "unassigned"]
    assert "controller ? (component 99)" in out and "unassigned" in out


def test_duplicate_component_ids_are_reported_with_the_remedy(capsys, boards):
    first, twin = boards(index=0, seg_index=0), boards(index=0, seg_index=1)
    code, out = _scan(capsys, [first, twin])
    assert code == 1
    (problem,) = [line for line in out.splitlines() if "component 25 (" in line]
    assert "2 controllers answer as system 1 component 25" in problem
    assert first.connection in problem and twin.connection in problem
    assert "give one of them another controller index: `tdcr flash --segment N`" in problem


def test_two_boards_claiming_one_segment(capsys, boards):
    first, second = boards(index=0, seg_index=0), boards(index=1, seg_index=0)
    code, out = _scan(capsys, [first, second])
    assert code == 1
    assert ("problem: segment 0 is claimed by controller 0 (component 25) on "
            f"{first.connection} and controller 1 (component 26) on {second.connection}") in out
    assert "reassign the wrong one with `tdcr flash --segment N`" in out


def test_a_dialect_mismatch_names_board_and_reflash(capsys, boards):
    old = boards(index=0, seg_index=0)
    old.dialect_hash ^= 0x5A5A
    code, out = _scan(capsys, [old])
    assert code == 1 and _row(out, old.connection)[7] == "MISMATCH"
    assert f"speaks dialect 0x{old.dialect_hash:08x}" in out
    assert "rebuild and reflash it from this checkout with `tdcr flash --segment 0`" in out


def test_a_silent_connection_is_named(capsys, boards):
    alive = boards(index=0, seg_index=0)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as unused:
        unused.bind(("127.0.0.1", 0))
        dead = f"udpout:127.0.0.1:{unused.getsockname()[1]}"
        code = main(["scan", *FAST, "--connect", alive.connection, "--connect", dead])
    out = capsys.readouterr().out
    assert code == 1 and f"{dead}: no controller answered within 0.4 s" in out


def test_without_connections_it_says_how_to_get_one(capsys, tmp_path, monkeypatch):
    monkeypatch.setenv("TDCR_SIM_DIR", str(tmp_path))  # no sim running there
    assert main(["scan"]) == 3
    captured = capsys.readouterr()
    assert captured.out == "serial ports: none\n" and "give --connect CONN" in captured.err
