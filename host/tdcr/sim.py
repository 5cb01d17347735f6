"""SITL launcher: runs one sim firmware process per controller (on UDP, or on a simulated CAN bus)
and remembers them in a state file."""

from __future__ import annotations

import dataclasses
import fcntl
import json
import os
import pathlib
import re
import signal
import socket
import subprocess
import sys
import time

from tdcr import checkout
from tdcr.errors import TdcrError

SIM_ENV = "sim"
FIRST_PORT = 14561  # one UDP port per controller, counting up; ports in use are skipped
# Another first port for every sim started from this environment: two sims started at the same
# moment (two users, or two test workers) would both find the same ports free.
FIRST_PORT_ENV = "TDCR_SIM_FIRST_PORT"
BINARY_ENV = "TDCR_SIM_BINARY"  # the sim firmware to run instead of the checkout's build
CAN_CHANNEL = "vcan0"  # the bus simulator serves any channel name; this one reads like Linux's
CAN_BITRATE = 1_000_000
SIM_UID_PREFIX = b"TDCRSIM\0"  # hal_unique_id() of the sim port: this + the controller index
# A robot file with a [plant] logs its plants for the simulated tracker (sim_tracker.py) this
# often: 200 Hz of robot time, far finer than any tracker rate it is sampled at, and a fifth of
# the lines of the 1 ms log that `--plant-log` asks for (tests judging single ticks).
TRACKER_LOG_PERIOD_US = 5000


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
    bus: str = "udp"  # "udp": its own UDP port; "can": on the simulated bus at `port`
    node: int = 0     # CAN node id, 0 while unassigned (CAN_NODE_ID)
    plant_log: str = ""  # the plant's true positions (read_plant_log), "" when not logged

    @property
    def uid(self) -> bytes:
        return sim_uid(self.index)

    @property
    def connection(self) -> str:
        """The connection string a client uses ("" for a CAN controller without a node id yet).

        UDP: the client must send first (e.g. a heartbeat), the sim answers whoever talks to it.
        """
        if self.bus == "can":
            return can_connection(self.port, self.node) if self.node else ""
        return f"udpout:127.0.0.1:{self.port}"


@dataclasses.dataclass(frozen=True)
class SimBus:
    """The bus simulator process of a CAN sim (tdcr.can.busim)."""

    port: int
    pid: int
    log: str
    channel: str = CAN_CHANNEL

    @property
    def connection(self) -> str:
        """Every node on the bus (node=all): what node-id assignment uses."""
        return f"can:socketcand:127.0.0.1:{self.port}:{self.channel}:node=all"


@dataclasses.dataclass(frozen=True)
class SimState:
    robot: str
    time_scale: float
    controllers: tuple[SimController, ...]
    bus: SimBus | None = None  # the CAN bus simulator, None on UDP
    binary: str = ""  # the sim firmware the controllers run (how `stop` knows their processes)

    @property
    def connections(self) -> list[str]:
        """Connection strings of the controllers that can be reached (on CAN: those with a node id)."""
        return [c.connection for c in self.controllers if c.connection]


@dataclasses.dataclass(frozen=True)
class PlantLog:
    """What a sim controller's plant really did (`tdcr-sim --plant-log`), for judging tests on
    the truth rather than on what the firmware reports.

    time_us is the controller's clock (the one TDCR_CABLE_STATE.time_usec and the setpoints use);
    output_mm[k, i] the true output position of actuator channel i (mm from its retracted hard
    stop: what moves the cable), duty[k, i] the duty the plant was driven with (0 while the
    firmware holds the drivers disabled).
    """

    time_us: "numpy.ndarray"
    output_mm: "numpy.ndarray"
    duty: "numpy.ndarray"

    def between(self, start_us: float, end_us: float = float("inf")) -> "PlantLog":
        """The samples with start_us <= time_us <= end_us."""
        keep = (self.time_us >= start_us) & (self.time_us <= end_us)
        return PlantLog(self.time_us[keep], self.output_mm[keep], self.duty[keep])

    def at(self, time_us: float) -> "numpy.ndarray":
        """Output positions (mm) of the last sample at or before time_us."""
        import numpy as np
        k = int(np.searchsorted(self.time_us, time_us, side="right")) - 1
        if k < 0:
            raise SimError(f"the plant log starts at {self.time_us[0] if len(self.time_us) else '-'} us, "
                           f"after {time_us:.0f} us")
        return self.output_mm[k]

    def max_change(self, since_us: float | None = None) -> "numpy.ndarray":
        """Per channel, the largest |position - position at since_us| from then on (mm): how far
        anything moved; since_us None = from the first sample."""
        import numpy as np
        part = self.between(self.time_us[0] if since_us is None else since_us)
        if len(part.time_us) == 0:
            return np.zeros(self.output_mm.shape[1])
        start = self.at(part.time_us[0] if since_us is None else since_us)
        return np.max(np.abs(part.output_mm - start), axis=0)

    def first_driven_us(self, channel: int, since_us: float = 0.0) -> float | None:
        """Controller time of the first sample from since_us on with a non-zero duty on channel."""
        part = self.between(since_us)
        driven = part.duty[:, channel] != 0
        return float(part.time_us[driven.argmax()]) if driven.any() else None

    def last_driven_us(self, since_us: float = 0.0) -> float | None:
        """Controller time of the last sample from since_us on with any non-zero duty."""
        part = self.between(since_us)
        driven = (part.duty != 0).any(axis=1)
        return float(part.time_us[len(driven) - 1 - driven[::-1].argmax()]) if driven.any() else None


def read_plant_log(path: str | os.PathLike) -> PlantLog:
    """Parse a plant log (a partial last line, from a sim still writing, is left out)."""
    import numpy as np
    text = pathlib.Path(path).read_text()
    lines = [line for line in text.splitlines(keepends=True) if line and not line.startswith("#")]
    if not lines or not lines[0].startswith("time_us"):
        raise SimError(f"{path} is not a plant log (no time_us header)")
    channels = lines[0].count("out")
    rows = [line for line in lines[1:] if line.endswith("\n")]
    data = np.loadtxt(rows, delimiter=",", ndmin=2) if rows else np.zeros((0, 1 + 2 * channels))
    return PlantLog(data[:, 0], data[:, 1:1 + channels], data[:, 1 + channels:1 + 2 * channels])


def plant_log(controller: SimController, covering_us: float | None = None,
              timeout_s: float = 5.0) -> PlantLog:
    """The plant log of a controller started with plant_log=True; with covering_us, wait until it
    reaches that controller time (the sim flushes every 20 ms of its time)."""
    if not controller.plant_log:
        raise SimError(f"sim controller {controller.index} was started without a plant log "
                       f"(sim.start(..., plant_log=True) or `tdcr sim start --plant-log`)")
    deadline = time.monotonic() + timeout_s
    while True:
        log = read_plant_log(controller.plant_log)
        if covering_us is None or (len(log.time_us) and log.time_us[-1] >= covering_us):
            return log
        if time.monotonic() > deadline:
            last = log.time_us[-1] if len(log.time_us) else None
            raise SimError(f"the plant log of sim controller {controller.index} ends at {last} us, "
                           f"not {covering_us:.0f} us, after {timeout_s:g} s")
        time.sleep(0.02)


def sim_uid(index: int) -> bytes:
    """The 96-bit unique id the sim firmware reports for controller `index` (hal_sim.c)."""
    return SIM_UID_PREFIX + index.to_bytes(4, "little")


def can_connection(port: int, node: int, channel: str = CAN_CHANNEL) -> str:
    return f"can:socketcand:127.0.0.1:{port}:{channel}:node={node}"


def state_dir() -> pathlib.Path:
    """Where the running sim is recorded and the controllers' flash files live.

    TDCR_SIM_DIR overrides it (tests and `make demo` use their own). The default is per user,
    $XDG_STATE_HOME/tdcr/sim (~/.local/state/tdcr/sim), so that every tdcr of the user, a
    checkout's or one installed from the wheel, finds the sim the other started.
    """
    override = os.environ.get("TDCR_SIM_DIR")
    if override:
        return pathlib.Path(override)
    xdg = os.environ.get("XDG_STATE_HOME", "")
    base = pathlib.Path(xdg) if os.path.isabs(xdg) else pathlib.Path.home() / ".local" / "state"  # the XDG
    return base / "tdcr" / "sim"  # spec: a relative XDG_STATE_HOME is invalid and ignored


def _state_file() -> pathlib.Path:
    return state_dir() / "state.json"


NO_BINARY = ("this tdcr runs without a checkout, so it cannot build the sim firmware: give a built one "
             "with `tdcr sim start --binary PATH` or TDCR_SIM_BINARY=PATH (a checkout's `make sim` builds "
             "it as .pio/build/sim/program)")


def sim_binary(binary: str | os.PathLike | None = None) -> pathlib.Path | None:
    """The sim firmware program: `binary` if given, else $TDCR_SIM_BINARY, else the checkout's
    `pio run -e sim` output; None without any of them (an installed tdcr)."""
    explicit = binary or os.environ.get(BINARY_ENV)
    if explicit:
        return pathlib.Path(explicit)
    root = checkout.root()
    return root / ".pio" / "build" / SIM_ENV / "program" if root is not None else None


def build_sim_binary(binary: str | os.PathLike | None = None) -> pathlib.Path:
    """The sim firmware to run: a given one as it is, else built from the checkout with
    PlatformIO through the offline core, as `make sim` does."""
    if binary or os.environ.get(BINARY_ENV):
        return sim_binary(binary)
    root = checkout.root()
    if root is None:
        raise SimError(NO_BINARY)
    python = sys.executable
    pio = pathlib.Path(python).with_name("pio")
    env = dict(os.environ)
    # One build at a time per checkout: two `tdcr sim start` at once (or two test workers) would
    # run PlatformIO twice in one build folder, each overwriting the other's files.
    lock_path = root / ".pio" / "sim-build.lock"
    lock_path.parent.mkdir(exist_ok=True)
    with open(lock_path, "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if os.environ.get("PIO_ONLINE") != "1":
            env.setdefault("PLATFORMIO_CORE_DIR", str(root / ".pio-core"))
            prep = subprocess.run([python, str(root / "tools" / "pio_offline.py")], env=env)
            if prep.returncode != 0:
                raise SimError("preparing the offline PlatformIO core failed (see above)")
        result = subprocess.run(
            [str(pio), "run", "-s", "-e", SIM_ENV, "-d", str(root)],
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
        bus = SimBus(**data["bus"]) if data.get("bus") else None
        return SimState(data["robot"], float(data["time_scale"]), controllers, bus, str(data.get("binary", "")))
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


# The sim controllers and the bus simulator stand in for hardware that has CPUs of its own: on a
# loaded host (a CI runner, a laptop with a browser open) they must not queue behind unrelated
# work, or the simulation becomes the weak link instead of the host tool under test (which keeps
# the default priority). Raised where allowed (root, CAP_SYS_NICE), else left as they are.
HARDWARE_NICENESS = -5


def _run_as_hardware(pid: int) -> None:
    try:
        os.setpriority(os.PRIO_PROCESS, pid, HARDWARE_NICENESS)
    except (OSError, AttributeError):  # not permitted, or no setpriority (Windows)
        pass


def default_first_port() -> int:
    """$TDCR_SIM_FIRST_PORT if set, else FIRST_PORT."""
    text = os.environ.get(FIRST_PORT_ENV)
    if text is None:
        return FIRST_PORT
    try:
        port = int(text)
    except ValueError:
        port = 0
    if not 1024 <= port <= 65535:
        raise SimError(f"{FIRST_PORT_ENV}={text!r} is not a UDP port number in 1024..65535")
    return port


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

    from tdcr.link.channel import hear_only_the_destination

    link = mavutil.mavlink_connection(connection, source_system=255, source_component=190)
    hear_only_the_destination(link)  # not another sim still streaming to a port we were given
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
          fresh: bool = False, first_port: int | None = None, extra_args: tuple[str, ...] = (),
          timeout_s: float = 10.0, assign: bool = True, bus: str = "udp",
          can_drop_rate: float = 0.0, can_corrupt_rate: float = 0.0,
          plant_log: bool = False, binary: str | os.PathLike | None = None) -> SimState:
    """Start one sim controller per controller of the robot and wait until each answers.

    bus="udp": each controller on its own UDP port. bus="can": a bus simulator (tdcr.can.busim,
    at CAN_BITRATE x time_scale, so the bus load is what the real bus would carry) with every
    controller on it, waiting until each announces its unique id; can_drop_rate and
    can_corrupt_rate inject faults per received frame (seeded with `seed`). binary: the sim
    firmware to run (default: $TDCR_SIM_BINARY, else built from the checkout).

    Flash files persist in the state folder, so identities and saved parameters survive a
    stop/start like a power cycle; fresh=True deletes them first (factory-fresh boards).
    assign=True then gives each controller the identity and geometry of the robot file, as
    `tdcr flash --env sim` would (a no-op when its flash already has them); assign=False leaves
    fresh boards unassigned, for rehearsing the flashing of real ones.
    plant_log=True makes each controller write its plant's true positions (controllerN.plant.csv
    in the state folder, SimController.plant_log; read them with plant_log()).

    A robot with a [plant] (robot.plant, docs/robot.md) gets its actuators' imperfections (backlash,
    static friction, encoder noise; extra_args given after them win) and a plant log every
    TRACKER_LOG_PERIOD_US (1 ms with plant_log=True), which the simulated tracker reads.
    """
    if not time_scale > 0:
        raise SimError(f"--time-scale must be > 0, got {time_scale}")
    if bus not in ("udp", "can"):
        raise SimError(f"--bus must be udp or can, got {bus}")
    existing = read_state()
    if existing is not None and (any(_alive(c.pid) for c in existing.controllers)
                                 or (existing.bus is not None and _alive(existing.bus.pid))):
        raise SimError("a sim is already running (see `tdcr sim status`); stop it with `tdcr sim stop`")
    binary = build_sim_binary(binary)
    if not binary.is_file():
        raise SimError(f"sim firmware {binary} does not exist: build it with `make sim` in a checkout "
                       f"(.pio/build/sim/program)")
    if not os.access(binary, os.X_OK):
        raise SimError(f"sim firmware {binary} is not executable (chmod +x it, or give the built "
                       f".pio/build/sim/program)")
    binary = binary.resolve()
    folder = state_dir()
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise SimError(f"cannot use {folder} for the sim's state and flash files ({exc.strerror}); "
                       f"set TDCR_SIM_DIR to a writable folder") from None
    configs = robot.controller_configs()
    sim_bus = (_start_bus(folder, time_scale, seed, can_drop_rate, can_corrupt_rate)
               if bus == "can" else None)
    if first_port is None:
        first_port = default_first_port()
    ports = [sim_bus.port] * len(configs) if sim_bus else _free_ports(len(configs), first_port)
    controllers = []
    for config, port in zip(configs, ports):
        index, actuators, segments = config.index, config.actuators, tuple(config.segments)
        flash = folder / f"controller{index}.flash"
        if fresh and flash.exists():
            flash.unlink()
        log = folder / f"controller{index}.log"
        truth = folder / f"controller{index}.plant.csv" if plant_log or robot.plant else None
        link = ["--can", f"127.0.0.1:{port}:{sim_bus.channel}"] if sim_bus else ["--port", str(port)]
        args = [str(binary), "--index", str(index), "--actuators", str(actuators),
                *link, "--time-scale", repr(time_scale), "--seed", str(seed + index),
                "--flash", str(flash), *(["--plant-log", str(truth)] if truth else []),
                # The plant is the robot of the file: assembled straight, every actuator at home.
                "--stroke", repr(robot.actuator.stroke * 1e3), "--start", repr(robot.actuator.home_position * 1e3),
                *plant_arguments(robot.plant, plant_log), *extra_args]
        with open(log, "wb") as log_file:
            proc = subprocess.Popen(args, stdout=log_file, stderr=subprocess.STDOUT,
                                    stdin=subprocess.DEVNULL, start_new_session=True)
        _run_as_hardware(proc.pid)
        controllers.append(SimController(index, actuators, segments, port, proc.pid, str(flash), str(log), bus,
                                         plant_log=str(truth) if truth else ""))
    state = SimState(robot_label, time_scale, tuple(controllers), sim_bus, str(binary))
    _write_state(state)
    if sim_bus is not None:
        state = _wait_on_bus(state, timeout_s)
    for c in controllers if sim_bus is None else ():
        if not wait_for_heartbeat(c.connection, timeout_s):
            log_tail = pathlib.Path(c.log).read_text(errors="replace")[-2000:]
            stop()
            raise SimError(f"sim controller {c.index} did not answer on {c.connection} within "
                           f"{timeout_s:.0f} s; its log:\n{log_tail}")
    if assign:
        try:
            if sim_bus is not None:
                state = _assign_can_nodes(state)
            for c, config in zip(state.controllers, configs):
                _assign_identity(c, robot, config)
        except BaseException:
            stop()
            raise
    return state


def plant_arguments(plant, plant_log: bool = False) -> list[str]:
    """tdcr-sim options for a robot's [plant]: its actuators' imperfections and the tracker's
    plant-log period (none without a [plant])."""
    if plant is None:
        return []
    args = ["--backlash", repr(plant.backlash * 1e3), "--noise", repr(plant.encoder_noise)]
    if plant.deadband is not None:
        args += ["--deadband", repr(plant.deadband)]
    if not plant_log:
        args += ["--plant-log-period", str(TRACKER_LOG_PERIOD_US)]
    return args


def _start_bus(folder: pathlib.Path, time_scale: float, seed: int, drop_rate: float,
               corrupt_rate: float, timeout_s: float = 5.0) -> SimBus:
    """Start the bus simulator on a free port of 127.0.0.1 and read the port it chose."""
    log = folder / "bus.log"
    args = [sys.executable, "-m", "tdcr.can.busim", "--port", "0",
            "--bitrate", str(round(CAN_BITRATE * time_scale)), "--seed", str(seed),
            "--drop-rate", repr(drop_rate), "--corrupt-rate", repr(corrupt_rate)]
    with open(log, "wb") as log_file:
        proc = subprocess.Popen(args, stdout=log_file, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL, start_new_session=True)
    _run_as_hardware(proc.pid)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        found = re.search(r"on 127\.0\.0\.1:(\d+)", log.read_text(errors="replace"))
        if found:
            return SimBus(int(found.group(1)), proc.pid, str(log))
        if proc.poll() is not None:
            break
        time.sleep(0.02)
    if proc.poll() is None:
        proc.kill()
    raise SimError(f"the CAN bus simulator did not start; its log:\n{log.read_text(errors='replace')[-2000:]}")


def _wait_on_bus(state: SimState, timeout_s: float) -> SimState:
    """Wait until every controller announced its uid on the bus; record the node ids they have."""
    from tdcr.can import framing, nodes  # python-can, only for CAN sims

    wanted = {c.uid for c in state.controllers}
    heard: dict[bytes, int] = {}
    deadline = time.monotonic() + timeout_s
    bus = nodes.open_bus(state.bus.connection)
    try:
        while time.monotonic() < deadline and not wanted <= heard.keys():
            heard.update(nodes.scan(bus, rounds=1))
    finally:
        bus.close()
    missing = [c for c in state.controllers if c.uid not in heard]
    if missing:
        c = missing[0]
        log_tail = pathlib.Path(c.log).read_text(errors="replace")[-2000:]
        stop()
        raise SimError(f"sim controller {c.index} did not announce itself on the CAN bus "
                       f"{state.bus.connection} within {timeout_s:.0f} s; its log:\n{log_tail}")
    return record_can_nodes({uid: (0 if node == framing.NODE_UNASSIGNED else node)
                             for uid, node in heard.items()}, state)


def _assign_can_nodes(state: SimState) -> SimState:
    """Give every controller on the bus node id index + 1 (what `tdcr scan` does on real buses)."""
    from tdcr.can import nodes

    assigned = nodes.assign_nodes(state.bus.connection, {c.uid: c.index + 1 for c in state.controllers})
    return record_can_nodes(assigned, state)


def record_can_nodes(node_of_uid: dict[bytes, int], state: SimState | None = None) -> SimState:
    """Note the CAN node ids controllers have now (after a scan assigned them) in the state file,
    so `state.connections` and every host command's default target reach them."""
    state = state or read_state()
    if state is None or state.bus is None:
        raise SimError("no CAN sim is running (start one with `tdcr sim start --bus can`)")
    controllers = tuple(dataclasses.replace(c, node=node_of_uid.get(c.uid, c.node)) for c in state.controllers)
    state = dataclasses.replace(state, controllers=controllers)
    _write_state(state)
    return state


def _assign_identity(controller: SimController, robot, config) -> None:
    """Provision one sim controller from the robot file (segment index, geometry, cable mapping).
    A robot with a signing key gets it installed first (as `tdcr key install` would; a board that
    has it already keeps it): a sim board is the user's own, like a board on their desk."""
    from tdcr import inventory, provision  # the link stack; the rest of the launcher needs none of it
    from tdcr.link import keying, signing

    key = signing.key_for(robot)
    if key is not None:
        keying.install([controller.connection], key, timeout=5.0, say=lambda _line: None)
    with inventory.survey([controller.connection], timeout=5.0, signing_key=key) as found:
        if len(found.controllers) != 1:
            raise SimError(f"sim controller {controller.index} on {controller.connection}: expected one "
                           f"board to answer, {len(found.controllers)} did")
        provision.provision(found.controllers[0].params(), robot, config)


def _write_state(state: SimState) -> None:
    data = dataclasses.asdict(state)
    tmp = _state_file().with_suffix(".tmp")
    tmp.write_text(json.dumps(data, indent=2))
    tmp.replace(_state_file())


def _is_sim_process(pid: int, binary: str) -> bool:
    """Guard against signalling an unrelated process that reused a recorded pid."""
    try:
        cmdline = pathlib.Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")[0]
    except OSError:
        return False
    # A state file from before binaries were recorded: the checkout's build is named "program".
    name = pathlib.Path(binary).name if binary else "program"
    return pathlib.Path(cmdline.decode(errors="replace")).name == name


def _is_bus_process(pid: int) -> bool:
    try:
        return b"tdcr.can.busim" in pathlib.Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
    except OSError:
        return False


def _wait_or_kill(pids: list[int], timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    for pid in pids:
        while _alive(pid) and time.monotonic() < deadline:
            time.sleep(0.02)
        if _alive(pid):
            os.kill(pid, signal.SIGKILL)


def stop(timeout_s: float = 5.0) -> list[SimController]:
    """Stop every process the last start recorded; returns the ones that were running."""
    state = read_state()
    if state is None:
        return []
    stopped = []
    for c in state.controllers:
        if _alive(c.pid) and _is_sim_process(c.pid, state.binary):
            os.kill(c.pid, signal.SIGTERM)
            stopped.append(c)
    _wait_or_kill([c.pid for c in stopped], timeout_s)
    # The bus goes last, so no controller sees its bus vanish while it is still running.
    if state.bus is not None and _alive(state.bus.pid) and _is_bus_process(state.bus.pid):
        os.kill(state.bus.pid, signal.SIGTERM)
        _wait_or_kill([state.bus.pid], timeout_s)
    _state_file().unlink(missing_ok=True)
    return stopped


def status() -> list[tuple[SimController, bool]]:
    """Each recorded controller and whether its process is running."""
    state = read_state()
    if state is None:
        return []
    return [(c, _alive(c.pid)) for c in state.controllers]
