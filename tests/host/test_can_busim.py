"""tdcr.can.busim with python-can's socketcand interface: fan-out, arbitration order, injected faults."""

import time

import can
import pytest

from tdcr.can.busim import BusSimulator


def connect(sim, channel="vcan0"):
    return can.Bus(interface="socketcand", host="127.0.0.1", port=sim.port, channel=channel)


def receive_all(bus, count, timeout=3.0):
    got = []
    deadline = time.monotonic() + timeout
    while len(got) < count and time.monotonic() < deadline:
        msg = bus.recv(timeout=0.05)
        if msg is not None:
            got.append(msg)
    return got


@pytest.fixture
def sim():
    with BusSimulator(seed=1) as bus_sim:
        yield bus_sim


@pytest.fixture
def nodes(sim):
    buses = [connect(sim) for _ in range(4)]
    assert sim.wait_clients(4)
    yield buses
    for bus in buses:
        bus.shutdown()


def test_every_frame_reaches_every_other_client(sim, nodes):
    a, b, c, d = nodes
    a.send(can.Message(arbitration_id=0x1234567, data=b"\x01\x02\x03", is_extended_id=True))
    b.send(can.Message(arbitration_id=0x123, data=b"", is_extended_id=False))
    for bus, expected in ((a, {0x123}), (b, {0x1234567}), (c, {0x1234567, 0x123}), (d, {0x1234567, 0x123})):
        got = receive_all(bus, len(expected))
        assert {m.arbitration_id for m in got} == expected
    assert receive_all(a, 1, timeout=0.2) == []  # no echo of its own frame


def test_pending_frames_leave_in_arbitration_order_each_node_in_its_own_order(sim, nodes):
    a, b, c, listener = nodes
    sim.pause()
    a.send(can.Message(arbitration_id=0x0300000, data=b"a1", is_extended_id=True))
    a.send(can.Message(arbitration_id=0x0100000, data=b"a2", is_extended_id=True))  # behind a1 in a's FIFO
    b.send(can.Message(arbitration_id=0x0200000, data=b"b1", is_extended_id=True))
    c.send(can.Message(arbitration_id=0x0050000, data=b"c1", is_extended_id=True))
    deadline = time.monotonic() + 2
    while sim.pending() < 4 and time.monotonic() < deadline:
        time.sleep(0.005)
    assert sim.pending() == 4
    sim.resume()
    got = receive_all(listener, 4)
    assert [bytes(m.data) for m in got] == [b"c1", b"b1", b"a1", b"a2"]
    assert all(m.is_extended_id for m in got)


def test_channels_are_separate_buses(sim):
    one, other = connect(sim, "can0"), connect(sim, "can1")
    try:
        assert sim.wait_clients(2)
        one.send(can.Message(arbitration_id=0x10, data=b"x", is_extended_id=True))
        assert receive_all(other, 1, timeout=0.3) == []
    finally:
        one.shutdown()
        other.shutdown()


def test_injected_drop_and_corruption_are_seeded_and_counted():
    with BusSimulator(drop_rate=0.2, corrupt_rate=0.2, seed=5, bitrate=0) as sim:
        tx, rx = connect(sim), connect(sim)
        try:
            assert sim.wait_clients(2)
            for i in range(200):
                tx.send(can.Message(arbitration_id=0x100 + i, data=bytes(8), is_extended_id=True))
            deadline = time.monotonic() + 3
            while sim.stats.frames < 200 and time.monotonic() < deadline:
                time.sleep(0.01)
            assert sim.stats.frames == 200
            got = receive_all(rx, 200 - sim.stats.dropped, timeout=3)
            assert receive_all(rx, 1, timeout=0.1) == []
            assert 20 < sim.stats.dropped < 60
            assert len(got) == 200 - sim.stats.dropped == sim.stats.delivered
            assert sum(1 for m in got if any(m.data)) == sim.stats.corrupted > 10
        finally:
            tx.shutdown()
            rx.shutdown()


def test_bus_is_paced_at_its_bit_rate():
    with BusSimulator(bitrate=100_000, seed=1) as sim:  # 160-bit frames: 1.6 ms each
        tx, rx = connect(sim), connect(sim)
        try:
            assert sim.wait_clients(2)
            start = time.monotonic()
            for i in range(50):
                tx.send(can.Message(arbitration_id=0x100, data=bytes(8), is_extended_id=True))
            assert len(receive_all(rx, 50)) == 50
            assert time.monotonic() - start > 50 * 160 / 100_000 * 0.8
        finally:
            tx.shutdown()
            rx.shutdown()
