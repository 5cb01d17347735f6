"""Trajectory and recording files: play files (poses or arcs with times), tdcr recordings, Tracker exports.

All are delimited text (comma, tab or semicolon), '#' comment lines allowed, one header row
naming the columns. A Tracker (physlets.org/tracker) data table export may start with a line
naming the mass point ("mass A"), and leaves cells empty for frames it did not track.
"""

from __future__ import annotations

import csv
import math
import pathlib
import re
from dataclasses import dataclass, field

import numpy as np

from tdcr.errors import UsageError

RECORDING_COLUMNS = ["t", "x", "y", "z", "x_target", "y_target", "z_target", "state", "faults"]


@dataclass
class Table:
    """Numeric columns of a delimited file (NaN where a cell was empty)."""

    path: str
    columns: dict[str, np.ndarray]
    title: str = ""  # the mass-point line of a Tracker export, or a '# tdcr ...' comment
    comments: list[str] = field(default_factory=list)

    def has(self, *names: str) -> bool:
        return all(name in self.columns for name in names)

    def column(self, name: str) -> np.ndarray:
        try:
            return self.columns[name]
        except KeyError:
            raise UsageError(f"{self.path}: no column '{name}' (columns: {', '.join(self.columns)})") from None


def _number(cell: str) -> float:
    cell = cell.strip()
    if not cell:
        return math.nan
    try:
        return float(cell)
    except ValueError:
        # Tracker in a decimal-comma locale writes 0,123 when the delimiter is a tab.
        return float(cell.replace(",", "."))


def read_table(path: str | pathlib.Path) -> Table:
    path = pathlib.Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise UsageError(f"{path}: cannot read: {exc}") from None
    comments = [line[1:].strip() for line in text.splitlines() if line.startswith("#")]
    lines = [line for line in text.splitlines() if line.strip() and not line.startswith("#")]
    if not lines:
        raise UsageError(f"{path}: no data")
    delimiter = "\t" if "\t" in lines[0] or (len(lines) > 1 and "\t" in lines[1]) else (
        ";" if ";" in lines[0] else ",")
    rows = list(csv.reader(lines, delimiter=delimiter))
    title = ""
    if len(rows) > 1 and len([c for c in rows[0] if c.strip()]) == 1 and len(rows[1]) > 1:
        title = rows[0][0].strip()  # Tracker's mass-point line
        rows = rows[1:]
    header = [re.sub(r"\s*\(.*\)$", "", h.strip()) for h in rows[0]]  # "x (m)" -> "x"
    if not header or any(not h for h in header):
        raise UsageError(f"{path}: the first row must name every column (e.g. t,x,y)")
    data = []
    for number, row in enumerate(rows[1:], start=2):
        if len(row) < len(header):
            row = row + [""] * (len(header) - len(row))
        try:
            data.append([_number(cell) for cell in row[:len(header)]])
        except ValueError:
            raise UsageError(f"{path}: row {number}: not a number in {row}") from None
    if not data:
        raise UsageError(f"{path}: a header but no rows")
    array = np.array(data, dtype=float)
    columns = {name: array[:, i] for i, name in enumerate(header)}
    if not title:
        title = next((c for c in comments if c.startswith("tdcr")), "")
    return Table(str(path), columns, title, comments)


@dataclass
class PlayFile:
    """A play file: times and, per row, a tip position or one arc per segment."""

    times: np.ndarray
    positions: np.ndarray | None = None  # (rows, 3), m
    arcs: list | None = None  # per row: [(s, kappa, phi) per segment]


def read_play_file(path: str | pathlib.Path, segment_lengths: list[float]) -> PlayFile:
    """Columns t,x,y,z (tip poses, m) or t,kappa1,phi1[,s1],kappa2,... (arcs; s defaults to the
    segment length; a 1-segment file may say kappa,phi[,s])."""
    table = read_table(path)
    times = table.column("t")
    if np.any(~np.isfinite(times)):
        raise UsageError(f"{path}: every row needs a time t")
    if table.has("x", "y", "z"):
        positions = np.stack([table.column(c) for c in ("x", "y", "z")], axis=1)
        if not np.all(np.isfinite(positions)):
            raise UsageError(f"{path}: a row has an empty or non-finite x, y or z")
        return PlayFile(times, positions=positions)
    names = dict(table.columns)
    if len(segment_lengths) == 1:
        for base in ("kappa", "phi", "s"):
            if base in names:
                names[f"{base}1"] = names.pop(base)
    if "kappa1" not in names:
        raise UsageError(f"{path}: columns t,x,y,z (tip poses) or t,kappa1,phi1[,s1],... (arcs) expected, "
                         f"got {', '.join(table.columns)}")
    arcs = []
    for row in range(len(times)):
        row_arcs = []
        for k, length in enumerate(segment_lengths, start=1):
            if f"kappa{k}" not in names or f"phi{k}" not in names:
                raise UsageError(f"{path}: the robot has {len(segment_lengths)} segments: columns "
                                 f"kappa{k} and phi{k} are missing")
            s = names[f"s{k}"][row] if f"s{k}" in names else length
            arc = (float(s), float(names[f"kappa{k}"][row]), float(names[f"phi{k}"][row]))
            if not all(math.isfinite(v) for v in arc) or arc[0] <= 0 or arc[1] < 0:
                raise UsageError(f"{path}: row {row + 2}: segment {k} needs s > 0, kappa >= 0, finite phi")
            row_arcs.append(arc)
        arcs.append(row_arcs)
    return PlayFile(times, arcs=arcs)


class RecordingWriter:
    """A tdcr recording: time, tip from FK of measured cables, target tip, state, cables."""

    def __init__(self, path: str | pathlib.Path, actuators: int, robot_name: str):
        self.path = pathlib.Path(path)
        try:
            self._file = self.path.open("w", newline="", encoding="utf-8")
        except OSError as exc:
            raise UsageError(f"{path}: cannot write: {exc}") from None
        self._file.write(f"# tdcr recording, robot {robot_name}; lengths in m, time in s\n")
        self._writer = csv.writer(self._file)
        self._writer.writerow(RECORDING_COLUMNS + [f"l{i}" for i in range(actuators)]
                              + [f"l{i}_setpoint" for i in range(actuators)])
        self.rows = 0

    def write(self, t: float, tip, target_tip, state: int, faults: int, lengths, setpoints) -> None:
        values = [t, *tip, *target_tip]
        self._writer.writerow([f"{v:.6f}" for v in values] + [state, faults]
                              + [f"{v:.7f}" for v in lengths] + [f"{v:.7f}" for v in setpoints])
        self.rows += 1

    def close(self) -> None:
        self._file.close()
