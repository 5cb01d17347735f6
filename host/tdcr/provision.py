"""Provisioning: the identity, geometry and cable-mapping parameters a controller needs, set, verified and saved.

provision() gives one controller its parameters (used by the sim launcher, and by `tdcr chain
verify` through differences()); provision_board() finds the board on a connection first and
reboots it when its new controller index needs that (`tdcr provision`, and `tdcr flash` after
uploading). The values come from the robot description only (docs/robot.md says which and why),
in the firmware's units: mm, mm/s, degrees.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

from typing import Callable

from tdcr.errors import LinkError, ParamError, RobotFileError, TdcrError
from tdcr.link import Param, ParamClient
from tdcr.robot import TENDONS_PER_CONTROLLER_SEGMENT, ControllerConfig, Robot

# Parameters the firmware reads at boot only (PARAM_FLAG_REBOOT in firmware/core/params.h).
REBOOT_PARAMS = frozenset({"CTRL_INDEX", "ACT_COUNT"})
IDENTITY_PARAMS = ("CTRL_INDEX", "SEG_INDEX", "ACT_COUNT")


@dataclass(frozen=True)
class Change:
    """One parameter whose value differs from what the robot description asks."""

    name: str
    old: float | int | None  # None: the controller has no such parameter
    new: float | int

    def __str__(self) -> str:
        return f"{self.name}: {format_value(self.old)} -> {format_value(self.new)}"


@dataclass(frozen=True)
class Report:
    """What provision() did to one controller."""

    controller: int  # CTRL_INDEX it was given
    segments: tuple[int, ...]
    changes: tuple[Change, ...]  # what was (or, in a dry run, would be) set
    verified: int  # parameters read back equal to the description
    saved: bool  # stored in flash with MAV_CMD_PREFLIGHT_STORAGE
    dry_run: bool = False

    @property
    def reboot_needed(self) -> tuple[str, ...]:
        """Changed parameters that only take effect after a reboot."""
        return tuple(c.name for c in self.changes if c.name in REBOOT_PARAMS)

    def lines(self) -> list[str]:
        segs = ", ".join(map(str, self.segments))
        head = f"controller {self.controller} (segment{'s' if len(self.segments) > 1 else ''} {segs}):"
        if not self.changes:
            saved = ", saved to flash" if self.saved else ""
            return [f"{head} all {self.verified} parameters already as the robot file says{saved}"]
        verb = "would set" if self.dry_run else "set"
        out = [f"{head} {verb} {len(self.changes)} parameter(s)"]
        out += [f"  {change}" for change in self.changes]
        if not self.dry_run:
            out.append(f"  read back {self.verified} parameters: all as the robot file says")
            out.append("  saved to flash (no reboot)" if self.saved else "  NOT saved: lost at the next reboot "
                       "(`tdcr param save`)")
        if self.reboot_needed:
            out.append(f"  {', '.join(self.reboot_needed)} take effect after a reboot")
        return out


def controller_parameters(robot: Robot, config: ControllerConfig | int) -> dict[str, float | int]:
    """Every parameter value controller `config` (or its index) of the robot needs, by name.

    Raises RobotFileError when the robot cannot be driven by that board (wrong tendon count).
    """
    if isinstance(config, int):
        configs = robot.controller_configs()
        if not 0 <= config < len(configs):
            raise RobotFileError(f"{robot.source}: no controller {config} (controllers 0..{len(configs) - 1})")
        config = configs[config]
    act = robot.actuator
    stroke_mm = act.stroke * 1e3
    values: dict[str, float | int] = {
        "CTRL_INDEX": config.index,
        "SEG_INDEX": config.segments[0],
        "ACT_COUNT": config.actuators,
        "STROKE_MIN": 0.0,
        "STROKE_MAX": stroke_mm,
        # The firmware refuses SPEED_MAX above SPEED_RATED: the rating first.
        "SPEED_RATED": act.max_speed * 1e3,
        "SPEED_MAX": act.max_speed * 1e3,
    }
    # The boards get the file's [[segments]] as written; a [calibration] is the host's alone
    # (docs/robot.md), so a calibrated file provisions exactly as its nominal one.
    segments = robot.nominal_segments
    for j, k in enumerate(config.segments):
        seg = segments[k]
        if seg.tendon_count != TENDONS_PER_CONTROLLER_SEGMENT:
            raise RobotFileError(f"{robot.source}: segment {k} has {seg.tendon_count} tendons; a controller "
                                 f"drives {TENDONS_PER_CONTROLLER_SEGMENT} per segment")
        values[f"SEG{j + 1}_LENGTH"] = seg.length * 1e3
        values[f"SEG{j + 1}_RADIUS"] = seg.tendon_radius * 1e3
        for t, angle in enumerate(seg.tendon_angles):
            # The firmware keeps -360..360; the same angle wrapped to 0..360 always fits.
            values[f"SEG{j + 1}_ANG{t + 1}"] = math.degrees(angle) % 360.0
        values[f"SEG{j + 1}_SECTIONS"] = seg.sections
        # A cable ending at segment k runs straight through segments 0..k at home.
        straight_mm = sum(s.length for s in segments[:k + 1]) * 1e3
        for t in range(TENDONS_PER_CONTROLLER_SEGMENT):
            n = j * TENDONS_PER_CONTROLLER_SEGMENT + t + 1
            # Firmware: cable = CABLE0 + sign * position, position 0 at the retracted end stop;
            # at position home_position the cable has its straight length (docs/robot.md).
            if config.cable_pull == "retract":
                values[f"ACT{n}_REV"] = 0
                values[f"ACT{n}_CABLE0"] = straight_mm - act.home_position * 1e3
            else:
                values[f"ACT{n}_REV"] = 1
                values[f"ACT{n}_CABLE0"] = straight_mm + act.home_position * 1e3
            values[f"ACT{n}_HOME"] = straight_mm
            if config.encoder_reversed is not None:
                values[f"ACT{n}_ENC_REV"] = int(config.encoder_reversed[n - 1])
    return values


def _float32(value: float) -> float:
    return struct.unpack("<f", struct.pack("<f", float(value)))[0]


def same_value(current: float | int, wanted: float | int) -> bool:
    """Equal as the controller stores them (32-bit floats)."""
    return _float32(current) == _float32(wanted)


def format_value(value: float | int | None) -> str:
    if value is None:
        return "(missing)"
    if isinstance(value, int):
        return str(value)
    return f"{_float32(value):.6g}"


def differences(current: dict[str, Param], wanted: dict[str, float | int]) -> list[Change]:
    """The wanted values a parameter listing does not have, in the order of `wanted`."""
    changes = []
    for name, value in wanted.items():
        param = current.get(name)
        if param is None or not same_value(param.value, value):
            changes.append(Change(name, None if param is None else param.value, value))
    return changes


def _order(changes: list[Change]) -> list[Change]:
    # SEG_INDEX last: until a board has its whole configuration it stays unassigned, so an
    # interrupted provisioning never leaves a half-configured board claiming a segment.
    return sorted(changes, key=lambda c: c.name == "SEG_INDEX")


def _set_all(params: ParamClient, changes: list[Change], current: dict[str, Param]) -> None:
    """Set every change. The firmware refuses a write that breaks a cross-check with the values it
    has (STROKE_MIN < STROKE_MAX, SPEED_MAX <= SPEED_RATED, ...), which depends on the order: a
    refused one is tried again after the others, as long as a pass makes progress. SEG_INDEX
    stays last (see _order): only a board with everything else set claims its segment."""
    pending = [change for change in changes if change.name != "SEG_INDEX"]
    last = [change for change in changes if change.name == "SEG_INDEX"]
    while pending or last:
        if not pending:
            pending, last = last, []
        refused: list[tuple[Change, ParamError]] = []
        for change in pending:
            try:
                params.set(change.name, change.new, current[change.name].type)
            except ParamError as exc:
                refused.append((change, exc))
        if len(refused) == len(pending):
            exc = refused[0][1]
            raise ParamError(f"{exc} (parameters of the stroke, cable mapping, limits and segment "
                             f"index only change while disarmed, and the controller refuses values "
                             f"that break its cross-checks: see its STATUSTEXT, `tdcr status`)") from None
        pending = [change for change, _ in refused]


def provision(params: ParamClient, robot: Robot, config: ControllerConfig | int, save: bool = True,
              dry_run: bool = False) -> Report:
    """Give one controller everything the robot description says it needs.

    Reads every parameter, sets those that differ, reads them all back and compares, then saves
    them to flash (MAV_CMD_PREFLIGHT_STORAGE) unless save=False. Never reboots: CTRL_INDEX and
    ACT_COUNT changes take effect at the next reboot (Report.reboot_needed says which); the
    segment index, geometry and cable mapping take effect at once. The controller must be
    disarmed. Raises ParamError when a value is not taken or does not read back.
    """
    if isinstance(config, int):
        config = robot.controller_configs()[config]
    wanted = controller_parameters(robot, config)
    current = params.list()
    missing = [name for name in wanted if name not in current]
    if missing:
        raise ParamError(f"{params.who} has no parameter {', '.join(missing[:4])}"
                         f"{' ...' if len(missing) > 4 else ''}: its firmware is older than this host "
                         f"(reflash it with `tdcr flash --segment {config.segments[0]}`)")
    changes = _order(differences(current, wanted))
    if dry_run:
        # Read, not written: the parameters that already have the robot file's values.
        return Report(config.index, config.segments, tuple(changes), len(wanted) - len(changes), False,
                      dry_run=True)
    _set_all(params, changes, current)
    after = params.list() if changes else current
    wrong = differences(after, wanted)
    if wrong:
        raise ParamError(f"{params.who}: read back after setting, {len(wrong)} parameter(s) differ: "
                         + "; ".join(str(c) for c in wrong[:4]))
    if save:
        # Even with nothing changed: values set earlier without a save would be lost at reboot.
        params.save()
    return Report(config.index, config.segments, tuple(changes), len(wanted), save)


# -- a board on a connection -------------------------------------------------------------------

MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN = 246


class ProvisionError(TdcrError):
    """The board found is not one this host can give an identity (another dialect, no answer after a reboot)."""


def _board_on(found, config: ControllerConfig):
    """The board to provision on a link: the only one there, else the unassigned one or ours."""
    boards = found.controllers
    if len(boards) > 1:
        boards = [c for c in boards if c.unassigned or c.index is None] or \
                 [c for c in boards if c.index == config.index]
    if not boards:
        raise LinkError(f"no heartbeat on {', '.join(c.connection for c in found.channels)}: is the board "
                        f"powered and is this its MAVLink port?")
    if len(boards) > 1:
        raise LinkError(f"{len(boards)} candidate boards answer ({', '.join(c.label for c in boards)}): "
                        f"connect only the board to provision")
    board = boards[0]
    if board.identity_error:
        raise LinkError(board.identity_error)
    return board


def provision_board(connection: str, robot: Robot, config: ControllerConfig, timeout: float,
                    allow_reboot: bool, dry_run: bool = False,
                    say: Callable[[str], None] = print) -> Report:
    """Find the one board to provision on `connection` and give it controller `config`'s
    parameters (provision()); with allow_reboot, reboot it once when CTRL_INDEX or ACT_COUNT
    changed and check that it answers under its new identity. `say` gets each line of progress."""
    from tdcr import inventory  # the survey's link stack; the parameter maths above needs none of it

    from tdcr.link import keying, signing

    key = signing.key_for(robot)
    if key is not None and not dry_run:
        # The robot's board gets the robot's key as it gets its identity (a new board has none;
        # one that has it keeps it; one with another key is refused, naming --old-key).
        keying.install([connection], key, timeout=timeout, say=lambda line: say(f"signing: {line}"))
    with inventory.survey([connection], timeout=timeout, signing_key=key) as found:
        board = _board_on(found, config)
        if board.dialect_ok is False:
            raise ProvisionError(f"{board.label} speaks another dialect: it runs firmware built from another "
                                 f"protocol/tdcr.xml; flash it with this version (`tdcr flash --segment "
                                 f"{config.segments[0]}`)")
        info = board.segments[0]
        say(f"found {board.label}: {'unassigned' if board.unassigned else 'segments ' + ','.join(map(str, board.segment_numbers))}, "
            f"board {info.board}, firmware {info.firmware_version_text}")
        report = provision(board.params(), robot, config, dry_run=dry_run)
        for line in report.lines():
            say(line)
        # A sim board takes CTRL_INDEX and ACT_COUNT from its command line, not from a reboot.
        reboot = bool(report.reboot_needed) and allow_reboot and not dry_run and not board.is_sim
        if reboot:
            board.commands().send(MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, [1])
            say(f"rebooted it so that {', '.join(report.reboot_needed)} take effect")
        elif report.reboot_needed and board.is_sim and not dry_run:
            say(f"  a sim board takes {', '.join(report.reboot_needed)} from `tdcr sim start`: restart the sim "
                f"for this robot file")
    if reboot:
        with inventory.survey([connection], timeout=timeout, signing_key=key) as found:
            mine = found.of_index(config.index)
            if len(mine) != 1 or mine[0].segment_numbers != config.segments:
                raise ProvisionError(f"after the reboot controller {config.index} does not answer on {connection} "
                                     f"with segments {config.segments}; run `tdcr scan --connect {connection}`")
    return report


def connection_on_can_bus(bus: str, say: Callable[[str], None] = print) -> str:
    """The connection of the one board to provision on a CAN bus (node=all): the one without a
    node id, which gets the lowest free one (kept in its flash) so it can be provisioned over
    MAVLink; on a bus of one board, that board."""
    from tdcr.can import framing, nodes  # python-can only for CAN

    handle = nodes.open_bus(bus)
    try:
        found = nodes.scan(handle)
    finally:
        handle.close()
    fresh = [uid for uid, node in found.items() if node == framing.NODE_UNASSIGNED]
    if len(fresh) > 1:
        raise ProvisionError(f"{len(fresh)} boards without a CAN node id on {bus} ({', '.join(u.hex() for u in fresh)}): "
                             f"have only one of them new on the bus, or give ids with "
                             f"`tdcr scan --connect {bus} --assign` and pass --connect {bus.replace('node=all', 'node=N')}")
    if not fresh:
        if len(found) == 1:  # reflashing a board that kept its node id
            return nodes.node_connection(bus, next(iter(found.values())))
        raise ProvisionError(f"every board on {bus} already has a node id, so which one is meant is unknown: "
                             f"pass its own connection, e.g. --connect {bus.replace('node=all', 'node=N')} "
                             f"(`tdcr scan --connect {bus}` lists them)")
    node = nodes.assign_nodes(bus)[fresh[0]]
    say(f"gave the new board (uid {fresh[0].hex()}) CAN node id {node}")
    return nodes.node_connection(bus, node)
