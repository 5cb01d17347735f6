"""Node identity on a CAN bus from the host: find controllers by unique id and give them node ids.

docs/can.md, "Node identity": a QUERY makes nodes announce (uid, node id); an ASSIGN pair gives
the node with a uid its id, which it saves as CAN_NODE_ID and acknowledges by announcing again.
`tdcr scan` and `tdcr flash` on a `can:` connection call assign_nodes() with the bus (any
`can:` string of it; the node= option is replaced by node=all) and, from the robot file, the
node id each known uid should have.
"""

from __future__ import annotations

import time
from typing import Mapping

from tdcr.can import framing
from tdcr.can.link import CanConnectionError, mavcan
from tdcr.errors import LinkError

SCAN_WINDOW = 0.2      # s to collect announcements after a QUERY (answers spread over 64 ms)
ASSIGN_TIMEOUT = 0.3   # s to wait for the acknowledging announcement of one ASSIGN
ASSIGN_TRIES = 3       # an ASSIGN pair or its acknowledgement may be lost on the bus


class CanIdentityError(LinkError):
    """A controller on the CAN bus could not be found or given a node id."""


def bus_connection(connection: str) -> str:
    """The same bus as `connection`, hearing every node (node=all) as the host."""
    fields = [f for f in connection.split(":") if not f.startswith(("node=", "local="))]
    return ":".join(fields + ["node=all"])


def is_bus_connection(connection: str) -> bool:
    """A connection that hears the whole bus (node=all) rather than one controller."""
    return connection.startswith("can:") and connection.endswith(":node=all")


def node_connection(connection: str, node: int) -> str:
    """The connection that reaches controller `node` on the bus of `connection`."""
    return bus_connection(connection)[: -len("node=all")] + f"node={node}"


def open_bus(connection: str) -> mavcan:
    try:
        return mavcan(bus_connection(connection))
    except CanConnectionError as exc:
        raise CanIdentityError(str(exc)) from None
    except Exception as exc:  # python-can raises its own errors and OSError for unreachable buses
        raise CanIdentityError(f"cannot open CAN bus {connection}: {exc}") from None


def _collect(bus: mavcan, seconds: float, collector: framing.AnnounceCollector, until=None) -> None:
    """Take announcements for `seconds` (or until until() is true); MAVLink bytes are discarded."""
    deadline = time.monotonic() + seconds
    while True:
        while bus.service_frames:
            collector.feed(bus.service_frames.popleft())
        if until is not None and until():
            return
        left = deadline - time.monotonic()
        if left <= 0:
            return
        bus.select(min(left, 0.02))
        bus.recv()  # drains reassembled MAVLink, which select() would otherwise stop at


def scan(bus: mavcan, all_nodes: bool = True, rounds: int = 2) -> dict[bytes, int]:
    """{uid: node id} of every controller that answers a QUERY (NODE_UNASSIGNED if it has none).

    Several rounds, because one QUERY or announcement may be lost on a noisy bus; every
    announcement heard (a node booting, an unassigned node's periodic one) counts too.
    """
    collector = framing.AnnounceCollector()
    for _ in range(rounds):
        bus.send_can(framing.service_query(all_nodes=all_nodes))
        _collect(bus, SCAN_WINDOW, collector)
    return dict(collector.nodes)


def assign(bus: mavcan, uid: bytes, node: int) -> None:
    """Give the controller with this uid node id `node`; returns once it acknowledged."""
    for _ in range(ASSIGN_TRIES):
        collector = framing.AnnounceCollector()
        for frame in framing.service_assign(uid, node):
            bus.send_can(frame)
        _collect(bus, ASSIGN_TIMEOUT, collector, until=lambda: collector.nodes.get(uid) == node)
        if collector.nodes.get(uid) == node:
            return
    raise CanIdentityError(f"controller {uid.hex()} did not take CAN node id {node} "
                           f"({ASSIGN_TRIES} tries); is it on the bus?")


def assign_nodes(connection: str, wanted: Mapping[bytes, int] | None = None,
                 first: int = framing.NODE_FIRST) -> dict[bytes, int]:
    """Scan the bus and give node ids, so that every controller has its own: {uid: node id}.

    wanted: the node id of known uids (the robot file names controllers by uid); they get it,
    and it is kept free for them. Other unassigned controllers, and all but the lowest uid of
    controllers claiming the same id (a cloned parameter set), get the lowest free ids from
    `first`. Raises CanIdentityError when a wanted uid does not answer or ids run out.
    """
    wanted = dict(wanted or {})
    bus = open_bus(connection)
    try:
        found = scan(bus)
        missing = [uid.hex() for uid in wanted if uid not in found]
        if missing:
            raise CanIdentityError(f"no controller with uid {', '.join(missing)} on {connection}")
        final: dict[bytes, int] = {}
        for uid, node in wanted.items():
            if found[uid] != node:
                assign(bus, uid, node)
            final[uid] = node
        taken = set(final.values())
        for uid in sorted(set(found) - set(wanted)):
            node = found[uid]
            if node == framing.NODE_UNASSIGNED or node in taken:
                node = next((n for n in range(first, framing.NODE_LAST + 1) if n not in taken), None)
                if node is None:
                    raise CanIdentityError(f"no free CAN node id left for controller {uid.hex()}")
                assign(bus, uid, node)
            final[uid] = node
            taken.add(node)
        return final
    finally:
        bus.close()
