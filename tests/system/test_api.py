"""The Python API (tdcr.connect) against the sim: the example script runs, and the session disarms
whatever the calling code does (raises mid-motion, interrupts, leaves the block), judged on the
controllers' state and on the sim plant's true positions."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

import tdcr
from tdcr import sim
from tdcr.errors import MotionError, MotionInterrupted, UsageError

from conftest import REPO
from helpers import wait_for

COAST_US = 200_000  # controller us: an actuator let go coasts to rest well within this
# Controller us from the newest telemetry the host had when the caller raised to the drivers going
# off: a disarm on its way, beside other work on a 2-core machine (0.04 s seen under two busy loops).
LET_GO_WITHIN_US = 500_000


def _newest_time_us(session) -> int:
    states = session.link.telemetry.newest_cable_states()
    return max(s.time_usec for s in states.values())


def _states(session) -> set[str]:
    from tdcr.link import state_name
    return {state_name(session.link.state(c)) for c in session.link.controllers}


def test_the_example_script_runs_against_the_sim(start_sim, tmp_path):
    start_sim("prototype", assign=True)
    run = subprocess.run([sys.executable, str(REPO / "examples" / "api_example.py"), "--out", str(tmp_path)],
                         capture_output=True, text=True, timeout=240, env=dict(os.environ))
    assert run.returncode == 0, run.stderr
    assert "mm from the target" in run.stdout and "PID_KP of segment 0:" in run.stdout, run.stdout
    rows = (tmp_path / "run.csv").read_text().splitlines()
    assert len(rows) > 50  # about 7 s of the robot's time at 20 rows/s
    with tdcr.connect() as robot:
        assert _states(robot) == {"DISARMED"}


def test_a_caller_raising_mid_motion_leaves_the_robot_disarmed_where_it_stopped(start_sim):
    state = start_sim("prototype", assign=True, plant_log=True)
    with tdcr.connect() as robot:
        robot.home(method="current")
        tip = robot.tip()
        assert np.allclose(tip, [0, 0, 0.22], atol=1e-3)

        def fails(progress):
            if progress.fraction > 0.6:
                raise RuntimeError("the experiment's own code failed")

        target = tip + np.array([0.03, 0.0, -0.004])
        with pytest.raises(RuntimeError, match="experiment's own code"):
            robot.move(position=target, tolerance=0.01, on_progress=fails)
        stopped_us = _newest_time_us(robot)
        wait_for(lambda: _states(robot) == {"DISARMED"}, 2.0, "every controller DISARMED")
        end_us = _newest_time_us(robot) + 2 * COAST_US
        wait_for(lambda: _newest_time_us(robot) >= end_us, 5.0, "telemetry past the coast")
        # Disarmed, not e-stopped: no fault latched; the next motion needs no `tdcr clear`.
        assert not any(robot.link.fault_flags(c) for c in robot.link.controllers)
    log = sim.plant_log(state.controllers[0], covering_us=end_us)
    moved = np.abs(log.at(stopped_us) - log.output_mm[0]).max()
    assert moved > 0.5, moved  # it was moving when the caller failed ...
    # ... was let go soon after (the drivers off: every duty 0 from then on; judged from the plant,
    # as the newest telemetry the host had may be older than the moment the disarm arrived) ...
    driven = np.flatnonzero(np.any(log.duty != 0, axis=1))
    last_driven = driven[-1] if len(driven) else -1
    assert last_driven + 1 < len(log.time_us), "the drivers were never let go"
    let_go_us = log.time_us[last_driven + 1]
    assert let_go_us - stopped_us < LET_GO_WITHIN_US, (let_go_us, stopped_us)
    after = log.between(let_go_us + COAST_US, end_us)
    assert len(after.time_us) and np.abs(after.output_mm - after.output_mm[0]).max() < 0.01  # ... and stays


def test_ctrl_c_in_a_notebook_cell_disarms_and_the_session_stays_usable(start_sim):
    start_sim("prototype", assign=True)
    with tdcr.connect() as robot:
        robot.home(method="current")
        start = robot.tip()

        def interrupt(progress):
            if progress.fraction > 0.2:
                raise KeyboardInterrupt

        with pytest.raises(MotionInterrupted, match="every controller was disarmed"):
            robot.move(position=start + np.array([0.03, 0.0, -0.004]), tolerance=0.01, on_progress=interrupt)
        wait_for(lambda: _states(robot) == {"DISARMED"}, 2.0, "every controller DISARMED")
        # The next cell goes on with the same session.
        report = robot.move(position=start, tolerance=0.01)
        assert report.error is not None and report.error < 1e-3, report.summary()
        wait_for(lambda: _states(robot) == {"DISARMED"}, 2.0, "DISARMED after the motion")


def test_leaving_the_block_disarms_what_the_session_armed(start_sim):
    start_sim("prototype", assign=True)
    with pytest.raises(ZeroDivisionError):
        with tdcr.connect() as robot:
            robot.home(method="current")
            robot.arm()
            wait_for(lambda: _states(robot) == {"ARMED"}, 2.0, "ARMED")
            1 / 0
    with tdcr.connect() as robot:
        wait_for(lambda: _states(robot) == {"DISARMED"}, 2.0, "DISARMED after the block")
        assert not any(robot.link.fault_flags(c) for c in robot.link.controllers)


def test_bad_arguments_are_refused_before_anything_is_armed(start_sim, tmp_path):
    start_sim("prototype", assign=True)
    with tdcr.connect() as robot:
        robot.home(method="current")
        target = robot.tip()
        for call, error in ((lambda: robot.move(position=target, rate=0), UsageError),
                            (lambda: robot.move(position=(np.nan, 0, 0.2)), UsageError),
                            (lambda: robot.move(position=target, speed_scale=2), UsageError),
                            (lambda: robot.move(position=target, record=tmp_path / "no" / "x.csv"), UsageError),
                            (lambda: robot.move(position=(0.2, 0, 0.0)), MotionError),
                            (lambda: robot.params(segment=3), UsageError)):
            with pytest.raises(error):
                call()
            assert _states(robot) == {"DISARMED"}
        assert robot.link.started_motion is False
