"""`tdcr provision --segment N`: give a board that already runs the firmware its identity and the robot file's parameters."""

from __future__ import annotations

import argparse

from tdcr import provision, sim
from tdcr.can import nodes
from tdcr.cli import targets
from tdcr.errors import LinkError
from tdcr.provision import ProvisionError

HEARTBEAT_TIMEOUT_S = 5.0


EXIT_CODES = """exit status:
  0  provisioned (--dry-run: the board was read, nothing written)
  1  the board speaks another dialect, or does not answer under its new identity after the reboot
  2  bad command line or robot file
  3  no connection, no heartbeat, or a parameter not taken or read back differently"""


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "provision", help="give a flashed board its identity and the robot file's geometry and cable "
                          "mapping (set, read back, save to flash): what `tdcr flash` does after uploading",
        formatter_class=argparse.RawDescriptionHelpFormatter, epilog=EXIT_CODES)
    parser.add_argument("--segment", type=int, required=True, help="segment the board drives (0 = base)")
    parser.add_argument("--connect", metavar="CONN", help="the board's MAVLink connection (default: its "
                        "[[controllers]] connection in the robot file, else the running sim's controller)")
    targets.add_robot_option(parser)
    parser.add_argument("--dry-run", action="store_true",
                        help="read the board and print what would change; write nothing")
    parser.add_argument("--no-reboot", action="store_true",
                        help="never reboot: a new CTRL_INDEX or ACT_COUNT then takes effect at the next power-up")
    parser.add_argument("--timeout", type=float, default=HEARTBEAT_TIMEOUT_S,
                        help=f"seconds to wait for the board's heartbeat (default {HEARTBEAT_TIMEOUT_S:g})")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    robot = targets.load(args)
    config = robot.controller_of(args.segment)
    connection = args.connect or config.connection
    if connection is None:
        connection = targets.sim_connection(config.index)
        if connection is None:
            raise LinkError(f"no connection for controller {config.index} (segment {args.segment}): give --connect "
                            f"CONN (e.g. /dev/ttyACM0,115200), a `connection` in the [[controllers]] table of "
                            f"{robot.source}, or start the sim with `tdcr sim start --robot FILE`")
        running = next(c for c in sim.read_state().controllers if c.index == config.index)
        if running.actuators != config.actuators:
            raise ProvisionError(f"the sim runs controller {config.index} with {running.actuators} actuators, "
                                 f"{robot.source} wants {config.actuators}: restart it with `tdcr sim stop && "
                                 f"tdcr sim start --robot {args.robot or robot.name}`")
    if nodes.is_bus_connection(connection):
        if args.dry_run:
            raise LinkError(f"{connection} names every node of the bus: give the board's own connection "
                            f"(node=N, see `tdcr scan --connect {connection}`) for a dry run")
        connection = provision.connection_on_can_bus(connection)
    report = provision.provision_board(connection, robot, config, args.timeout, allow_reboot=not args.no_reboot,
                                       dry_run=args.dry_run)
    if args.dry_run:
        print(f"dry run: nothing was written ({len(report.changes)} parameter(s) differ)")
    else:
        print(f"segment {args.segment}: controller {config.index} provisioned on {connection}")
    return 0
