"""Installing and removing a robot's signing key on its controllers over the link (SETUP_SIGNING),
each step checked by what the controller then does (docs/signing.md)."""

from __future__ import annotations

import dataclasses
import time
from typing import Callable, Sequence

from tdcr import protocol
from tdcr.errors import LinkError
from tdcr.link import signing
from tdcr.link.channel import Channel
from tdcr.link.heartbeat import send_gcs_heartbeat
from tdcr.link.identity import is_controller

MAV_CMD_REQUEST_MESSAGE = 512
MAV_RESULT_ACCEPTED = 0
MAV_TYPE_GCS = 6


@dataclasses.dataclass
class KeyedController:
    connection: str
    system_id: int
    component_id: int
    was_signed: bool  # its heartbeats were signed before (it had a key, ours or another)

    @property
    def label(self) -> str:
        return f"controller {self.system_id}/{self.component_id} on {self.connection}"


def _is_signed(msg) -> bool:
    return bool(msg.get_header().incompat_flags & 0x01)


def _heartbeats(channel: Channel, timeout: float, settle: float = 0.3) -> dict[tuple[int, int], bool]:
    """(system, component) -> whether its heartbeat was signed, for every controller heard (they
    send one a second)."""
    heard: dict[tuple[int, int], bool] = {}
    with channel.waiter(lambda m: m.get_type() == "HEARTBEAT" and is_controller(m.get_srcComponent())
                        and m.type != MAV_TYPE_GCS) as beats:
        deadline = time.monotonic() + timeout
        next_ping = 0.0
        while time.monotonic() < deadline:
            now = time.monotonic()
            if now >= next_ping:
                # Our heartbeat only (a UDP controller learns where to answer from it): a request
                # for theirs would be a command, refused and counted when it goes unsigned.
                send_gcs_heartbeat(channel)
                next_ping = now + 0.5
            msg = beats.get(min(deadline, next_ping) - now)
            if msg is not None:
                key = (msg.get_srcSystem(), msg.get_srcComponent())
                if key not in heard:
                    deadline = min(deadline, time.monotonic() + settle)
                heard[key] = _is_signed(msg)
    return heard


def _send_setup(connection: str, c: "KeyedController", sender_key: bytes | None, key: bytes,
                timestamp: int, timeout: float) -> None:
    """One SETUP_SIGNING to c, signed with sender_key (None: unsigned)."""
    channel = Channel(connection, signing_key=sender_key)
    try:
        if sender_key is not None:
            _heartbeats(channel, timeout)  # take up its timestamp before sending
        channel.send("setup_signing", c.system_id, c.component_id, list(key), timestamp)
        time.sleep(0.2)
    finally:
        channel.close()


def _reports(connection: str, c: "KeyedController", key: bytes | None, timeout: float) -> int | None:
    channel = Channel(connection, signing_key=key)
    try:
        return _status_signing(channel, c.system_id, c.component_id, timeout)
    finally:
        channel.close()


ATTEMPTS = 3  # SETUP_SIGNING has no answer in MAVLink: sent again only when the check says it did not take


def _status_signing(channel: Channel, system: int, component: int, timeout: float) -> int | None:
    """TDCR_CONTROLLER_STATUS.signing of a controller asked over channel; None when it did not
    take the request (an unsigned or wrongly signed one is refused) or never answered."""
    msg_id = protocol.MAVLINK_MSG_ID_TDCR_CONTROLLER_STATUS
    deadline = time.monotonic() + timeout
    with channel.waiter(lambda m: m.get_srcSystem() == system and m.get_srcComponent() == component
                        and m.get_type() in ("COMMAND_ACK", "TDCR_CONTROLLER_STATUS")) as replies:
        while time.monotonic() < deadline:
            channel.send("command_long", system, component, MAV_CMD_REQUEST_MESSAGE, 0, msg_id,
                         0, 0, 0, 0, 0, 0)
            retry = time.monotonic() + 0.5
            accepted = False
            while time.monotonic() < min(retry, deadline):
                msg = replies.get(min(retry, deadline) - time.monotonic())
                if msg is None:
                    continue
                if msg.get_type() == "COMMAND_ACK" and msg.command == MAV_CMD_REQUEST_MESSAGE:
                    if msg.result != MAV_RESULT_ACCEPTED:
                        return None
                    accepted = True
                elif msg.get_type() == "TDCR_CONTROLLER_STATUS":
                    return int(getattr(msg, "signing", 0) or 0)
            if accepted:
                continue
    return None


def _controllers(connections: Sequence[str], timeout: float) -> list[KeyedController]:
    found = []
    for connection in connections:
        channel = Channel(connection)  # unsigned: it hears signed and unsigned heartbeats alike
        try:
            for (system, component), signed in _heartbeats(channel, timeout).items():
                found.append(KeyedController(connection, system, component, signed))
        finally:
            channel.close()
    if not found:
        raise LinkError(f"no controller heartbeat on {', '.join(connections)} within {timeout:g} s: "
                        f"check the connections (or `tdcr sim status`)")
    return found


def install(connections: Sequence[str], key: bytes, old_key: bytes | None = None, timeout: float = 3.0,
            say: Callable[[str], None] = print) -> list[KeyedController]:
    """Install key on every controller that answers on connections. One without a key takes it
    unsigned; one with a key needs the request signed with that key: old_key (default: key itself,
    which then re-installs it). Checked afterwards: each controller must take a request signed with
    key and report a key. Raises LinkError naming the controllers that did not."""
    controllers = _controllers(connections, timeout)
    failed = []
    for c in controllers:
        sender_key = (old_key or key) if c.was_signed else None
        for _ in range(ATTEMPTS):
            _send_setup(c.connection, c, sender_key, key, signing.next_timestamp(key), timeout)
            if _reports(c.connection, c, key, timeout) == 1:
                say(f"{c.label}: key {signing.key_id(key)} installed, unsigned commands refused")
                break
        else:
            failed.append(c)
    if failed:
        hint = ("it has a key of its own: give it with --old-key FILE, or wipe it over its USB serial port "
                "(docs/signing.md)") if any(c.was_signed for c in failed) else "is it disarmed?"
        raise LinkError("the key did not take on " + ", ".join(c.label for c in failed) + f": {hint}")
    return controllers


def remove(connections: Sequence[str], key: bytes, timeout: float = 3.0,
           say: Callable[[str], None] = print) -> list[KeyedController]:
    """Remove the key from every controller on connections (SETUP_SIGNING with an all-zero key,
    signed with key); checked: each must then take an unsigned request and report no key."""
    controllers = _controllers(connections, timeout)
    failed = []
    for c in controllers:
        for attempt in range(ATTEMPTS):
            if c.was_signed or attempt > 0:
                _send_setup(c.connection, c, key, bytes(signing.KEY_BYTES), 0, timeout)
            if _reports(c.connection, c, None, timeout) == 0:
                say(f"{c.label}: no key, unsigned commands taken")
                break
        else:
            failed.append(c)
    if failed:
        raise LinkError("the key was not removed from " + ", ".join(c.label for c in failed) +
                        ": they have another key (or are armed); wipe them over their USB serial port "
                        "(docs/signing.md)")
    return controllers
