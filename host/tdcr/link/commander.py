"""One commander per robot, seen from the host: who drives a controller, and a refusal that says so.

A controller takes arm, setpoint, homing and parameter commands only from the host (MAVLink
system and component id) that armed it or started its homing, until it leaves ARMED / HOMING;
e-stop and reads are open to all (docs/protocol.md, "One commander"). When another host drives
it, the controller refuses with MAV_RESULT_DENIED and a STATUSTEXT "... driven by host S/C";
this module turns that into an error naming the commander and what to do.
"""

from __future__ import annotations

import re

from tdcr.errors import CommandError
from tdcr.link.commands import CommandDenied

_DRIVEN_BY = re.compile(r"driven by (?:host )?(\d+)/(\d+)")


class DrivenByAnotherHost(CommandDenied):
    """The controller is armed (or homing) by another host, which alone may command it now."""

    def __init__(self, message: str, system: int, component: int, command: int = 0,
                 result: int | None = None, reasons: tuple[str, ...] = ()):
        super().__init__(message, command=command, result=result, reasons=reasons)
        self.system = system
        self.component = component


def commander_in(reasons: tuple[str, ...]) -> tuple[int, int] | None:
    """(system, component) of the commander a refusal's STATUSTEXTs name, if they name one."""
    for text in reasons:
        found = _DRIVEN_BY.search(text)
        if found:
            return int(found.group(1)), int(found.group(2))
    return None


def explain(exc: CommandError, who: str) -> CommandError:
    """exc as a DrivenByAnotherHost when the controller said another host drives it, else exc."""
    commander = commander_in(getattr(exc, "reasons", ()))
    if commander is None:
        return exc
    system, component = commander
    message = (f"{who} is driven by another host, system {system} component {component} (another "
               f"`tdcr` process or a ground station armed it or started its homing), and takes "
               f"commands only from it until it disarms: wait for that one to finish, or stop the "
               f"robot with `tdcr estop` (accepted from anyone)")
    return DrivenByAnotherHost(message, system, component, command=exc.command, result=exc.result,
                               reasons=exc.reasons)


def commander_of(status) -> tuple[int, int] | None:
    """The commander a TDCR_CONTROLLER_STATUS record names, None when nobody drives."""
    system = getattr(status, "commander_system", 0)
    component = getattr(status, "commander_component", 0)
    return (system, component) if system or component else None
