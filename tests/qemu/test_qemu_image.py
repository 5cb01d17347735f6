"""The STM32F4 firmware image in QEMU (netduinoplus2) driven by the unchanged host tool over its USART.

The image is the stm32f4 port built for the emulator (env `qemu`): the same drivers as the
Nucleo release image, with the sim port's actuator model inside it because QEMU has no encoder
timers, parameter pages in reset-surviving RAM because QEMU's flash is read-only, and a SysTick
stand-in for the IWDG, which QEMU does not emulate (docs/hardware.md).
"""

from __future__ import annotations

import json
import re
import time

from tdcr import protocol, provision
from tdcr.cli import main
from tdcr.provision import provision_board
from tdcr.kinematics import Arc
from tdcr.link import RobotLink
from tdcr.motion import KinematicModel
from tdcr.robot import load_robot

TEST_HANG_MAGIC = 4711  # firmware/core/dispatch.c: the test commands' safety argument


def tdcr(qemu, capsys, command: str, *argv) -> tuple[int, str, str]:
    """Run `tdcr COMMAND --connect <the board> ARGV...` in-process; COMMAND may be "param get"."""
    code = main([*command.split(), "--connect", qemu.connection, *argv])
    out = capsys.readouterr()
    return code, out.out, out.err


def wait_for(predicate, timeout: float, what: str):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError(f"timed out after {timeout:g} s waiting for {what}")


def status_of(link: RobotLink):
    controller = link.controllers[0]
    return wait_for(lambda: link.telemetry.statuses.get(controller.component_id), 5.0, "controller status")


def provision_as_segment_0(qemu) -> None:
    robot = load_robot("prototype")
    # What `tdcr flash --segment 0` does once the image is on the board: identity and geometry
    # set, read back and saved, then a reboot (MAV_CMD 246) so the controller index takes effect.
    report = provision_board(qemu.connection, robot, robot.controller_of(0), timeout=10.0, allow_reboot=True)
    assert report.saved and "CTRL_INDEX" in report.reboot_needed


def test_scan_and_parameters_of_a_fresh_board(qemu, capsys):
    code, out, _ = tdcr(qemu, capsys, "scan", "--timeout", "5")
    assert "qemu-f405" in out and "unassigned" in out, out
    assert "1 controller(s) on 1 connection(s)" in out

    code, out, err = tdcr(qemu, capsys, "param get", "ACT_COUNT", "LOOP_RATE_HZ", "LOOP_OVR_US")
    assert code == 0, err
    values = dict(line.split() for line in out.strip().splitlines())
    assert values == {"ACT_COUNT": "3", "LOOP_RATE_HZ": "1000", "LOOP_OVR_US": "250000"}

    code, out, err = tdcr(qemu, capsys, "param list")
    assert code == 0, err
    listed = {line.split()[0] for line in out.strip().splitlines()}
    wanted = set(provision.controller_parameters(load_robot("prototype"), 0))
    assert wanted <= listed, f"missing: {wanted - listed}"


def test_clock_runs_at_wall_time_and_never_steps_back(qemu):
    provision_as_segment_0(qemu)  # a fresh board is refused by the link until it has an identity
    with RobotLink.connect([qemu.connection], timeout=5.0) as link:
        first = status_of(link)
        t0 = time.monotonic()
        samples = [first.time_usec]
        while time.monotonic() - t0 < 3.0:
            time.sleep(0.25)
            samples.append(link.telemetry.statuses[link.controllers[0].component_id].time_usec)
        elapsed_host = time.monotonic() - t0
    assert all(b >= a for a, b in zip(samples, samples[1:])), samples
    elapsed_board = (samples[-1] - samples[0]) / 1e6
    assert abs(elapsed_board - elapsed_host) < 1.5, (elapsed_board, elapsed_host)  # 1 Hz status


def test_provision_reboot_home_arm_and_move(qemu_any_link, capsys):
    qemu = qemu_any_link
    provision_as_segment_0(qemu)
    with RobotLink.connect([qemu.connection], timeout=5.0) as link:
        controller = link.controllers[0]
        assert controller.index == 0 and controller.segments[0].segment == 0
        # The reboot was a software reset; the saved parameters survived it.
        assert status_of(link).reset_cause == protocol.TDCR_RESET_CAUSE_SOFTWARE

    code, out, err = tdcr(qemu, capsys, "home", "--method", "end-stop", "--timeout", "10")
    assert code == 0, err + out
    code, out, err = tdcr(qemu, capsys, "status", "--json")
    assert code == 0, err
    before = json.loads(out)["controllers"][0]
    assert before["faults"] == [], before
    lengths_before = before["segments"]["0"]["length"]

    model = KinematicModel(load_robot("prototype"))
    target = model.tip_from_cables(model.cables_from_arcs([Arc(0.22, 2.0, 0.5)]))
    # 20 setpoints a second, not the default 50: QEMU hands the guest's USART one byte per
    # emulator event-loop turn, 2-7 kB/s on a quiet host and less under load, and 50 Hz with the
    # TIMESYNC traffic is about 2.8 kB/s: a host hiccup left a backlog that never drained and the
    # board's setpoint watchdog disarmed it (docs/hardware.md, "QEMU's serial throughput").
    code, out, err = tdcr(qemu, capsys, "move", "--robot", "prototype", "--arm", "--rate", "20",
                          "--position", ",".join(f"{v:.6f}" for v in target))
    assert code == 0, err + out
    error_mm = float(re.search(r"([0-9.]+) mm from the target", out).group(1))
    assert error_mm < 1.0, out

    code, out, err = tdcr(qemu, capsys, "status", "--json")
    after = json.loads(out)["controllers"][0]
    lengths_after = after["segments"]["0"]["length"]
    assert after["faults"] == [], after
    moved_mm = max(abs(a - b) for a, b in zip(lengths_after, lengths_before)) * 1000
    assert moved_mm > 5.0, (lengths_before, lengths_after)

    # Since the reboot: homing, a move, telemetry, parameter traffic and a flash save (below).
    # The deepest the stack went must leave a quarter of the 4 KiB reservation unused.
    code, out, err = tdcr(qemu, capsys, "param save", "--no-backup")
    assert code == 0, err
    used, size = qemu.stack_use()
    print(f"stack: {used} of {size} B used at the deepest")
    assert used <= 0.75 * size, f"stack used {used} of {size} B"


def test_hung_loop_is_reset_by_the_watchdog_stand_in(qemu):
    provision_as_segment_0(qemu)  # a fresh board is refused by the link until it has an identity
    with RobotLink.connect([qemu.connection], timeout=5.0) as link:
        controller = link.controllers[0]
        # Provisioning rebooted it by command: a software reset, not yet the watchdog's.
        assert status_of(link).reset_cause == protocol.TDCR_RESET_CAUSE_SOFTWARE
        booted_at = link.telemetry.statuses[controller.component_id].time_usec
        controller.commands.send(protocol.MAV_CMD_TDCR_TEST_HANG, [TEST_HANG_MAGIC])
        hung_at = time.monotonic()

        def rebooted():
            status = link.telemetry.statuses.get(controller.component_id)
            return status if status.reset_cause == protocol.TDCR_RESET_CAUSE_HW_WATCHDOG else None

        status = wait_for(rebooted, 5.0, "a watchdog reset after the hang")
        assert time.monotonic() - hung_at < 3.0
        assert status.time_usec < booted_at + 1_000_000 * (time.monotonic() - hung_at)  # clock restarted
        assert status.fault_flags & protocol.TDCR_FAULT_HW_WATCHDOG_RESET


def test_a_stack_overflow_hits_the_guard_cuts_the_outputs_and_resets_with_its_cause(qemu, capsys):
    # The test-only command recurses until the stack reaches its 512-byte MPU guard, while the
    # controller is ARMED and holding (outputs driven). The fault handler cuts the outputs and
    # resets; the next boot reports the cause and how many outputs it found driven and cut.
    provision_as_segment_0(qemu)
    code, out, err = tdcr(qemu, capsys, "home", "--method", "end-stop", "--timeout", "10")
    assert code == 0, err + out
    with RobotLink.connect([qemu.connection], timeout=5.0) as link:
        controller = link.controllers[0]
        link.arm()
        # Driven: streaming a target 5 mm shorter for the first cable, so the PID drives it.
        segment = controller.segments[0].segment
        state = wait_for(lambda: link.telemetry.newest_cable_states().get(segment), 5.0, "cable state")
        target = [state.length[0] - 0.005, state.length[1], state.length[2]]
        deadline = time.monotonic() + 5.0
        driven = None
        while driven is None and time.monotonic() < deadline:
            link.send_setpoint(segment, controller.clock.map.to_controller_us(time.monotonic() + 0.1), target)
            time.sleep(0.05)
            c = link.telemetry.newest_cable_states().get(segment)
            driven = c if c is not None and any(p != 0 for p in c.pwm) else None
        assert driven is not None, "no output was driven"
        assert driven.state == protocol.TDCR_CONTROLLER_STATE_ARMED
        faulted_at = time.monotonic()
        controller.commands.send(protocol.MAV_CMD_TDCR_TEST_STACK_OVERFLOW, [TEST_HANG_MAGIC])

        def rebooted():
            status = link.telemetry.statuses.get(controller.component_id)
            return status if status is not None and status.reset_cause == protocol.TDCR_RESET_CAUSE_FAULT else None

        status = wait_for(rebooted, 5.0, "a reset by the fault after the overflow")
        assert time.monotonic() - faulted_at < 3.0
        notice = wait_for(lambda: [e for e in link.telemetry.messages_since(faulted_at)
                                   if "reset by a CPU fault" in e.text], 5.0, "the fault's report")[0]
        cut, left = map(int, re.search(r"(\d+) driven outputs cut, (\d+) left", notice.text).groups())
        assert cut >= 1 and left == 0, notice.text
        after = wait_for(lambda: (c := link.telemetry.newest_cable_states().get(segment))
                         and c.received > faulted_at + 0.2 and c, 5.0, "cable state after the reset")
        assert all(p == 0 for p in after.pwm) and after.state != protocol.TDCR_CONTROLLER_STATE_ARMED
        assert not status.fault_flags & protocol.TDCR_FAULT_HW_WATCHDOG_RESET


def test_can_link_that_cannot_start_falls_back_to_the_serial_port(qemu):
    # LINK_PORT 1 asks for the host link on CAN. QEMU stubs the bxCAN, so it never leaves
    # initialization: the board must say so and stay reachable on its USART, not go silent.
    provision_as_segment_0(qemu)
    with RobotLink.connect([qemu.connection], timeout=5.0) as link:
        controller = link.controllers[0]
        controller.params.set("LINK_PORT", 1)
        controller.params.save()
        rebooted_at = time.monotonic()
        controller.commands.send(protocol.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, [1])

        def fallback_warning():
            return [e for e in link.telemetry.messages_since(rebooted_at) if "CAN did not start" in e.text]

        warning = wait_for(fallback_warning, 10.0, "the CAN fallback warning after the reboot")[0]
        assert warning.text == "LINK_PORT 1: CAN did not start, link on serial", warning.text
        # Still answering on serial, still asking for CAN at the next boot, and not faulted.
        assert controller.params.get("LINK_PORT").value == 1
        at_warning = link.telemetry.statuses.get(controller.component_id)
        status = wait_for(lambda: link.telemetry.statuses.get(controller.component_id) is not at_warning
                          and link.telemetry.statuses[controller.component_id], 5.0,
                          "a status sent after the reboot (the warning comes first)")
        assert status.reset_cause == protocol.TDCR_RESET_CAUSE_SOFTWARE
        assert status.fault_flags & ~protocol.TDCR_FAULT_NOT_HOMED == 0, status.fault_flags
