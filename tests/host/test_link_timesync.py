"""TIMESYNC clock mapping: offset and rate fitted from round trips, slow round trips ignored."""

import random
import time

import pytest

from fake_controller import FakeController
from tdcr.errors import LinkError
from tdcr.link import ClockMap, ClockSample, RobotLink
from tdcr.link.params import (ENCODE_BYTEWISE, ENCODE_C_CAST, decode_value, encode_value,
                              encoding_from_capabilities)


def test_clock_map_fits_offset_and_rate_and_ignores_delayed_replies():
    rng = random.Random(4)
    rate, offset = 10.0, 5000.0  # a sim 10x faster than real time, booted long ago
    clock = ClockMap()
    for i in range(30):
        host = 100.0 + 0.05 * i
        rtt = 0.0004 + rng.uniform(0, 0.0001)
        skew = rng.uniform(-0.00005, 0.00005)  # the reply's asymmetry, within the round trip
        if i == 7:
            rtt, skew = 0.2, 0.09  # one reply stuck in a queue: would bias the fit by 0.9 s
        clock.add(ClockSample(host=host, controller=offset + rate * (host + skew), rtt=rtt))
    assert clock.rate == pytest.approx(rate, rel=1e-3)
    assert clock.to_controller(101.0) == pytest.approx(offset + rate * 101.0, abs=2e-3)
    assert clock.to_host(clock.to_controller(103.3)) == pytest.approx(103.3)


def test_the_fastest_round_trips_set_the_offset():
    """On a loaded host most round trips are slow and lopsided (the answer waits for the receive
    thread); each sample is off by up to half its round trip. The few fast ones must set the
    line: the offset comes out within a fast round trip's half, not the slow ones' mean skew."""
    rng = random.Random(7)
    clock = ClockMap()
    for i in range(40):
        host = 10.0 + 0.25 * i
        if i % 5 == 0:  # a fast round trip, nearly symmetric
            rtt, skew = 0.0003, rng.uniform(-0.0001, 0.0001)
        else:  # slow: the answer leg took most of it, so the sample's time reads early
            rtt = rng.uniform(0.0009, 0.0013)
            skew = -rtt / 2 * rng.uniform(0.5, 0.9)
        clock.add(ClockSample(host=host, controller=host + skew, rtt=rtt))
    assert abs(clock.to_controller(20.0) - 20.0) < 0.00015  # unweighted, 0.27 ms off


def test_clock_map_with_one_sample_assumes_real_time():
    clock = ClockMap()
    clock.add(ClockSample(host=1.0, controller=50.0, rtt=0.001))
    assert clock.rate == 1.0 and clock.to_controller(2.0) == pytest.approx(51.0)


@pytest.mark.parametrize("scale", [1.0, 8.0])
def test_sync_against_a_controller_clock_running_fast(scale):
    with FakeController(time_scale=scale, clock_offset=777.0) as fake:
        with RobotLink.connect([fake.connection], timeout=2.0) as link:
            clock = link.controllers[0].clock
            clock.sync(rounds=10, interval=0.01)
            assert clock.map.rate == pytest.approx(scale, rel=0.02)
            # Where it matters: the controller time a setpoint is stamped with, 0.1 s ahead.
            ahead = time.monotonic() + 0.1
            assert clock.map.to_controller(ahead) == pytest.approx(fake.clock_at(ahead), abs=0.003 * scale)


def test_sync_without_answers_is_an_error():
    with FakeController() as fake:
        fake.answer_timesync = False
        with RobotLink.connect([fake.connection], timeout=2.0, sync_clocks=False) as link:
            with pytest.raises(LinkError, match="no answer to TIMESYNC"):
                link.controllers[0].clock.sync(rounds=2, timeout=0.05)


@pytest.mark.parametrize("ptype, value", [(6, 300), (6, -7), (2, -3), (1, 200), (5, 4000000000), (4, -300)])
def test_integer_params_round_trip_in_both_encodings(ptype, value):
    for encoding in (ENCODE_BYTEWISE, ENCODE_C_CAST):
        wire = encode_value(value, ptype, encoding)
        assert decode_value(wire, ptype, encoding) == value


def test_bytewise_puts_the_integer_bits_in_the_float():
    import struct
    assert struct.pack("<f", encode_value(1, 6, ENCODE_BYTEWISE)) == b"\x01\x00\x00\x00"
    assert encode_value(1, 6, ENCODE_C_CAST) == 1.0
    assert encode_value(0.5, 9, ENCODE_BYTEWISE) == 0.5
    assert encoding_from_capabilities(16) == ENCODE_BYTEWISE
    assert encoding_from_capabilities(131072) == ENCODE_C_CAST


def test_a_sample_far_off_the_line_is_left_out():
    # A loaded sim that answered one TIMESYNC from a clock 30 ms behind (it had not run for a
    # while), over a fast round trip: the rtt filter cannot see it, the residual can.
    clock = ClockMap()
    for i in range(20):
        host = 10.0 + 0.1 * i
        controller = 4.0 * host - (0.03 if i == 12 else 0.0)
        clock.add(ClockSample(host=host, controller=controller, rtt=0.0004))
    assert clock.outliers == 1
    assert clock.rate == pytest.approx(4.0, rel=1e-6)
    assert clock.to_controller(12.0) == pytest.approx(48.0, abs=1e-6)


def test_once_settled_the_rate_moves_by_at_most_one_percent_per_sample():
    clock = ClockMap(window=12)
    for i in range(15):  # 1.4 s of samples of a real-time clock
        clock.add(ClockSample(host=0.1 * i, controller=0.1 * i, rtt=0.0004))
    assert clock.rate == pytest.approx(1.0)
    # Then every sample says 1.5 (a window of consistent nonsense): the rate creeps, never jumps.
    rates = []
    for i in range(15, 23):
        clock.add(ClockSample(host=0.1 * i, controller=1.4 + 1.5 * 0.1 * (i - 14), rtt=0.0004))
        rates.append(clock.rate)
    steps = [b / a for a, b in zip([1.0] + rates, rates)]
    assert max(steps) <= 1.01 + 1e-12 and rates[-1] > 1.0


def test_a_rate_that_is_not_a_clock_is_refused():
    clock = ClockMap()
    clock.add(ClockSample(host=0.0, controller=5.0, rtt=0.0004))
    clock.add(ClockSample(host=0.1, controller=5.0 - 1.0, rtt=0.0004))  # time running backwards
    assert clock.rate == 1.0


def test_one_fast_round_trip_among_slow_ones_still_gives_the_rate():
    # A loaded host: one lucky 0.1 ms round trip first, the others 2 ms, of a sim at --time-scale 4.
    # The fast one alone sets the offset but spans no time; the rate must come from the rest,
    # not stay 1.0 (seen: every setpoint of one segment dropped as too late, the other fine).
    clock = ClockMap()
    for i in range(8):
        host = 50.0 + 0.015 * i
        rtt = 0.0001 if i == 0 else 0.002  # the first: no rate could be fitted before it
        clock.add(ClockSample(host=host, controller=7.0 + 4.0 * (host - 50.0), rtt=rtt))
    assert clock.rate == pytest.approx(4.0, rel=1e-3)
    assert clock.to_controller(51.0) == pytest.approx(7.0 + 4.0, abs=1e-3)
