"""Safety on the real sim firmware: bad setpoints, garbage bytes and a silent host never move the robot wrongly."""

from __future__ import annotations

import math
import os
import socket
import time

import pytest

from tdcr import protocol
from tdcr.errors import CommandError
from tdcr.link import RobotLink

from helpers import STATE, cable_lengths, connect, fresh_cable_state, home_and_arm, wait_for, wait_state


@pytest.fixture
def armed_prototype(start_sim):
    state = start_sim("prototype", fresh=True, assign=True)
    link = connect(state)
    home_and_arm(link)
    yield state, link
    link.close()


def controller_now_us(link: RobotLink, lead_s: float = 0.0) -> int:
    return link.controllers[0].clock.map.to_controller_us(time.monotonic() + lead_s)


def test_arming_is_refused_until_homed(start_sim):
    state = start_sim("prototype", fresh=True, assign=True)
    with connect(state) as link:
        wait_state(link, "DISARMED")
        assert link.fault_flags(link.controllers[0]) & protocol.TDCR_FAULT_NOT_HOMED
        with pytest.raises(CommandError):
            link.arm()
        time.sleep(0.3)
        assert link.state(link.controllers[0]) == STATE["DISARMED"]


def test_nan_and_out_of_range_setpoints_are_rejected_and_nothing_moves(armed_prototype):
    state, link = armed_prototype
    before = fresh_cable_state(link, 0, time.monotonic())
    at = controller_now_us(link, 0.2)
    link.send_setpoint(0, at, [math.nan, 0.22, 0.22])
    link.send_setpoint(0, at, [0.22, math.inf, 0.22])
    link.send_setpoint(0, at, [5.0, 0.22, 0.22])  # 5 m of cable: far outside the stroke
    wait_for(lambda: link.fault_flags(link.controllers[0]) & protocol.TDCR_FAULT_SETPOINT_INVALID,
             3.0, "SETPOINT_INVALID fault")
    texts = [m.text for m in link.telemetry.messages_since(0)]
    assert any("setpoint" in t.lower() for t in texts), texts
    time.sleep(0.5)
    after = fresh_cable_state(link, 0, time.monotonic())
    for a, b in zip(before.length, after.length):
        assert abs(a - b) < 0.0005, f"cable moved from {before.length} to {after.length}"
    assert link.state(link.controllers[0]) != STATE["ARMED"] or after.setpoint_seq == before.setpoint_seq


def test_garbage_bytes_are_skipped_and_the_next_frame_is_served(armed_prototype):
    state, link = armed_prototype
    before = fresh_cable_state(link, 0, time.monotonic())
    rng = __import__("random").Random(7)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        for _ in range(50):
            junk = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 300)))
            s.sendto(b"\xfd" + junk, ("127.0.0.1", state.controllers[0].port))
            s.sendto(os.urandom(64), ("127.0.0.1", state.controllers[0].port))
    # The controller still answers a parameter read right after the garbage ...
    assert link.controllers[0].params.get("WDG_TIMEOUT_MS").value == 200
    # ... and did not move.
    after = fresh_cable_state(link, 0, time.monotonic())
    for a, b in zip(before.length, after.length):
        assert abs(a - b) < 0.0005


def test_silent_host_makes_the_controller_hold_then_disarm(armed_prototype):
    state, link = armed_prototype
    start = fresh_cable_state(link, 0, time.monotonic())
    target = [start.length[0] - 0.010, start.length[1] + 0.005, start.length[2] + 0.005]
    # Stream setpoints toward the target for a while, then go silent mid-motion.
    t_end = time.monotonic() + 1.0
    while time.monotonic() < t_end:
        link.send_setpoint(0, controller_now_us(link, 0.1), target)
        time.sleep(0.02)
    silent_at = time.monotonic()
    wait_for(lambda: link.fault_flags(link.controllers[0]) & protocol.TDCR_FAULT_WATCHDOG_EXPIRED,
             5.0, "WATCHDOG_EXPIRED")
    wait_state(link, "DISARMED", timeout=5.0)
    # 200 ms timeout + 500 ms hold, in controller time, i.e. TIME_SCALE times faster here.
    assert time.monotonic() - silent_at < 2.0
    # Disarmed means outputs off: the cables stay where they are.
    held = fresh_cable_state(link, 0, time.monotonic())
    assert all(p == 0 for p in held.pwm)
    time.sleep(0.5)
    later = fresh_cable_state(link, 0, time.monotonic())
    for a, b in zip(held.length, later.length):
        assert abs(a - b) < 0.0002
