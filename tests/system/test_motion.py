"""Motion on the real sim firmware through the `tdcr` commands: moves, trajectories, losing a controller or the host."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from tdcr import protocol, sim
from tdcr import robot as robot_description
from tdcr.kinematics import Arc
from tdcr.motion import KinematicModel, Streamer, joint_move
from tdcr.motion.files import read_table
from tdcr.motion.streamer import QUEUE_MARGIN

from helpers import STATE, connect, home_and_arm, wait_for, wait_state

TDCR = [sys.executable, "-m", "tdcr"]


def tdcr(*args: str, timeout: float = 60.0) -> subprocess.CompletedProcess:
    return subprocess.run([*TDCR, *args], capture_output=True, text=True, timeout=timeout,
                          env=dict(os.environ))


def _ctrl_c_as_at_a_terminal() -> None:
    # A shell starts background jobs with SIGINT ignored, and Python then keeps ignoring it: a
    # test run launched that way (`make test &`, some CI runners) would deliver no Ctrl-C at all.
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def start_tdcr(*args: str) -> subprocess.Popen:
    return subprocess.Popen([*TDCR, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ), preexec_fn=_ctrl_c_as_at_a_terminal)


def tip_of(link, robot) -> np.ndarray:
    model = KinematicModel(robot, link.segments)
    states = link.telemetry.newest_cable_states()
    cables = np.concatenate([np.asarray(states[k].length) for k in range(len(robot.segments))])
    return model.tip_from_cables(cables)


def test_move_to_a_reachable_target_and_refuse_an_unreachable_one(start_sim):
    start_sim("prototype", fresh=True, assign=True)
    assert tdcr("home", "--method", "current").returncode == 0
    refused = tdcr("move", "--position", "0.05,0,0.2")
    assert refused.returncode != 0 and "tdcr arm" in refused.stderr  # never arms by itself
    robot = robot_description.load_robot("prototype")
    model = KinematicModel(robot)
    # A 1-segment inextensible robot reaches a surface: aim at a point on it.
    target = model.tip_from_cables(model.cables_from_arcs([Arc(0.22, 3.0, 0.5)]))
    done = tdcr("move", "--position", ",".join(f"{v:.6f}" for v in target), "--arm")
    assert done.returncode == 0, done.stderr
    with connect(sim.read_state()) as link:
        link.telemetry.wait(lambda t: 0 in t.cable_states, 2.0)
        tip = tip_of(link, robot)
        assert np.linalg.norm(tip - target) < 0.002, f"tip {tip} not at {target}"
        assert link.state(link.controllers[0]) == STATE["DISARMED"]  # the CLI disarms after a move
    far = tdcr("move", "--position", "0.3,0,0.0", "--arm")
    assert far.returncode != 0
    assert "nearest reachable" in far.stderr and "\n" not in far.stderr.strip()
    with connect(sim.read_state()) as link:
        link.telemetry.wait(lambda t: 0 in t.cable_states, 2.0)
        assert np.linalg.norm(tip_of(link, robot) - tip) < 0.0005  # did not move


def test_play_a_trajectory_file_and_record_it(start_sim, tmp_path):
    start_sim("prototype", fresh=True, assign=True)
    plan = tmp_path / "bend.csv"
    # Too fast for the 5.7 mm/s actuators on the last leg: refused before anything moves.
    plan.write_text("t,kappa1,phi1\n0,0,0\n4,2.0,0.5\n8,3.0,1.5\n12,0,0\n")
    recording = tmp_path / "run.csv"
    assert tdcr("home", "--method", "current").returncode == 0
    too_fast = tdcr("play", str(plan), "--arm")
    assert too_fast.returncode != 0 and "--stretch" in too_fast.stderr
    plan.write_text("t,kappa1,phi1\n0,0,0\n4,2.0,0.5\n8,3.0,1.5\n13,0,0\n")
    # Within speed now, but a cable reverses at the corner of row 3 faster than max_acceleration.
    sharp = tdcr("play", str(plan), "--arm")
    assert sharp.returncode == 4 and "row 3:" in sharp.stderr and "max_acceleration" in sharp.stderr, sharp.stderr
    played = tdcr("play", str(plan), "--arm", "--stretch", "--record", str(recording))
    assert played.returncode == 0, played.stderr
    assert "slowed for max_acceleration" in played.stdout, played.stdout
    report = tdcr("validate", str(recording), "--json")
    assert report.returncode == 0, report.stderr
    rmse = next(iter(json.loads(report.stdout).values()))
    assert rmse["n"] > 50 and rmse["total"] < 0.002


def _move_underway(start_sim, time_scale: float | None = None):
    """A 2-segment sim with a `tdcr move` half a second into its motion: (state, process, link)."""
    scale = {} if time_scale is None else {"time_scale": time_scale}
    state = start_sim("extended", fresh=True, assign=True, **scale)
    assert tdcr("home", "--method", "current").returncode == 0
    move = start_tdcr("move", "--position", "0.06,0.0,0.42", "--arm")
    link = connect(state)
    wait_for(lambda: all(link.state(c) == STATE["ARMED"] for c in link.controllers), 10, "the move to start")
    time.sleep(0.5)
    return state, move, link


def test_killing_one_controller_mid_motion_stops_the_others_and_names_it(start_sim):
    state, move, link = _move_underway(start_sim)
    with link:
        os.kill(state.controllers[1].pid, signal.SIGKILL)
        _, err = move.communicate(timeout=20)
        assert move.returncode != 0
        assert "controller 1" in err and "lost" in err, err
        # The surviving controller was stopped by the host, and it stays stopped.
        survivor = link.controllers[0]
        wait_for(lambda: link.state(survivor) in (STATE["ESTOP"], STATE["DISARMED"], STATE["FAULT"]),
                 2.0, "controller 0 to stop")


@pytest.mark.parametrize("how", ["SIGKILL", "SIGINT", "SIGTERM"])
def test_host_stopped_mid_motion_leaves_the_controllers_safe(start_sim, how):
    # Real time: how fast the host reacts to a signal is host time, as on a real robot; at 4x the
    # test would ask a loaded host to be 4 times faster than any robot needs.
    state, move, link = _move_underway(start_sim, time_scale=1.0)
    with link:
        # A killed host leaves its plan queued: the controllers finish it (at most the lead of a
        # planned motion), then hold after WDG_TIMEOUT_MS and disarm WDG_HOLD_MS later.
        capacity = min(info.queue_capacity for info in link.segments.values())
        plan_s = (capacity - QUEUE_MARGIN) / 50.0
        move.send_signal(getattr(signal, how))
        stopped_at = time.monotonic()
        _, err = move.communicate(timeout=20)
        exited_s = time.monotonic() - stopped_at
        wait_for(lambda: all(link.state(c) == STATE["DISARMED"] for c in link.controllers), 5.0,
                 "every controller to disarm")
        # Robot time: the plan, WDG_TIMEOUT_MS + WDG_HOLD_MS = 0.7 s at most, the link's delays.
        elapsed_robot_s = (time.monotonic() - stopped_at) * state.time_scale
        flags = [protocol.fault_names(link.fault_flags(c)) for c in link.controllers]
        assert elapsed_robot_s < plan_s + 0.7 + 1.0, (f"disarmed after {elapsed_robot_s:.2f} s of robot time; "
                                             f"tdcr exited {exited_s:.3f} s after the signal with "
                                             f"{move.returncode}: {err.strip()!r}; faults {flags}")
        if how == "SIGKILL":  # nobody disarmed them: their own watchdog did
            assert all(link.fault_flags(c) & protocol.TDCR_FAULT_WATCHDOG_EXPIRED for c in link.controllers)
        else:  # Ctrl-C or `kill`: the host disarmed them itself, no watchdog fault
            assert move.returncode == 130
            assert not any(link.fault_flags(c) & protocol.TDCR_FAULT_WATCHDOG_EXPIRED for c in link.controllers)


def _crossing_time_us(samples: list[tuple[int, tuple[float, ...]]], start: np.ndarray, goal: np.ndarray,
                      fraction: float) -> float:
    """Controller time at which the commanded cable with the largest travel passes `fraction` of
    its way, interpolated between telemetry samples."""
    i = int(np.argmax(np.abs(goal - start)))
    times = np.array([s[0] for s in samples], dtype=float)
    progress = (np.array([s[1][i] for s in samples]) - start[i]) / (goal[i] - start[i])
    after = int(np.argmax(progress >= fraction))
    assert after > 0 and progress[after] >= fraction, "the move never got that far"
    t0, t1, p0, p1 = times[after - 1], times[after], progress[after - 1], progress[after]
    return t0 + (fraction - p0) / (p1 - p0) * (t1 - t0)


def _sim_clock_zero_s(log_path: str) -> float:
    for line in open(log_path):
        if line.startswith("tdcr-sim: clock 0 us at monotonic"):
            return int(line.split()[6]) * 1e-9
    raise AssertionError(f"{log_path} does not say where the sim's clock starts")


def test_two_segments_move_in_step_within_one_control_period(start_sim):
    """Both controllers are at the same point of the move at the same time (quarter, half and
    three quarters of the way, where the setpoints move fastest and the instant is sharp)."""
    # Real time: host hiccups and TIMESYNC noise would be multiplied by a faster sim clock.
    state = start_sim("extended", fresh=True, assign=True, time_scale=1.0)
    robot = robot_description.load_robot("extended")
    samples: dict[int, list[tuple[int, tuple[float, ...]]]] = {0: [], 1: []}
    with connect(state) as link:
        home_and_arm(link)
        for controller in link.controllers:  # cable states at 100 Hz: interpolated, they time the crossings
            controller.commands.send(511, [protocol.MAVLINK_MSG_ID_TDCR_CABLE_STATE, 10000])
        link.telemetry.subscribe(lambda s: samples[s.segment].append((s.time_usec, s.length_setpoint))
                                 if hasattr(s, "length_setpoint") else None)
        model = KinematicModel(robot, link.segments)
        start = np.concatenate([np.asarray(link.telemetry.cable_states[k].length) for k in (0, 1)])
        goal = model.cables_from_arcs([Arc(0.22, 2.0, 0.5), Arc(0.22, 2.5, 2.0)])
        Streamer(link, model.slices).run(joint_move(model, start, goal))
    # Judge on the sims' own clocks, not the host's TIMESYNC fits: each sim logs the monotonic
    # instant of its time 0, and its clock runs time_scale times faster from there.
    zero_s = [_sim_clock_zero_s(c.log) for c in state.controllers]
    spreads_ms = []
    for fraction in (0.25, 0.5, 0.75):
        wall = [zero_s[k] + _crossing_time_us(samples[k], start[model.slices[k]], goal[model.slices[k]],
                                              fraction) * 1e-6 / state.time_scale for k in (0, 1)]
        spreads_ms.append(abs(wall[0] - wall[1]) * state.time_scale * 1e3)  # robot time
    assert max(spreads_ms) <= 1.0, f"segments out of step by {spreads_ms} ms (control period 1 ms)"


def test_a_host_stalled_for_250_ms_mid_move_finishes_without_fault(start_sim, tmp_path):
    # Real time: the stall is 250 ms on the controllers' clocks too, as on a lab laptop (a GC
    # pause, a video call). The planned move queues more than that ahead on each controller.
    state = start_sim("extended", time_scale=1.0, fresh=True, assign=True)
    assert tdcr("home", "--method", "current").returncode == 0
    recording = tmp_path / "run.csv"
    move = start_tdcr("move", "--position", "0.04,0.0,0.43", "--arm", "--record", str(recording))
    with connect(state) as link:
        wait_for(lambda: all(link.state(c) == STATE["ARMED"] for c in link.controllers), 10, "the move to start")
        time.sleep(2.5)  # into the motion (min-jerk: slow at first), which takes about 6 s
        move.send_signal(signal.SIGSTOP)
        time.sleep(0.25)
        move.send_signal(signal.SIGCONT)
        out, err = move.communicate(timeout=60)
        assert move.returncode == 0, err
        said = [e.text for e in link.telemetry.log]
        assert not any("holding" in text or "rejected" in text for text in said), said
    rows = read_table(recording).columns
    assert np.all(rows["faults"] == 0), "a fault was recorded"
    # The stall landed mid-motion: a gap in the rows (20 per second), motion before and after.
    # Rows carry the telemetry's own time, and telemetry that arrived during the stall waits in
    # the socket: the first row after it may be one of those (a gap of 0.200 s was seen), so the
    # gap is at least two rows' worth, not the stall's 0.25 s.
    gaps = np.diff(rows["t"])
    stall = int(np.argmax(gaps))
    assert gaps[stall] > 0.1 + 1e-6, f"no stall in the recording (largest gap {gaps[stall]:.3f} s)"
    tip = np.stack([rows[a] for a in "xyz"], axis=1)
    target = np.stack([rows[f"{a}_target"] for a in "xyz"], axis=1)
    moved = np.linalg.norm(np.diff(tip, axis=0), axis=1)
    assert moved[:stall].sum() > 0.002 and moved[stall + 1:].sum() > 0.002, "the stall was not mid-move"
    error = np.linalg.norm(tip - target, axis=1)
    assert error.max() < 0.001, f"path error up to {error.max() * 1000:.2f} mm (row {int(np.argmax(error))})"
    assert "mm from the target" in out, out
