"""Streamer against fake controllers: timed, synchronous setpoints; safe stops on loss, fault and Ctrl-C."""

import math
import threading
import time

import numpy as np
import pytest

from fake_controller import ARMED, DISARMED, ESTOP, FakeController
from tdcr.errors import LinkLostError, MotionError, MotionInterrupted
from tdcr.kinematics import Arc
from tdcr.link import RobotLink
from tdcr.motion import KinematicModel, Streamer, joint_move
from tdcr.motion.streamer import CLOCK_SLACK_HOST_S, QUEUE_MARGIN, SLEW
from tdcr.robot import load_robot

SCALE = 3.0  # the fakes' clocks run 3x faster: a 4 s move takes 1.3 s, the watchdog leaves 233 ms of slack


@pytest.fixture
def robot2():
    """The extended robot on two fake controllers with different clock offsets, homed and armed."""
    fakes = [FakeController(index=0, segments=(0,), time_scale=SCALE, clock_offset=50.0, homed=True).start(),
             FakeController(index=1, segments=(1,), time_scale=SCALE, clock_offset=9000.0, homed=True).start()]
    link = RobotLink.connect([f.connection for f in fakes], timeout=2.0)
    model = KinematicModel(load_robot("extended"), link.segments)
    assert link.telemetry.wait(lambda t: len(t.cable_states) == 2, 1.0)
    link.arm()  # last: armed controllers disarm after 0.7 s (robot clock) without setpoints
    yield fakes, link, model
    link.close()
    for fake in fakes:
        fake.stop()


def _move(model, link):
    streamer = Streamer(link, model.slices)
    start = streamer.measured()
    goal = model.cables_from_arcs([Arc(0.22, 1.0, 0.3), Arc(0.22, 1.5, 1.8)])
    return streamer, joint_move(model, start, goal), goal


def test_move_reaches_the_goal_with_synchronous_timed_setpoints(robot2):
    fakes, link, model = robot2
    streamer, traj, goal = _move(model, link)
    progress = []
    result = streamer.run(traj, on_progress=progress.append)
    # The fakes share this process (and its GIL) with the streamer: allow a rare late tick.
    assert result.settled and result.late_ticks <= 5
    assert np.allclose(result.measured, goal, atol=5e-4)
    assert progress[-1].fraction == 1.0 and progress[0].fraction == 0.0
    time.sleep(0.05)  # the last datagrams may still be on their way
    a, b = ([sp for sp in fake.setpoints] for fake in fakes)
    assert len(a) == len(b) == result.setpoints
    assert a[0][3] & 2 and not a[1][3] & 2  # CLEAR_QUEUE on the first setpoint only
    # Stamps 1/50 s apart on the controller clocks, whatever their rate: on average exactly, each
    # within the slew the streamer allows for following clock refits.
    stamps_a = np.array([sp[1] for sp in a])
    assert np.allclose(np.diff(stamps_a), 0.02, rtol=SLEW)
    assert abs(np.mean(np.diff(stamps_a)) - 0.02) < 0.0002
    # Synchronous: setpoint k is due at the same host instant on both controllers.
    host_a, host_b = (fake._start + (np.array([sp[1] for sp in sps]) - fake.clock_offset) / SCALE
                      for fake, sps in zip(fakes, (a, b)))
    assert np.max(np.abs(host_a - host_b)) < 0.002
    # Lead: as much as the controllers queue, less the margin: at this time scale (32 - 6) / 50 Hz.
    lead = np.array([sp[1] - sp[5] for sp in a])
    assert streamer.auto_lead() == pytest.approx((32 - math.ceil(CLOCK_SLACK_HOST_S * SCALE * 50)) / 50)
    assert streamer.auto_lead() <= (32 - QUEUE_MARGIN) / 50
    assert 0.9 * streamer.auto_lead() < np.median(lead) < 1.1 * streamer.auto_lead()
    # Every step within the speed limit on the controller clock.
    lengths = np.array([sp[2] for sp in a])
    speed = np.abs(np.diff(lengths, axis=0)) / np.diff(stamps_a)[:, None]
    assert speed.max() <= 0.0057


def test_lost_controller_stops_the_others_and_is_named(robot2):
    fakes, link, model = robot2
    streamer, traj, _ = _move(model, link)
    threading.Timer(0.2, lambda: setattr(fakes[1], "silent", True)).start()
    with pytest.raises(LinkLostError, match="controller 1 \\(segment 1\\)") as err:
        streamer.run(traj)
    assert err.value.lost == (26,)
    assert fakes[0].state == ESTOP
    assert "e-stopped" in str(err.value)


def test_fault_mid_motion_estops_everyone_and_quotes_the_controller(robot2):
    fakes, link, model = robot2
    streamer, traj, _ = _move(model, link)
    threading.Timer(0.2, lambda: fakes[0].inject_fault(2)).start()
    with pytest.raises(MotionError, match="controller 0 \\(segment 0\\) is FAULT \\(ENCODER_STALL\\)") as err:
        streamer.run(traj)
    assert "fault 0x2 on actuator 1" in str(err.value)
    assert fakes[1].state == ESTOP and fakes[0].state == ESTOP


def test_stop_request_disarms(robot2):
    fakes, link, model = robot2
    streamer, traj, _ = _move(model, link)
    threading.Timer(0.2, streamer.stop_event.set).start()
    before = time.monotonic()
    with pytest.raises(MotionInterrupted, match="disarmed"):
        streamer.run(traj)
    assert time.monotonic() - before < traj.duration / SCALE
    assert [f.state for f in fakes] == [DISARMED, DISARMED]


def test_refuses_to_stream_unless_armed(robot2):
    fakes, link, model = robot2
    link.disarm()
    assert link.telemetry.wait(lambda t: all(link.state(c) == DISARMED for c in link.controllers), 1.0)
    streamer, traj, _ = _move(model, link)
    with pytest.raises(MotionError, match="controller 0 \\(segment 0\\) is DISARMED"):
        streamer.run(traj)
    assert not fakes[0].setpoints
    assert fakes[0].state != ARMED


def _stall_once(at: float, seconds: float):
    """An on_progress callback that stops the streaming thread once (a GC pause, a busy laptop)."""
    stalled = []

    def callback(progress):
        if not stalled and progress.robot_time >= at:
            stalled.append(progress.robot_time)
            time.sleep(seconds)
    return callback


def _arrived_before_due(fake) -> bool:
    return all(sp[1] > sp[5] for sp in fake.setpoints)


def test_a_stalled_host_is_absorbed_by_the_queues(robot2):
    fakes, link, model = robot2
    streamer, traj, goal = _move(model, link)
    # 0.1 s of host = 0.3 s on the controllers' clocks: well within the 0.56 s queued.
    result = streamer.run(traj, on_progress=_stall_once(traj.duration / 3, 0.1))
    assert result.settled and np.allclose(result.measured, goal, atol=5e-4)
    assert result.retimed == 0.0
    assert all(f.state == ARMED and not f.faults for f in fakes)
    assert all(_arrived_before_due(f) for f in fakes)
    assert all(f.rejected == 0 and f.dropped == 0 for f in fakes)


def test_a_stall_longer_than_the_queue_retimes_the_plan_and_never_sends_stale(robot2):
    fakes, link, model = robot2
    streamer, traj, goal = _move(model, link)
    # 0.3 s of host = 0.9 s on the controllers' clocks: the queues run dry.
    result = streamer.run(traj, on_progress=_stall_once(traj.duration / 3, 0.3))
    assert result.settled and np.allclose(result.measured, goal, atol=5e-4)
    assert result.retimed > 0.2
    assert all(f.state == ARMED and not f.faults for f in fakes)
    assert all(_arrived_before_due(f) for f in fakes)
    assert all(f.dropped == 0 for f in fakes)
    # Re-timed, not skipped: every point of the plan was sent, in order on each clock.
    deadline = time.monotonic() + 1.0  # the last datagrams may still be on their way
    while any(len(f.setpoints) < result.setpoints for f in fakes) and time.monotonic() < deadline:
        time.sleep(0.01)
    for fake in fakes:
        stamps = [sp[1] for sp in fake.setpoints]
        assert len(stamps) == result.setpoints and stamps == sorted(stamps)


def test_a_retimed_tick_is_never_closer_to_the_last_setpoint_than_the_slew_allows():
    # After a host stall the plan is re-timed: the next tick's stamp comes from the clock map,
    # which a refit may have moved back. Closer than (1 - SLEW) periods to the last setpoint,
    # that step would be faster than planned and the controller refuses it ("implies speed
    # above limit"), e-stopping the robot.
    from types import SimpleNamespace
    from tdcr.motion.streamer import SLEW
    streamer = Streamer.__new__(Streamer)
    streamer._stamps = {25: 1_000_000}
    streamer._robot_step_us = 20_000.0
    mapped = SimpleNamespace(to_controller_us=lambda host: 1_005_000)  # the refit: 5 ms after the last
    controller = SimpleNamespace(component_id=25, clock=SimpleNamespace(map=mapped))
    stamp = streamer._stamp(controller, 0.0, first=False, respace=True)
    assert stamp - 1_000_000 == round(20_000 * (1 - SLEW))
    # A later map is taken as it is (the re-timing moved the plan later), and a first tick too.
    mapped.to_controller_us = lambda host: 1_200_000
    assert streamer._stamp(controller, 0.0, first=False, respace=True) == 1_200_000
    mapped.to_controller_us = lambda host: 900_000
    assert streamer._stamp(controller, 0.0, first=True, respace=False) == 900_000
