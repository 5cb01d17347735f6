"""Link against fake controllers on UDP loopback: discovery, identity, dialect check, commands, params, loss."""

import re
import time

import pytest

from fake_controller import ARMED, DISARMED, FakeController
from tdcr import protocol
from tdcr.errors import CommandError, DialectMismatchError, LinkError, LinkLostError, ParamError
from tdcr.link import (Channel, CommandDenied, CommandFailed, CommandRejected, CommandTimeout, CommandUnsupported,
                       RobotLink, discover, send_gcs_heartbeat, state_name)


@pytest.fixture
def fakes():
    started = []

    def make(**kwargs):
        fake = FakeController(**kwargs).start()
        started.append(fake)
        return fake

    yield make
    for fake in started:
        fake.stop()


@pytest.fixture
def link_to():
    links = []

    def connect(*fakes, **kwargs):
        link = RobotLink.connect([f.connection for f in fakes], timeout=2.0, **kwargs)
        links.append(link)
        return link

    yield connect
    for link in links:
        link.close()


def test_connect_discovers_and_identifies_two_controllers(fakes, link_to):
    a, b = fakes(index=0, segments=(0,), board="simA"), fakes(index=1, segments=(1,), board="simB")
    link = link_to(a, b)
    assert [c.component_id for c in link.controllers] == [25, 26]
    assert sorted(link.segments) == [0, 1]
    assert link.controller_of(1).board == "simB"
    assert link.segments[0].speed_max == pytest.approx(0.0057)
    assert link.segments[1].tendon_angles[0] == pytest.approx(1.5707963, rel=1e-6)
    assert "segment 1" in link.controller_of(1).name
    with pytest.raises(LinkError, match="no controller drives segment 2"):
        link.controller_of(2)


def test_identity_requests_keep_coming_for_as_long_as_connect_waits(fakes):
    # A lossy bus can eat several identity requests in a row; connect asks once a second until
    # its own timeout is spent, instead of giving up after three.
    fake = fakes(index=0, segments=(0,))
    fake.drop_identity_requests = 3
    with RobotLink.connect([fake.connection], timeout=5.0, sync_clocks=False) as link:
        assert [s.segment for s in link.controllers[0].segments] == [0]
    assert fake.drop_identity_requests == 0  # three requests lost, the fourth answered
    fake.drop_identity_requests = 10
    with pytest.raises(LinkError, match="sent no TDCR_SEGMENT_INFO"):
        RobotLink.connect([fake.connection], timeout=2.0, sync_clocks=False)


def test_one_controller_driving_two_segments(fakes, link_to):
    link = link_to(fakes(index=0, segments=(0, 1)))
    assert len(link.controllers) == 1
    assert [s.segment for s in link.controllers[0].segments] == [0, 1]
    assert link.controller_of(0) is link.controller_of(1)


def test_dialect_mismatch_names_segment_board_and_remedy(fakes, link_to):
    good = fakes(index=0, segments=(0,))
    bad = fakes(index=1, segments=(1,), board="stm32f4")
    bad.dialect_hash = protocol.dialect_hash() ^ 0x1
    with pytest.raises(DialectMismatchError) as err:
        link_to(good, bad)
    text = str(err.value)
    assert "segment 1" in text and "stm32f4" in text and "tdcr flash --segment 1" in text
    # Without the check (tdcr scan wants to list it anyway) the link comes up.
    assert len(link_to(good, bad, check_dialects=False).controllers) == 2


def test_a_keyed_controller_refusing_to_describe_itself_is_named_as_keyed(fakes, link_to):
    # Its ACK is signed (a keyed controller signs every frame), while the STATUSTEXT that says
    # why comes at most once a second and may be missing: the signature alone tells.
    keyed = fakes(index=0, segments=(0,))
    keyed.sign_with(bytes(range(1, 33)))
    keyed.ack_override[protocol.MAV_CMD_REQUEST_MESSAGE] = protocol.MAV_RESULT_DENIED
    with pytest.raises(LinkError, match="has a signing key and refuses unsigned commands"):
        link_to(keyed)
    old = fakes(index=1, segments=(1,))
    old.ack_override[protocol.MAV_CMD_REQUEST_MESSAGE] = protocol.MAV_RESULT_DENIED
    with pytest.raises(LinkError, match="cannot describe itself"):
        link_to(old)


def test_an_unassigned_controller_cannot_be_driven_and_the_error_says_how_to_fix_it(fakes, link_to):
    fresh = fakes(index=0, segments=(255,))
    with pytest.raises(LinkError, match=r"unassigned .*tdcr flash --segment N"):
        link_to(fresh)


def test_no_controller_is_a_clear_error():
    silent = FakeController()
    silent.silent = True
    with silent:
        with pytest.raises(LinkError, match="no controller heartbeat on udpout:127.0.0.1"):
            RobotLink.connect([silent.connection], timeout=0.4)
    with pytest.raises(LinkError, match="tdcr sim start"):
        RobotLink.connect([])


def test_commands_and_state_machine(fakes, link_to):
    fake = fakes()
    link = link_to(fake)
    controller = link.controllers[0]
    with pytest.raises(CommandRejected, match="MAV_CMD_COMPONENT_ARM_DISARM temporarily rejected"):
        link.arm()  # not homed yet
    link.home()
    assert link.telemetry.wait(lambda t: link.fault_flags(controller) == 0 and link.state(controller) == DISARMED, 2.0)
    link.arm()
    assert link.telemetry.wait(lambda t: link.state(controller) == ARMED, 1.0)
    assert state_name(link.state(controller)) == "ARMED"
    link.disarm()
    assert fake.state == DISARMED


@pytest.mark.parametrize("result, error, words", [
    (1, CommandRejected, "temporarily rejected"), (2, CommandDenied, "denied"),
    (3, CommandUnsupported, "unsupported"), (4, CommandFailed, "failed"),
])
def test_refusals_become_errors_naming_the_command(fakes, link_to, result, error, words):
    fake = fakes()
    link = link_to(fake)
    fake.ack_override[protocol.MAV_CMD_TDCR_HOME] = result
    with pytest.raises(error) as err:
        link.home()
    assert "MAV_CMD_TDCR_HOME" in str(err.value) and words in str(err.value)
    assert "controller 0" in str(err.value)
    assert err.value.result == result


def test_lost_commands_are_retried_with_confirmation(fakes, link_to):
    fake = fakes()
    link = link_to(fake)
    fake.commands.clear()
    fake.drop_commands = 2
    link.controllers[0].commands.send(protocol.MAV_CMD_TDCR_CLEAR_FAULTS, [0], timeout=0.1, retries=3)
    fake.drop_commands = 100
    with pytest.raises(CommandTimeout, match="no COMMAND_ACK for MAV_CMD_TDCR_ESTOP after 2 tries"):
        link.controllers[0].commands.send(protocol.MAV_CMD_TDCR_ESTOP, timeout=0.05, retries=1)


def test_params_list_get_set_save(fakes, link_to):
    fake = fakes()
    params = link_to(fake).controllers[0].params
    listed = params.list()
    assert list(listed) == ["WDG_TIMEOUT_MS", "PID_KP", "SEGMENT", "TELEM_HZ"]
    assert listed["WDG_TIMEOUT_MS"].value == 300 and isinstance(listed["WDG_TIMEOUT_MS"].value, int)
    assert params.get("PID_KP").value == pytest.approx(2.5)
    assert params.set("PID_KP", 3.25).value == pytest.approx(3.25)
    assert params.set("WDG_TIMEOUT_MS", 250).value == 250
    assert fake.params["WDG_TIMEOUT_MS"] == (250.0, 6)
    with pytest.raises(ParamError, match="not an integer"):
        params.set("WDG_TIMEOUT_MS", 2.5)
    with pytest.raises(ParamError, match="keeps 100"):
        params.set("PID_KP", 500.0)  # the controller clamps it
    params.timeout = 0.05
    fake.drop_param_lists = 2  # lost requests (one CAN fragment is enough) are asked again
    assert list(params.list()) == list(listed) and fake.drop_param_lists == 0
    fake.drop_param_lists = params.retries + 1
    with pytest.raises(ParamError, match="no PARAM_VALUE answered 6 PARAM_REQUEST_LIST"):
        params.list()
    fake.drop_param_lists = 0
    fake.drop_param_sets = 1
    assert params.set("PID_KP", 4.0).value == pytest.approx(4.0)  # retried
    with pytest.raises(ParamError, match="no parameter 'NOPE'"):
        params.get("NOPE")
    params.save()
    assert fake.saved_params["PID_KP"] == (4.0, 9)


def test_state_is_the_newest_of_heartbeat_status_and_cable_state(fakes, link_to):
    # Homing ends between a heartbeat and the next cable state: the status sent after it says
    # DISARMED while the heartbeat before it still said HOMING. The newest report wins.
    from dataclasses import replace
    fake = fakes()
    link = link_to(fake)
    controller = link.controllers[0]
    assert link.telemetry.wait(lambda t: controller.component_id in t.statuses and 0 in t.cable_states, 2.0)
    fake.silent = True
    time.sleep(0.05)
    telemetry = link.telemetry
    cid = controller.component_id
    telemetry.cable_states[0] = replace(telemetry.cable_states[0], state=2, received=10.0)  # HOMING
    telemetry.heartbeats[cid] = replace(telemetry.heartbeats[cid], state=2, received=11.0)
    telemetry.statuses[cid] = replace(telemetry.statuses[cid], state=DISARMED, fault_flags=0, received=12.0)
    assert link.state(controller) == DISARMED
    assert link.report_since(controller, 9.0) == (DISARMED, 0)
    telemetry.heartbeats[cid] = replace(telemetry.heartbeats[cid], state=ARMED, received=13.0)
    assert link.state(controller) == ARMED
    telemetry.cable_states[0] = replace(telemetry.cable_states[0], state=DISARMED, fault_flags=8, received=14.0)
    assert link.state(controller) == DISARMED and link.fault_flags(controller) == 8


def test_link_loss_names_the_silent_controller(fakes, link_to):
    a, b = fakes(index=0, segments=(0,)), fakes(index=1, segments=(1,))
    link = link_to(a, b)
    link.check_alive(timeout=0.5)
    b.silent = True
    time.sleep(0.4)
    assert [c.component_id for c in link.lost(timeout=0.3)] == [26]
    with pytest.raises(LinkLostError, match="controller 1 \\(segment 1\\)") as err:
        link.check_alive(timeout=0.3)
    assert err.value.lost == (26,)


def test_telemetry_keeps_the_latest_state_per_segment(fakes, link_to):
    link = link_to(fakes(index=0, segments=(0, 1)))
    assert link.telemetry.wait(lambda t: set(t.cable_states) == {0, 1} and t.statuses, 1.0)
    states = link.telemetry.newest_cable_states()
    assert states[1].length == pytest.approx((0.44,) * 3)
    first = states[0].received
    assert link.telemetry.wait(lambda t: t.cable_states[0].received > first, 1.0)


def test_gcs_heartbeat_reaches_controllers_every_second(fakes, link_to):
    fake = fakes()
    seen = []
    link = link_to(fake)
    original = fake._handle
    fake._handle = lambda msg: (seen.append(time.monotonic()) if msg.get_type() == "HEARTBEAT" else None,
                                original(msg))
    time.sleep(1.05)
    assert len(seen) >= 1
    link.close()


def test_stop_all_estops_every_controller_even_if_one_refuses(fakes, link_to):
    a, b = fakes(index=0, segments=(0,)), fakes(index=1, segments=(1,))
    link = link_to(a, b)
    a.ack_override[protocol.MAV_CMD_TDCR_ESTOP] = 4
    problems = link.stop_all(estop=True)
    assert len(problems) == 1 and "controller 0" in problems[0]
    assert b.state == 5  # ESTOP
    with pytest.raises(CommandError):
        link.estop()


@pytest.mark.parametrize("connection, words", [
    ("bogus:thing", "unknown connection kind 'bogus:'"),
    ("tcp:127.0.0.1:abc", "expected tcp:HOST:PORT"),
    ("udpout:14550", "expected udpout:HOST:PORT"),
    ("tcp:localhost:70000", "port number 1-65535"),
    ("/dev/ttyACM0,fast", "baud rate 'fast' is not an integer"),
    ("/dev/tdcr-no-such-port", "cannot open /dev/tdcr-no-such-port"),
])
def test_a_bad_connection_string_is_named_with_the_forms_that_work(connection, words):
    with pytest.raises(LinkError, match=re.escape(words)):
        RobotLink.connect([connection], timeout=0.5)


def test_a_udp_connection_hears_only_the_controller_it_was_opened_to(fakes):
    # A controller keeps streaming to a host whose socket has closed; when the kernel gives that
    # port to a new socket aimed at another controller, the new connection must not hear two
    # (seen in CI: "two controllers answer as component 25" on two sims' ports).
    ours, stray = fakes(index=1, segments=(1,)), fakes(index=0, segments=(0,))
    channel = Channel(ours.connection)
    try:
        send_gcs_heartbeat(channel)  # binds the socket to its port
        stray.stream_to(("127.0.0.1", channel._conn.port.getsockname()[1]))
        found = discover(channel, timeout=2.0, send_heartbeat=lambda: send_gcs_heartbeat(channel), settle=0.5)
    finally:
        channel.close()
    assert found == [(1, ours.component)]


def test_a_refused_tcp_connection_is_one_error_and_nothing_on_stdout(capsys):
    import socket
    with socket.socket() as probe:  # a port nobody listens on: bound, never listening
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
        with pytest.raises(LinkError, match="connection refused"):
            RobotLink.connect([f"tcp:127.0.0.1:{port}"], timeout=0.5)
    assert "sleeping" not in capsys.readouterr().out  # pymavlink's retry chatter
