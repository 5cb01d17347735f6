"""One commander per robot, the host's side: a component id per process, ACKs counted only when
addressed to us, refusals carrying the controller's reasons and naming the host that drives."""

import os
import subprocess
import sys

import pytest

from fake_controller import FakeController
from tdcr import protocol
from tdcr.errors import CommandError, LinkError
from tdcr.link import CommandDenied, CommandTimeout, RobotLink
from tdcr.link import host_identity
from tdcr.link.commander import DrivenByAnotherHost, commander_in

ARM = 400
IDENTITY = "from tdcr.link.host_identity import host_identity; import sys; print(*host_identity()); sys.stdout.flush(); sys.stdin.read()"


@pytest.fixture
def own_lock_dir(tmp_path, monkeypatch):
    monkeypatch.setenv(host_identity.LOCK_DIR_ENV, str(tmp_path / "ids"))
    return tmp_path / "ids"


def _identity_of_a_new_process(env) -> tuple[subprocess.Popen, tuple[int, int]]:
    proc = subprocess.Popen([sys.executable, "-c", IDENTITY], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            text=True, env=env)
    system, component = map(int, proc.stdout.readline().split())
    return proc, (system, component)


def test_each_process_reserves_its_own_component_id_and_frees_it_when_it_ends(own_lock_dir):
    env = dict(os.environ)
    first, a = _identity_of_a_new_process(env)
    second, b = _identity_of_a_new_process(env)
    try:
        assert a[0] == b[0] == protocol.HOST_SYSTEM_ID
        assert a[1] != b[1] and {a[1], b[1]} == {190, 191}
    finally:
        first.communicate("")   # the first one ends: its id is free again
    third, c = _identity_of_a_new_process(env)
    try:
        assert c == a
    finally:
        second.communicate("")
        third.communicate("")


def test_a_second_laptop_sets_its_system_id(own_lock_dir, monkeypatch):
    env = dict(os.environ, TDCR_HOST_SYSTEM_ID="254")
    proc, (system, _) = _identity_of_a_new_process(env)
    proc.communicate("")
    assert system == 254
    monkeypatch.setenv("TDCR_HOST_SYSTEM_ID", "0")
    with pytest.raises(LinkError, match="TDCR_HOST_SYSTEM_ID='0': expected a MAVLink system id 1-255"):
        host_identity.system_id()


@pytest.fixture
def fake():
    with FakeController(homed=True) as controller:
        yield controller


def test_an_ack_addressed_to_another_host_is_not_ours(fake):
    with RobotLink.connect([fake.connection], timeout=2.0) as link:
        fake.ack_to = (255, 250)   # what a second host on the same link sees of the first's ACKs
        with pytest.raises(CommandTimeout):
            link.controllers[0].commands.send(protocol.MAV_CMD_TDCR_CLEAR_FAULTS, [0], timeout=0.1, retries=1)
        fake.ack_to = None
        link.controllers[0].commands.send(protocol.MAV_CMD_TDCR_CLEAR_FAULTS, [0], timeout=0.5)


def test_a_refusal_carries_the_controllers_reason(fake):
    with RobotLink.connect([fake.connection], timeout=2.0) as link:
        fake.ack_override[ARM] = 2
        fake.refusal_text[ARM] = "arm refused: ACT1 at 75.0 mm, limits 80.0..150.0"
        with pytest.raises(CommandDenied) as err:
            link.arm()
        assert 'the controller says "arm refused: ACT1 at 75.0 mm, limits 80.0..150.0"' in str(err.value)
        assert not isinstance(err.value, DrivenByAnotherHost)
        assert err.value.reasons == ("arm refused: ACT1 at 75.0 mm, limits 80.0..150.0",)


def test_a_controller_driven_by_another_host_is_named_with_what_to_do(fake):
    with RobotLink.connect([fake.connection], timeout=2.0) as link:
        fake.ack_override[ARM] = 2
        fake.refusal_text[ARM] = "command denied: driven by host 255/191"
        with pytest.raises(DrivenByAnotherHost) as err:
            link.arm()
        assert (err.value.system, err.value.component) == (255, 191)
        message = str(err.value)
        assert "controller 0 (segment 0) is driven by another host, system 255 component 191" in message
        assert "`tdcr estop`" in message
        assert not link.started_motion   # refused: nothing of ours to stop


def test_a_retried_home_found_running_counts_as_started(fake):
    with RobotLink.connect([fake.connection], timeout=2.0) as link:
        fake.ack_override[protocol.MAV_CMD_TDCR_HOME] = 5   # MAV_RESULT_IN_PROGRESS
        link.home()
        with pytest.raises(CommandTimeout):   # for other commands it means "wait for the result"
            link.controllers[0].commands.send(protocol.MAV_CMD_TDCR_HOME, [-1, 0], timeout=0.05,
                                              retries=0, in_progress_timeout=0.1)


def test_commander_in_reads_the_firmwares_words():
    assert commander_in(("setpoints of 255/191 denied: driven by 255/190",)) == (255, 190)
    assert commander_in(("PID_KP denied: driven by host 254/192",)) == (254, 192)
    assert commander_in(("arm refused: not homed (run home)",)) is None


def test_an_error_without_reasons_stays_as_it_was():
    from tdcr.link.commander import explain
    exc = CommandError("x", command=ARM, result=2)
    assert explain(exc, "controller 0") is exc
