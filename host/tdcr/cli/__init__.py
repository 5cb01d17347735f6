"""The `tdcr` command line: one sub-module per command group, each with register(subparsers)."""

from __future__ import annotations

import argparse
import contextlib
import importlib
import signal
import sys
import threading

from tdcr.errors import TdcrError

# Command groups, in help order. Each module defines register(subparsers) and sets
# `func` on its parsers; a function returns an exit code (0 when it returns None).
COMMAND_MODULES = [
    "tdcr.cli.kin",
    "tdcr.cli.robot",
    "tdcr.cli.sim",
    "tdcr.cli.flash",
    "tdcr.cli.scan",
    "tdcr.cli.chain",
    "tdcr.cli.param",
    "tdcr.cli.ui",
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="tdcr",
        description="Tendon-driven continuum robot tool: kinematics, SITL, motion, flashing.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def _raise_interrupt(_signum, _frame) -> None:
    raise KeyboardInterrupt


@contextlib.contextmanager
def _sigterm_as_ctrl_c():
    """`kill` (SIGTERM) stops a command the way Ctrl-C does: a motion disarms the controllers
    and says so, instead of dying and leaving them to their watchdog fault."""
    if threading.current_thread() is not threading.main_thread():
        yield  # only the main thread may install handlers
        return
    previous = signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        with _sigterm_as_ctrl_c():
            code = args.func(args)
    except TdcrError as exc:
        # One clear line on stderr; the traceback helps nobody at the robot.
        print(f"tdcr: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("tdcr: interrupted", file=sys.stderr)
        return 130
    return 0 if code is None else int(code)


if __name__ == "__main__":
    sys.exit(main())
