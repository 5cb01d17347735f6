"""`tdcr scan`: list every controller on the links and flag duplicates, unassigned boards and dialect mismatches."""

from __future__ import annotations

import argparse

from tdcr import inventory
from tdcr.cli import targets


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "scan", help="find every segment controller on the links (exit 1 when something needs fixing)")
    targets.add_connect_option(parser)
    parser.add_argument("--robot", help="take the connections from this robot file's [[controllers]]")
    parser.add_argument("--timeout", type=float, default=2.0,
                        help="seconds to wait for a first heartbeat per connection (default 2)")
    parser.set_defaults(func=run)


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


def run(args: argparse.Namespace) -> int:
    robot = targets.load(args) if args.robot else None
    connections = targets.connections(robot, args.connect)
    with inventory.survey(connections, timeout=args.timeout) as found:
        rows = [COLUMNS] + [_row(c) for c in found.controllers]
        widths = [max(len(row[i]) for row in rows) for i in range(len(COLUMNS))]
        for row in rows:
            print("  ".join(cell.ljust(width) for cell, width in zip(row, widths)).rstrip())
        silent = [c for c in connections if not any(f.connection == c for f in found.controllers)]
        for connection in silent:
            print(f"{connection}: no controller answered within {args.timeout:g} s (check cable and "
                  f"power, or `tdcr sim status`)")
        problems = found.problems()
        print(f"{len(found.controllers)} controller(s) on {len(connections)} connection(s)"
              + (", no problems" if not problems and not silent else ""))
        for problem in problems:
            print(f"problem: {problem.message}")
        return 1 if problems or silent else 0
