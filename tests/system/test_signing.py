"""MAVLink 2 signing on the sim, judged on the plant's true positions: once `tdcr key install` has
keyed the controller, unsigned and replayed frames from a plain pymavlink client change nothing,
`tdcr` with the key moves the robot, the key survives a power cycle, and an unsigned e-stop still
stops a motion."""

from __future__ import annotations

import os
import subprocess
import sys
import time

import numpy as np
import pytest
from pymavlink import mavutil

from tdcr import protocol, sim
from tdcr.link import RobotLink, signing, state_name

from helpers import wait_for

TDCR = [sys.executable, "-m", "tdcr"]
UNCHANGED_MM = 0.1
STRANGER = 240  # a component id no tdcr process uses (tdcr.link.host_identity's pool is below)
MAV_CMD_COMPONENT_ARM_DISARM = 400
MAV_CMD_REQUEST_MESSAGE = 512


def tdcr(*args: str, timeout: float = 60.0) -> subprocess.CompletedProcess:
    return subprocess.run([*TDCR, *args], capture_output=True, text=True, timeout=timeout, env=dict(os.environ))


def _key() -> bytes:
    from tdcr import robot as robot_description
    key = signing.key_for(robot_description.load_robot("prototype"))
    assert key is not None
    return key


def _signed_link(state) -> RobotLink:
    return RobotLink.connect(state.connections, timeout=5.0, signing_key=_key())


class Plain:
    """A standard MAVLink client (pymavlink's mavutil, none of tdcr's link code), unsigned unless
    given a key; raw() sends bytes as they are (a recorded frame)."""

    def __init__(self, connection: str, key: bytes | None = None):
        protocol.use_with_mavutil()
        self.link = mavutil.mavlink_connection(connection, source_system=255, source_component=STRANGER,
                                               dialect="tdcr")
        if key is not None:
            self.link.setup_signing(key, sign_outgoing=True)
        self.link.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        hb = self.link.recv_match(type="HEARTBEAT", blocking=True, timeout=5)
        assert hb is not None, "no HEARTBEAT from the sim controller"
        self.system, self.component = hb.get_srcSystem(), hb.get_srcComponent()

    def encode(self, name: str, *args) -> bytes:
        """A frame as this client would send it (signed when it has a key), not sent."""
        return getattr(self.link.mav, f"{name}_encode")(*args).pack(self.link.mav)

    def drain(self) -> None:
        """Forget what arrived so far (the sim sends everything to every client: an answer read
        later must be to the request sent now, not a stale one from the socket's buffer)."""
        while self.link.recv_match(blocking=False) is not None:
            pass

    def raw(self, frame: bytes) -> None:
        self.drain()
        self.link.write(frame)

    def param_set(self, name: str, value: float) -> float | None:
        self.drain()
        self.link.mav.param_set_send(self.system, self.component, name.encode(), value,
                                     mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
        return self._param_value(name)

    def param_get(self, name: str) -> float | None:
        self.drain()
        self.link.mav.param_request_read_send(self.system, self.component, name.encode(), -1)
        return self._param_value(name)

    def _param_value(self, name: str) -> float | None:
        deadline = time.monotonic() + 3
        while time.monotonic() < deadline:
            msg = self.link.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.5)
            if msg is not None and msg.param_id == name:
                return msg.param_value
        return None

    def command(self, command: int, *params: float) -> int | None:
        p = list(params) + [0.0] * (7 - len(params))
        self.drain()
        self.link.mav.command_long_send(self.system, self.component, command, 0, *p)
        return self.ack(command)

    def ack(self, command: int) -> int | None:
        deadline = time.monotonic() + 3
        while time.monotonic() < deadline:
            msg = self.link.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.5)
            if msg is not None and msg.command == command and msg.target_component == STRANGER:
                return msg.result
        return None

    def status(self):
        self.drain()
        self.link.mav.command_long_send(self.system, self.component, MAV_CMD_REQUEST_MESSAGE, 0,
                                        protocol.MAVLINK_MSG_ID_TDCR_CONTROLLER_STATUS, 0, 0, 0, 0, 0, 0)
        return self.link.recv_match(type="TDCR_CONTROLLER_STATUS", blocking=True, timeout=3)

    def close(self) -> None:
        self.link.close()


@pytest.fixture
def keyed(start_sim):
    """The prototype on the sim (plant log on), then keyed the way a user does it."""
    state = start_sim("prototype", fresh=True, assign=True, plant_log=True)
    made = tdcr("key", "new")
    assert made.returncode == 0, made.stderr
    installed = tdcr("key", "install")
    assert installed.returncode == 0, installed.stderr
    assert "installed, unsigned commands refused" in installed.stdout
    return state


def _newest_us(link) -> int:
    return max(s.time_usec for s in link.telemetry.newest_cable_states().values())


def _plant_travel_mm(state, link, run, settle_us: int = 300_000):
    """Run `run`; the largest true actuator travel from before it to settle_us (robot) after."""
    wait_for(lambda: link.telemetry.newest_cable_states(), 2.0, "telemetry")
    start_us = _newest_us(link)
    result = run()
    end_us = _newest_us(link) + settle_us
    wait_for(lambda: _newest_us(link) >= end_us, 10.0, "telemetry later on")
    log = sim.plant_log(state.controllers[0], covering_us=end_us).between(start_us)
    return result, float(np.abs(log.output_mm - log.output_mm[0]).max())


def _state(link) -> str:
    return state_name(link.state(link.controllers[0]))


def test_key_show_names_the_file_and_refuses_a_key_others_can_read(keyed, own_config):
    shown = tdcr("key", "show")
    assert shown.returncode == 0 and "mode 0600" in shown.stdout and signing.key_id(_key()) in shown.stdout
    path = own_config / "tdcr" / "keys" / "prototype.key"
    path.rename(path.with_suffix(".away"))
    try:
        keyless = tdcr("status")  # unsigned: the controller refuses even to describe itself
        assert keyless.returncode == 3
        assert "has a signing key and refuses unsigned commands" in keyless.stderr, keyless.stderr
    finally:
        path.with_suffix(".away").rename(path)
    os.chmod(path, 0o644)
    try:
        refused = tdcr("status")
        assert refused.returncode == 2
        assert "readable by others (mode 0644)" in refused.stderr and "chmod 600" in refused.stderr
    finally:
        os.chmod(path, 0o600)


def test_unsigned_param_set_and_arm_change_nothing(keyed):
    assert tdcr("home", "--method", "current").returncode == 0
    plain = Plain(keyed.connections[0])
    try:
        with _signed_link(keyed) as link:
            before = plain.param_get("PID_KP")  # reads need no signature
            assert before is not None
            assert plain.param_set("PID_KP", before + 0.25) == pytest.approx(before)  # the kept value
            assert plain.param_get("PID_KP") == pytest.approx(before)
            result, travel = _plant_travel_mm(keyed, link, lambda: plain.command(MAV_CMD_COMPONENT_ARM_DISARM, 1))
            assert result == mavutil.mavlink.MAV_RESULT_DENIED
            assert _state(link) == "DISARMED" and travel < UNCHANGED_MM
            # An unsigned request is a command too: refused (the status others asked for still
            # reaches every client of the sim).
            assert plain.command(MAV_CMD_REQUEST_MESSAGE, protocol.MAVLINK_MSG_ID_TDCR_CONTROLLER_STATUS) \
                == mavutil.mavlink.MAV_RESULT_DENIED
        shown = tdcr("status")
        assert shown.returncode == 0
        assert "signing: key installed, unsigned commands refused; refused since boot: " in shown.stdout
        refused = int(shown.stdout.split("refused since boot: ")[1].split(" unsigned")[0])
        assert refused >= 3  # the PARAM_SET, the arm, the status request
    finally:
        plain.close()


def test_a_replayed_signed_frame_is_refused(keyed):
    assert tdcr("home", "--method", "current").returncode == 0
    signed = Plain(keyed.connections[0], key=_key())  # a host with the key, recorded by an eavesdropper
    try:
        with _signed_link(keyed) as link:
            first = signed.encode("param_set", signed.system, signed.component, b"PID_KP", 0.8,
                                  mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
            signed.raw(first)
            assert signed._param_value("PID_KP") == pytest.approx(0.8)
            assert signed.param_set("PID_KP", 0.6) == pytest.approx(0.6)
            signed.raw(first)  # replayed: answered with the value kept
            assert signed._param_value("PID_KP") == pytest.approx(0.6)

            arm = signed.encode("command_long", signed.system, signed.component, MAV_CMD_COMPONENT_ARM_DISARM,
                                0, 1, 0, 0, 0, 0, 0, 0)
            signed.raw(arm)
            assert signed.ack(MAV_CMD_COMPONENT_ARM_DISARM) == mavutil.mavlink.MAV_RESULT_ACCEPTED
            assert signed.command(MAV_CMD_COMPONENT_ARM_DISARM, 0) == mavutil.mavlink.MAV_RESULT_ACCEPTED
            wait_for(lambda: _state(link) == "DISARMED", 5.0, "disarmed")
            result, travel = _plant_travel_mm(keyed, link, lambda: (signed.raw(arm),
                                                                    signed.ack(MAV_CMD_COMPONENT_ARM_DISARM))[1])
            assert result == mavutil.mavlink.MAV_RESULT_DENIED
            assert _state(link) == "DISARMED" and travel < UNCHANGED_MM
            status = signed.status()
            assert status is not None and status.signing == 1 and status.rx_signature_refused >= 2
    finally:
        signed.close()


def test_tdcr_with_the_key_moves_the_robot_and_the_python_api_works(keyed):
    assert tdcr("home", "--method", "current").returncode == 0
    with _signed_link(keyed) as link:
        result, travel = _plant_travel_mm(keyed, link, lambda: tdcr(
            "move", "--position", "0.0334,0,0.2166", "--tolerance", "2", "--arm", timeout=120))
        assert result.returncode == 0, result.stderr
        assert travel > 5.0  # the plant really moved (mm of actuator travel)
    import tdcr as api
    with api.connect("prototype") as robot:
        tip = robot.tip()
        assert tip[0] == pytest.approx(0.0334, abs=0.003)


def test_after_a_power_cycle_the_key_is_still_required(keyed, start_sim):
    sim.stop()
    state = start_sim("prototype", assign=False, plant_log=True)  # same flash files: a power cycle
    plain = Plain(state.connections[0])
    try:
        before = plain.param_get("PID_KP")
        assert plain.param_set("PID_KP", before + 0.25) == pytest.approx(before)
        with _signed_link(state) as link:
            assert _state(link) == "DISARMED"
        got = tdcr("param", "set", "PID_KP", str(before + 0.125))
        assert got.returncode == 0, got.stderr
        assert plain.param_get("PID_KP") == pytest.approx(before + 0.125)
    finally:
        plain.close()


def test_an_unsigned_estop_still_stops_a_signed_motion(keyed):
    assert tdcr("home", "--method", "current").returncode == 0
    plain = Plain(keyed.connections[0])
    with _signed_link(keyed) as link:
        wait_for(lambda: link.telemetry.newest_cable_states(), 2.0, "telemetry")
        start_us = _newest_us(link)
        # Slow (a tenth of rated speed, ~30 s on the robot's clock): still under way when stopped.
        move = subprocess.Popen([*TDCR, "move", "--position", "0.0334,0,0.2166", "--tolerance", "2", "--arm",
                                 "--speed-scale", "0.1"],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=dict(os.environ))
        try:
            def moving():
                log = sim.plant_log(keyed.controllers[0]).between(start_us)
                return len(log.output_mm) and np.abs(log.output_mm - log.output_mm[0]).max() > 0.5
            wait_for(moving, 60.0, "the motion to be under way", poll=0.1)
            assert plain.command(protocol.MAV_CMD_TDCR_ESTOP) == mavutil.mavlink.MAV_RESULT_ACCEPTED
            stop_us = _newest_us(link)
            out, err = move.communicate(timeout=60)
        finally:
            if move.poll() is None:
                move.kill()
            plain.close()
        assert move.returncode != 0, out + err
        assert "ESTOP" in err or "e-stop" in err.lower(), err
        wait_for(lambda: _state(link) == "ESTOP", 5.0, "ESTOP")
        end_us = _newest_us(link) + 500_000
        wait_for(lambda: _newest_us(link) >= end_us, 10.0, "telemetry 0.5 s on")
        # 0.1 s for the last setpoint's momentum (the plant's 0.05 s time constant), then still.
        after = sim.plant_log(keyed.controllers[0], covering_us=end_us).between(stop_us + 100_000)
        assert float(np.abs(after.output_mm - after.output_mm[0]).max()) < UNCHANGED_MM


def test_signing_over_the_can_bus(start_sim):
    """The same key over the simulated CAN bus: `tdcr sim start` keys the boards, `tdcr` moves the
    robot signed, an unsigned PARAM_SET sent through tdcr's own CAN link changes nothing."""
    from tdcr.link import Channel

    assert tdcr("key", "new").returncode == 0
    state = start_sim("prototype", bus="can", assign=True, plant_log=True, time_scale=1.0)
    shown = tdcr("status")
    assert shown.returncode == 0, shown.stderr
    assert "signing: key installed, unsigned commands refused" in shown.stdout
    assert tdcr("home", "--method", "current", timeout=120).returncode == 0
    with _signed_link(state) as link:
        result, travel = _plant_travel_mm(state, link, lambda: tdcr(
            "move", "--position", "0.0334,0,0.2166", "--tolerance", "2", "--arm", timeout=120))
        assert result.returncode == 0, result.stderr
        assert travel > 5.0
    plain = Channel(state.connections[0], source_component=STRANGER)
    try:
        with plain.waiter(lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == "PID_KP") as values:
            plain.send("param_request_read", 1, 25, b"PID_KP", -1)
            before = values.get(5.0)
            assert before is not None
            plain.send("param_set", 1, 25, b"PID_KP", before.param_value + 0.25, 9)
            after = values.get(5.0)
            assert after is not None and after.param_value == pytest.approx(before.param_value)
    finally:
        plain.close()
