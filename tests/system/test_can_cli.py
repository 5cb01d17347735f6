"""A CAN bus of factory-fresh sim controllers set up and jogged with the `tdcr` commands a user types."""

from __future__ import annotations

import json
import os
import pathlib
import subprocess
import sys
import threading
import time

from tdcr import robot as robot_description
from tdcr import sim
from tdcr.kinematics import Arc
from tdcr.motion import KinematicModel

ROBOT = str(pathlib.Path(__file__).parent / "three_segments.toml")
TDCR = [sys.executable, "-m", "tdcr"]
# Real time: the Python bus simulator and python-can share 2 cores with three sims, and the
# setpoints' 200 ms watchdog and 500 ms lateness limit are on the robot's clock.
SCALE = "1"


def tdcr(*args: str, stdin: str | None = None, timeout: float = 90.0) -> subprocess.CompletedProcess:
    return subprocess.run([*TDCR, *args], capture_output=True, text=True, timeout=timeout, input=stdin,
                          env=dict(os.environ))


def ok(*args: str) -> str:
    result = tdcr(*args)
    assert result.returncode == 0, f"tdcr {' '.join(args)}:\n{result.stdout}\n{result.stderr}"
    return result.stdout


def tip(status_json: str) -> list[float]:
    data = json.loads(status_json)
    assert data["tip"] is not None, data.get("tip_problem")
    return data["tip"]


class JogScreen:
    """What a `tdcr jog` on a pipe printed so far (it redraws whole frames), read by a thread."""

    def __init__(self, process: subprocess.Popen):
        self.lines: list[str] = []
        self._thread = threading.Thread(target=self._read, args=(process.stdout,), daemon=True)
        self._thread.start()

    def _read(self, stream) -> None:
        for line in iter(stream.readline, ""):
            self.lines.append(line.rstrip("\n"))

    def shows(self, text: str) -> bool:
        return any(text in line for line in list(self.lines))

    def measured_x(self) -> float | None:
        for line in reversed(list(self.lines)):
            if line.startswith("measured") and " x " in line:
                return float(line.split()[2])
        return None

    def wait_for(self, predicate, timeout: float, what: str) -> None:
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                raise AssertionError(f"jog: timed out waiting for {what}; it printed:\n"
                                     + "\n".join(self.lines[-20:]))
            time.sleep(0.05)


def test_scan_assign_flash_restart_and_jog_over_can(sim_binary, sim_dir):
    try:
        ok("sim", "start", "--robot", ROBOT, "--bus", "can", "--unassigned", "--fresh", "--time-scale", SCALE)
        # Factory-fresh boards have no node id: scan finds them by uid and says what to do.
        fresh = tdcr("scan")
        assert fresh.returncode == 1
        assert fresh.stdout.count("(unassigned)") == 3, fresh.stdout
        assert "--assign" in fresh.stdout + fresh.stderr
        # Node ids given; the boards still lack their segment identity, so scan still exits 1.
        assigned = tdcr("scan", "--assign").stdout
        assert all(f"node {n}" in assigned for n in (1, 2, 3)), assigned
        assert assigned.count("SEG_INDEX 255") == 3
        for segment in (0, 1, 2):
            ok("flash", "--env", "sim", "--segment", str(segment), "--robot", ROBOT)
        assert tdcr("scan").returncode == 0

        # A power cycle: node ids and identities come back from each board's flash.
        ok("sim", "stop")
        ok("sim", "start", "--robot", ROBOT, "--bus", "can", "--unassigned", "--time-scale", SCALE)
        after = ok("scan")
        assert all(f"node {n}" in after for n in (1, 2, 3)) and "unassigned" not in after, after

        ok("home", "--method", "current")
        # Jog from a bent pose, where a sideways step is inside the workspace. From exactly
        # straight it lies on the boundary (straight is the longest tip z), so every IK solve of
        # the step's line falls back to the seed table (~10 ms each on 3 segments): CPU that the
        # Python bus simulator needs on 2 cores (a real bus is not starved by the host).
        model = KinematicModel(robot_description.load_robot(ROBOT))
        bent = model.tip_from_cables(model.cables_from_arcs([Arc(0.22, 1.0, 0.3)] * 3))
        ok("move", "--position", ",".join(f"{v:.6f}" for v in bent), "--arm")
        before = tip(ok("status", "--json"))
        # Two steps in +x, then quit: jog reads keys from stdin.
        jog = subprocess.Popen([*TDCR, "jog", "--arm", "--step", "5"], stdin=subprocess.PIPE,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=dict(os.environ))
        screen = JogScreen(jog)
        try:
            # Keys only once jog shows its first screen (it reads stdin from then on), and the
            # quit key only once the tip is where the two steps lead: a loaded machine starts
            # and moves slowly, and keys sent early would be read all at once, the quit with them.
            screen.wait_for(lambda: screen.shows("> ready"), 60.0, "the jog screen")
            # Two taps, the second once the first step is under way: the same key again within
            # the repeat gap (0.75 s) is the key held (auto-repeat), docs/jog.md.
            jog.stdin.write("d")
            jog.stdin.flush()
            screen.wait_for(lambda: (x := screen.measured_x()) is not None and x - before[0] > 0.004,
                            60.0, "the tip to move one step in +x")
            jog.stdin.write("d")
            jog.stdin.flush()
            screen.wait_for(lambda: (x := screen.measured_x()) is not None and x - before[0] > 0.0075,
                            60.0, "the tip to move two steps in +x")
            jog.stdin.write("q")
            jog.stdin.flush()
        except BrokenPipeError:
            pass  # jog ended early: its stderr below says why
        jog.wait(timeout=30)
        err = jog.stderr.read()
        assert jog.returncode == 0, "\n".join(screen.lines[-20:]) + "\n" + err
        moved = tip(ok("status", "--json"))
        # Two 5 mm steps in +x (inside the workspace from this bent pose).
        assert moved[0] - before[0] > 0.0075, (before, moved)
    finally:
        tdcr("sim", "stop")


def test_flashing_a_board_on_a_can_bus_gives_it_a_node_id_then_its_identity(sim_binary, sim_dir, tmp_path):
    """`tdcr flash --connect <bus>` as for a real board: upload (a stand-in pio here, the upload
    itself cannot run), then the new board, the only one without a node id, gets one and is
    provisioned over MAVLink on the bus."""
    project = tmp_path / "project"
    project.mkdir()
    (project / "platformio.ini").write_text("[platformio]\nsrc_dir = firmware\n\n[env:nucleo_f446re]\n"
                                            "platform = ststm32\nboard = nucleo_f446re\n")
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    calls = tmp_path / "pio_calls.txt"
    pio = bin_dir / "pio"
    pio.write_text(f"#!/bin/sh\necho \"$@\" >> {calls}\n")
    pio.chmod(0o755)
    env = dict(os.environ, PATH=f"{bin_dir}{os.pathsep}{os.environ['PATH']}")
    try:
        ok("sim", "start", "--robot", "prototype", "--bus", "can", "--unassigned", "--fresh", "--time-scale", SCALE)
        bus = sim.read_state().bus.connection
        flashed = subprocess.run([*TDCR, "flash", "--segment", "0", "--robot", "prototype", "--env", "nucleo_f446re",
                                  "--project-dir", str(project), "--connect", bus],
                                 capture_output=True, text=True, timeout=120, env=env)
        assert flashed.returncode == 0, flashed.stdout + flashed.stderr
        assert "-e nucleo_f446re -t upload" in calls.read_text()
        assert "CAN node id 1" in flashed.stdout
        listing = ok("scan", "--connect", bus)
        assert "node 1" in listing and "no problems" in listing, listing
    finally:
        tdcr("sim", "stop")
