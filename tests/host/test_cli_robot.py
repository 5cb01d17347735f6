"""The robot commands end to end against fake controllers: refusals with remedies, move, play, record,
jog driven through a pipe, and validate on recordings and Tracker exports."""

import json
import os
import re
import threading
import time

import numpy as np
import pytest

from fake_controller import ARMED, DISARMED, ESTOP, FakeController
from tdcr.cli import main
from tdcr.kinematics import Arc
from tdcr.motion import KinematicModel
from tdcr.robot import load_robot

# Fake clocks 3x real time. Faster would shrink the 0.7 s watchdog below what a loaded 2-core CI
# machine can promise between two setpoints (at 10x it was 70 ms, and a move once timed out).
SCALE = 3.0


@pytest.fixture
def fake():
    controller = FakeController(time_scale=SCALE).start()
    yield controller
    controller.stop()


def tdcr(fake, *argv):
    return main([argv[0], "--connect", fake.connection, "--timeout", "2", *argv[1:]])


def bent_tip(kappa=2.0, phi=0.0):
    model = KinematicModel(load_robot("prototype"))
    return model.tip_from_cables(model.cables_from_arcs([Arc(0.22, kappa, phi)]))


def test_move_refuses_until_homed_and_armed_and_never_arms_itself(fake, capsys):
    target = ",".join(f"{v:.5f}" for v in bent_tip())
    assert tdcr(fake, "move", "--robot", "prototype", "--position", target) == 4
    assert "not homed: run `tdcr home`" in capsys.readouterr().err
    assert tdcr(fake, "home") == 0
    assert "homed" in capsys.readouterr().out
    assert tdcr(fake, "move", "--robot", "prototype", "--position", target) == 4
    assert "run `tdcr arm` right before, or pass --arm" in capsys.readouterr().err
    assert fake.state == DISARMED and not fake.setpoints


def test_home_waits_for_a_report_from_after_its_command(capsys):
    # Nothing arrives for 1.5 s after the ack (a stalled link, a busy host): the newest report is
    # then one from before homing began, DISARMED and not homed. `tdcr home` must wait for one
    # sent after its command, not take that one for the end of homing.
    fake = FakeController(home_time=2.0).start()
    fake.telemetry_pause_after_home = 1.5
    try:
        code = tdcr(fake, "home")
        out = capsys.readouterr()
        assert code == 0, out.err
        assert "homed: every controller DISARMED without faults" in out.out
        assert fake.state == DISARMED and not fake.faults & 256
    finally:
        fake.stop()


def test_home_that_fails_names_the_state_and_the_fault(fake, capsys):
    fake.homing_fails = True
    assert tdcr(fake, "home") == 4
    err = capsys.readouterr().err
    assert "homing failed: controller 0 (segment 0) is FAULT (NOT_HOMED, HOMING_FAILED)" in err, err


def test_move_reaches_a_reachable_target_and_reports_the_tip_error(fake, capsys):
    assert tdcr(fake, "home") == 0
    target = bent_tip(2.0, 0.5)
    code = tdcr(fake, "move", "--robot", "prototype", "--position", ",".join(f"{v:.6f}" for v in target),
                "--arm", "--speed-scale", "0.9")
    out = capsys.readouterr()
    assert code == 0, out.err
    assert "mm from the target" in out.out and "disarmed" in out.out
    error_mm = float(out.out.split(" mm from the target")[0].split(", ")[-1])
    assert error_mm < 1.0
    assert fake.state == DISARMED  # left safe, no watchdog fault
    assert not fake.faults


def test_unreachable_target_is_refused_with_the_nearest_reachable_tip(fake, capsys):
    fake.faults = 0
    assert tdcr(fake, "move", "--robot", "prototype", "--position", "0,0,0.3", "--arm") == 4
    err = capsys.readouterr().err
    assert "outside the reachable workspace" in err and "nearest reachable tip" in err
    assert not fake.setpoints


def _final_cables(fake):
    return np.array(fake.setpoints[-1][2])


# A move ends once the measured cables are within the streamer's settle tolerance (0.1 mm) of the
# end; when the host runs late, the last setpoint sent can still be short of it by as much.
SETTLED = 2e-4


def test_move_by_direction_arc_cables_and_one_actuator(fake, capsys):
    assert tdcr(fake, "home") == 0
    model = KinematicModel(load_robot("prototype"))
    # A direction alone: one segment's direction fixes its bend.
    bent = model.cables_from_arcs([Arc(0.22, 3.0, 0.8)])
    direction = model.tip_frame_from_cables(bent)[:3, 2]
    code = tdcr(fake, "move", "--robot", "prototype", "--direction", ",".join(f"{v:.9f}" for v in direction), "--arm")
    out = capsys.readouterr()
    assert code == 0, out.err
    np.testing.assert_allclose(_final_cables(fake), bent, atol=SETTLED)
    # The end says where the tip points and how far that is from the direction asked.
    assert float(out.out.split(" deg from the target direction")[0].split(", ")[-1]) < 0.1, out.out
    # --arc: the shape itself.
    shape = model.cables_from_arcs([Arc(0.22, 2.0, -1.0)])
    assert tdcr(fake, "move", "--robot", "prototype", "--arc", "0.22,2,-1", "--arm") == 0, capsys.readouterr().err
    np.testing.assert_allclose(_final_cables(fake), shape, atol=SETTLED)
    # --cables: lengths given.
    lengths = model.cables_from_arcs([Arc(0.22, 1.0, 2.0)])
    assert tdcr(fake, "move", "--robot", "prototype", "--cables", ",".join(f"{v:.9f}" for v in lengths),
                "--arm") == 0, capsys.readouterr().err
    np.testing.assert_allclose(_final_cables(fake), lengths, atol=SETTLED)
    # --actuator N --to MM: only that one moves, to that position along its stroke.
    assert tdcr(fake, "move", "--robot", "prototype", "--actuator", "2", "--to", "80", "--arm") == 0, \
        capsys.readouterr().err
    final = _final_cables(fake)
    # 80 mm from the retracted stop, 5 mm past home_position: with cable_pull "retract" the
    # cable is 5 mm longer than straight (docs/robot.md, "Actuator position").
    assert final[1] == pytest.approx(0.22 + (0.080 - 0.075), abs=SETTLED)
    np.testing.assert_allclose(final[[0, 2]], lengths[[0, 2]], atol=SETTLED)
    assert fake.state == DISARMED and not fake.faults


def test_move_direction_out_of_reach_is_refused_naming_the_nearest(fake, capsys):
    fake.faults = 0
    assert tdcr(fake, "move", "--robot", "prototype", "--direction", "0,0,-1", "--arm") == 4
    err = capsys.readouterr().err
    assert "deg from the nearest one the robot can point" in err and err.count("\n") == 1
    assert not fake.setpoints


@pytest.mark.parametrize("argv,fragment", [
    ([], "give a target"),
    (["--position", "0,0,0.2", "--arc", "0.22,1,0"], "one kind of target"),
    (["--actuator", "2"], "go together"),
    (["--actuator", "4", "--to", "10"], "actuators 1..3"),
    (["--actuator", "1", "--to", "151"], "within its stroke"),
    (["--direction", "0,0,0"], "must not be zero"),
    (["--arc", "0.22,9,0", "--arc", "0.22,1,0"], "one --arc"),
    (["--cables", "0.2,0.2"], "expected 3 values"),
    (["--direction", "0,0,1", "--angle-tolerance", "0"], "angle-tolerance"),
])
def test_move_target_usage_errors(fake, capsys, argv, fragment):
    assert tdcr(fake, "move", "--robot", "prototype", *argv) == 2
    err = capsys.readouterr().err
    assert fragment in err and err.count("\n") == 1


def _interrupt(*_args, **_kwargs):
    raise KeyboardInterrupt


@pytest.mark.parametrize("where", ["tdcr.motion.Streamer.check_ready",  # waiting to see ARMED
                                   "tdcr.motion.Streamer.__init__"])  # armed, before streaming
def test_ctrl_c_after_arming_but_before_streaming_disarms(fake, capsys, monkeypatch, where):
    # Armed controllers without setpoints hold for ARM_IDLE_MS (30 s): a Ctrl-C between the arm
    # and the first setpoint must disarm them like one during the motion does.
    assert tdcr(fake, "home") == 0
    monkeypatch.setattr(where, _interrupt)
    target = ",".join(f"{v:.6f}" for v in bent_tip(2.0, 0.5))
    code = tdcr(fake, "move", "--robot", "prototype", "--position", target, "--arm")
    assert code == 130
    assert "interrupted: every controller was disarmed" in capsys.readouterr().err
    assert fake.state == DISARMED and not fake.setpoints


def test_ctrl_c_in_a_command_that_never_armed_leaves_the_state_alone(fake, capsys, monkeypatch):
    # Another `tdcr` may be driving the robot: `tdcr status` interrupted must not disarm it.
    assert tdcr(fake, "home") == 0 and tdcr(fake, "arm") == 0
    monkeypatch.setattr("tdcr.session.Session._request_controller_status", _interrupt)
    assert tdcr(fake, "status") == 130
    assert "interrupted" in capsys.readouterr().err
    assert fake.state == ARMED


def test_fault_is_reported_with_clear_as_remedy(fake, capsys):
    fake.inject_fault(2)
    assert tdcr(fake, "move", "--robot", "prototype", "--position", "0,0,0.22", "--arm") == 4
    err = capsys.readouterr().err
    assert "ENCODER_STALL" in err and "then `tdcr clear` and `tdcr arm`" in err
    assert tdcr(fake, "clear") == 0
    assert fake.state == DISARMED
    assert tdcr(fake, "estop") == 0 and fake.state == ESTOP
    assert tdcr(fake, "arm") == 4
    assert "tdcr clear" in capsys.readouterr().err


def test_status_lists_state_faults_cables_and_tip(fake, capsys):
    assert tdcr(fake, "status", "--robot", "prototype") == 0
    out = capsys.readouterr().out
    assert "controller 0 (segment 0) on udpout:127.0.0.1" in out
    assert "DISARMED, faults: NOT_HOMED" in out and "220.00 220.00 220.00 mm" in out
    # Before homing the cable lengths mean nothing: no tip from them.
    assert "tip unknown: controller 0 (segment 0) not homed" in out and "tip +" not in out
    # The fake reports ticks of 20 us on average, 50 us at most, in a 1 ms period, starting 7 us
    # late at p99, 120 us at worst, one period missed.
    assert ("loop: tick avg 20 us, max 50 us of 1000 us; start late p99 7 us, max 120 us, 1 missed"
            in out)
    assert "setpoints 0 accepted, 0 rejected" in out
    assert tdcr(fake, "home") == 0 and tdcr(fake, "status", "--robot", "prototype") == 0
    assert "tip +0.0000 +0.0000 +0.2200 m" in capsys.readouterr().out


def test_status_json_carries_the_loop_health(fake, capsys):
    assert tdcr(fake, "status", "--robot", "prototype", "--json") == 0
    loop = json.loads(capsys.readouterr().out)["controllers"][0]["loop"]
    assert loop == {"period_us": 1000, "tick_avg_us": 20, "tick_max_us": 50, "late_p99_us": 7,
                    "late_max_us": 120, "ticks_missed": 1, "setpoints_accepted": 0,
                    "setpoints_rejected": 0, "setpoints_dropped": 0, "reset_cause": "UNKNOWN"}


def test_play_poses_with_recording_then_validate_it(fake, tmp_path, capsys):
    fake.faults = 0
    play = tmp_path / "bend.csv"
    rows = ["t,x,y,z"] + [f"{t},{p[0]:.6f},{p[1]:.6f},{p[2]:.6f}"
                          for t, p in ((0, bent_tip(0.5)), (4, bent_tip(1.5)), (8, bent_tip(0.5)))]
    play.write_text("\n".join(rows) + "\n")
    recording = tmp_path / "rec.csv"
    code = tdcr(fake, "play", str(play), "--robot", "prototype", "--arm", "--record", str(recording))
    out = capsys.readouterr()
    assert code == 0, out.err
    lines = recording.read_text().splitlines()
    assert lines[0].startswith("# tdcr recording") and lines[1].startswith("t,x,y,z,x_target")
    assert len(lines) > 50
    plot = tmp_path / "fig9.png"
    assert main(["validate", str(recording), "--plot", str(plot)]) == 0
    out = capsys.readouterr().out
    assert "RMSE (seed Eq. 8)" in out and plot.stat().st_size > 1000
    total = float(out.splitlines()[2].split()[-2])
    assert total < 0.005  # the fake follows its setpoints within its speed limit


def test_validate_tracker_export_against_a_reference(tmp_path, capsys):
    reference = tmp_path / "desired.csv"
    t = np.linspace(0, 10, 11)
    reference.write_text("t,x,y,z\n" + "\n".join(f"{ti},{0.01 * ti},0,{0.22 - 0.005 * ti}" for ti in t) + "\n")
    tracker = tmp_path / "test1.txt"
    # Tracker: mass-point line, tab-separated t/x/y, an untracked frame left empty; video x -> robot x,
    # video y -> robot z. Offsets: x +3 mm everywhere, z -4 mm everywhere: RMSE 3, 4 and 5 mm.
    body = [f"{ti + 2.0}\t{0.01 * ti + 0.003}\t{0.22 - 0.005 * ti - 0.004}" for ti in t]
    body[5] = f"{t[5] + 2.0}\t\t"
    tracker.write_text("mass A\nt\tx\ty\n" + "\n".join(body) + "\n")
    assert main(["validate", str(tracker), "--reference", str(reference), "--json"]) == 0
    import json
    result = json.loads(capsys.readouterr().out)["mass A"]
    assert result["x"] == pytest.approx(0.003, abs=1e-9)
    assert result["z"] == pytest.approx(0.004, abs=1e-9)
    assert result["total"] == pytest.approx(0.005, abs=1e-9)
    assert result["n"] == 10 and "y" not in result


def test_jog_through_a_pipe_slides_along_the_boundary_and_arrows_do_not_quit(monkeypatch, capsys):
    fake = FakeController(time_scale=SCALE).start()
    try:
        _jog_session(fake, monkeypatch, capsys)
    finally:
        fake.stop()


def _jog_session(fake, monkeypatch, capsys):
    fake.faults = 0
    read_fd, write_fd = os.pipe()

    class PipeStdin:
        def fileno(self):
            return read_fd

    monkeypatch.setattr("sys.stdin", PipeStdin())

    def type_keys():
        time.sleep(0.8)
        # +z from straight is out of reach (the segment cannot stretch); then double the speed and
        # the step, and two taps toward +x: a letter, then an arrow (which must not quit).
        for key in (b"r", b"+", b"d", b"\x1b[C"):
            os.write(write_fd, key)
            time.sleep(1.0)
        time.sleep(0.5)
        os.write(write_fd, b"q")

    threading.Thread(target=type_keys, daemon=True).start()
    code = tdcr(fake, "jog", "--robot", "prototype", "--arm", "--step", "5")
    os.close(write_fd)
    os.close(read_fd)
    out = capsys.readouterr()
    assert code == 0, out.err
    assert "out of reach: sliding along the workspace boundary" in out.out
    assert "speed x2" in out.out and "step 10.00 mm" in out.out
    # Two 10 mm taps in +x, along the segment's curved workspace (y stays 0).
    last = out.out.rsplit("tdcr jog", 1)[1]
    assert re.search(r"tip       x \+0\.0(19|20)\d  y \+0\.0000", last), last
    assert "motion    still" in last
    assert "controller 0 (segment 0): ARMED" in out.out
    assert fake.state == DISARMED
    # It really moved: the last setpoints bend the segment toward +x.
    final = fake.setpoints[-1][2]
    assert final[1] > final[0]  # the tendon at 90 deg is not the one shortened for +x


def test_home_by_current_pose_needs_the_users_word_off_the_sim(fake, capsys):
    # Declaring an unknown pose home mis-homes any robot that is not straight at home_position.
    assert tdcr(fake, "home", "--method", "current") == 2
    assert "--yes" in capsys.readouterr().err and fake.state != ARMED
    assert tdcr(fake, "home", "--method", "current", "--yes") == 0
    assert "homed" in capsys.readouterr().out


def test_the_jog_library_is_driven_by_buttons_without_a_terminal(fake):
    # docs/jog.md "The library": what a dashboard does. hold/release like a mouse button, a
    # mode change, a quit; the stream runs on its own thread.
    from tdcr.cli.robot import JOG_LEAD_S
    from tdcr.link import RobotLink
    from tdcr.motion import Streamer
    from tdcr.motion.jog import JogSession

    assert tdcr(fake, "home") == 0
    robot = load_robot("prototype")
    with RobotLink.connect([fake.connection], timeout=2) as link:
        assert link.telemetry.wait(lambda t: 0 in t.cable_states, 2.0)
        model = KinematicModel(robot, link.segments)
        measured = np.asarray(link.telemetry.newest_cable_states()[0].length[:3])
        streamer = Streamer(link, model.slices, rate_hz=50.0, lead_time=JOG_LEAD_S)
        session = JogSession(model, measured, tick=1 / 50.0, time_scale=streamer.time_scale())
        session.start()
        link.arm()
        errors = []
        thread = threading.Thread(target=lambda: errors.append(streamer.stream(session.feed)), daemon=True)
        thread.start()
        command = session.command
        try:
            command.hold("+x")
            time.sleep(2.0 / SCALE)  # 2 s of robot time at 5 mm/s
            command.release()
            time.sleep(1.5 / SCALE)
            moved = session.view().commanded_tip
            # Held for more than a click's step, along the segment's surface; then still.
            assert moved[0] > 0.006 and abs(moved[1]) < 1e-4, moved
            time.sleep(0.5)
            assert np.linalg.norm(session.view().commanded_tip - moved) < 1e-9
            command.set_mode("actuator")
            before = session.feed.last_sent.copy()
            command.hold("+")
            command.release()  # a click: one cable step (2 mm) on actuator 1
            time.sleep(2.0 / SCALE)
            change = session.feed.last_sent - before
            assert change[0] == pytest.approx(-0.002, abs=1e-6) and np.allclose(change[1:], 0.0, atol=1e-9)
        finally:
            command.request_quit()
            thread.join(timeout=5.0)
            session.close()
        assert not thread.is_alive() and errors and errors[0].setpoints > 0
        link.disarm()
    assert fake.state == DISARMED and not fake.faults
