"""`tdcr flash --segment N`: build and upload the firmware (or upload a built --image; with --env sim, build the sim binary), then give the board its identity."""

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

from tdcr import checkout, provision, sim
from tdcr.can import nodes
from tdcr.cli import targets
from tdcr.errors import TdcrError, UsageError
from tdcr.robot import ControllerConfig, Robot

REPO = checkout.root()  # None in an installed wheel: it has no firmware sources to build
IMAGE_KINDS = {".bin": "raw image, as st-flash and dfu-util take it", ".elf": "linked image, for openocd"}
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


EXIT_CODES = """exit status:
  0  uploaded and provisioned (--dry-run: the commands printed)
  1  building or uploading failed, no uploader or built image, no running sim for --env sim
  2  bad command line or robot file (env, --image, no checkout and no --image)
  3  the board does not answer after the upload, or provisioning over the link failed"""


def register(subparsers) -> None:
    parser = subparsers.add_parser("flash", help="build and upload a segment controller's firmware and "
                                   "give the board its identity (segment, actuators, geometry)",
                                   formatter_class=argparse.RawDescriptionHelpFormatter, epilog=EXIT_CODES)
    parser.add_argument("--segment", type=int, required=True, help="segment the board drives (0 = base)")
    parser.add_argument("--env", help="PlatformIO env (default: the only board env in platformio.ini; "
                        "`sim` for SITL)")
    parser.add_argument("--port", help="upload port (passed to `pio run --upload-port`)")
    parser.add_argument("--connect", metavar="CONN", help="the board's MAVLink connection once flashed "
                        "(default: its [[controllers]] connection in the robot file)")
    targets.add_robot_option(parser)
    parser.add_argument("--project-dir", help="PlatformIO project to build (default: this checkout)")
    parser.add_argument("--image", metavar="FILE", help="upload this built image (firmware.bin or firmware.elf, "
                        "e.g. from a checkout's .pio/build/ENV/) with st-flash, openocd or dfu-util instead of "
                        "building; what an installed tdcr without a checkout needs")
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


def _offline_setup(project: pathlib.Path) -> pathlib.Path | None:
    """The checkout whose tools/pio_offline.py prepares the offline PlatformIO core: the project's
    own when it is a tdcr checkout, else this tdcr's; None when there is neither."""
    for root in (project, REPO):
        if root is not None and (root / "tools" / "pio_offline.py").is_file():
            return root
    return None


def pio_commands(pio: str, env: str, project: pathlib.Path, upload: bool, port: str | None) -> list[Command]:
    """Prepare the offline core (unless PIO_ONLINE=1), then `pio run` (with upload)."""
    commands = []
    extra = {}
    offline = _offline_setup(project) if os.environ.get("PIO_ONLINE") != "1" else None
    if offline is not None:
        extra = {"PLATFORMIO_CORE_DIR": os.environ.get("PLATFORMIO_CORE_DIR", str(offline / ".pio-core"))}
        commands.append(Command((sys.executable, str(offline / "tools" / "pio_offline.py")), extra))
    argv = [pio, "run", "-d", str(project), "-e", env]
    if upload:
        argv += ["-t", "upload"]
        if port:
            argv += ["--upload-port", port]
    else:
        argv.insert(2, "-s")
    commands.append(Command(tuple(argv), extra))
    return commands


def upload_command(image_bin: pathlib.Path | None, image_elf: pathlib.Path | None,
                   port: str | None) -> tuple[Command, pathlib.Path] | None:
    """The first uploader installed that takes one of the images given (st-flash and dfu-util the
    .bin, openocd either), with the image it uploads; None when none is installed."""
    if image_bin is not None and shutil.which("st-flash"):
        return Command(("st-flash", "--reset", *(["--serial", port] if port else []), "write", str(image_bin),
                        FLASH_ADDRESS)), image_bin
    if shutil.which("openocd") and (image_elf or image_bin):
        program = f"program {image_elf} verify reset exit" if image_elf else \
                  f"program {image_bin} {FLASH_ADDRESS} verify reset exit"
        return Command(("openocd", "-f", "interface/stlink.cfg", "-f", "target/stm32f4x.cfg", "-c", program)), \
            image_elf or image_bin
    if image_bin is not None and shutil.which("dfu-util"):
        return Command(("dfu-util", "-a", "0", "-s", f"{FLASH_ADDRESS}:leave", "-D", str(image_bin))), image_bin
    return None


NO_UPLOADER = ("st-flash, openocd or dfu-util is installed: `apt-get install stlink-tools` (st-flash), "
               "or PlatformIO to build and upload (`pip install platformio`, or `make venv` in a checkout)")


def fallback_commands(env: str, project: pathlib.Path, port: str | None) -> list[Command]:
    """Without PlatformIO: upload the image an earlier build left, with the first uploader found."""
    build = project / ".pio" / "build" / env
    chosen = upload_command(build / "firmware.bin", build / "firmware.elf", port)
    if chosen is None:
        raise FlashError(f"neither PlatformIO (`pio`) nor {NO_UPLOADER}")
    command, image = chosen
    if not image.is_file():
        raise FlashError(f"PlatformIO is not installed and there is no built image {image}: build it "
                         f"where PlatformIO is (`pio run -e {env}`) and copy .pio/build/{env} here, "
                         f"or give it with --image")
    return [command]


def image_commands(image: pathlib.Path, port: str | None) -> list[Command]:
    """--image FILE: upload that file as it is (nothing is built)."""
    if image.suffix not in IMAGE_KINDS:
        raise UsageError(f"--image {image}: give the firmware.bin ({IMAGE_KINDS['.bin']}) or firmware.elf "
                         f"({IMAGE_KINDS['.elf']}) of a build")
    if not image.is_file():
        raise UsageError(f"--image {image}: no such file")
    chosen = upload_command(image if image.suffix == ".bin" else None,
                            image if image.suffix == ".elf" else None, port)
    if chosen is None and image.suffix == ".elf":
        raise FlashError(f"openocd is not installed, and it is what uploads an .elf ({image}): `apt-get install "
                         f"openocd`, or give the .bin of the same build to st-flash or dfu-util")
    if chosen is None:
        raise FlashError(f"none of st-flash, openocd or dfu-util is installed to upload {image}: "
                         f"`apt-get install stlink-tools` (st-flash)")
    return [chosen[0]]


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


NO_CHECKOUT = ("this tdcr is installed without a checkout, so it has no firmware to build: give a built image "
               "with --image FILE (firmware.bin or .elf, from `pio run -e ENV` in a checkout: .pio/build/ENV/), "
               "or a checkout with --project-dir DIR; a board that already runs the firmware only needs "
               "`tdcr provision --segment N`")


def run(args: argparse.Namespace) -> int:
    robot = targets.load(args)
    config = robot.controller_of(args.segment)
    if args.image:
        if args.env or args.project_dir:
            raise UsageError("--image uploads a built image, --env and --project-dir choose what to build: "
                             "give --image alone")
        return _flash_hardware(args, robot, config, image_commands(pathlib.Path(args.image), args.port),
                               pathlib.Path(args.image).name)
    project = pathlib.Path(args.project_dir).resolve() if args.project_dir else REPO
    if project is None:
        if args.env == sim.SIM_ENV:
            return _flash_sim(args, robot, config, None, None)
        raise UsageError(NO_CHECKOUT)
    env = choose_env(args.env, project)
    pio = find_pio()
    if env == sim.SIM_ENV:
        return _flash_sim(args, robot, config, project, pio)
    commands = (pio_commands(pio, env, project, upload=True, port=args.port) if pio
                else fallback_commands(env, project, args.port))
    return _flash_hardware(args, robot, config, commands, env)


def _flash_hardware(args, robot: Robot, config: ControllerConfig, commands: list[Command], what: str) -> int:
    """Upload with `commands`, then give the board its identity over its MAVLink connection."""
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
        connection = provision.connection_on_can_bus(connection)
    provision.provision_board(connection, robot, config, args.timeout, allow_reboot=True)
    print(f"segment {args.segment}: controller {config.index} flashed ({what}) and provisioned")
    return 0


def _flash_sim(args, robot: Robot, config: ControllerConfig, project: pathlib.Path | None, pio: str | None) -> int:
    """SITL: build the sim binary; 'flashing' writes the identity into the sim controller's flash file.
    Without a project (an installed tdcr) there is nothing to build: the running sim's binary stays."""
    if project is not None and pio is None:
        raise FlashError("PlatformIO (`pio`) is needed to build the sim: `make venv`")
    commands = pio_commands(pio, sim.SIM_ENV, project, upload=False, port=None) if project is not None else []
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
    if project is None:
        print("no checkout to build the sim from: the running sim's firmware stays as it is")
    run_commands(commands)
    # The sim takes CTRL_INDEX and ACT_COUNT from its command line, so no reboot is ever needed.
    provision.provision_board(connection, robot, config, args.timeout, allow_reboot=False)
    print(f"segment {args.segment}: sim controller {config.index} provisioned (kept in {running.flash})")
    return 0
