"""SITL: docs/quickstart.md run command by command against the real sim firmware; `chain add` then `move` drives both segments."""

from __future__ import annotations

import os
import pathlib
import re
import shlex
import subprocess
import sys
import time


from conftest import REPO, TIME_SCALE
from tdcr import sim
from tdcr.link import RobotLink

QUICKSTART = REPO / "docs" / "quickstart.md"
BLOCK = re.compile(r"^```(sh(?: hardware)?)\n(.*?)^```", re.S | re.M)


def quickstart_commands(kind: str) -> list[tuple[list[str], int]]:
    """(argv after `tdcr`, expected exit status) of every tdcr line in the quickstart's `kind` blocks."""
    commands = []
    for block_kind, body in BLOCK.findall(QUICKSTART.read_text()):
        if block_kind != kind:
            continue
        for line in body.splitlines():
            command, _, comment = line.partition("#")
            if not command.strip():
                continue
            argv = shlex.split(command)
            assert argv[0] == "tdcr", f"quickstart line is not a tdcr command: {line}"
            expected = re.search(r"exit status (\d+)", comment)
            commands.append((argv[1:], int(expected.group(1)) if expected else 0))
    return commands


def _tdcr(argv: list[str], cwd: pathlib.Path, stdin_keys: list[str] | None = None) -> tuple[int, str]:
    """Run one command as a user would (its own process), with this test's sim state dir."""
    command = [sys.executable, "-m", "tdcr", *argv]
    if stdin_keys is None:
        result = subprocess.run(command, cwd=cwd, env=os.environ, capture_output=True, text=True, timeout=120)
        return result.returncode, result.stdout + result.stderr
    proc = subprocess.Popen(command, cwd=cwd, env=os.environ, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    for key in stdin_keys:
        time.sleep(1.5)  # let the previous key's motion run
        proc.stdin.write(key)
        proc.stdin.flush()
    out, _ = proc.communicate(timeout=60)
    return proc.returncode, out


def _moved_segments(threshold_m: float = 1e-3) -> list[int]:
    """Segments whose measured cable lengths are off the straight pose by more than threshold."""
    with RobotLink.connect(sim.running_connections()) as link:
        deadline = time.monotonic() + 5
        while len(link.telemetry.cable_states) < len(link.segments) and time.monotonic() < deadline:
            time.sleep(0.05)
        moved = []
        for segment, state in sorted(link.telemetry.cable_states.items()):
            straight = 0.22 * (segment + 1)
            if max(abs(length - straight) for length in state.length) > threshold_m:
                moved.append(segment)
        return moved


def test_quickstart_walkthrough(start_sim, tmp_path):
    """Every SITL command of docs/quickstart.md, in order, with the exit status the doc states."""
    commands = quickstart_commands("sh")
    assert len(commands) >= 15, "the quickstart lost its commands"
    for argv, expected in commands:
        if argv[:2] == ["sim", "start"]:
            argv = argv + ["--time-scale", str(TIME_SCALE)]  # bounded test time, same behaviour
        keys = ["d", "q"] if argv[0] == "jog" else None
        code, out = _tdcr(argv, tmp_path, keys)
        assert code == expected, f"`tdcr {shlex.join(argv)}` exited {code}, the quickstart says {expected}:\n{out}"
        if argv[0] == "scan" and expected == 1:
            assert "unassigned" in out
        if argv[:2] == ["chain", "add"]:
            assert "added segment 1" in out
        if argv[0] == "move":
            # The second segment, added with `chain add`, moves with the first: one motion, both boards.
            assert _moved_segments() == [0, 1], out
        if argv[0] == "jog":
            assert "keys:" in out
    assert (tmp_path / "segment1.params").is_file()
    assert sim.running_connections() is None  # the walkthrough ends with `tdcr sim stop`
