"""How the flash/scan/chain/param commands pick the robot file, the connections and one controller."""

from __future__ import annotations

import argparse
from typing import Sequence

from tdcr import robot as robot_description
from tdcr import sim
from tdcr.errors import LinkError, UsageError
from tdcr.inventory import FoundController, Inventory
from tdcr.robot import Robot


def add_robot_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--robot", help="robot description TOML or built-in name "
                        "(default: the one the running sim was started with, else prototype)")


def add_connect_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--connect", action="append", default=[], metavar="CONN",
                        help="pymavlink connection string, repeatable (default: the robot file's "
                             "connections, else the running sim)")


def robot_label(args: argparse.Namespace) -> str:
    """The --robot given, else what the running sim runs, else the default robot."""
    if getattr(args, "robot", None):
        return args.robot
    state = sim.read_state() if sim.running_connections() else None
    return state.robot if state is not None else robot_description.DEFAULT_ROBOT


def load(args: argparse.Namespace) -> Robot:
    return robot_description.load_robot(robot_label(args))


def sim_connection(index: int) -> str | None:
    """The running sim's connection for controller `index`, None when it runs no such controller."""
    if not sim.running_connections():
        return None
    for controller in sim.read_state().controllers:
        if controller.index == index:
            return controller.connection
    return None


def connections(robot: Robot | None, explicit: Sequence[str] = ()) -> list[str]:
    """--connect if given; else each controller's connection from the robot file, the running
    sim's for controllers without one (or without a robot file)."""
    if explicit:
        return list(dict.fromkeys(explicit))
    configs = robot.controller_configs() if robot is not None else ()
    if not any(c.connection for c in configs):
        running = sim.running_connections()
        if not running:
            raise LinkError("no connection: give --connect CONN, add `connection = \"...\"` to the robot "
                            "file's [[controllers]], or start the sim with `tdcr sim start`")
        return running
    found = []
    for config in configs:
        connection = config.connection or sim_connection(config.index)
        if connection is None:
            raise LinkError(f"{robot.source}: controller {config.index} has no `connection` and no sim "
                            f"runs it: add one to its [[controllers]] table or `tdcr sim start --robot FILE`")
        found.append(connection)
    return list(dict.fromkeys(found))


def pick(inventory: Inventory, segment: int | None, index: int | None) -> FoundController:
    """The one controller --segment or --controller names (or the only one there is)."""
    if segment is not None:
        matches, what = inventory.of_segment(segment), f"segment {segment}"
    elif index is not None:
        matches, what = inventory.of_index(index), f"controller index {index}"
    else:
        matches, what = inventory.controllers, "the link"
        if len(matches) > 1:
            listing = ", ".join(c.label for c in matches)
            raise UsageError(f"{len(matches)} controllers answer ({listing}): say which with "
                             f"--segment N or --controller K")
    if not matches:
        known = ", ".join(c.label for c in inventory.controllers) or "none"
        raise LinkError(f"no controller answers for {what} (found: {known}); see `tdcr scan`")
    if len(matches) > 1:
        raise LinkError(f"{len(matches)} controllers claim {what}: "
                        + ", ".join(c.label for c in matches) + "; see `tdcr scan`")
    return matches[0]
