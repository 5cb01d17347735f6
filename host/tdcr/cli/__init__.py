"""The `tdcr` command line: one sub-module per command group, each with register(subparsers)."""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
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
    "tdcr.cli.provision",
    "tdcr.cli.scan",
    "tdcr.cli.chain",
    "tdcr.cli.param",
    "tdcr.cli.key",
    "tdcr.cli.calibrate",
    "tdcr.cli.ui",
]


def version_text() -> str:
    """The package version and the dialect hash it speaks (what a controller must report)."""
    from tdcr import __version__, protocol

    return f"tdcr {__version__} (dialect 0x{protocol.dialect_hash():08x})"


class _VersionAction(argparse.Action):
    """--version, computed when asked: the dialect is loaded only then."""

    def __init__(self, option_strings, dest, **kwargs):
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS,
                         help="print the version and the dialect hash, then exit")

    def __call__(self, parser, namespace, values, option_string=None):
        try:
            text = version_text()
        except TdcrError as exc:
            parser.exit(1, f"tdcr: error: {exc}\n")
        print(text)
        parser.exit(0)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="tdcr",
        description="Tendon-driven continuum robot tool: kinematics, SITL, motion, flashing.",
    )
    parser.add_argument("--version", action=_VersionAction)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def _raise_interrupt(_signum, _frame) -> None:
    raise KeyboardInterrupt


STOP_SIGNALS = (signal.SIGTERM, signal.SIGHUP)


@contextlib.contextmanager
def _stop_signals_as_ctrl_c():
    """`kill` (SIGTERM) and a closed terminal (SIGHUP) stop a command the way Ctrl-C does: a
    motion disarms the controllers and says so, instead of dying and leaving them armed to their
    watchdog fault."""
    if threading.current_thread() is not threading.main_thread():
        yield  # only the main thread may install handlers
        return
    previous = {sig: signal.signal(sig, _raise_interrupt) for sig in STOP_SIGNALS}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _quiet_stdout() -> None:
    """After a reader closed our stdout (`tdcr status | head`), send the rest nowhere: Python
    would otherwise fail again flushing it at exit."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        with _stop_signals_as_ctrl_c():
            code = args.func(args)
    except BrokenPipeError:
        # The reader of our output left. A motion was stopped and disarmed on the way out
        # (tdcr/session.py); say so where it can still be read.
        _quiet_stdout()
        print("tdcr: output closed (broken pipe): stopped; anything this command armed was disarmed",
              file=sys.stderr)
        return 141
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
