"""COMMAND_LONG client: send a command to one component, retry until COMMAND_ACK, turn refusals into errors."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Sequence

from tdcr.errors import CommandError
from tdcr.link.channel import Channel

# MAV_RESULT values (common.xml); spelled out so messages can name them without the dialect.
MAV_RESULT_ACCEPTED = 0
MAV_RESULT_TEMPORARILY_REJECTED = 1
MAV_RESULT_DENIED = 2
MAV_RESULT_UNSUPPORTED = 3
MAV_RESULT_FAILED = 4
MAV_RESULT_IN_PROGRESS = 5
MAV_RESULT_CANCELLED = 6

_RESULT_MEANING = {
    MAV_RESULT_TEMPORARILY_REJECTED: "temporarily rejected (not possible in the controller's present state)",
    MAV_RESULT_DENIED: "denied (invalid parameters or not allowed)",
    MAV_RESULT_UNSUPPORTED: "unsupported (the firmware does not know this command)",
    MAV_RESULT_FAILED: "failed (accepted but could not be carried out)",
    MAV_RESULT_CANCELLED: "cancelled",
}


class CommandRejected(CommandError):
    """MAV_RESULT_TEMPORARILY_REJECTED: try again once the controller's state allows it."""


class CommandDenied(CommandError):
    """MAV_RESULT_DENIED."""


class CommandUnsupported(CommandError):
    """MAV_RESULT_UNSUPPORTED."""


class CommandFailed(CommandError):
    """MAV_RESULT_FAILED or CANCELLED."""


class CommandTimeout(CommandError):
    """No COMMAND_ACK after every retry."""


_RESULT_ERROR = {
    MAV_RESULT_TEMPORARILY_REJECTED: CommandRejected,
    MAV_RESULT_DENIED: CommandDenied,
    MAV_RESULT_UNSUPPORTED: CommandUnsupported,
    MAV_RESULT_FAILED: CommandFailed,
    MAV_RESULT_CANCELLED: CommandFailed,
}


@dataclass(frozen=True)
class CommandAck:
    command: int
    result: int
    progress: int
    result_param2: int


def command_name(dialect, command: int) -> str:
    entry = dialect.enums["MAV_CMD"].get(command)
    return entry.name if entry else f"command {command}"


def result_name(dialect, result: int) -> str:
    entry = dialect.enums["MAV_RESULT"].get(result)
    return entry.name if entry else f"MAV_RESULT {result}"


MAV_SEVERITY_WARNING = 4
MAVLINK_IFLAG_SIGNED = 0x01  # MAVLink 2 incompat flag: the frame carries a signature block


class CommandClient:
    """Commands to one component (a segment controller) over a channel.

    Only COMMAND_ACKs addressed to this host count (several hosts may share a link and see each
    other's), and a refusal carries the reasons the controller gave in STATUSTEXT (warnings or
    worse from that component since the command was sent; the firmware sends them before the
    ACK)."""

    def __init__(self, channel: Channel, target_system: int, target_component: int,
                 timeout: float = 0.5, retries: int = 3, who: str | None = None):
        self.channel = channel
        self.target_system = target_system
        self.target_component = target_component
        self.timeout = timeout  # s to wait for an ACK per attempt
        self.retries = retries  # attempts after the first
        self.who = who or f"component {target_component}"

    def _for_us(self, msg) -> bool:
        """An ACK addressed to this host (or to nobody in particular, as some firmware sends)."""
        system = getattr(msg, "target_system", 0)
        component = getattr(msg, "target_component", 0)
        ours = (getattr(self.channel, "source_system", system), getattr(self.channel, "source_component", component))
        return (system, component) in ((0, 0), ours)

    def _is_ack(self, command: int):
        def accept(msg) -> bool:
            return (msg.get_type() == "COMMAND_ACK" and msg.command == command
                    and msg.get_srcSystem() == self.target_system
                    and msg.get_srcComponent() == self.target_component and self._for_us(msg))
        return accept

    def _is_reason(self, msg) -> bool:
        return (msg.get_type() == "STATUSTEXT" and msg.severity <= MAV_SEVERITY_WARNING
                and msg.get_srcSystem() == self.target_system
                and msg.get_srcComponent() == self.target_component)

    def send_nowait(self, command: int, params: Sequence[float] = ()) -> None:
        """Send once without waiting for the ACK (for stopping many controllers at the same moment)."""
        values = list(params) + [0.0] * (7 - len(params))
        self.channel.send("command_long", self.target_system, self.target_component, command, 0, *values)

    def send(self, command: int, params: Sequence[float] = (), timeout: float | None = None,
             retries: int | None = None, in_progress_timeout: float = 5.0,
             started_is_done: bool = False) -> CommandAck:
        """Send and wait for the ACK; returns it when ACCEPTED, raises a CommandError subclass otherwise.

        Retries re-send with an incremented `confirmation`, as the command protocol says, so a
        controller can tell a retry from a new command. MAV_RESULT_IN_PROGRESS extends the wait
        (up to in_progress_timeout) instead of re-sending; with started_is_done (commands whose
        ACCEPTED means "started", like homing) it is success: a retry found the operation that
        the first try started running.
        """
        if len(params) > 7:
            raise ValueError("COMMAND_LONG has 7 parameters")
        timeout = self.timeout if timeout is None else timeout
        retries = self.retries if retries is None else retries
        values = [float(p) for p in params] + [0.0] * (7 - len(params))
        name = command_name(self.channel.dialect, command)
        with self.channel.waiter(self._is_ack(command)) as acks, \
                self.channel.waiter(self._is_reason) as reasons:
            for confirmation in range(retries + 1):
                self.channel.send("command_long", self.target_system, self.target_component,
                                  command, confirmation, *values)
                deadline = time.monotonic() + timeout
                while True:
                    ack = acks.get(deadline - time.monotonic())
                    if ack is None:
                        break  # retry
                    if ack.result == MAV_RESULT_IN_PROGRESS:
                        if started_is_done:
                            return CommandAck(ack.command, ack.result, getattr(ack, "progress", 0),
                                              getattr(ack, "result_param2", 0))
                        deadline = time.monotonic() + in_progress_timeout
                        continue
                    return self._finish(name, command, ack, reasons)
        raise CommandTimeout(
            f"{self.who}: no COMMAND_ACK for {name} after {retries + 1} tries "
            f"({timeout:g} s each) on {self.channel.connection}: is the controller powered and connected?",
            command=command)

    def _finish(self, name: str, command: int, ack, reasons) -> CommandAck:
        result = CommandAck(ack.command, ack.result, getattr(ack, "progress", 0),
                            getattr(ack, "result_param2", 0))
        if ack.result == MAV_RESULT_ACCEPTED:
            return result
        error = _RESULT_ERROR.get(ack.result, CommandFailed)
        meaning = _RESULT_MEANING.get(ack.result, result_name(self.channel.dialect, ack.result))
        texts = []
        while (msg := reasons.get(0.0)) is not None:
            text = msg.text.decode("utf-8", "replace") if isinstance(msg.text, bytes) else msg.text
            if text.rstrip("\0") and text.rstrip("\0") not in texts:
                texts.append(text.rstrip("\0"))
        said = f": the controller says \"{'; '.join(texts)}\"" if texts else ""
        # A keyed controller signs every frame: the ACK's header says so even to a link without
        # the key (pymavlink then cannot check the signature, but the flag is in the frame).
        header = getattr(ack, "_header", None)
        signed = bool(getattr(header, "incompat_flags", 0) & MAVLINK_IFLAG_SIGNED)
        raise error(f"{self.who}: {name} {meaning}{said}", command=command, result=ack.result,
                    reasons=tuple(texts), signed_reply=signed)
