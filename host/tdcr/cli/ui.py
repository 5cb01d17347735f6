"""`tdcr ui`: the web dashboard (the robot live in 3D, jog, move, parameters, recordings) on 127.0.0.1."""

from __future__ import annotations

import re


def register(subparsers) -> None:
    from tdcr.ui import DEFAULT_PORT
    ui = subparsers.add_parser("ui", help="web dashboard: the robot live in 3D, jog, move, parameters, recordings")
    ui._negative_number_matcher = re.compile(r"^-\.?\d")
    ui.add_argument("--robot", metavar="FILE",
                    help="robot description TOML or built-in name (default: the running sim's, else prototype)")
    ui.add_argument("--connect", action="append", metavar="CONN",
                    help="pymavlink connection string of one controller, repeat per controller; "
                         "default: the running sim (`tdcr sim start`)")
    ui.add_argument("--timeout", type=float, default=5.0, metavar="S",
                    help="seconds to wait for the controllers to answer (default 5)")
    ui.add_argument("--port", type=int, default=DEFAULT_PORT,
                    help=f"TCP port of the page (default {DEFAULT_PORT}; 0: any free port)")
    ui.add_argument("--host", default="127.0.0.1",
                    help="address to bind (default 127.0.0.1, this computer only); any other address "
                         "requires the token printed with the page's address")
    ui.add_argument("--token", help="the token for a non-loopback --host (default: a random one)")
    ui.add_argument("--no-browser", action="store_true", help="do not open a browser")
    ui.add_argument("--rate", type=float, default=30.0, metavar="HZ",
                    help="most telemetry frames per second sent to each page (default 30)")
    ui.add_argument("--telemetry-rate", type=float, default=30.0, metavar="HZ",
                    help="TDCR_CABLE_STATE rate asked of the controllers while the page runs, on their "
                         "clock; 0 leaves it as it is (default 30; the firmware's own is 20, restored "
                         "on exit)")
    ui.add_argument("--record-dir", default=".", metavar="DIR",
                    help="folder of the recordings started from the page (default: the current one)")
    ui.set_defaults(func=run_ui)


def run_ui(args) -> int:
    from tdcr.errors import UsageError
    from tdcr.ui.server import serve
    if not 0 <= args.port <= 65535:
        raise UsageError(f"--port {args.port}: 0 to 65535")
    if not 0 <= args.telemetry_rate <= 500:
        raise UsageError(f"--telemetry-rate {args.telemetry_rate:g}: 0 to 500 Hz")
    return serve(robot=args.robot, connect=args.connect, timeout=args.timeout, host=args.host,
                 port=args.port, token=args.token, open_browser=not args.no_browser, rate_hz=args.rate,
                 record_dir=args.record_dir, telemetry_hz=args.telemetry_rate or None)
