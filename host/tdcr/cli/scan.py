"""`tdcr scan`: list every controller on the links (and the serial ports, with what answers on each) and flag duplicates, unassigned boards and dialect mismatches."""

from __future__ import annotations

import argparse

from tdcr import inventory, serialports, sim
from tdcr.can import framing, nodes
from tdcr.cli import targets
from tdcr.errors import LinkError


EXIT_CODES = """exit status:
  0  every controller found answers with its identity and this host's dialect
  1  something needs fixing (each `problem:` line names the remedy), or a connection
     you named answered nothing
  2  bad command line or robot file
  3  nothing to scan (no --connect, robot file connection, running sim, or serial port
     where a controller answered), or a connection cannot be opened"""


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "scan", help="find every segment controller on the links (exit 1 when something needs fixing)",
        formatter_class=argparse.RawDescriptionHelpFormatter, epilog=EXIT_CODES)
    targets.add_connect_option(parser)
    parser.add_argument("--robot", help="take the connections from this robot file's [[controllers]]")
    parser.add_argument("--timeout", type=float, default=2.0,
                        help="seconds to wait for a first heartbeat per connection (default 2)")
    parser.add_argument("--assign", action="store_true",
                        help="on a CAN bus (can:...:node=all): give every controller without a node id one, "
                             "kept in its flash")
    parser.add_argument("--serial", action="store_true",
                        help="also list and probe the serial ports when there are other targets (by default "
                             "they are probed only when no --connect, robot file connection or sim is there)")
    parser.add_argument("--baud", type=int, default=serialports.DEFAULT_BAUD,
                        help=f"baud rate to probe serial ports at (default {serialports.DEFAULT_BAUD})")
    parser.set_defaults(func=run)


def _scan_bus(bus: str, assign: bool) -> tuple[list[str], list[str]]:
    """List the bus's controllers by uid; (connections of those with a node id, problems)."""
    if assign:
        found = nodes.assign_nodes(bus)
        _record_in_sim(bus, found)
    else:
        handle = nodes.open_bus(bus)
        try:
            found = nodes.scan(handle)
        finally:
            handle.close()
    print(f"{bus}: {len(found)} controller(s) answered")
    problems = []
    for uid, node in sorted(found.items()):
        if node == framing.NODE_UNASSIGNED:
            print(f"  uid {uid.hex()}  node -  (unassigned)")
            problems.append(f"controller uid {uid.hex()} on {bus} has no CAN node id: give it one with "
                            f"`tdcr scan --connect {bus} --assign`, then `tdcr flash`")
        else:
            print(f"  uid {uid.hex()}  node {node}")
    return [nodes.node_connection(bus, n) for n in sorted(found.values()) if n != framing.NODE_UNASSIGNED], problems


def _record_in_sim(bus: str, found: dict[bytes, int]) -> None:
    """On the running sim's bus, note the node ids so every later command reaches them."""
    state = sim.read_state()
    if state is not None and state.bus is not None and state.bus.connection == bus:
        sim.record_can_nodes({uid: 0 if n == framing.NODE_UNASSIGNED else n for uid, n in found.items()})


COLUMNS = ("CONNECTION", "ID", "COMP", "SEGMENTS", "ACT", "FIRMWARE", "BOARD", "DIALECT", "STATE", "FAULTS")


def _row(found: inventory.FoundController) -> tuple[str, ...]:
    if found.identity_error is not None:
        segments = "?"
    elif found.unassigned:
        segments = "unassigned"
    else:
        segments = ",".join(map(str, found.segment_numbers))
    info = found.segments[0] if found.segments else None
    dialect = {True: "ok", False: "MISMATCH", None: "?"}[found.dialect_ok]
    return (found.connection, "-" if found.index is None else str(found.index), str(found.component_id),
            segments, str(found.actuator_count or "?"), info.firmware_version_text if info else "?",
            info.board if info else "?", dialect, found.describe_state(), found.describe_faults())


def _scan_serial(baud: int, timeout: float, exclude: list[str]) -> list[str]:
    """List the serial ports with what answered on each; the connections of those where a tdcr
    controller did (ports already among the other connections are not opened twice)."""
    taken = {c.partition(",")[0] for c in exclude}
    ports = [p for p in serialports.list_ports() if p.device not in taken]
    reports = serialports.survey(ports, baud=baud, timeout=timeout)
    if not reports:
        print("serial ports: none")
        return []
    print(f"serial ports (probed at {baud} baud):")
    rows = [(r.port.device, r.port.description or "-", r.port.usb_id or "-",
             f"SN {r.port.serial_number}" if r.port.serial_number else "-",
             r.answer.text + (f" (probe it with --connect {r.connection})" if r.answer.kind == "skipped" else ""))
            for r in reports]
    widths = [max(len(row[i]) for row in rows) for i in range(4)]
    for row in rows:
        print("  " + "  ".join(cell.ljust(width) for cell, width in zip(row[:4], widths)) + "  " + row[4])
    return [r.connection for r in reports if r.answer.kind == "controller"]


def _has_targets(robot, explicit: list[str]) -> bool:
    """Whether something other than the serial ports says where to look."""
    return bool(explicit) or (robot is not None and any(c.connection for c in robot.controller_configs())) \
        or sim.running_connections() is not None


def run(args: argparse.Namespace) -> int:
    robot = targets.load(args) if args.robot else None
    running = sim.read_state() if not args.connect and sim.running_connections() is not None else None
    sim_bus = running.bus.connection if running is not None and running.bus is not None else None
    # Serial ports are where unconfigured boards are; with a sim, a robot file's connections or
    # --connect, the user has said where to look (and the sim is the default target of every command).
    discover = args.serial or not _has_targets(robot, args.connect)
    try:
        connections = targets.connections(robot, args.connect)
    except LinkError:
        if sim_bus is None and not discover:
            raise
        connections = []  # a CAN sim whose controllers have no node id yet, or only the serial ports
    if sim_bus is not None:
        connections.append(sim_bus)  # the sim's bus: its unassigned controllers too
    if discover:
        connections += _scan_serial(args.baud, args.timeout, connections)
        if not connections:
            raise LinkError("no controller found: no serial port answered (see above) and no sim runs; give "
                            "--connect CONN, add `connection = \"...\"` to the robot file's [[controllers]], "
                            "or start the sim with `tdcr sim start`")
    bus_problems: list[str] = []
    for bus in [c for c in connections if nodes.is_bus_connection(c)]:
        reachable, problems = _scan_bus(bus, args.assign)
        bus_problems += problems
        connections = [c for c in connections if c != bus] + [c for c in reachable if c not in connections]
    with inventory.survey(connections, timeout=args.timeout,
                          signing_key=targets.signing_key(args, robot)) as found:
        rows = [COLUMNS] + [_row(c) for c in found.controllers]
        widths = [max(len(row[i]) for row in rows) for i in range(len(COLUMNS))]
        for row in rows:
            print("  ".join(cell.ljust(width) for cell, width in zip(row, widths)).rstrip())
        silent = [c for c in connections if not any(f.connection == c for f in found.controllers)]
        for connection in silent:
            print(f"{connection}: no controller answered within {args.timeout:g} s (check cable and "
                  f"power, or `tdcr sim status`)")
        problems = [p.message for p in found.problems()] + bus_problems
        print(f"{len(found.controllers)} controller(s) on {len(connections)} connection(s)"
              + (", no problems" if not problems and not silent else ""))
        for problem in problems:
            print(f"problem: {problem}")
        return 1 if problems or silent else 0
