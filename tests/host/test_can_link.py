"""tdcr.can.link: pymavlink over the simulated bus (socketcand), loss and corruption, connection strings."""

import threading
import time

import pytest

from tdcr import protocol
from tdcr.can import framing
from tdcr.can.busim import BusSimulator
from tdcr.can.link import CanConnectionError, mavcan, open_connection, parse_connection


@pytest.fixture(scope="module")
def mav():
    return protocol.use_with_mavutil()


def url(sim, node, **options):
    extra = "".join(f":{k}={v}" for k, v in options.items())
    return f"can:socketcand:127.0.0.1:{sim.port}:vcan0:node={node}{extra}"


def cable_state(mav, i, segment):
    return mav.MAVLink_tdcr_cable_state_message(
        i, [0.28 + i * 1e-4, 0.27, 0.29], [0.28, 0.27, 0.29], [0.001, 0.0, -0.001], [i, -i, 2 * i],
        0, i, [100, -100, 0], segment, 3, 1)


def collect(conn, count, timeout=5.0):
    """Messages (BAD_DATA included) received until count good ones arrived or the bus went quiet."""
    got, bad = [], []
    deadline = time.monotonic() + timeout
    while len(got) < count and time.monotonic() < deadline:
        msg = conn.recv_match(blocking=True, timeout=0.3)
        if msg is None:
            if got:
                break  # quiet: the rest was lost
            continue
        # BAD_DATA: the MAVLink CRC failed; UNKNOWN_<id>: a flipped message id
        (bad if msg.get_type() == "BAD_DATA" or msg.get_type().startswith("UNKNOWN") else got).append(msg)
    return got, bad


def test_connection_strings():
    spec = parse_connection("can:socketcand:127.0.0.1:29536:vcan0:node=3")
    assert spec.bus_kwargs == {"interface": "socketcand", "host": "127.0.0.1", "port": 29536, "channel": "vcan0",
                                "tcp_tune": True}
    assert (spec.node, spec.local, spec.fd) == (3, 0, False)
    spec = parse_connection("can:slcan:/dev/ttyACM0@115200:node=all:bitrate=500000")
    assert spec.bus_kwargs == {"interface": "slcan", "channel": "/dev/ttyACM0@115200", "bitrate": 500000}
    assert spec.node is None
    spec = parse_connection("can:gs_usb:0:node=2:local=0:fd=1")
    assert spec.bus_kwargs == {"interface": "gs_usb", "channel": 0, "bitrate": 1_000_000, "fd": True}
    assert parse_connection("can:socketcan:can0:node=9").bus_kwargs == {"interface": "socketcan", "channel": "can0"}
    for bad in ("can:socketcand:127.0.0.1:vcan0:node=3", "can:pcan:PCAN_USBBUS1:node=1",
                "can:socketcan:can0", "can:socketcan:can0:node=126", "udp:127.0.0.1:5760"):
        with pytest.raises(CanConnectionError):
            parse_connection(bad)


def test_three_controllers_and_host_connections_see_only_their_peer(mav):
    with BusSimulator(seed=1) as sim:
        controllers = {n: mavcan(url(sim, 0, local=n), source_system=1, source_component=24 + n) for n in (1, 2, 3)}
        hosts = {n: open_connection(url(sim, n), 255, 190, dialect="tdcr") for n in (1, 2, 3)}
        try:
            # The host's three connections (local node 0) share one bus connection; each
            # controller (its own local node) has its own.
            assert sim.wait_clients(4) and sim.clients_on_bus() == 4
            for n, conn in controllers.items():
                for i in range(5):
                    conn.mav.send(cable_state(mav, i, segment=n))
            for n, host in hosts.items():
                got, bad = collect(host, 5)
                assert bad == []
                assert [(m.segment, m.time_usec) for m in got] == [(n, i) for i in range(5)]
                assert all(m.get_srcComponent() == 24 + n for m in got)
            hosts[2].mav.command_long_send(1, 26, mav.MAV_CMD_TDCR_ESTOP, 0, 0, 0, 0, 0, 0, 0, 0)
            got, _ = collect(controllers[2], 1)
            assert [m.command for m in got] == [mav.MAV_CMD_TDCR_ESTOP]
            assert collect(controllers[1], 1, timeout=0.3)[0] == []  # addressed to node 2 only
        finally:
            for conn in [*controllers.values(), *hosts.values()]:
                conn.close()


def test_a_request_sent_as_soon_as_the_connection_opens_gets_its_answer(mav):
    # A socketcand server may not forward frames to a client straight after its handshake (the
    # bus simulator waits busim.JOIN_DELAY): an answer to a frame sent then was lost, so every
    # new connection's first request went unanswered.
    with BusSimulator(seed=1) as sim:
        controller = mavcan(url(sim, 0, local=1), source_system=1, source_component=25)
        stop = threading.Event()

        def answer():  # a controller that answers each parameter read at once
            while not stop.is_set():
                msg = controller.recv_match(type="PARAM_REQUEST_READ", blocking=True, timeout=0.05)
                if msg is not None:
                    controller.mav.param_value_send(b"PID_KP", 2.5, 9, 1, 0)

        responder = threading.Thread(target=answer, daemon=True)
        try:
            assert sim.wait_clients(1)
            responder.start()
            for attempt in range(3):  # a new connection each time: each one's first request
                host = open_connection(url(sim, 1), 255, 190, dialect="tdcr")
                try:
                    host.mav.param_request_read_send(1, 25, b"PID_KP", -1)
                    answer_msg = host.recv_match(type="PARAM_VALUE", blocking=True, timeout=2.0)
                    assert answer_msg is not None, f"connection {attempt}: the first request went unanswered"
                finally:
                    host.close()
        finally:
            stop.set()
            responder.join(timeout=1.0)
            controller.close()


@pytest.mark.parametrize("drop_rate, corrupt_rate", [(0.01, 0.0), (0.0, 0.01)])
def test_injected_faults_never_deliver_a_wrong_message_and_loss_is_reported(mav, drop_rate, corrupt_rate):
    count = 300
    with BusSimulator(drop_rate=drop_rate, corrupt_rate=corrupt_rate, seed=42) as sim:
        controller = mavcan(url(sim, 0, local=3), source_system=1, source_component=27)
        host = mavcan(url(sim, 3), source_system=255, source_component=190)
        try:
            assert sim.wait_clients(2)
            sent = {}
            for i in range(count):
                msg = cable_state(mav, i, segment=0)
                controller.mav.send(msg)
                sent[i] = msg.pack(controller.mav)[10:-2]  # the payload as it went out
            got, bad = collect(host, count)
        finally:
            controller.close()
            host.close()
    expected_fragments = -(-len(cable_state(mav, 0, 0).pack(controller.mav)) // 8)
    for msg in got:  # every message delivered is exactly one that was sent
        assert msg.get_msgbuf()[10:-2] == sent[msg.time_usec]
    stats = host.can_stats
    lost = count - len(got)
    if drop_rate:
        assert bad == []  # a dropped fragment never makes a spliced frame: reassembly drops it
        assert stats.frames_lost == lost > 0
        assert host.loss_rate == pytest.approx(lost / count)
        assert 0.5 * drop_rate * expected_fragments < host.loss_rate < 2 * drop_rate * expected_fragments
        # pymavlink's sequence check sees the same loss (all but a lost last frame)
        assert lost - 1 <= host.mav_loss <= lost
    else:
        assert sim.stats.corrupted > 0
        # The MAVLink CRC caught every flip; a flip in a header's length byte is caught earlier
        # by reassembly (the fragments disagree with the length) and counted as lost.
        assert len(bad) > 0
        assert len(bad) + len(got) + stats.frames_lost == count


def test_partial_writes_are_sent_as_whole_frames(mav):
    with BusSimulator(seed=1, bitrate=0) as sim:
        controller = mavcan(url(sim, 0, local=4))
        host = mavcan(url(sim, 4))
        try:
            assert sim.wait_clients(2)
            frame = protocol.encode(cable_state(mav, 7, 0), 1, 28)
            controller.write(frame[:5])
            controller.write(frame[5:40])
            assert controller.can_frames_sent == 0
            controller.write(frame[40:] + b"\x00garbage")
            assert controller.can_frames_sent == -(-len(frame) // 8)
            got, _ = collect(host, 1)
            assert [m.time_usec for m in got] == [7]
        finally:
            controller.close()
            host.close()


def test_service_frames_reach_the_identity_queue(mav):
    uid = bytes(range(12))
    with BusSimulator(seed=1, bitrate=0) as sim:
        host = mavcan(url(sim, "all"))
        node = mavcan(url(sim, 0, local=9))
        try:
            assert sim.wait_clients(2)
            for frame in framing.service_announce(uid, framing.NODE_UNASSIGNED):
                node.send_can(frame)
            deadline = time.monotonic() + 2
            while len(host.service_frames) < 2 and time.monotonic() < deadline:
                host.select(0.05)
            collector = framing.AnnounceCollector()
            results = [collector.feed(f) for f in host.service_frames]
            assert results[-1] == (uid, framing.NODE_UNASSIGNED)
        finally:
            host.close()
            node.close()
