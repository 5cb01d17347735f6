"""Shared steps of the system tests: connect to the sim, bring it to a known state, watch it."""

from __future__ import annotations

import time

from tdcr import protocol
from tdcr.link import RobotLink

STATE = {name: getattr(protocol, f"TDCR_CONTROLLER_STATE_{name}")
         for name in ("BOOT", "DISARMED", "HOMING", "ARMED", "FAULT", "ESTOP")}
HOME_METHOD_CURRENT = 1


def connect(state) -> RobotLink:
    return RobotLink.connect(state.connections, timeout=5.0)


def wait_for(predicate, timeout: float, what: str, poll: float = 0.02):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(poll)
    raise AssertionError(f"timed out after {timeout:g} s waiting for {what}")


def wait_state(link: RobotLink, name: str, timeout: float = 10.0) -> None:
    for controller in link.controllers:
        wait_for(lambda c=controller: link.state(c) == STATE[name], timeout,
                 f"{controller.name} to be {name} (is {link.state(controller)})")


def home_and_arm(link: RobotLink) -> None:
    link.home(HOME_METHOD_CURRENT)
    for controller in link.controllers:
        wait_for(lambda c=controller: link.state(c) == STATE["DISARMED"]
                 and not link.fault_flags(c) & protocol.TDCR_FAULT_NOT_HOMED,
                 10.0, f"{controller.name} to finish homing")
    link.arm()
    wait_state(link, "ARMED")


def cable_lengths(link: RobotLink, segment: int) -> tuple[float, ...]:
    return link.telemetry.cable_states[segment].length


def fresh_cable_state(link: RobotLink, segment: int, after: float):
    """The first TDCR_CABLE_STATE of a segment received after host time `after`."""
    return wait_for(lambda: (s := link.telemetry.cable_states.get(segment)) is not None
                    and s.received > after and s, 5.0, f"cable state of segment {segment}")
