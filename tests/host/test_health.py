"""How tdcr status words a controller's health: each fault with its remedy, the loss counters, the commander."""

from tdcr import protocol
from tdcr.link import health, host_identity
from tdcr.link.telemetry import ControllerStatus


def status(**fields):
    base = dict(component_id=25, received=0.0, time_usec=0, fault_flags=0, state=1, setpoints_accepted=0,
                setpoints_rejected=0, loop_time_max=0, loop_time_avg=0, loop_period=1000, reset_cause=0)
    return ControllerStatus(**{**base, **fields})


def test_the_new_faults_are_named_with_their_remedy():
    lines = health.fault_remedies(protocol.TDCR_FAULT_FOLLOWING_ERROR | protocol.TDCR_FAULT_ENCODER_DIRECTION)
    assert [line.split(":")[0] for line in lines] == ["FOLLOWING_ERROR", "ENCODER_DIRECTION"]
    assert all("Remedy" in line and "ACTn_ENC_REV" in line for line in lines)


def test_loss_counters_are_shown_by_name_and_none_is_said_so():
    counts = health.losses(status(rx_crc_errors=2, rx_parser_drops=5, rx_overruns=1, can_errors=0,
                                  events_dropped=3, tx_dropped=7))
    line = health.loss_line(counts)
    assert line == ("link losses (since boot): bad CRC 2, parser drops 5, serial overruns 1, CAN errors 0, "
                    "dropped messages 3, telemetry not sent 7")
    assert health.loss_line(health.losses(status())).startswith("link losses (none)")
    assert "no TDCR_CONTROLLER_STATUS" in health.loss_line(health.losses(None))


def test_the_commander_is_named_and_nobody_is_none():
    assert health.commander(status()) is None
    # Another host: a component id this test process did not reserve for itself (it reserves the
    # first free one of the pool, which depends on the other tdcr processes on the machine).
    _, ours = host_identity.host_identity()
    other = 193 if ours != 193 else 194
    assert health.commander(status(commander_system=255, commander_component=other)) == {
        "system": 255, "component": other, "text": f"host 255/{other}"}


def test_the_signing_state_and_its_refusals_are_said():
    keyed = health.signing(status(signing=1, rx_unsigned_refused=4, rx_signature_refused=1))
    assert keyed == {"keyed": True, "unsigned_refused": 4, "signature_refused": 1}
    assert health.signing_line(keyed) == ("signing: key installed, unsigned commands refused; refused since "
                                          "boot: 4 unsigned, 1 with a bad, replayed or too old signature")
    assert health.signing_line(health.signing(status())).startswith("signing: no key, unsigned commands taken")
    assert health.signing(None) is None
