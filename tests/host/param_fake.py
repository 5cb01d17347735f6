"""A fake controller with the firmware's real parameter table (parsed from firmware/core/params.h) for host tests.

It builds on the link's FakeController: parameters keep the firmware's names, types, defaults
and ranges (a value out of range is answered with the old one, as the firmware does), SEG_INDEX
changes what TDCR_SEGMENT_INFO reports, PREFLIGHT_STORAGE saves and reboot restores the saved
values. So provisioning code that uses a wrong name or unit fails here, not on the robot.
"""

from __future__ import annotations

import math
import pathlib
import re

from fake_controller import USER1, MAV_RESULT_ACCEPTED, MAV_RESULT_DENIED, FakeController, FakeSegment
from tdcr import protocol

PARAMS_H = pathlib.Path(__file__).resolve().parents[2] / "firmware" / "core" / "params.h"
MAV_CMD_PREFLIGHT_STORAGE = 245
MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN = 246
INT32, REAL32 = 6, 9
UNASSIGNED = 255

_X = re.compile(r"X\((\w+?(?:##n##\w+)?),\s*PARAM_(INT32|FLOAT),\s*([^,]+),\s*([-\d.f]+),\s*([-\d.f]+),\s*([-\d.f]+)\)")


def _number(text: str) -> float:
    return float(text.rstrip("f"))


def firmware_param_table() -> list[tuple[str, int, float, float, float]]:
    """(name, MAV_PARAM_TYPE, default, min, max) of every firmware parameter, in table order."""
    source = PARAMS_H.read_text().replace("\\\n", " ")
    macros = {}
    for name in ("PARAM_ACTUATOR", "PARAM_SEGMENT"):
        body = re.search(rf"#define {name}\(n\)(.*)", source).group(1)
        macros[name] = _X.findall(body)
    table_body = re.search(r"#define PARAM_TABLE(.*)", source).group(1)
    rows = []
    for item in re.finditer(r"X\([^)]*\)|(PARAM_ACTUATOR|PARAM_SEGMENT)\((\d)\)", table_body):
        if item.group(1):
            expanded = [(n.replace("##n##", item.group(2)), *rest) for n, *rest in macros[item.group(1)]]
        else:
            expanded = _X.findall(item.group(0))
        for name, kind, _flags, default, low, high in expanded:
            rows.append((name, INT32 if kind == "INT32" else REAL32, _number(default), _number(low), _number(high)))
    return rows


class ParamTableController(FakeController):
    """FakeController whose parameters are the firmware's, validated like the firmware validates them."""

    def __init__(self, index: int | None = 0, actuators: int = 3, seg_index: int = UNASSIGNED,
                 board: str = "fake", **kwargs):
        """index None: a factory-fresh hardware board (CTRL_INDEX 255, component 99, and a new
        CTRL_INDEX takes effect at reboot); a number: fixed at boot, as the sim's --index."""
        self.table = {name: (kind, low, high) for name, kind, _d, low, high in firmware_param_table()}
        self.fixed_index = index is not None
        super().__init__(index=index if index is not None else 74, segments=(0,), board=board, **kwargs)
        self.params = {name: (default, kind) for name, kind, default, _l, _h in firmware_param_table()}
        self.params["CTRL_INDEX"] = (float(index if index is not None else UNASSIGNED), INT32)
        self.params["ACT_COUNT"] = (float(actuators), INT32)
        self.params["SEG_INDEX"] = (float(seg_index), INT32)
        self.saved_params = None
        self.reboots = 0
        self._reboot_pending = False
        self.set_log: list[str] = []  # names of every PARAM_SET taken, in order
        self._follow_identity()

    def _follow_identity(self) -> None:
        """Segments as the firmware reports them: SEG_INDEX + k (uint8), ACT_COUNT / 3 of them."""
        base = int(self.params["SEG_INDEX"][0])
        count = int(self.params["ACT_COUNT"][0]) // 3
        self.segments = {(base + k) & 0xFF: FakeSegment((base + k) & 0xFF) for k in range(count)}
        for k, seg in enumerate(self.segments.values()):
            p = lambda name: self.params[f"SEG{k + 1}_{name}"][0]  # noqa: E731 - local shorthand
            seg.length, seg.radius, seg.sections = p("LENGTH") * 1e-3, p("RADIUS") * 1e-3, int(p("SECTIONS"))
            seg.angles_deg = (p("ANG1"), p("ANG2"), p("ANG3"))

    def cable_limits(self, channel: int) -> tuple[float, float]:
        """(min, max) cable length, m, of channel n (1-based), as the firmware derives them."""
        zero = self.params[f"ACT{channel}_CABLE0"][0]
        sign = -1.0 if self.params[f"ACT{channel}_REV"][0] else 1.0
        ends = [(zero + sign * self.params[key][0]) * 1e-3 for key in ("STROKE_MIN", "STROKE_MAX")]
        return min(ends), max(ends)

    def _segment_info(self, seg: FakeSegment):
        k = list(self.segments).index(seg.index)
        limits = [self.cable_limits(3 * k + t + 1) for t in range(3)]
        return self._mav.tdcr_segment_info_encode(
            [0x1000 + self.component, 0, 0], 0x01000000, self.dialect_hash, seg.length, seg.radius,
            [math.radians(a) for a in seg.angles_deg], [lo for lo, _ in limits], [hi for _, hi in limits],
            self.params["SPEED_MAX"][0] * 1e-3, seg.index, len(self.segments),
            int(self.params["ACT_COUNT"][0]), seg.sections, 2, self.board.encode())

    def _handle(self, msg) -> None:
        if msg.get_type() == "PARAM_SET" and msg.target_component == self.component and not self.drop_param_sets:
            name = msg.param_id
            if name in self.params:
                kind, low, high = self.table[name]
                value = msg.param_value
                integral = kind == REAL32 or value == math.floor(value)
                if math.isfinite(value) and low <= value <= high and integral and self._cross_checks(name, value):
                    self.params[name] = (value, kind)
                    self.set_log.append(name)
                    if name == "SEG_INDEX":
                        self._follow_identity()
                self._send(self._param_value(name))  # always: the value now in force
            return
        super()._handle(msg)

    def _cross_checks(self, name: str, value: float) -> bool:
        """Two of the firmware's per-write rules (core/settings.c), whose order matters."""
        values = {key: v for key, (v, _) in self.params.items()}
        values[name] = value
        return values["STROKE_MIN"] < values["STROKE_MAX"] and values["SPEED_MAX"] <= values["SPEED_RATED"]

    def _command(self, msg) -> int:
        if msg.command == MAV_CMD_PREFLIGHT_STORAGE:
            if int(msg.param1) != 1:
                return MAV_RESULT_DENIED
            self.saved_params = dict(self.params)
            return MAV_RESULT_ACCEPTED
        if msg.command == MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN:
            self._reboot_pending = True  # after the ACK has left, like the firmware
            return MAV_RESULT_ACCEPTED
        return super()._command(msg)

    def _step(self) -> None:
        if self._reboot_pending:
            self._reboot_pending = False
            self.reboots += 1
            self.params = dict(self.saved_params) if self.saved_params is not None else self.params
            if not self.fixed_index:
                index = int(self.params["CTRL_INDEX"][0])
                self.component = USER1 + (index if index != UNASSIGNED else 74)
                self._mav = protocol.new_link(self.system_id, self.component)
            self._follow_identity()
        super()._step()

    def value(self, name: str) -> float:
        return self.params[name][0]
