"""Host safety on the sim, judged on the plant's true positions: every case issue 13 reproduced is
refused before anything is armed (cables unchanged within 0.1 mm), and any exit after arming
(closed stdout, SIGHUP, SIGTERM) disarms."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from tdcr import sim

from helpers import connect, wait_for

TDCR = [sys.executable, "-m", "tdcr"]
UNCHANGED_MM = 0.1


def tdcr(*args: str, timeout: float = 60.0) -> subprocess.CompletedProcess:
    return subprocess.run([*TDCR, *args], capture_output=True, text=True, timeout=timeout, env=dict(os.environ))


def _newest_us(link) -> int:
    return max(s.time_usec for s in link.telemetry.newest_cable_states().values())


def _states(link) -> set[str]:
    from tdcr.link import state_name
    return {state_name(link.state(c)) for c in link.controllers}


@pytest.fixture
def homed_prototype(start_sim):
    state = start_sim("prototype", fresh=True, assign=True, plant_log=True)
    assert tdcr("home", "--method", "current").returncode == 0
    return state


def _plant_travel_mm(state, link, run) -> tuple[subprocess.CompletedProcess, float]:
    """Run the command; the largest true actuator travel from before it to 0.3 s (robot) after."""
    wait_for(lambda: link.telemetry.newest_cable_states(), 2.0, "telemetry")
    start_us = _newest_us(link)
    result = run()
    end_us = _newest_us(link) + 300_000
    wait_for(lambda: _newest_us(link) >= end_us, 5.0, "telemetry 0.3 s on")
    log = sim.plant_log(state.controllers[0], covering_us=end_us).between(start_us)
    return result, float(np.abs(log.output_mm - log.output_mm[0]).max())


@pytest.mark.parametrize("rows, words", [
    ("t,kappa1,phi1\n0,0,0\n5,9.0,0\n", ["row 3", "curvature 9 1/m exceeds max_curvature 7.143"]),
    ("t,kappa1,phi1,s1\n0,0,0,0.22\n5,1.0,0,0.19\n", ["row 3", "length s = 0.19 m", "0.22 m backbone 30.0 mm short"]),
])
def test_play_refuses_arcs_beyond_the_robot_before_arming(homed_prototype, tmp_path, rows, words):
    plan = tmp_path / "arcs.csv"
    plan.write_text(rows)
    with connect(homed_prototype) as link:
        result, travel = _plant_travel_mm(homed_prototype, link, lambda: tdcr("play", str(plan), "--arm"))
        assert result.returncode == 4, result.stdout
        for word in words:
            assert word in result.stderr, result.stderr
        assert str(plan) in result.stderr
        assert travel < UNCHANGED_MM and _states(link) == {"DISARMED"}


@pytest.mark.parametrize("extra, words", [
    (["--record", "/nonexistent/x.csv"], ["/nonexistent/x.csv", "does not exist"]),
    (["--rate", "0"], ["setpoint rate 0 Hz"]),
    (["--speed-scale", "nan"], ["speed scale nan"]),
])
def test_bad_arguments_refuse_a_move_before_anything_is_armed(homed_prototype, extra, words):
    with connect(homed_prototype) as link:
        result, travel = _plant_travel_mm(homed_prototype, link, lambda: tdcr(
            "move", "--position", "0.0334,0,0.2166", "--tolerance", "2", "--arm", *extra))
        assert result.returncode == 2, result.stderr
        for word in words:
            assert word in result.stderr, result.stderr
        assert travel < UNCHANGED_MM and _states(link) == {"DISARMED"}
    # The board's own log: it was never armed (not even for an instant).
    logs = "".join(p.read_text() for p in sim.state_dir().glob("*.log"))
    assert "] armed" not in logs, logs


def _start(*args: str) -> subprocess.Popen:
    return subprocess.Popen([*TDCR, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ))


def _wait_armed_and_moving(link) -> None:
    wait_for(lambda: _states(link) == {"ARMED"}, 20.0, "the move to arm")
    time.sleep(0.5)


def _armed_then_disarmed_without_fault() -> str:
    """The board's own log says it was armed, then disarmed, and never faulted or e-stopped."""
    log = "".join(p.read_text() for p in sim.state_dir().glob("controller*.log"))
    armed = log.rfind("] armed")
    assert armed >= 0 and "] disarmed" in log[armed:], log
    assert "FAULT" not in log[armed:] and "e-stop" not in log[armed:].lower(), log
    return log


@pytest.mark.parametrize("how", ["closed stdout", "SIGHUP", "SIGTERM"])
def test_a_move_stopped_from_outside_disarms_and_the_plant_stops(homed_prototype, how):
    with connect(homed_prototype) as link:
        if how == "closed stdout":
            # `tdcr move ... | head -2`: the reader leaves after the plan line and the first
            # progress line; the next line finds the pipe closed, mid-motion.
            move = subprocess.Popen(f"{sys.executable} -m tdcr move --position -0.0334,0,0.2166 --tolerance 2 "
                                    f"--arm | head -2", shell=True, stdout=subprocess.PIPE,
                                    stderr=subprocess.PIPE, text=True, env=dict(os.environ))
        else:
            move = _start("move", "--position", "-0.0334,0,0.2166", "--tolerance", "2", "--arm")
            _wait_armed_and_moving(link)
            move.send_signal(signal.SIGHUP if how == "SIGHUP" else signal.SIGTERM)
        out, err = move.communicate(timeout=60)
        wait_for(lambda: _states(link) == {"DISARMED"}, 5.0, "DISARMED after the stop")
        assert not any(link.fault_flags(c) for c in link.controllers), err  # disarmed, not faulted
        assert "disarmed" in err, (out, err)
        _armed_then_disarmed_without_fault()
        stopped_us = _newest_us(link)
        end_us = stopped_us + 300_000
        wait_for(lambda: _newest_us(link) >= end_us, 5.0, "telemetry 0.3 s on")
    log = sim.plant_log(homed_prototype.controllers[0], covering_us=end_us).between(stopped_us)
    assert float(np.abs(log.output_mm - log.output_mm[0]).max()) < 0.01
    if how == "closed stdout":
        # It stopped mid-motion: the tip is short of the target, well before the end.
        with connect(homed_prototype) as link:
            from tdcr.motion import KinematicModel
            from tdcr.robot import load_robot
            model = KinematicModel(load_robot("prototype"), link.segments)
            cables = np.asarray(link.telemetry.newest_cable_states()[0].length[:3])
            assert np.linalg.norm(model.tip_from_cables(cables) - [-0.0334, 0, 0.2166]) > 0.005


@pytest.mark.parametrize("pull", ["retract", "extend"])
def test_a_home_off_mid_stroke_lands_on_the_commanded_cables_for_either_pull(start_sim, tmp_path, pull):
    """home_position 40 mm of 150: the end-stop homing, the host's kinematics, provisioning and the
    plant agree on what a position is, so the true actuator positions give the commanded cables."""
    from tdcr.kinematics import Arc
    from tdcr.motion import KinematicModel
    from tdcr.robot import builtin_robot_text, load_robot
    home_mm = 40.0
    text = builtin_robot_text("prototype").replace("home_position = 0.075", f"home_position = {home_mm / 1000}")
    text += f'\n[[controllers]]\nsegments = [0]\ncable_pull = "{pull}"\n'
    path = tmp_path / f"home40_{pull}.toml"
    path.write_text(text)
    robot = load_robot(path)
    state = start_sim(str(path), fresh=True, assign=True, plant_log=True)
    homed = tdcr("home", "--robot", str(path))  # end stops: out to x = 0, back to home
    assert homed.returncode == 0, homed.stderr
    model = KinematicModel(robot)
    # Bent so that one cable is pulled 25 mm and the others paid out: past the 40 mm of a cable
    # with the home near the stop, on the side the old convention got wrong.
    goal = model.cables_from_arcs([Arc(0.22, 4.0, 0.3)])
    moved = tdcr("move", "--robot", str(path), "--position",
                 ",".join(f"{v:.6f}" for v in model.tip_from_cables(goal)), "--arm", "--tolerance", "0.5",
                 timeout=120)
    assert moved.returncode == 0, moved.stderr
    with connect(state) as link:
        end_us = _newest_us(link) + 100_000
        wait_for(lambda: _newest_us(link) >= end_us, 5.0, "telemetry after the move")
    true_mm = sim.plant_log(state.controllers[0], covering_us=end_us).at(end_us)[:3]
    sign = 1.0 if pull == "retract" else -1.0
    true_cables = 0.22 + sign * (true_mm / 1000 - home_mm / 1000)  # the definition in docs/robot.md
    assert np.abs(true_cables - goal).max() < 0.2e-3, (true_cables - goal) * 1000
