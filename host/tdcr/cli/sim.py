"""`tdcr sim start|stop|status`: run the firmware in SITL, one process per controller (UDP or a simulated CAN bus)."""

from __future__ import annotations

import argparse
import pathlib

from tdcr import robot as robot_description
from tdcr import sim


def register(subparsers) -> None:
    parser = subparsers.add_parser("sim", help="run simulated segment controllers (SITL)")
    sub = parser.add_subparsers(dest="sim_command", metavar="ACTION", required=True)

    start = sub.add_parser("start", help="start one sim controller per controller of the robot")
    start.add_argument("--robot", help="robot description TOML (default: the seed prototype)")
    start.add_argument("--time-scale", type=float, default=1.0,
                       help="simulated seconds per wall second (default 1 = real time)")
    start.add_argument("--seed", type=int, default=1, help="seed of the plant's noise")
    start.add_argument("--fresh", action="store_true",
                       help="erase the controllers' flash first (factory-fresh boards)")
    start.add_argument("--unassigned", action="store_true",
                       help="leave factory-fresh controllers unassigned (to rehearse `tdcr flash`); "
                            "by default each gets the identity of the robot file")
    start.add_argument("--port", type=int, default=sim.FIRST_PORT,
                       help=f"first UDP port (default {sim.FIRST_PORT})")
    start.add_argument("--bus", choices=("udp", "can"), default="udp",
                       help="udp: one UDP port per controller (default); can: every controller on "
                            "one simulated CAN bus on 127.0.0.1 (python-can's socketcand interface)")
    start.add_argument("--can-drop-rate", type=float, default=0.0,
                       help="--bus can: chance that a node misses a frame (fault injection)")
    start.add_argument("--noise", type=float, default=0.0, help="encoder count jitter, counts p-p")
    start.add_argument("--backlash", type=float, default=0.0, help="actuator backlash, mm")
    start.add_argument("--plant-log", action="store_true",
                       help="each controller writes its plant's true positions and duties to "
                            "controllerN.plant.csv in the sim folder (tdcr.sim.read_plant_log)")
    start.add_argument("--binary", metavar="PATH",
                       help="the sim firmware to run, built elsewhere (default: $TDCR_SIM_BINARY, else "
                            "built from this checkout; an installed tdcr needs one of the two)")
    start.set_defaults(func=run_start)

    stop = sub.add_parser("stop", help="stop every sim controller of the running sim")
    stop.set_defaults(func=run_stop)

    status = sub.add_parser("status", help="list the sim controllers and whether they run")
    status.set_defaults(func=run_status)


def _label(given: str | None, robot) -> str:
    """What the state file records as the sim's robot: a file by its absolute path, since every
    later command finds the sim's state from any folder; a built-in robot by its name."""
    if given and pathlib.Path(given).is_file():
        return str(pathlib.Path(given).resolve())
    return given or robot.name


def run_start(args: argparse.Namespace) -> int:
    robot = robot_description.load_robot(args.robot)
    extra = ("--noise", repr(args.noise), "--backlash", repr(args.backlash))
    state = sim.start(robot, _label(args.robot, robot), time_scale=args.time_scale,
                      seed=args.seed, fresh=args.fresh, first_port=args.port, extra_args=extra,
                      assign=not args.unassigned, bus=args.bus, can_drop_rate=args.can_drop_rate,
                      plant_log=args.plant_log, binary=args.binary)
    print(f"sim running for robot {state.robot} at time scale {state.time_scale:g}:")
    if state.bus is not None:
        print(f"  CAN bus simulator: {state.bus.connection} (log {state.bus.log})")
    for c in state.controllers:
        segs = ",".join(str(s) for s in c.segments)
        print(f"  controller {c.index}: {c.actuators} actuators, segments {segs}: "
              f"{c.connection or f'unassigned on the CAN bus (uid {c.uid.hex()}): run `tdcr scan`'}"
              + (f" (plant log {c.plant_log})" if c.plant_log else ""))
    return 0


def run_stop(args: argparse.Namespace) -> int:
    stopped = sim.stop()  # and the CAN bus simulator, if there is one
    print(f"stopped {len(stopped)} sim controller(s)" if stopped else "no sim was running")
    return 0


def run_status(args: argparse.Namespace) -> int:
    entries = sim.status()
    state = sim.read_state()
    if state is not None and state.bus is not None:
        print(f"CAN bus simulator: pid {state.bus.pid} {state.bus.connection} (log {state.bus.log})")
    if not entries:
        print("no sim is running (start one with `tdcr sim start`)")
        return 1
    for c, alive in entries:
        print(f"controller {c.index}: {'running' if alive else 'STOPPED'} pid {c.pid} "
              f"{c.connection or 'CAN, no node id yet'} (log {c.log})")
    return 0 if all(alive for _, alive in entries) else 1
