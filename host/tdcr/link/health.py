"""A controller's health as people read it: faults with their remedies, link losses, who drives it.

Everything comes from the dialect (fault names and remedies are the XML's descriptions) and from
TDCR_CONTROLLER_STATUS; `tdcr status` prints these lines and puts the dicts in its --json.
"""

from __future__ import annotations

from tdcr import protocol
from tdcr.link import commander as commander_rule
from tdcr.link.host_identity import describe

# TDCR_CONTROLLER_STATUS fields of the loss accounting, in the order they are shown.
LOSS_FIELDS = (("rx_crc_errors", "bad CRC"), ("rx_parser_drops", "parser drops"),
               ("rx_overruns", "serial overruns"), ("can_errors", "CAN errors"),
               ("events_dropped", "dropped messages"), ("tx_dropped", "telemetry not sent"))


def losses(status) -> dict | None:
    """The controller's loss counters since boot, None without a status."""
    if status is None:
        return None
    return {field: getattr(status, field, 0) for field, _ in LOSS_FIELDS}


def loss_line(counts: dict | None) -> str:
    if counts is None:
        return "link losses: no TDCR_CONTROLLER_STATUS received"
    parts = [f"{label} {counts[field]}" for field, label in LOSS_FIELDS]
    verdict = "none" if not any(counts.values()) else "since boot"
    return f"link losses ({verdict}): " + ", ".join(parts)


def signing(status) -> dict | None:
    """The controller's signing state by its status: {"keyed", "unsigned_refused",
    "signature_refused"} (frames refused since boot), None without a status."""
    if status is None:
        return None
    return {"keyed": bool(getattr(status, "signing", 0)),
            "unsigned_refused": getattr(status, "rx_unsigned_refused", 0),
            "signature_refused": getattr(status, "rx_signature_refused", 0)}


def signing_line(state: dict | None) -> str:
    if state is None:
        return "signing: no TDCR_CONTROLLER_STATUS received"
    head = ("signing: key installed, unsigned commands refused" if state["keyed"]
            else "signing: no key, unsigned commands taken (`tdcr key new`, `tdcr key install`)")
    return (f"{head}; refused since boot: {state['unsigned_refused']} unsigned, "
            f"{state['signature_refused']} with a bad, replayed or too old signature")


def fault_remedies(flags: int) -> list[str]:
    """One line per fault bit set: its name and the XML's description (what it means, the remedy)."""
    lines = []
    for bit in range(32):
        if flags >> bit & 1:
            name = protocol.fault_names(1 << bit)[0]
            lines.append(f"{name}: {protocol.fault_help(1 << bit)}")
    return lines


def commander(status) -> dict | None:
    """Who drives the controller by its status: {"system", "component", "text"}, None if nobody."""
    found = commander_rule.commander_of(status)
    if found is None:
        return None
    system, component = found
    return {"system": system, "component": component, "text": describe(system, component)}
