"""`tdcr param list|get|set|save|load|diff|describe`: one controller's parameters by name, with backup files and restore."""

from __future__ import annotations

import argparse
import datetime
import math
import pathlib

from tdcr import inventory, paramtable, provision
from tdcr.cli import targets
from tdcr.errors import ParamError, UsageError
from tdcr.link import Param, ParamClient


def register(subparsers) -> None:
    parser = subparsers.add_parser("param", help="list, get, set, save, back up and restore controller parameters")
    sub = parser.add_subparsers(dest="param_command", metavar="ACTION", required=True)

    def action(name: str, help_text: str, func):
        p = sub.add_parser(name, help=help_text)
        which = p.add_mutually_exclusive_group()
        which.add_argument("--segment", type=int, help="the controller driving this segment (0 = base)")
        which.add_argument("--controller", type=int, help="the controller with this index (CTRL_INDEX)")
        targets.add_connect_option(p)
        targets.add_robot_option(p)
        p.set_defaults(func=func)
        return p

    action("list", "every parameter and its value", run_list)
    get = action("get", "the value of some parameters", run_get)
    get.add_argument("names", nargs="+", metavar="NAME")
    set_ = action("set", "set parameters (in RAM: `tdcr param save` keeps them)", run_set)
    set_.add_argument("pairs", nargs="+", metavar="NAME VALUE",
                      help="pairs NAME VALUE or NAME=VALUE")
    save = action("save", "store the parameters in the controller's flash (never reboots) and back "
                  "them up to a file", run_save)
    save.add_argument("--file", help="backup file (default: segment<N>.params in the current folder)")
    save.add_argument("--no-backup", action="store_true", help="only store in flash")
    load = action("load", "restore parameters from a backup file", run_load)
    load.add_argument("file")
    load.add_argument("--save", action="store_true", help="store them in flash afterwards")
    diff = action("diff", "compare with a backup file, or with what the robot file asks (no FILE)", run_diff)
    diff.add_argument("file", nargs="?")
    describe = sub.add_parser("describe", help="what parameters mean: type, default, range, flags (the "
                              "firmware's table; no board needed)")
    describe.add_argument("names", nargs="*", metavar="NAME",
                          help="names or shell patterns such as PID_* (default: every parameter)")
    describe.set_defaults(func=run_describe)


def _target(args: argparse.Namespace):
    robot = targets.load(args) if args.robot else None
    found = inventory.survey(targets.connections(robot, args.connect),
                             signing_key=targets.signing_key(args, robot))
    try:
        return found, targets.pick(found, args.segment, args.controller)
    except BaseException:
        found.close()
        raise


def _show(param: Param) -> str:
    if isinstance(param.value, int):
        return str(param.value)
    return f"{param.value:.9g}"


def _number(text: str) -> float | int:
    try:
        value = float(text)
    except ValueError:
        raise UsageError(f"'{text}' is not a number") from None
    if not math.isfinite(value):
        raise UsageError(f"'{text}' is not a finite number")
    return int(value) if value.is_integer() and "." not in text and "e" not in text.lower() else value


def run_list(args: argparse.Namespace) -> int:
    found, controller = _target(args)
    with found:
        for name, param in controller.params().list().items():
            print(f"{name:<16} {_show(param)}")
    return 0


def run_get(args: argparse.Namespace) -> int:
    found, controller = _target(args)
    with found:
        params = controller.params()
        for name in args.names:
            print(f"{name:<16} {_show(params.get(name))}")
    return 0


def run_set(args: argparse.Namespace) -> int:
    words = [part for word in args.pairs for part in (word.split("=", 1) if "=" in word else [word])]
    if len(words) % 2 or not all(words):
        raise UsageError("param set takes NAME VALUE pairs (or NAME=VALUE)")
    pairs = [(words[i], _number(words[i + 1])) for i in range(0, len(words), 2)]
    check_documented(pairs)
    found, controller = _target(args)
    with found:
        params = controller.params()
        for name, value in pairs:
            param = _set_saying_why(params, name, value)
            print(f"{name:<16} {_show(param)}")
    print("set in RAM only: `tdcr param save` stores them in flash")
    return 0


def _set_saying_why(params: ParamClient, name: str, value: float | int) -> Param:
    """params.set, with the controller's own reason (its STATUSTEXT, sent before the PARAM_VALUE
    that keeps the old value: the cross-check or lock it broke) in the error."""
    def from_target(msg) -> bool:
        return (msg.get_type() == "STATUSTEXT" and msg.get_srcSystem() == params.target_system
                and msg.get_srcComponent() == params.target_component)

    with params.channel.waiter(from_target) as texts:
        try:
            return params.set(name, value)
        except ParamError as exc:
            said = []
            while (msg := texts.get(0.0)) is not None:
                text = msg.text.decode("utf-8", "replace") if isinstance(msg.text, bytes) else msg.text
                said.append(text.rstrip("\0"))
            if not said:
                raise
            raise ParamError(f"{exc}: the controller says \"{'; '.join(said)}\"") from None


def check_documented(pairs: list[tuple[str, float | int]]) -> None:
    """Refuse, before any board is asked, a value outside the documented range of its parameter
    (names the table does not have are left to the board to answer)."""
    for name, value in pairs:
        doc = paramtable.lookup(name)
        reason = doc.refusal(value) if doc is not None else None
        if reason:
            raise UsageError(f"{reason} (`tdcr param describe {name}`); nothing was set")


def run_describe(args: argparse.Namespace) -> int:
    rows = [("NAME", "TYPE", "DEFAULT", "RANGE", "FLAGS", "MEANING")]
    for doc in paramtable.select(args.names):
        flags = " ".join(paramtable.FLAG_LETTERS[f] for f in doc.flags) or "-"
        rows.append((doc.name, doc.type, doc.show(doc.default), doc.range_text, flags, doc.meaning))
    widths = [max(len(row[i]) for row in rows) for i in range(5)]
    for row in rows:
        print("  ".join(cell.ljust(width) for cell, width in zip(row[:5], widths)) + "  " + row[5])
    used = sorted({flag for doc in paramtable.select(args.names) for flag in doc.flags})
    if used:
        print("flags: " + "; ".join(f"{paramtable.FLAG_LETTERS[f]} {paramtable.FLAG_HELP[f]}" for f in used))
    return 0


def backup_name(controller: inventory.FoundController) -> str:
    if controller.segment_numbers:
        return f"segment{controller.segment_numbers[0]}.params"
    return f"controller{controller.index}.params"


def write_backup(path: pathlib.Path, controller: inventory.FoundController, values: dict[str, Param]) -> None:
    """MAVProxy's NAME VALUE format (MAVProxy and QGroundControl can load it too), with a header."""
    info = controller.segments[0] if controller.segments else None
    stamp = datetime.datetime.now().isoformat(timespec="seconds")
    lines = [f"# tdcr parameters of {controller.label}",
             f"# segments {','.join(map(str, controller.segment_numbers)) or 'unassigned'}, board "
             f"{info.board if info else '?'}, firmware {info.firmware_version_text if info else '?'}, {stamp}"]
    lines += [f"{name:<16} {_show(param)}" for name, param in values.items()]
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text("\n".join(lines) + "\n")
    tmp.replace(path)


def read_backup(path: pathlib.Path) -> dict[str, float | int]:
    try:
        text = path.read_text()
    except OSError as exc:
        raise UsageError(f"cannot read {path}: {exc}") from None
    values: dict[str, float | int] = {}
    for number, line in enumerate(text.splitlines(), 1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        fields = line.replace(",", " ").split()
        if len(fields) != 2:
            raise UsageError(f"{path}:{number}: expected NAME VALUE, got '{line}'")
        values[fields[0]] = _number(fields[1])
    return values


def run_save(args: argparse.Namespace) -> int:
    found, controller = _target(args)
    with found:
        params = controller.params()
        params.save()
        print(f"{controller.label}: parameters stored in flash (no reboot)")
        if not args.no_backup:
            path = pathlib.Path(args.file or backup_name(controller))
            write_backup(path, controller, params.list())
            print(f"backup written to {path} (restore with `tdcr param load {path}`)")
    return 0


def _changes(current: dict[str, Param], wanted: dict[str, float | int]) -> list[provision.Change]:
    unknown = [name for name in wanted if name not in current]
    if unknown:
        raise ParamError(f"the controller has no parameter {', '.join(unknown[:4])}: is the file from "
                         f"another firmware version?")
    return provision.differences(current, wanted)


def run_load(args: argparse.Namespace) -> int:
    wanted = read_backup(pathlib.Path(args.file))
    found, controller = _target(args)
    with found:
        params = controller.params()
        current = params.list()
        # SEG_INDEX last, as provisioning does: a board is never half-restored under a segment.
        changes = sorted(_changes(current, wanted), key=lambda c: c.name == "SEG_INDEX")
        for change in changes:
            params.set(change.name, change.new, current[change.name].type)
            print(f"  {change}")
        print(f"{controller.label}: restored {len(changes)} parameter(s) from {args.file}"
              + ("" if changes else " (all were equal)"))
        reboot = [c.name for c in changes if c.name in provision.REBOOT_PARAMS]
        if reboot:
            print(f"{', '.join(reboot)} take effect after save and a reboot")
        if args.save:
            params.save()
            print("stored in flash (no reboot)")
        elif changes:
            print("in RAM only: `tdcr param save` stores them in flash")
    return 0


def run_diff(args: argparse.Namespace) -> int:
    found, controller = _target(args)
    with found:
        current = controller.params().list()
        if args.file:
            wanted, source = read_backup(pathlib.Path(args.file)), args.file
        else:
            robot = targets.load(args)
            if controller.index is None:
                raise UsageError(f"{controller.label} has no controller index yet: nothing in the robot "
                                 f"file to compare with (give it one with `tdcr flash --segment N`)")
            wanted, source = provision.controller_parameters(robot, controller.index), robot.source
        changes = _changes(current, wanted)
        for change in changes:
            print(f"{change.name:<16} controller {provision.format_value(change.old):>12}   "
                  f"{source} {provision.format_value(change.new)}")
        print(f"{controller.label}: {len(changes)} parameter(s) differ from {source}")
    return 1 if changes else 0
