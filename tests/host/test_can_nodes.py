"""tdcr.can.nodes on the bus simulator: scan by uid, assign free ids, honour wanted ids, split duplicates."""

from __future__ import annotations

import threading

import can
import pytest

from tdcr.can import framing, nodes
from tdcr.can.busim import BusSimulator
from tdcr.can.framing import CanId


class FakeNode(threading.Thread):
    """A controller's identity behaviour (can_serial.c): answer QUERY, take ASSIGN, re-announce."""

    def __init__(self, port: int, uid: bytes, node: int):
        super().__init__(daemon=True)
        self.uid, self.node = uid, node
        self.bus = can.Bus(interface="socketcand", host="127.0.0.1", port=port, channel="vcan0")
        self.stop = threading.Event()
        self._lo_matched = False

    def announce(self) -> None:
        for frame in framing.service_announce(self.uid, self.node):
            self.bus.send(can.Message(arbitration_id=frame.can_id, data=frame.data, is_extended_id=True))

    def run(self) -> None:
        while not self.stop.is_set():
            msg = self.bus.recv(0.02)
            fields = CanId.unpack(msg.arbitration_id) if msg is not None else None
            if fields is None or not fields.service or fields.source != framing.NODE_HOST:
                continue
            data = bytes(msg.data)
            lo_matched, self._lo_matched = self._lo_matched, False
            if data[0] == framing.SERVICE_QUERY and (data[1] or self.node == framing.NODE_UNASSIGNED):
                self.announce()
            elif data[0] == framing.SERVICE_ASSIGN_LO:
                self._lo_matched = data[1:8] == self.uid[:7]
            elif data[0] == framing.SERVICE_ASSIGN_HI and lo_matched and data[1:6] == self.uid[7:]:
                self.node = data[6]
                self.announce()

    def close(self) -> None:
        self.stop.set()
        self.join(timeout=2.0)
        self.bus.shutdown()


def uid(k: int) -> bytes:
    return b"TESTUID" + bytes([0, 0, 0, 0, k])


@pytest.fixture
def bus():
    with BusSimulator(port=0) as sim:
        made: list[FakeNode] = []

        def add(uid_: bytes, node: int) -> FakeNode:
            fake = FakeNode(sim.port, uid_, node)
            fake.start()
            made.append(fake)
            assert sim.wait_clients(len(made))
            return fake

        yield sim, add
        for fake in made:
            fake.close()


def test_unassigned_nodes_get_free_ids_and_assigned_ones_keep_theirs(bus):
    sim, add = bus
    keeps = add(uid(1), 1)
    fresh = [add(uid(k), framing.NODE_UNASSIGNED) for k in (2, 3)]
    assigned = nodes.assign_nodes(f"can:socketcand:127.0.0.1:{sim.port}:vcan0:node=1")
    assert assigned == {uid(1): 1, uid(2): 2, uid(3): 3}
    assert [keeps.node] + [f.node for f in fresh] == [1, 2, 3]


def test_wanted_ids_are_given_and_duplicates_split(bus):
    sim, add = bus
    a, b, c = add(uid(1), 4), add(uid(2), 4), add(uid(3), 9)  # a and b: a cloned parameter set
    assigned = nodes.assign_nodes(f"can:socketcand:127.0.0.1:{sim.port}:vcan0:node=all", wanted={uid(3): 1})
    assert assigned[uid(3)] == 1 and c.node == 1
    assert assigned[uid(1)] == 4 and a.node == 4  # the lower uid keeps the id ...
    assert assigned[uid(2)] == 2 and b.node == 2  # ... the other takes the lowest free one


def test_a_wanted_uid_that_does_not_answer_is_an_error(bus):
    sim, add = bus
    add(uid(1), 1)
    with pytest.raises(nodes.CanIdentityError, match="no controller with uid"):
        nodes.assign_nodes(f"can:socketcand:127.0.0.1:{sim.port}:vcan0:node=all", wanted={uid(7): 2})
