"""Firmware safety on the real sim firmware, judged on the sim plant's true positions (its plant log),
not on what the firmware reports: a wrong encoder direction while moving and while homing, arming
refused outside the limits or on invalid parameters, two `tdcr move` at once, loss counters."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

from tdcr import protocol, sim
from tdcr import robot as robot_description
from tdcr.errors import CommandError, ParamError
from tdcr.kinematics import Arc
from tdcr.motion import KinematicModel

from helpers import STATE, connect, wait_for, wait_state

TDCR = [sys.executable, "-m", "tdcr"]
CABLE_STATE_100_HZ = [protocol.MAVLINK_MSG_ID_TDCR_CABLE_STATE, 10000]
MOTION_MM = 0.05  # one encoder count: the plant has moved
COAST_US = 300_000  # outputs off, the motor still runs down (the sim's 50 ms lag): then it is still
# The bounds (Done when): the fault within 0.3 s of motion, at most 2 mm past the command.
FAULT_WITHIN_S = 0.3
PAST_COMMAND_MM = 2.0


def tdcr(*args: str, timeout: float = 120.0) -> subprocess.CompletedProcess:
    return subprocess.run([*TDCR, *args], capture_output=True, text=True, timeout=timeout,
                          env=dict(os.environ))


def bent_target() -> str:
    """A reachable tip of the prototype (1 segment, 2 DOF): a 3 /m bend toward phi 0.5 rad."""
    model = KinematicModel(robot_description.load_robot("prototype"))
    tip = model.tip_from_cables(model.cables_from_arcs([Arc(0.22, 3.0, 0.5)]))
    return ",".join(f"{v:.6f}" for v in tip)


def newest_time_us(link) -> int:
    wait_for(lambda: 0 in link.telemetry.cable_states, 3.0, "cable state")
    return link.telemetry.cable_states[0].time_usec


class SetpointRecorder:
    """Commanded cable lengths (mm) of segment 0 on the controller's clock, from TDCR_CABLE_STATE at
    100 Hz: what the controller was told to do, to judge the plant's true travel against."""

    def __init__(self, link):
        self.samples: list[tuple[int, tuple[float, ...], int]] = []
        link.controllers[0].commands.send(511, CABLE_STATE_100_HZ)
        link.telemetry.subscribe(self._on)

    def _on(self, record) -> None:
        if getattr(record, "segment", None) == 0 and hasattr(record, "length_setpoint"):
            self.samples.append((record.time_usec, tuple(v * 1e3 for v in record.length_setpoint),
                                 record.fault_flags))

    def commanded_mm(self, channel: int, start_us: float, end_us: float) -> np.ndarray:
        return np.array([s[1][channel] for s in self.samples if start_us <= s[0] <= end_us])


def judge_runaway(log: sim.PlantLog, channel: int, start_us: float, home_cable_mm: float,
                  commanded_mm: np.ndarray) -> dict:
    """On the plant's truth from start_us: when the channel first moved, when every output was
    off for good, and how far its true cable went beyond the commanded range."""
    part = log.between(start_us)
    at_start = part.output_mm[0, channel]
    moved = np.abs(part.output_mm[:, channel] - at_start) > MOTION_MM
    assert moved.any(), "the plant never moved: nothing was tested"
    moving_us = part.time_us[moved.argmax()]
    stopped_us = part.last_driven_us()
    assert stopped_us is not None
    # Default mapping (cable_pull retract): cable = ACTn_HOME + (true position - position at home).
    true_cable = home_cable_mm + (part.output_mm[:, channel] - at_start)
    envelope = np.concatenate([commanded_mm, [home_cable_mm]])
    past = max(true_cable.max() - envelope.max(), envelope.min() - true_cable.min(), 0.0)
    return {"fault_after_motion_s": (stopped_us - moving_us) * 1e-6, "past_command_mm": past,
            "coast_mm": float(np.max(np.abs(log.between(stopped_us).output_mm[:, channel]
                                             - log.at(stopped_us)[channel]))),
            "moved_after_coast_mm": float(log.max_change(stopped_us + COAST_US)[channel]),
            "travel_mm": float(np.max(np.abs(true_cable - home_cable_mm)))}


def test_wrong_encoder_direction_faults_within_0_3_s_of_motion_and_stops_the_plant_near_the_command(start_sim):
    state = start_sim("prototype", fresh=True, assign=True, plant_log=True)
    controller = state.controllers[0]
    with connect(state) as link:
        params = link.controllers[0].params
        params.set("ACT2_ENC_REV", 1)   # wrong: the sim's encoder counts up as the actuator extends
        home_cable = params.get("ACT2_HOME").value
    assert tdcr("home", "--method", "current").returncode == 0
    with connect(state) as link:
        recorder = SetpointRecorder(link)
        start_us = newest_time_us(link)
        move = tdcr("move", "--position", bent_target(), "--arm")
        assert move.returncode != 0, move.stdout
        assert "ENCODER_DIRECTION" in move.stderr or "FOLLOWING_ERROR" in move.stderr, move.stderr
        wait_for(lambda: link.fault_flags(link.controllers[0]) & (protocol.TDCR_FAULT_ENCODER_DIRECTION
                                                                   | protocol.TDCR_FAULT_FOLLOWING_ERROR),
                 5.0, "the fault in telemetry")
        end_us = newest_time_us(link) + 2 * COAST_US
    log = sim.plant_log(controller, covering_us=end_us)
    stopped_us = log.last_driven_us(start_us)
    result = judge_runaway(log, 1, start_us, home_cable, recorder.commanded_mm(1, start_us, stopped_us))
    print(f"\nwrong ACT2_ENC_REV, tdcr move: {result}")
    assert result["fault_after_motion_s"] <= FAULT_WITHIN_S, result
    assert result["past_command_mm"] <= PAST_COMMAND_MM, result
    assert result["moved_after_coast_mm"] < 0.01, result
    # tdcr status names the fault with its remedy, and the loss counters.
    status = tdcr("status")
    assert status.returncode == 0, status.stderr
    assert "ACTn_ENC_REV" in status.stdout and "Remedy" in status.stdout, status.stdout
    assert "link losses" in status.stdout, status.stdout


def test_wrong_encoder_direction_faults_while_homing_and_the_plant_stops_within_2_mm(start_sim):
    state = start_sim("prototype", fresh=True, assign=True, plant_log=True)
    controller = state.controllers[0]
    with connect(state) as link:
        link.controllers[0].params.set("ACT1_ENC_REV", 1)
        start_us = newest_time_us(link)
    home = tdcr("home")   # end stops: each actuator driven toward its retracted stop
    assert home.returncode != 0, home.stdout
    assert "ENCODER_DIRECTION" in home.stderr, home.stderr
    with connect(state) as link:
        wait_state(link, "FAULT")
        end_us = newest_time_us(link) + 2 * COAST_US
    log = sim.plant_log(controller, covering_us=end_us)
    part = log.between(start_us)
    moved = np.abs(part.output_mm[:, 0] - part.output_mm[0, 0]) > MOTION_MM
    moving_us = part.time_us[moved.argmax()]
    stopped_us = part.last_driven_us()
    travel = float(np.max(np.abs(part.output_mm[:, 0] - part.output_mm[0, 0])))
    result = {"fault_after_motion_s": (stopped_us - moving_us) * 1e-6, "travel_mm": travel,
              "moved_after_coast_mm": float(log.max_change(stopped_us + COAST_US).max())}
    print(f"\nwrong ACT1_ENC_REV, tdcr home: {result}")
    assert moved.any() and result["fault_after_motion_s"] <= FAULT_WITHIN_S, result
    # The seek drives toward the stop, as commanded, and stops right after: far from any 2 mm.
    assert travel <= PAST_COMMAND_MM, result
    assert result["moved_after_coast_mm"] < 0.01, result


def test_arming_outside_the_soft_limits_is_refused_naming_actuator_position_and_limits(start_sim):
    state = start_sim("prototype", fresh=True, assign=True, plant_log=True)
    assert tdcr("home", "--method", "current").returncode == 0
    with connect(state) as link:
        params = link.controllers[0].params
        # The limits raised while disarmed (with the homes, so the set stays consistent): the
        # actuators, homed at 75 mm, are now below the lower limit.
        params.set("STROKE_MIN", 80.0)
        for n in (1, 2, 3):
            params.set(f"ACT{n}_HOME", params.get(f"ACT{n}_HOME").value + 25.0)
        start_us = newest_time_us(link)
    arm = tdcr("arm")
    assert arm.returncode != 0
    assert "ACT1 at 75.0 mm, limits 80.0..150.0" in arm.stderr and "home again" in arm.stderr, arm.stderr
    with connect(state) as link:
        with pytest.raises(CommandError, match="arm refused: ACT1"):   # a ground station's arm too
            link.arm()
        time.sleep(1.0)
        assert link.state(link.controllers[0]) == STATE["DISARMED"]
        end_us = newest_time_us(link)
    log = sim.plant_log(state.controllers[0], covering_us=end_us).between(start_us)
    assert not log.duty.any(), "an output was driven"
    assert log.max_change().max() == 0.0


def test_arming_and_homing_with_invalid_parameters_are_refused_naming_the_rule(start_sim):
    state = start_sim("prototype", fresh=True, assign=True, plant_log=True)
    assert tdcr("home", "--method", "current").returncode == 0
    # A cross-check the firmware refuses at once, saying which rule:
    refused = tdcr("param", "set", "STROKE_MIN", "200")
    assert refused.returncode != 0 and "needs STROKE_MIN < STROKE_MAX" in refused.stderr, refused.stderr
    with connect(state) as link:
        params = link.controllers[0].params
        with pytest.raises(ParamError):
            params.set("HOME_DUTY", 0.1)   # below STALL_DUTY: homing would never find its stop
        params.set("ACT2_HOME", 400.0)  # taken (robot files move offsets and homes together) ...
        start_us = newest_time_us(link)
        wait_for(lambda: link.fault_flags(link.controllers[0]) & protocol.TDCR_FAULT_CONFIG_INVALID,
                 3.0, "CONFIG_INVALID while the home is outside the stroke")
        for command in (link.arm, lambda: link.home(0)):   # ... but nothing drives on it
            with pytest.raises(CommandError, match="refused: needs ACT2_HOME inside the stroke"):
                command()
    move = tdcr("move", "--position", bent_target(), "--arm")
    assert move.returncode != 0 and "CONFIG_INVALID" in move.stderr, move.stderr
    with connect(state) as link:
        time.sleep(0.5)
        end_us = newest_time_us(link)
    log = sim.plant_log(state.controllers[0], covering_us=end_us).between(start_us)
    assert not log.duty.any(), "an output was driven"
    assert log.max_change().max() == 0.0


def test_two_moves_at_once_the_second_is_refused_naming_the_first_which_completes(start_sim):
    # Real time: the first move streams while a second tdcr starts up beside it (imports, IK)
    # on a loaded machine; at 4x a 125 ms stall of its streaming thread would already be late.
    state = start_sim("prototype", fresh=True, assign=True, plant_log=True, time_scale=1.0)
    assert tdcr("home", "--method", "current").returncode == 0
    target = bent_target()
    with connect(state) as link:
        controller = link.controllers[0]
        # Slow enough (about 10 s) that the second is surely refused mid-motion.
        first = subprocess.Popen([*TDCR, "move", "--position", target, "--arm", "--speed-scale", "0.4"],
                                 stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                 env=dict(os.environ))
        try:
            wait_for(lambda: link.state(controller) == STATE["ARMED"]
                     and link.telemetry.cable_states[0].setpoint_seq > 0, 30.0, "the first move to stream")
            wait_for(lambda: link.commander(controller), 5.0, "the commander in TDCR_CONTROLLER_STATUS")
            system, component = link.commander(controller)
            second = tdcr("move", "--position", "0.0,0.0,0.22", "--arm", timeout=60)
            first_done = first.poll() is not None
            out, err = first.communicate(timeout=120)
            assert not first_done, f"the first move ended before the second was refused: {err}; second: {second.stderr}"
        finally:
            if first.poll() is None:
                first.kill()
    assert second.returncode != 0
    assert "driven by another host" in second.stderr, second.stderr
    assert f"system {system} component {component}" in second.stderr, second.stderr
    assert "tdcr estop" in second.stderr, second.stderr
    assert first.returncode == 0, err
    assert "mm from the target" in out and "disarmed" in out, out


def test_loss_counters_reach_tdcr_status(start_sim):
    state = start_sim("prototype", fresh=True, assign=True)
    port = state.controllers[0].port
    frame = bytearray(protocol.encode(protocol.load_dialect().MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)))
    frame[-1] ^= 0xFF  # bad CRC
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        for _ in range(3):
            s.sendto(bytes(frame), ("127.0.0.1", port))
            s.sendto(b"\xfd\x09\x80" + bytes(20), ("127.0.0.1", port))  # an unknown incompat flag
    time.sleep(0.5)
    status = tdcr("status", "--json")
    assert status.returncode == 0, status.stderr
    losses = json.loads(status.stdout)["controllers"][0]["losses"]
    assert losses["rx_crc_errors"] >= 3 and losses["rx_parser_drops"] >= 3, losses
    text = tdcr("status").stdout
    assert "bad CRC" in text and "parser drops" in text, text
