"""Three sim controllers on the simulated CAN bus: scan by uid, assign, move, a node unplugged, 1 % frame loss."""

from __future__ import annotations

import os
import pathlib
import signal
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from tdcr import inventory, provision, robot as robot_description, sim
from tdcr.can import framing, nodes
from tdcr.errors import LinkLostError
from tdcr.link import RobotLink
from tdcr.motion import KinematicModel, Streamer, joint_move

from helpers import STATE, home_and_arm, wait_for

ROBOT = pathlib.Path(__file__).parent / "three_segments.toml"
WATCHDOG_S = 0.2    # WDG_TIMEOUT_MS on the controllers' clock
# The streamer calls a controller lost after this much host time in silence: its default, since
# shorter ones see false losses when the machine is loaded (the bus simulator is one Python process).
LIVENESS_S = 0.5
MOVE_MM = 4.0       # per cable: about 0.7 s of actuator travel at 5.7 mm/s
LEAD_S = 0.2        # setpoint lead on the controllers' clock
# Slower than the UDP tests' 4: three controllers' telemetry through the Python bus simulator
# and python-can on a 2-core machine leave less headroom for the setpoints' latency.
CAN_TIME_SCALE = 2.0


def scan_assign_identify(state: sim.SimState) -> sim.SimState:
    """What `tdcr scan` + `tdcr flash` do on CAN: node ids by uid, then each controller's identity."""
    assigned = nodes.assign_nodes(state.bus.connection)
    expected_uids = {sim.sim_uid(c.index) for c in state.controllers}
    assert set(assigned) == expected_uids, f"scan found {sorted(u.hex() for u in assigned)}"
    assert len(set(assigned.values())) == 3
    assert all(framing.NODE_FIRST <= n <= framing.NODE_LAST for n in assigned.values())
    state = sim.record_can_nodes(assigned, state)
    robot = robot_description.load_robot(str(ROBOT))
    with inventory.survey(state.connections, timeout=5.0) as found:
        assert len(found.controllers) == 3, [c.connection for c in found.controllers]
        by_index = {c.index: c for c in found.controllers}
        # One link each, so all three at once (under frame loss each waits out its retries).
        with ThreadPoolExecutor(max_workers=3) as pool:
            list(pool.map(lambda config: provision.provision(by_index[config.index].params(), robot, config),
                          robot.controller_configs()))
    return state


def measured(link: RobotLink) -> np.ndarray:
    states = link.telemetry.newest_cable_states()
    return np.concatenate([np.asarray(states[s].length[:3]) for s in range(3)])


def start_pose(link: RobotLink) -> np.ndarray:
    wait_for(lambda: len(link.telemetry.newest_cable_states()) == 3, 5.0, "cable states of all three segments")
    return measured(link)


def bend(start: np.ndarray) -> np.ndarray:
    """Each segment: cable 1 shorter, cables 2 and 3 longer (a planar bend, within every limit)."""
    return start + np.tile([-MOVE_MM, MOVE_MM / 2, MOVE_MM / 2], 3) * 1e-3


@pytest.fixture
def can_sim(start_sim):
    def start(**kwargs) -> tuple[sim.SimState, RobotLink, KinematicModel]:
        state = start_sim(str(ROBOT), time_scale=CAN_TIME_SCALE, fresh=True, bus="can", **kwargs)
        assert state.connections == [], "fresh controllers must start without a CAN node id"
        state = scan_assign_identify(state)
        link = RobotLink.connect(state.connections, timeout=5.0)
        started.append(link)
        home_and_arm(link)
        robot = robot_description.load_robot(str(ROBOT))
        model = KinematicModel(robot, {i: link.controller_of(i).segments[0] for i in range(3)})
        return state, link, model

    started: list[RobotLink] = []
    yield start
    for link in started:
        link.close()


def test_scan_assign_move_and_unplug_one_mid_motion(can_sim):
    state, link, model = can_sim()
    # Node ids are kept in flash: each controller reports the one it was given.
    for controller in link.controllers:
        node = next(c.node for c in state.controllers if c.index == controller.index)
        assert controller.params.get("CAN_NODE_ID").value == node

    # Move: all three segments at once, on the controllers' clock.
    streamer = Streamer(link, model.slices, rate_hz=50, lead_time=LEAD_S, liveness_timeout=LIVENESS_S)
    start = start_pose(link)
    goal = bend(start)
    result = streamer.run(joint_move(model, start, goal), settle_tolerance=0.0005)
    assert result.settled, f"ended at {measured(link)}, wanted {goal}"
    assert np.max(np.abs(measured(link) - goal)) < 0.0005

    # Unplug controller 2 (its process dies with its bus connection) halfway back.
    back = joint_move(model, goal, start)
    outcome: dict = {}
    runner = threading.Thread(target=lambda: outcome.setdefault("error", _run_catching(streamer, back)))
    runner.start()
    time.sleep(back.duration / state.time_scale / 2)
    victim = next(c for c in state.controllers if c.index == 2)
    os.kill(victim.pid, signal.SIGKILL)
    unplugged = time.monotonic()
    others = [c for c in link.controllers if c.index != 2]
    # Every other controller stops driving its actuators: e-stopped by the host once it misses
    # the unplugged one, within the watchdog time after the host noticed.
    for controller in others:
        wait_for(lambda c=controller: link.state(c) != STATE["ARMED"], LIVENESS_S + WATCHDOG_S + 0.5,
                 f"{controller.name} to stop")
    stopped_after = time.monotonic() - unplugged
    runner.join(timeout=5.0)
    assert isinstance(outcome.get("error"), LinkLostError), outcome
    assert stopped_after < LIVENESS_S + WATCHDOG_S, f"others stopped {stopped_after:.3f} s after the unplug"
    held = {c.index: link.telemetry.cable_states[c.segments[0].segment] for c in others}
    time.sleep(0.3)
    for controller in others:
        segment = controller.segments[0].segment
        later = link.telemetry.cable_states[segment]
        assert later.received > held[controller.index].received
        assert all(p == 0 for p in later.pwm)
        assert np.max(np.abs(np.subtract(later.length, held[controller.index].length))) < 0.0002


def _run_catching(streamer: Streamer, trajectory):
    try:
        streamer.run(trajectory)
    except Exception as exc:  # the test checks which error it was
        return exc
    return None


def test_one_percent_frame_loss_moves_right_and_reports_the_loss(can_sim):
    state, link, model = can_sim(can_drop_rate=0.01)
    streamer = Streamer(link, model.slices, rate_hz=50, lead_time=LEAD_S, liveness_timeout=1.0)
    start = start_pose(link)
    goal = bend(start)
    low, high = np.minimum(start, goal) - 0.0005, np.maximum(start, goal) + 0.0005
    seen: list[np.ndarray] = []
    result = streamer.run(joint_move(model, start, goal), settle_tolerance=0.0005,
                          on_progress=lambda p: p.measured is not None and seen.append(p.measured))
    # No wrong motion: every cable went straight from start to goal, never outside that span
    # (a lost setpoint is interpolated over; a damaged frame never reaches the controller).
    assert len(seen) > 20
    for sample in seen:
        assert np.all(sample >= low) and np.all(sample <= high), f"{sample} outside [{low}, {high}]"
    assert result.settled and np.max(np.abs(measured(link) - goal)) < 0.0005
    # The link reports the loss: an n-fragment frame is lost with probability 1 - 0.99^n.
    rates = [c.channel.loss_rate for c in link.controllers]
    assert all(0.01 < r < 0.25 for r in rates), rates
    for controller in link.controllers:
        assert link.state(controller) == STATE["ARMED"]
