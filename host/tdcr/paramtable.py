"""The firmware's parameter table on the host: type, default, range, flags and meaning of every parameter.

The truth is the firmware's: names, types, defaults, ranges and flags come from the X-macro
table of firmware/core/params.h, the meanings from the parameter table of docs/firmware.md. In a
checkout both are read from there; an installed wheel carries the same table as JSON, written
into the package by its build step (host/setup.py calls from_sources()). So `tdcr param` can
describe a parameter and check a value against its range without a checkout or a board.
Stdlib only: the wheel's build step imports this module.
"""

from __future__ import annotations

import fnmatch
import functools
import json
import math
import re
from dataclasses import asdict, dataclass

from tdcr import checkout
from tdcr.errors import TdcrError, UsageError

PARAMS_H = "firmware/core/params.h"
FIRMWARE_DOC = "docs/firmware.md"
PACKAGED_TABLE = "params.json"
MAV_PARAM_TYPE = {"int": 6, "float": 9}  # MAV_PARAM_TYPE_INT32, MAV_PARAM_TYPE_REAL32
FLAG_NAMES = {"PARAM_FLAG_REBOOT": "reboot", "PARAM_FLAG_IDENTITY": "identity",
              "PARAM_FLAG_DISARMED": "disarmed"}
FLAG_LETTERS = {"reboot": "R", "identity": "I", "disarmed": "D"}  # docs/firmware.md's Flags column
FLAG_HELP = {"reboot": "takes effect after save + reboot", "identity": "identity, kept by a config reset",
             "disarmed": "changes only while disarmed"}


class ParamTableError(TdcrError):
    """The parameter table cannot be read (a source is missing or no longer has the expected form)."""


@dataclass(frozen=True)
class ParamDoc:
    """One firmware parameter as params.h defines it, with its meaning from docs/firmware.md."""

    name: str
    type: str  # "int" or "float"
    default: float
    min: float
    max: float
    flags: tuple[str, ...]  # of "reboot", "identity", "disarmed"
    meaning: str

    @property
    def mav_type(self) -> int:
        return MAV_PARAM_TYPE[self.type]

    def show(self, value: float) -> str:
        return str(int(value)) if self.type == "int" else f"{value:g}"

    @property
    def range_text(self) -> str:
        return f"{self.show(self.min)}..{self.show(self.max)}"

    def refusal(self, value: float) -> str | None:
        """Why the firmware refuses this value (range and type only; rules that tie parameters
        together, such as ACT_COUNT 3 or 6, are the board's to check), None when it takes it."""
        if not math.isfinite(value):
            return f"{self.name} takes finite numbers only"
        if self.type == "int" and not float(value).is_integer():
            return f"{self.name} is an integer parameter: {value:g} is not an integer"
        if not self.min <= value <= self.max:
            return f"{self.name} takes {self.range_text}: {value:g} is outside"
        return None


# -- reading the sources -----------------------------------------------------------------------

_DEFINE = re.compile(r"^[ \t]*#define[ \t]+(\w+)(?:\((\w*)\))?[ \t]*(.*)$", re.M)
_CALL = re.compile(r"(\w+)\s*\(([^()]*)\)")


def _number(text: str) -> float:
    try:
        return float(text.strip().rstrip("fFuU"))
    except ValueError:
        raise ParamTableError(f"{PARAMS_H}: '{text.strip()}' is not a number") from None


def _flag_names(flags: str, defines: dict, depth: int = 0) -> list[str]:
    """The flag names of an X(...) flags field: PARAM_FLAG_* joined by |, or object-like macros
    (#define PFLAG_D PARAM_FLAG_DISARMED) that stand for such a field."""
    names = []
    for flag in (f.strip().strip("()") for f in flags.split("|")):
        if flag in ("", "0"):
            continue
        if flag in FLAG_NAMES:
            names.append(FLAG_NAMES[flag])
        elif flag in defines and defines[flag][0] is None and depth < 4:
            names += _flag_names(defines[flag][1], defines, depth + 1)
        else:
            raise ParamTableError(f"{PARAMS_H}: unknown parameter flag {flag}")
    return names


def parse_params_h(text: str) -> list[tuple[str, str, tuple[str, ...], float, float, float]]:
    """(name, type, flags, default, min, max) of every entry of PARAM_TABLE, in table order,
    with the per-actuator and per-segment macros expanded as the preprocessor would."""
    defines = {m.group(1): (m.group(2), m.group(3)) for m in _DEFINE.finditer(text.replace("\\\n", " "))}
    if "PARAM_TABLE" not in defines:
        raise ParamTableError(f"{PARAMS_H}: no #define PARAM_TABLE")
    rows = []

    def expand(body: str, depth: int = 0) -> None:
        for call in _CALL.finditer(body):
            name, args = call.group(1), call.group(2)
            if name == "X":
                fields = [f.strip() for f in args.split(",")]
                if len(fields) != 6:
                    raise ParamTableError(f"{PARAMS_H}: X({args}) does not have 6 fields")
                pid, kind, flags, default, low, high = fields
                if kind not in ("PARAM_INT32", "PARAM_FLOAT"):
                    raise ParamTableError(f"{PARAMS_H}: {pid}: unknown type {kind}")
                names = tuple(dict.fromkeys(_flag_names(flags, defines)))
                rows.append((pid, "int" if kind == "PARAM_INT32" else "float", names,
                             _number(default), _number(low), _number(high)))
            elif name in defines and defines[name][0] and depth < 4:
                param, macro = defines[name]
                expand(re.sub(r"\s*##\s*", "", re.sub(rf"\b{param}\b", args.strip(), macro)), depth + 1)
            else:
                raise ParamTableError(f"{PARAMS_H}: PARAM_TABLE uses {name}(...), which is not a table macro")

    expand(defines["PARAM_TABLE"][1])
    return rows


def _doc_names(cell: str) -> list[str]:
    """The parameter names one row of the docs' table covers: 'STROKE_MIN / STROKE_MAX',
    'ACTn_CABLE0 (n = 1..6)', 'SEGn_ANG1..3' (per-actuator and per-segment names keep their n)."""
    names = []
    for part in re.sub(r"\(.*?\)", "", cell).split("/"):
        part = part.strip().strip("`")
        ranged = re.fullmatch(r"(\w*?)(\d+)\.\.(\d+)", part)
        if ranged:
            names += [f"{ranged.group(1)}{i}" for i in range(int(ranged.group(2)), int(ranged.group(3)) + 1)]
        elif part:
            names.append(part)
    return names


def parse_doc_table(markdown: str) -> dict[str, dict[str, str]]:
    """Each documented name (or template such as ACTn_REV) -> its row's cells, from the table of
    the "## Parameters" section."""
    section = re.search(r"^## Parameters\n(.*?)(?=^## |\Z)", markdown, re.M | re.S)
    if section is None:
        raise ParamTableError(f"{FIRMWARE_DOC}: no '## Parameters' section")
    lines = [line for line in section.group(1).splitlines() if line.startswith("|")]
    if len(lines) < 3:
        raise ParamTableError(f"{FIRMWARE_DOC}: the Parameters section has no table")
    header = [cell.strip().lower() for cell in lines[0].strip("|").split("|")]
    found = {}
    for line in lines[2:]:
        cells = dict(zip(header, (cell.strip() for cell in line.strip().strip("|").split("|"))))
        for name in _doc_names(cells.get("name", "")):
            found[name] = cells
    return found


def template_of(name: str) -> str:
    """ACT3_REV -> ACTn_REV, SEG2_LENGTH -> SEGn_LENGTH: how the docs name per-unit parameters."""
    return re.sub(r"^(ACT|SEG)\d+_", r"\1n_", name)


def from_sources(params_h: str, firmware_md: str) -> list[ParamDoc]:
    docs = parse_doc_table(firmware_md)
    table = []
    for name, kind, flags, default, low, high in parse_params_h(params_h):
        row = docs.get(name) or docs.get(template_of(name)) or {}
        table.append(ParamDoc(name, kind, default, low, high, flags, row.get("meaning", "")))
    return table


def to_json(table: list[ParamDoc]) -> str:
    return json.dumps({"sources": [PARAMS_H, FIRMWARE_DOC], "params": [asdict(p) for p in table]}, indent=1)


def from_json(text: str) -> list[ParamDoc]:
    return [ParamDoc(**{**p, "flags": tuple(p["flags"])}) for p in json.loads(text)["params"]]


# -- the table of this tdcr --------------------------------------------------------------------

@functools.cache
def table() -> dict[str, ParamDoc]:
    """Every firmware parameter by name, in the firmware's order: from the checkout's sources when
    there is one, else from the copy the wheel was built with."""
    root = checkout.root()
    try:
        if root is not None:
            params = from_sources((root / PARAMS_H).read_text(), (root / FIRMWARE_DOC).read_text())
        else:
            params = from_json(checkout.packaged(PACKAGED_TABLE).read_text())
    except OSError as exc:
        raise ParamTableError(f"the firmware's parameter table cannot be read: {exc}") from None
    return {p.name: p for p in params}


def lookup(name: str) -> ParamDoc | None:
    return table().get(name)


def select(patterns: list[str]) -> list[ParamDoc]:
    """The parameters named (exactly or by a shell pattern such as PID_* or ACT?_REV), in table
    order; a pattern that matches nothing is a UsageError naming the closest names."""
    params = table()
    if not patterns:
        return list(params.values())
    chosen: dict[str, ParamDoc] = {}
    for pattern in patterns:
        matches = [p for name, p in params.items() if fnmatch.fnmatchcase(name, pattern.upper())]
        if not matches:
            import difflib
            close = difflib.get_close_matches(pattern.upper(), params, n=3)
            hint = f" (did you mean {', '.join(close)}?)" if close else " (`tdcr param describe` lists them all)"
            raise UsageError(f"no firmware parameter {pattern}{hint}")
        chosen.update((p.name, p) for p in matches)
    return [p for name, p in params.items() if name in chosen]
