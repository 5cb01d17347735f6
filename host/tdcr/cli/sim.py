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
    start.add_argument("--port", type=int, default=None,
                       help=f"first UDP port (default ${sim.FIRST_PORT_ENV}, else {sim.FIRST_PORT})")
    start.add_argument("--bus", choices=("udp", "can"), default="udp",
                       help="udp: one UDP port per controller (default); can: every controller on "
                            "one simulated CAN bus on 127.0.0.1 (python-can's socketcand interface)")
    start.add_argument("--can-drop-rate", type=float, default=0.0,
                       help="--bus can: chance that a node misses a frame (fault injection)")
    start.add_argument("--noise", type=float, help="encoder count jitter, counts p-p (default: the robot "
                       "file's [plant] encoder_noise, else 0)")
    start.add_argument("--backlash", type=float, help="actuator backlash, mm (default: the robot file's "
                       "[plant] backlash, else 0)")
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

    track = sub.add_parser("track", help="the simulated tracker: where the sim robot's tip really was "
                                         "(its robot file's [plant]), exported as a tracker would")
    track.add_argument("out", nargs="?", metavar="OUT.csv",
                       help="write t,x,y,z (s on the tracker's clock, m in its frame), for `tdcr calibrate "
                            "fit REC.csv --tracker OUT.csv --time-offset auto` or `tdcr validate`")
    track.add_argument("--rate", type=float, default=20.0, metavar="HZ",
                       help="samples per second of the robot's clock (default 20)")
    track.add_argument("--since", type=float, metavar="S",
                       help="only from this time of the tracker's clock on (default: since the sim started)")
    track.add_argument("--seed", type=int, default=1, help="seed of the tracker's noise (default 1)")
    track.add_argument("--base-frame", action="store_true",
                       help="the tip in the robot's base frame instead of the tracker's (the sim's ground "
                            "truth, to judge where a move really went; a real tracker does not know it)")
    track.add_argument("--now", action="store_true",
                       help="print where the tip is now (no noise) instead of writing a file")
    track.add_argument("--json", action="store_true", help="with --now: machine-readable output")
    track.set_defaults(func=run_track)


def _label(given: str | None, robot) -> str:
    """What the state file records as the sim's robot: a file by its absolute path, since every
    later command finds the sim's state from any folder; a built-in robot by its name."""
    if given and pathlib.Path(given).is_file():
        return str(pathlib.Path(given).resolve())
    return given or robot.name


def run_start(args: argparse.Namespace) -> int:
    robot = robot_description.load_robot(args.robot)
    # Given on the command line, these win over the robot file's [plant] (sim.plant_arguments).
    extra = tuple(a for flag, value in (("--noise", args.noise), ("--backlash", args.backlash))
                  if value is not None for a in (flag, repr(value)))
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
    if robot.plant is not None:
        print(f"  [plant] of {state.robot}: the hidden truth; `tdcr sim track OUT.csv` exports what a "
              f"tracker sees of it")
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


def run_track(args: argparse.Namespace) -> int:
    from tdcr.errors import UsageError
    from tdcr.sim_tracker import SimTracker
    if args.now == (args.out is not None):
        raise UsageError("give OUT.csv to export the tracker's samples, or --now to print where the tip is")
    tracker = SimTracker()
    frame = "the robot's base frame" if args.base_frame else "the tracker's frame"
    if args.now:
        t, tip = tracker.now(base_frame=args.base_frame)
        if args.json:
            import json
            print(json.dumps({"t": t, "tip": tip.tolist(), "frame": "base" if args.base_frame else "tracker"}))
        else:
            print(f"tip at t {t:.3f} s of the tracker's clock: " + " ".join(f"{v:+.5f}" for v in tip)
                  + f" m in {frame}")
        return 0
    track = tracker.record(args.rate, args.since, args.seed, args.base_frame)
    track.write(args.out, f"tdcr sim tracker, robot {tracker.robot.name}, {frame}, noise "
                          f"{tracker.noise * 1e3:g} mm per axis")
    print(f"{len(track.t)} samples at {args.rate:g} Hz, t {track.t[0]:.2f} .. {track.t[-1]:.2f} s of the tracker's "
          f"clock, in {frame}, written to {args.out}")
    return 0
