"""`tdcr key new|install|show|remove`: the robot's MAVLink 2 signing key (docs/signing.md)."""

from __future__ import annotations

import argparse
import getpass
import os
import pathlib
import stat
import sys

from tdcr.cli import targets
from tdcr.errors import UsageError
from tdcr.link import keying, signing


def register(subparsers) -> None:
    parser = subparsers.add_parser("key", help="the robot's signing key: only hosts holding it can move "
                                   "the robot")
    sub = parser.add_subparsers(dest="key_command", metavar="ACTION", required=True)

    def action(name: str, help_text: str, func, link: bool = False):
        p = sub.add_parser(name, help=help_text)
        targets.add_robot_option(p)
        if link:
            targets.add_connect_option(p)
            p.add_argument("--timeout", type=float, default=3.0,
                           help="seconds to wait for each controller (default 3)")
        p.set_defaults(func=func)
        return p

    new = action("new", "make a new random key for the robot (in its key file, mode 0600)", run_new)
    new.add_argument("--replace", action="store_true",
                     help="replace an existing key (controllers keyed with it then need `tdcr key install "
                          "--old-key`)")
    new.add_argument("--passphrase", action="store_true",
                     help="derive the key from a passphrase read from the terminal (or stdin), as MAVProxy's "
                          "`signing key PASSPHRASE` does, so that MAVProxy can use the same key")
    new.add_argument("--file", type=pathlib.Path,
                     help="write it here instead of the robot's key path (then name it in the robot file's "
                          "signing_key)")
    install = action("install", "install the robot's key on every controller (SETUP_SIGNING)", run_install,
                     link=True)
    install.add_argument("--old-key", type=pathlib.Path, metavar="FILE",
                         help="the key the controllers have now, when it is another one")
    action("show", "where the key is, its id (never the key) and whether it is usable", run_show)
    remove = action("remove", "remove the key from every controller, then delete the key file", run_remove,
                    link=True)
    remove.add_argument("--keep-file", action="store_true", help="leave the key file in place")


def run_new(args: argparse.Namespace) -> int:
    robot = targets.load(args)
    path = args.file if args.file is not None else signing.key_path(robot)
    given = None
    if args.passphrase:
        if sys.stdin.isatty():
            phrase = getpass.getpass("passphrase: ")
            if getpass.getpass("again: ") != phrase:
                raise UsageError("the passphrases differ")
        else:
            phrase = sys.stdin.readline().rstrip("\n")
        given = signing.passphrase_key(phrase)
    key = signing.new_key(path, replace=args.replace, key=given)
    print(f"new signing key {signing.key_id(key)} for {robot.name} in {path} (mode 0600)")
    if args.file is not None and robot.signing_key != path.absolute():
        print(f"name it in the robot file: signing_key = \"{path}\"")
    print("install it on the controllers with `tdcr key install`; every tdcr command then signs, and "
          "the controllers refuse unsigned commands")
    return 0


def _key(args: argparse.Namespace, robot) -> bytes:
    key = signing.key_for(robot)
    if key is None:
        raise UsageError(f"{robot.name} has no signing key ({signing.key_path(robot)} does not exist): make "
                         f"one with `tdcr key new`")
    return key


def run_install(args: argparse.Namespace) -> int:
    robot = targets.load(args)
    key = _key(args, robot)
    old_key = signing.read_key(args.old_key) if args.old_key is not None else None
    connections = targets.connections(robot, args.connect)
    keying.install(connections, key, old_key=old_key, timeout=args.timeout)
    return 0


def run_show(args: argparse.Namespace) -> int:
    robot = targets.load(args)
    path = signing.key_path(robot)
    origin = "the robot file's signing_key" if robot.signing_key is not None else "the default for its name"
    print(f"robot {robot.name}: key file {path} ({origin})")
    if not os.path.lexists(path):
        print("  none: the robot talks unsigned (make a key with `tdcr key new`)")
        return 0
    mode = stat.S_IMODE(os.lstat(path).st_mode)
    key = signing.read_key(path)  # raises with the reason when it is not usable
    print(f"  key id {signing.key_id(key)}, mode {mode:04o}: every command signs with it")
    return 0


def run_remove(args: argparse.Namespace) -> int:
    robot = targets.load(args)
    key = _key(args, robot)
    connections = targets.connections(robot, args.connect)
    keying.remove(connections, key, timeout=args.timeout)
    path = signing.key_path(robot)
    if args.keep_file:
        print(f"{path} kept: move it away, or every command keeps signing (and unkeyed controllers "
              f"refuse signed commands)")
    else:
        path.unlink()
        print(f"deleted {path}: the robot talks unsigned")
    return 0
