"""SITL launcher: runs one sim firmware process per controller and remembers them in a state file."""

from __future__ import annotations

import dataclasses
import json
import os
import pathlib
import signal
import socket
import subprocess
import sys
import time

from tdcr.errors import TdcrError

REPO = pathlib.Path(__file__).resolve().parents[2]
SIM_ENV = "sim"
FIRST_PORT = 14561  # one UDP port per controller, counting up; ports in use are skipped
MAV_COMP_ID_USER1 = 25


class SimError(TdcrError):
    """The simulator could not be built, started, reached or stopped."""


@dataclasses.dataclass(frozen=True)
class SimController:
    """One running sim controller process, as recorded in the state file."""

    index: int
    actuators: int
    segments: tuple[int, ...]
    port: int
    pid: int
    flash: str
    log: str

    @property
    def connection(self) -> str:
        """The pymavlink connection string a client uses (it must send first, e.g. a heartbeat)."""
        return f"udpout:127.0.0.1:{self.port}"


@dataclasses.dataclass(frozen=True)
class SimState:
    robot: str
    time_scale: float
    controllers: tuple[SimController, ...]

    @property
    def connections(self) -> list[str]:
        return [c.connection for c in self.controllers]


def state_dir() -> pathlib.Path:
    """Where the running sim is recorded and the controllers' flash files live.

    TDCR_SIM_DIR overrides it (tests use their own); the default is per checkout, so the
    commands of one checkout find its sim and never another's.
    """
    return pathlib.Path(os.environ.get("TDCR_SIM_DIR", REPO / "build" / "sim"))


def _state_file() -> pathlib.Path:
    return state_dir() / "state.json"


def sim_binary() -> pathlib.Path:
    """The sim firmware program, built by `pio run -e sim` (TDCR_SIM_BINARY overrides)."""
    override = os.environ.get("TDCR_SIM_BINARY")
    return pathlib.Path(override) if override else REPO / ".pio" / "build" / SIM_ENV / "program"


def build_sim_binary() -> pathlib.Path:
    """Build the sim firmware with PlatformIO through the offline core, as `make sim` does."""
    if os.environ.get("TDCR_SIM_BINARY"):
        return sim_binary()
    python = sys.executable
    pio = pathlib.Path(python).with_name("pio")
    env = dict(os.environ)
    if os.environ.get("PIO_ONLINE") != "1":
        env.setdefault("PLATFORMIO_CORE_DIR", str(REPO / ".pio-core"))
        prep = subprocess.run([python, str(REPO / "tools" / "pio_offline.py")], env=env)
        if prep.returncode != 0:
            raise SimError("preparing the offline PlatformIO core failed (see above)")
    result = subprocess.run(
        [str(pio), "run", "-s", "-e", SIM_ENV, "-d", str(REPO)],
        env=env, capture_output=True, text=True,
    )
    if result.returncode != 0:
        raise SimError(f"building the sim firmware failed:\n{result.stdout}{result.stderr}")
    return sim_binary()


def read_state() -> SimState | None:
    """The recorded sim, or None when none is recorded."""
    path = _state_file()
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_text())
        controllers = tuple(
            SimController(**{**c, "segments": tuple(c["segments"])}) for c in data["controllers"]
        )
        return SimState(data["robot"], float(data["time_scale"]), controllers)
    except (ValueError, KeyError, TypeError) as exc:
        raise SimError(f"{path} is not a sim state file ({exc}); delete it and start again")


def running_connections() -> list[str] | None:
    """Connection strings of the running sim, the default target of every host command."""
    state = read_state()
    if state is None or not any(_alive(c.pid) for c in state.controllers):
        return None
    return state.connections


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    # A zombie child of ours is not alive; reap it.
    try:
        done, _ = os.waitpid(pid, os.WNOHANG)
        return done == 0
    except ChildProcessError:
        return True


def _port_free(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def _free_ports(count: int, first: int) -> list[int]:
    ports: list[int] = []
    port = first
    while len(ports) < count:
        if port > 65535:
            raise SimError(f"no {count} free UDP ports from {first} on 127.0.0.1")
        if _port_free(port):
            ports.append(port)
        port += 1
    return ports


def controller_layout(robot) -> list[tuple[int, tuple[int, ...]]]:
    """(actuator count, segment indices) of each sim controller the robot needs.

    The robot file's [[controllers]] say which board drives which segments; without them each
    segment has its own 3-actuator board.
    """
    return [(c.actuators, tuple(c.segments)) for c in robot.controller_configs()]


def wait_for_heartbeat(connection: str, timeout_s: float) -> bool:
    """True once the controller at `connection` sends a HEARTBEAT (we send ours first)."""
    from pymavlink import mavutil  # imported here: the launcher's other paths do not need it

    link = mavutil.mavlink_connection(connection, source_system=255, source_component=190)
    try:
        deadline = time.monotonic() + timeout_s
        next_ping = 0.0
        while time.monotonic() < deadline:
            if time.monotonic() >= next_ping:
                link.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS,
                                        mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                next_ping = time.monotonic() + 0.2
            msg = link.recv_match(type="HEARTBEAT", blocking=True, timeout=0.1)
            if msg is not None:
                return True
        return False
    finally:
        link.close()


def start(robot, robot_label: str, time_scale: float = 1.0, seed: int = 1,
          fresh: bool = False, first_port: int = FIRST_PORT, extra_args: tuple[str, ...] = (),
          timeout_s: float = 10.0, assign: bool = True) -> SimState:
    """Start one sim controller per controller of the robot and wait until each answers.

    Flash files persist in the state folder, so identities and saved parameters survive a
    stop/start like a power cycle; fresh=True deletes them first (factory-fresh boards).
    assign=True then gives each controller the identity and geometry of the robot file, as
    `tdcr flash --env sim` would (a no-op when its flash already has them); assign=False leaves
    fresh boards unassigned, for rehearsing the flashing of real ones.
    """
    if not time_scale > 0:
        raise SimError(f"--time-scale must be > 0, got {time_scale}")
    existing = read_state()
    if existing is not None and any(_alive(c.pid) for c in existing.controllers):
        raise SimError("a sim is already running (see `tdcr sim status`); stop it with `tdcr sim stop`")
    binary = build_sim_binary()
    if not binary.is_file():
        raise SimError(f"sim firmware {binary} is missing; build it with `make sim`")
    folder = state_dir()
    folder.mkdir(parents=True, exist_ok=True)
    configs = robot.controller_configs()
    ports = _free_ports(len(configs), first_port)
    controllers = []
    for config, port in zip(configs, ports):
        index, actuators, segments = config.index, config.actuators, tuple(config.segments)
        flash = folder / f"controller{index}.flash"
        if fresh and flash.exists():
            flash.unlink()
        log = folder / f"controller{index}.log"
        args = [str(binary), "--index", str(index), "--actuators", str(actuators),
                "--port", str(port), "--time-scale", repr(time_scale), "--seed", str(seed + index),
                "--flash", str(flash), *extra_args]
        with open(log, "wb") as log_file:
            proc = subprocess.Popen(args, stdout=log_file, stderr=subprocess.STDOUT,
                                    stdin=subprocess.DEVNULL, start_new_session=True)
        controllers.append(SimController(index, actuators, segments, port, proc.pid, str(flash), str(log)))
    state = SimState(robot_label, time_scale, tuple(controllers))
    _write_state(state)
    for c in controllers:
        if not wait_for_heartbeat(c.connection, timeout_s):
            log_tail = pathlib.Path(c.log).read_text(errors="replace")[-2000:]
            stop()
            raise SimError(f"sim controller {c.index} did not answer on {c.connection} within "
                           f"{timeout_s:.0f} s; its log:\n{log_tail}")
    if assign:
        try:
            for c, config in zip(controllers, configs):
                _assign_identity(c, robot, config)
        except BaseException:
            stop()
            raise
    return state


def _assign_identity(controller: SimController, robot, config) -> None:
    """Provision one sim controller from the robot file (segment index, geometry, cable mapping)."""
    from tdcr import inventory, provision  # the link stack; the rest of the launcher needs none of it

    with inventory.survey([controller.connection], timeout=5.0) as found:
        if len(found.controllers) != 1:
            raise SimError(f"sim controller {controller.index} on {controller.connection}: expected one "
                           f"board to answer, {len(found.controllers)} did")
        provision.provision(found.controllers[0].params(), robot, config)


def _write_state(state: SimState) -> None:
    data = dataclasses.asdict(state)
    tmp = _state_file().with_suffix(".tmp")
    tmp.write_text(json.dumps(data, indent=2))
    tmp.replace(_state_file())


def _is_sim_process(pid: int) -> bool:
    """Guard against signalling an unrelated process that reused a recorded pid."""
    try:
        cmdline = pathlib.Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")[0]
    except OSError:
        return False
    return pathlib.Path(cmdline.decode(errors="replace")).name == sim_binary().name


def stop(timeout_s: float = 5.0) -> list[SimController]:
    """Stop every process the last start recorded; returns the ones that were running."""
    state = read_state()
    if state is None:
        return []
    stopped = []
    for c in state.controllers:
        if _alive(c.pid) and _is_sim_process(c.pid):
            os.kill(c.pid, signal.SIGTERM)
            stopped.append(c)
    deadline = time.monotonic() + timeout_s
    for c in stopped:
        while _alive(c.pid) and time.monotonic() < deadline:
            time.sleep(0.02)
        if _alive(c.pid):
            os.kill(c.pid, signal.SIGKILL)
    _state_file().unlink(missing_ok=True)
    return stopped


def status() -> list[tuple[SimController, bool]]:
    """Each recorded controller and whether its process is running."""
    state = read_state()
    if state is None:
        return []
    return [(c, _alive(c.pid)) for c in state.controllers]
