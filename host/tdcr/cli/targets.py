"""How the flash/scan/chain/param commands pick the robot file, the connections and one controller."""

from __future__ import annotations

import argparse

from tdcr import connections as connections_of
from tdcr import robot as robot_description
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
    return connections_of.robot_name(getattr(args, "robot", None))


def load(args: argparse.Namespace) -> Robot:
    return robot_description.load_robot(robot_label(args))


def signing_key(args: argparse.Namespace, robot: Robot | None = None) -> bytes | None:
    """The signing key of the robot (given, else --robot, else the sim's or the default robot):
    None when it has none (docs/signing.md)."""
    from tdcr.link import signing

    return signing.key_for(robot if robot is not None else load(args))


sim_connection = connections_of.sim_connection
connections = connections_of.connections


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
