"""SITL: `tdcr flash --env sim` gives real sim firmware its identity; it survives restarts; scan flags what is wrong."""

from __future__ import annotations

import socket
import subprocess

import pytest

from tdcr import protocol, sim
from tdcr.cli import main
from tdcr.link import RobotLink
from tdcr.errors import DialectMismatchError, LinkError


def _run(capsys, *argv) -> tuple[int, str]:
    code = main(list(argv))
    captured = capsys.readouterr()
    return code, captured.out + captured.err


def _segments_column(out: str) -> list[str]:
    """The SEGMENTS column of a scan listing, one entry per controller row."""
    rows = [line.split() for line in out.splitlines() if line.startswith("udpout:")]
    return [row[3] for row in rows]


def test_flash_two_boards_scan_assign_restart_identities_kept(capsys, start_sim):
    start_sim("extended", fresh=True)  # two factory-fresh sim boards
    code, out = _run(capsys, "scan")
    assert code == 1 and _segments_column(out) == ["unassigned", "unassigned"]
    assert out.count("is unassigned (no segment index (SEG_INDEX 255), factory default): give it its "
                     "identity with `tdcr flash --env sim --segment N`") == 2

    for segment in (0, 1):
        code, out = _run(capsys, "flash", "--env", "sim", "--segment", str(segment), "--robot", "extended")
        assert code == 0, out
        assert f"SEG_INDEX: 255 -> {segment}" in out and "saved to flash (no reboot)" in out
    code, out = _run(capsys, "scan")
    assert code == 0 and _segments_column(out) == ["0", "1"] and "no problems" in out

    sim.stop()
    start_sim("extended")  # same flash files: a power cycle
    code, out = _run(capsys, "scan")
    assert code == 0 and _segments_column(out) == ["0", "1"], out
    code, out = _run(capsys, "chain", "verify", "--robot", "extended")
    assert code == 0 and "all 2 controller(s) verified" in out, out
    # The host's own link now drives them by segment, with the distal cables' limits through segment 0.
    with RobotLink.connect(sim.running_connections()) as link:
        assert sorted(link.segments) == [0, 1]
        assert link.segments[1].length_min == pytest.approx((0.365,) * 3, abs=1e-6)


def test_provision_gives_a_running_sim_board_its_identity_without_building(capsys, start_sim):
    start_sim("extended", fresh=True)  # factory-fresh boards that already run the firmware
    code, out = _run(capsys, "provision", "--segment", "1", "--robot", "extended", "--dry-run")
    assert code == 0 and "would set" in out and "SEG_INDEX: 255 -> 1" in out, out
    code, out = _run(capsys, "provision", "--segment", "1", "--robot", "extended")
    assert code == 0, out
    assert "SEG_INDEX: 255 -> 1" in out and "saved to flash (no reboot)" in out and "rebooted" not in out
    assert " run " not in out  # nothing built
    code, out = _run(capsys, "scan")
    assert code == 1 and _segments_column(out) == ["unassigned", "1"], out


def test_flash_sim_refuses_without_a_sim_and_dry_run_prints_the_build(capsys, sim_dir):
    code, out = _run(capsys, "flash", "--env", "sim", "--segment", "0")
    assert code == 1 and "no running sim controller 0 (for segment 0): start the sim for this robot with " \
                         "`tdcr sim start --robot prototype`" in out
    code, out = _run(capsys, "flash", "--env", "sim", "--segment", "1", "--robot", "extended", "--dry-run")
    assert code == 0 and " run -s -d " in out and "-e sim" in out
    assert "SEG_INDEX=1" in out and "ACT1_CABLE0=365" in out


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_duplicate_id_and_segment_are_reported_with_the_remedy(capsys, start_sim, sim_binary, sim_dir):
    state = start_sim("extended", fresh=True, assign=True)
    # A second board built as controller 0 as well (another process of the sim firmware).
    port = _free_port()
    twin = subprocess.Popen([str(sim_binary), "--index", "0", "--port", str(port), "--time-scale", "4",
                             "--flash", str(sim_dir / "twin.flash")],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        twin_conn = f"udpout:127.0.0.1:{port}"
        conns = [arg for c in state.connections + [twin_conn] for arg in ("--connect", c)]
        code, out = _run(capsys, "scan", *conns)
        assert code == 1
        assert "problem: 2 controllers answer as system 1 component 25" in out
        assert "give one of them another controller index" in out and "--segment N" in out
        # The host's link refuses them too, naming the remedy.
        with pytest.raises(LinkError, match="two controllers answer as component 25"):
            RobotLink.connect(state.connections + [twin_conn], timeout=3.0)
    finally:
        twin.terminate()
        twin.wait(timeout=5)

    # Two boards claiming one segment: reassigning the wrong one with flash fixes it.
    code, out = _run(capsys, "param", "set", "SEG_INDEX", "0", "--controller", "1")
    assert code == 0, out
    code, out = _run(capsys, "scan")
    assert code == 1 and "problem: segment 0 is claimed by controller 0" in out
    assert "reassign the wrong one with `tdcr flash --env sim --segment N`" in out
    assert _run(capsys, "flash", "--env", "sim", "--segment", "1", "--robot", "extended")[0] == 0
    assert _run(capsys, "scan")[0] == 0


def test_dialect_mismatch_is_reported_with_the_remedy(capsys, start_sim, monkeypatch):
    start_sim("prototype", fresh=True, assign=True)
    firmware_hash = protocol.dialect_hash()
    # This host now has another dialect than the firmware was built with (an edited tdcr.xml).
    monkeypatch.setattr(protocol, "dialect_hash", lambda module=None: firmware_hash ^ 0x00FF00FF)
    code, out = _run(capsys, "scan")
    assert code == 1
    row = [line.split() for line in out.splitlines() if line.startswith("udpout:")][0]
    assert row[7] == "MISMATCH"
    assert (f"speaks dialect 0x{firmware_hash:08x}, this host 0x{firmware_hash ^ 0x00FF00FF:08x}: rebuild "
            f"and reflash it from this checkout with `tdcr flash --env sim --segment 0`") in out
    with pytest.raises(DialectMismatchError, match="reflash it from this checkout"):
        RobotLink.connect(sim.running_connections(), timeout=3.0)
