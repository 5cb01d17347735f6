"""`tdcr flash --segment N`: build and upload the firmware (or, with --env sim, the sim binary), then give the board its identity."""

from __future__ import annotations

import argparse
import configparser
import os
import pathlib
import shlex
import shutil
import subprocess
import sys
from dataclasses import dataclass, field

from tdcr import inventory, provision, sim
from tdcr.can import framing, nodes
from tdcr.cli import targets
from tdcr.errors import LinkError, TdcrError, UsageError
from tdcr.robot import ControllerConfig, Robot

REPO = pathlib.Path(__file__).resolve().parents[3]
NOT_FLASHABLE = {"native": "the unit-test build of the core",
                 "qemu": "the image for QEMU's netduinoplus2 (plant simulated inside; run by make qemu-test)"}
FLASH_ADDRESS = "0x08000000"  # STM32 internal flash, where the image is linked
HEARTBEAT_TIMEOUT_S = 15.0  # a board that was just flashed boots within a few seconds


class FlashError(TdcrError):
    """Building, uploading or reaching a freshly flashed board failed."""


@dataclass(frozen=True)
class Command:
    """One program run, with the environment variables it needs beyond ours."""

    argv: tuple[str, ...]
    env: dict = field(default_factory=dict)

    def __str__(self) -> str:
        prefix = "".join(f"{key}={shlex.quote(value)} " for key, value in self.env.items())
        return prefix + shlex.join(self.argv)


def register(subparsers) -> None:
    parser = subparsers.add_parser("flash", help="build and upload a segment controller's firmware and "
                                   "give the board its identity (segment, actuators, geometry)")
    parser.add_argument("--segment", type=int, required=True, help="segment the board drives (0 = base)")
    parser.add_argument("--env", help="PlatformIO env (default: the only board env in platformio.ini; "
                        "`sim` for SITL)")
    parser.add_argument("--port", help="upload port (passed to `pio run --upload-port`)")
    parser.add_argument("--connect", metavar="CONN", help="the board's MAVLink connection once flashed "
                        "(default: its [[controllers]] connection in the robot file)")
    targets.add_robot_option(parser)
    parser.add_argument("--project-dir", default=str(REPO), help="PlatformIO project (default: this checkout)")
    parser.add_argument("--dry-run", action="store_true", help="print the exact commands, run nothing")
    parser.add_argument("--timeout", type=float, default=HEARTBEAT_TIMEOUT_S,
                        help=f"seconds to wait for the board's heartbeat (default {HEARTBEAT_TIMEOUT_S:g})")
    parser.set_defaults(func=run)


# -- build and upload --------------------------------------------------------------------------

def find_pio() -> str | None:
    """PlatformIO's `pio`: on PATH, else next to this Python (the project's virtualenv)."""
    found = shutil.which("pio")
    if found:
        return found
    sibling = pathlib.Path(sys.executable).with_name("pio")
    return str(sibling) if sibling.is_file() else None


def project_envs(project: pathlib.Path) -> list[str]:
    ini = configparser.ConfigParser(interpolation=None)
    if not ini.read(project / "platformio.ini"):
        raise UsageError(f"{project}: no platformio.ini")
    return [name[4:] for name in ini.sections() if name.startswith("env:")]


def choose_env(requested: str | None, project: pathlib.Path) -> str:
    envs = project_envs(project)
    boards = [e for e in envs if e not in NOT_FLASHABLE and e != sim.SIM_ENV]
    if requested is None:
        if len(boards) != 1:
            listing = ", ".join(boards) or "platformio.ini has no board env yet"
            raise UsageError(f"say which env to flash with --env ({listing}; `--env sim` for SITL)")
        return boards[0]
    if requested in NOT_FLASHABLE:
        raise UsageError(f"--env {requested} is {NOT_FLASHABLE[requested]}, nothing to flash; "
                         f"boards: {', '.join(boards) or 'none yet'}, or `--env sim`")
    if requested not in envs:
        raise UsageError(f"--env {requested}: not in {project / 'platformio.ini'} (envs: {', '.join(envs)})")
    return requested


def pio_commands(pio: str, env: str, project: pathlib.Path, upload: bool, port: str | None) -> list[Command]:
    """Prepare the offline core (unless PIO_ONLINE=1), then `pio run` (with upload)."""
    commands = []
    extra = {}
    if os.environ.get("PIO_ONLINE") != "1":
        extra = {"PLATFORMIO_CORE_DIR": os.environ.get("PLATFORMIO_CORE_DIR", str(REPO / ".pio-core"))}
        commands.append(Command((sys.executable, str(REPO / "tools" / "pio_offline.py")), extra))
    argv = [pio, "run", "-d", str(project), "-e", env]
    if upload:
        argv += ["-t", "upload"]
        if port:
            argv += ["--upload-port", port]
    else:
        argv.insert(2, "-s")
    commands.append(Command(tuple(argv), extra))
    return commands


def fallback_commands(env: str, project: pathlib.Path, port: str | None) -> list[Command]:
    """Without PlatformIO: upload the image an earlier build left, with the first uploader found."""
    build = project / ".pio" / "build" / env
    image_bin, image_elf = build / "firmware.bin", build / "firmware.elf"
    if shutil.which("st-flash"):
        argv = ["st-flash", "--reset"] + (["--serial", port] if port else []) + ["write", str(image_bin),
                                                                                  FLASH_ADDRESS]
        image = image_bin
    elif shutil.which("openocd"):
        argv = ["openocd", "-f", "interface/stlink.cfg", "-f", "target/stm32f4x.cfg",
                "-c", f"program {image_elf} verify reset exit"]
        image = image_elf
    elif shutil.which("dfu-util"):
        argv = ["dfu-util", "-a", "0", "-s", f"{FLASH_ADDRESS}:leave", "-D", str(image_bin)]
        image = image_bin
    else:
        raise FlashError("neither PlatformIO (`pio`) nor st-flash, openocd or dfu-util is installed: "
                         "`pip install platformio` (or `make venv`), or `apt-get install stlink-tools`")
    if not image.is_file():
        raise FlashError(f"PlatformIO is not installed and there is no built image {image}: build it "
                         f"where PlatformIO is (`pio run -e {env}`) and copy .pio/build/{env} here")
    return [Command(tuple(argv))]


def run_commands(commands: list[Command]) -> None:
    for command in commands:
        print(f"$ {command}", flush=True)
        result = subprocess.run(list(command.argv), env={**os.environ, **command.env})
        if result.returncode != 0:
            raise FlashError(f"`{shlex.join(command.argv)}` failed with exit code {result.returncode}")


# -- identity ----------------------------------------------------------------------------------

def _print_plan(robot: Robot, config: ControllerConfig, where: str) -> None:
    print(f"then: wait for the board's heartbeat on {where} and set (read back, save to flash):")
    values = provision.controller_parameters(robot, config)
    print("  " + " ".join(f"{name}={provision.format_value(value)}" for name, value in values.items()))


def _board_on(found: inventory.Inventory, config: ControllerConfig) -> inventory.FoundController:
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
                        f"connect only the board to flash")
    board = boards[0]
    if board.identity_error:
        raise LinkError(board.identity_error)
    return board


def provision_board(connection: str, robot: Robot, config: ControllerConfig, timeout: float,
                    allow_reboot: bool) -> provision.Report:
    with inventory.survey([connection], timeout=timeout) as found:
        board = _board_on(found, config)
        if board.dialect_ok is False:
            raise FlashError(f"{board.label} still speaks another dialect after flashing: is this the board "
                             f"you flashed, and the firmware built from this checkout?")
        print(f"found {board.label}: {'unassigned' if board.unassigned else 'segments ' + ','.join(map(str, board.segment_numbers))}, "
              f"board {board.segments[0].board}, firmware {board.segments[0].firmware_version_text}")
        report = provision.provision(board.params(), robot, config)
        for line in report.lines():
            print(line)
        if report.reboot_needed and allow_reboot:
            # Flashing reboots the board anyway; once more makes the new controller index live.
            board.commands().send(246, [1])
            print(f"rebooted it so that {', '.join(report.reboot_needed)} take effect")
    if report.reboot_needed and allow_reboot:
        with inventory.survey([connection], timeout=timeout) as found:
            mine = found.of_index(config.index)
            if len(mine) != 1 or mine[0].segment_numbers != config.segments:
                raise FlashError(f"after the reboot controller {config.index} does not answer on {connection} "
                                 f"with segments {config.segments}; run `tdcr scan --connect {connection}`")
    return report


def run(args: argparse.Namespace) -> int:
    project = pathlib.Path(args.project_dir).resolve()
    robot = targets.load(args)
    config = robot.controller_of(args.segment)
    env = choose_env(args.env, project)
    pio = find_pio()
    if env == sim.SIM_ENV:
        return _flash_sim(args, robot, config, project, pio)
    commands = (pio_commands(pio, env, project, upload=True, port=args.port) if pio
                else fallback_commands(env, project, args.port))
    connection = args.connect or config.connection
    if args.dry_run:
        for command in commands:
            print(command)
        _print_plan(robot, config, connection or "(its MAVLink port: give --connect CONN)")
        return 0
    if connection is None:
        raise UsageError(f"after uploading, the board's identity is set over MAVLink: give its port with "
                         f"--connect CONN (e.g. /dev/ttyACM0,115200) or `connection = ...` in the "
                         f"[[controllers]] table of {robot.source}")
    run_commands(commands)
    if nodes.is_bus_connection(connection):
        connection = board_on_can_bus(connection)
    provision_board(connection, robot, config, args.timeout, allow_reboot=True)
    print(f"segment {args.segment}: controller {config.index} flashed ({env}) and provisioned")
    return 0


def board_on_can_bus(bus: str) -> str:
    """The connection of the board just flashed on a CAN bus: it is the one without a node id,
    which gets the lowest free one (kept in its flash) so it can be provisioned over MAVLink."""
    handle = nodes.open_bus(bus)
    try:
        found = nodes.scan(handle)
    finally:
        handle.close()
    fresh = [uid for uid, node in found.items() if node == framing.NODE_UNASSIGNED]
    if len(fresh) > 1:
        raise FlashError(f"{len(fresh)} boards without a CAN node id on {bus} ({', '.join(u.hex() for u in fresh)}): "
                         f"flash with only one of them new on the bus, or give ids with "
                         f"`tdcr scan --connect {bus} --assign` and pass --connect {bus.replace('node=all', 'node=N')}")
    if not fresh:
        if len(found) == 1:  # reflashing a board that kept its node id
            return nodes.node_connection(bus, next(iter(found.values())))
        raise FlashError(f"every board on {bus} already has a node id, so which one was flashed is unknown: "
                         f"pass its own connection, e.g. --connect {bus.replace('node=all', 'node=N')} "
                         f"(`tdcr scan --connect {bus}` lists them)")
    node = nodes.assign_nodes(bus)[fresh[0]]
    print(f"gave the new board (uid {fresh[0].hex()}) CAN node id {node}")
    return nodes.node_connection(bus, node)


def _flash_sim(args, robot: Robot, config: ControllerConfig, project: pathlib.Path, pio: str | None) -> int:
    """SITL: build the sim binary; 'flashing' writes the identity into the sim controller's flash file."""
    if pio is None:
        raise FlashError("PlatformIO (`pio`) is needed to build the sim: `make venv`")
    commands = pio_commands(pio, sim.SIM_ENV, project, upload=False, port=None)
    connection = targets.sim_connection(config.index)
    if args.dry_run:
        for command in commands:
            print(command)
        _print_plan(robot, config, connection or f"the running sim's controller {config.index}")
        return 0
    if connection is None:
        raise FlashError(f"no running sim controller {config.index} (for segment {args.segment}): start the "
                         f"sim for this robot with `tdcr sim start --robot {args.robot or robot.name}`")
    running = next(c for c in sim.read_state().controllers if c.index == config.index)
    if running.actuators != config.actuators:
        raise FlashError(f"the sim runs controller {config.index} with {running.actuators} actuators, "
                         f"{robot.source} wants {config.actuators}: restart it with `tdcr sim stop && "
                         f"tdcr sim start --robot {args.robot or robot.name}`")
    run_commands(commands)
    # The sim takes CTRL_INDEX and ACT_COUNT from its command line, so no reboot is ever needed.
    provision_board(connection, robot, config, args.timeout, allow_reboot=False)
    print(f"segment {args.segment}: sim controller {config.index} provisioned (kept in {running.flash})")
    return 0
