"""Calibration data: actuator pulls and measured tip positions, from the ftdcr CSV format or a tdcr recording joined with a tracker export.

Two inputs give the same Dataset:
- the ftdcr format (../shared/data/ftdcr_v4/train.csv): `timestamp`, optional `pattern_label`,
  one `<name>_mm` column per actuator in tendon order (pull, positive = cable shortened) and
  `tip_x, tip_y, tip_z`, all in mm (a `_m` suffix on the pull columns means metres);
- a `tdcr record` CSV (measured cable lengths l0.., m) joined by time with a tracker export
  (Tracker's text export or a t,x,y,z CSV, read as `tdcr validate` reads them). A recording's
  cable length l becomes a pull past home: home_length - l (docs/robot.md).
Internally everything is in m; `unit` remembers what the file used, so predictions go back in it.

A recording's cable readings are encoder counts, and where an actuator rests within its count
depends on how it got there: a controller stops it once the count is reached, and it coasts on
(or its lead screw's backlash leaves the cable behind) in the direction it was going. So each
sample carries, per cable, the direction of that cable's last move (approach: +1 pulling, -1
releasing, 0 unknown), for the fit to find the common overshoot (fit.py), and pull_sigma, the
rest of the reading error (uniform within a count: step / sqrt(12)). Averaging a hold's readings
removes neither. Without them, a calibration whose tracker is about as good as its encoders
reports sigmas too small: the SITL calibration's errors came out 1.2-1.3x its sigmas, the sim's
actuators resting a quarter count past their readings.
"""

from __future__ import annotations

import csv
import math
import pathlib
import re
from dataclasses import dataclass, field

import numpy as np

from tdcr.errors import UsageError
from tdcr.kinematics.chain import tendon_routing
from tdcr.robot import Robot

TIP_COLUMNS = ("tip_x", "tip_y", "tip_z")
_PULL_COLUMN = re.compile(r"^(?P<name>.+)_(?P<unit>mm|m)$")
_UNITS = {"mm": 1000.0, "m": 1.0}
# A tracker sample is joined to the recording only if the recording has a row this close in
# time: cables interpolated across a longer gap (a pause in telemetry) are a guess.
MAX_JOIN_GAP = 0.25  # s
# --time-offset auto: both speeds on a grid this fine, smoothed over this long (a tracker's noise
# differentiated at its own rate would swamp the motion), and a match must correlate this well.
ALIGN_STEP = 0.02  # s
ALIGN_SMOOTHING = 0.2  # s
ALIGN_MIN_CORRELATION = 0.5
# --at-rest: a tracker sample counts as quasi-static if no recorded cable moved more than
# REST_SPAN within REST_WINDOW either side of it (2 encoder counts of the seed's actuators at
# 20 counts/mm: what a holding controller jitters by, one count either way). Compared with
# REST_ROUNDING to spare: two readings exactly 2 counts apart differ by 1.0000000000000167e-4 m
# or 9.999999999998899e-05 m as their values fall, and holds came apart into two samples of one
# measurement. (A limit half a count wider was tried: the SITL calibration then found fewer
# holds and recovered its plant worse.) Samples on a ramp carry the two clocks' misalignment
# times the motion's speed, an error no model of the robot holds.
REST_WINDOW = 0.25  # s
REST_SPAN = 0.0001  # m
REST_ROUNDING = 1e-9  # m
READING_STEP_REPEATS = 3
# A cable's move, for the direction it last moved in: more than this many reading steps (the
# sim's controllers overshoot a count and settle back two).
MOVE_STEPS = 3


@dataclass
class Dataset:
    """Samples of one robot: what its actuators pulled and where the tracker saw the tip."""

    source: str  # file name(s), for messages and the report
    times: np.ndarray  # (M,) s, the data's own clock
    pulls: np.ndarray  # (M, actuators) m, pull past home, positive = cable shortened
    tips: np.ndarray  # (M, 3) m, measurement frame; NaN for an axis the tracker does not see
    labels: list[str]  # (M,) the motion each sample belongs to ('' = unknown)
    unit: float = 1.0  # the file's length unit per m (1000 for mm)
    files: list[str] = field(default_factory=list)  # (M,) the file each sample came from
    # (M,) m: 1-sigma error of each pull reading (0: taken as exact, as an ftdcr file's are)
    pull_sigma: np.ndarray | None = None
    # (M, actuators): direction of each cable's last move before the sample (+1 pulled, -1
    # released, 0 unknown: an ftdcr file's)
    approach: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.pull_sigma is None:
            self.pull_sigma = np.zeros(len(self.times))
        if self.approach is None:
            self.approach = np.zeros(self.pulls.shape)

    def __len__(self) -> int:
        return len(self.times)

    def subset(self, rows: np.ndarray) -> "Dataset":
        rows = np.asarray(rows)
        return Dataset(self.source, self.times[rows], self.pulls[rows], self.tips[rows],
                       [self.labels[i] for i in rows], self.unit, [self.files[i] for i in rows],
                       self.pull_sigma[rows], self.approach[rows])


def concatenate(datasets: list[Dataset]) -> Dataset:
    if len(datasets) == 1:
        return datasets[0]
    units = {d.unit for d in datasets}
    if len(units) > 1:
        raise UsageError("the data files use different length units (mm and m): fit them separately "
                         "or convert one")
    return Dataset(
        source=", ".join(d.source for d in datasets),
        times=np.concatenate([d.times for d in datasets]),
        pulls=np.concatenate([d.pulls for d in datasets]),
        tips=np.concatenate([d.tips for d in datasets]),
        labels=[label for d in datasets for label in d.labels],
        unit=datasets[0].unit,
        files=[f for d in datasets for f in d.files],
        pull_sigma=np.concatenate([d.pull_sigma for d in datasets]),
        approach=np.concatenate([d.approach for d in datasets]),
    )


def motion_class(label: str) -> str:
    """The kind of motion a label names, for cross-validation: the label without its repetition
    prefix (`rep2_`), hold suffix and numbers; a closed path (`..._circle`) is its own class.

    `rep1_tendon0_id4_pull` -> tendon, `rep1_seg2_dir60` -> seg, `rep1_pair12_same_dir0_hold`
    -> pair, `rep1_seg3_circle` -> circle.
    """
    text = re.sub(r"^rep\d+_", "", label.strip())
    text = re.sub(r"_hold$", "", text)
    if text.endswith("circle"):
        return "circle"
    first = re.sub(r"\d+", "", text.split("_")[0])
    return first or text


# --- the ftdcr format -----------------------------------------------------------------------

def is_ftdcr(path: str | pathlib.Path) -> bool:
    """True when the file's header names any ftdcr column (timestamp, pattern_label, tip_x..):
    such a file is read, and its errors named, as one; anything else is taken for a recording."""
    try:
        with open(path, newline="", encoding="utf-8-sig") as handle:
            header = next(csv.reader(line for line in handle if not line.startswith("#")), [])
    except (OSError, UnicodeDecodeError):
        return False
    names = {h.strip() for h in header}
    return bool(names & {"timestamp", "pattern_label", *TIP_COLUMNS})


def read_ftdcr(path: str | pathlib.Path, actuators: int) -> Dataset:
    """One ftdcr CSV; errors name the file, row and column."""
    path = pathlib.Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise UsageError(f"{path}: cannot read: {exc}") from None
    rows = list(csv.reader(line for line in text.splitlines() if line.strip() and not line.startswith("#")))
    if not rows:
        raise UsageError(f"{path}: empty file (expected a header row and samples)")
    header = [h.strip() for h in rows[0]]
    missing = [c for c in ("timestamp", *TIP_COLUMNS) if c not in header]
    if missing:
        raise UsageError(f"{path}: missing column{'s' if len(missing) > 1 else ''} {', '.join(missing)} "
                         f"(columns: {', '.join(header)})")
    pull_columns = [(i, m) for i, h in enumerate(header) if h not in TIP_COLUMNS
                    and (m := _PULL_COLUMN.match(h))]
    if not pull_columns:
        raise UsageError(f"{path}: no actuator pull columns (named like servo_4_mm, one per tendon)")
    if len(pull_columns) != actuators:
        raise UsageError(f"{path}: {len(pull_columns)} pull columns "
                         f"({', '.join(header[i] for i, _ in pull_columns)}) but the robot has {actuators} "
                         f"tendons: the columns must be the robot's tendons in order")
    units = {m.group("unit") for _, m in pull_columns}
    if len(units) > 1:
        raise UsageError(f"{path}: pull columns mix units ({', '.join(sorted(units))})")
    unit = _UNITS[units.pop()]
    if len(rows) < 2:
        raise UsageError(f"{path}: a header but no rows")
    time_col = header.index("timestamp")
    tip_cols = [header.index(c) for c in TIP_COLUMNS]
    label_col = header.index("pattern_label") if "pattern_label" in header else None
    times, pulls, tips, labels = [], [], [], []
    for number, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            raise UsageError(f"{path}: row {number} has {len(row)} cells, the header {len(header)}")

        def value(col: int) -> float:
            try:
                x = float(row[col])
            except ValueError:
                raise UsageError(f"{path}: row {number}, column {header[col]}: not a number: "
                                 f"{row[col]!r}") from None
            if not math.isfinite(x):
                raise UsageError(f"{path}: row {number}, column {header[col]}: {row[col]} "
                                 f"(every value must be finite; drop the row)")
            return x

        times.append(value(time_col))
        pulls.append([value(i) for i, _ in pull_columns])
        tips.append([value(i) for i in tip_cols])
        labels.append(row[label_col].strip() if label_col is not None else "")
    return Dataset(str(path), np.array(times), np.array(pulls) / unit, np.array(tips) / unit,
                   labels, unit, [str(path)] * len(times))


# --- a tdcr recording joined with a tracker export --------------------------------------------

def _speed(times: np.ndarray, values: np.ndarray, start: float, count: int, smooth: bool) -> np.ndarray:
    """|d values / dt| on the grid start + ALIGN_STEP * (0..count-1), values interpolated first
    (each column over its finite samples) and, if smooth, averaged over ALIGN_SMOOTHING."""
    grid = start + ALIGN_STEP * np.arange(count)
    columns = []
    for column in values.T:
        finite = np.isfinite(column)
        if finite.sum() >= 2:
            columns.append(np.interp(grid, times[finite], column[finite]))
    resampled = np.stack(columns, axis=1)
    if smooth:
        # "valid": only full windows. Zero padding ("same") would turn the ends of values far
        # from 0 (cable lengths, a tracker's coordinates) into the fastest motion of the file.
        # Both speeds lose the same (width - 1) / 2 steps at their starts, so lags are unchanged.
        width = max(1, round(ALIGN_SMOOTHING / ALIGN_STEP))
        kernel = np.ones(width) / width
        resampled = np.stack([np.convolve(c, kernel, mode="valid") for c in resampled.T], axis=1)
    return np.linalg.norm(np.diff(resampled, axis=0), axis=1) / ALIGN_STEP


def estimate_time_offset(times: np.ndarray, lengths: np.ndarray, track_t: np.ndarray,
                         track_xyz: np.ndarray) -> tuple[float, float]:
    """(offset, correlation): the recording t + offset = tracker t at which the tracked tip moves
    when the recorded cables do, the peak of the cross-correlation of the tip's speed with the
    cables' speed (a robot's motions and holds are the same events in both clocks), refined to a
    fraction of ALIGN_STEP by a parabola; correlation is the two speeds' correlation there, over
    their overlap (1 = they move and rest together)."""
    from scipy import signal
    count_r = int((times[-1] - times[0]) / ALIGN_STEP) + 1
    count_t = int((track_t[-1] - track_t[0]) / ALIGN_STEP) + 1
    if count_r < 10 or count_t < 10:
        return 0.0, 0.0
    a = _speed(times, lengths, times[0], count_r, smooth=True)
    b = _speed(track_t, track_xyz, track_t[0], count_t, smooth=True)
    za, zb = a - a.mean(), b - b.mean()
    c = signal.correlate(zb, za, mode="full", method="fft")
    lags = signal.correlation_lags(len(zb), len(za), mode="full")
    k = int(np.argmax(c))
    shift = float(lags[k])
    if 0 < k < len(c) - 1:
        left, mid, right = c[k - 1], c[k], c[k + 1]
        curvature = left - 2 * mid + right
        if curvature < 0:
            shift += 0.5 * (left - right) / curvature
    lag = int(lags[k])
    first_a, first_b = max(0, -lag), max(0, lag)
    n = min(len(a) - first_a, len(b) - first_b)
    correlation = 0.0
    if n >= 10:
        pa, pb = a[first_a:first_a + n], b[first_b:first_b + n]
        if pa.std() > 0 and pb.std() > 0:
            correlation = float(np.corrcoef(pa, pb)[0, 1])
    return float(track_t[0] - times[0] + shift * ALIGN_STEP), correlation


def reading_step(lengths: np.ndarray) -> float:
    """The resolution (m) of recorded cable readings (M, actuators): the smallest change between
    consecutive readings of a cable that recurs (READING_STEP_REPEATS times: a holding
    controller's one-count jitter, or a slow move count by count); 0 when none does."""
    steps = np.abs(np.diff(lengths, axis=0)).ravel()
    # Rounded: readings one count apart differ by 5e-05 m give or take 1e-17 as their values fall.
    steps = np.round(steps[steps > REST_ROUNDING], 9)
    values, counts = np.unique(steps, return_counts=True)
    recurring = values[counts >= READING_STEP_REPEATS]
    return float(recurring[0]) if len(recurring) else 0.0


def last_move(lengths: np.ndarray, step: float) -> np.ndarray:
    """(M, actuators) direction of each cable's last move up to each recording row, in pull terms
    (+1: its length fell, the cable was pulled; -1 released; 0 before its first move): a move is
    a reading more than MOVE_STEPS steps from where the cable last turned, so neither a holding
    controller's jitter nor its settling back from an overshoot is one."""
    out = np.zeros(lengths.shape)
    if step <= 0:
        return out
    for c in range(lengths.shape[1]):
        anchor, direction = lengths[0, c], 0.0
        for i, reading in enumerate(lengths[:, c]):
            if abs(reading - anchor) > MOVE_STEPS * step + REST_ROUNDING:
                direction = 1.0 if reading < anchor else -1.0
                anchor = reading
            elif direction and (reading - anchor) * -direction > REST_ROUNDING:
                anchor = reading  # still going the same way, a count at a time
            out[i, c] = direction
    return out


def at_rest(times: np.ndarray, lengths: np.ndarray, at: np.ndarray) -> np.ndarray:
    """(K,) bool: whether every cable stayed within REST_SPAN over at -+ REST_WINDOW (recording
    rows times, lengths (M, actuators); the window's ends interpolated)."""
    out = np.zeros(len(at), dtype=bool)
    first = np.searchsorted(times, at - REST_WINDOW, side="left")
    last = np.searchsorted(times, at + REST_WINDOW, side="right")
    for k, (tau, a, b) in enumerate(zip(at, first, last)):
        if tau - REST_WINDOW < times[0] or tau + REST_WINDOW > times[-1]:
            continue
        ends = np.array([[np.interp(edge, times, column) for column in lengths.T]
                         for edge in (tau - REST_WINDOW, tau + REST_WINDOW)])
        window = np.concatenate([ends, lengths[a:b]])
        out[k] = float(np.max(window.max(axis=0) - window.min(axis=0))) <= REST_SPAN + REST_ROUNDING
    return out


def read_recording(path: str | pathlib.Path, tracker: str | pathlib.Path, robot: Robot,
                   time_offset: float | str | None = None, tracker_axes: str = "x,z",
                   rest_only: bool = False) -> Dataset:
    """A `tdcr record` CSV and a tracker export of the same motion, joined on the tracker's samples.

    time_offset: recording t + offset = tracker t (default: the two start together, as
    `tdcr validate` assumes); "auto": estimate_time_offset, for a tracker with a clock of its own.
    Each tracker sample gets the recording's cable lengths interpolated at its time; samples
    outside the recording, or farther than MAX_JOIN_GAP from its rows, are dropped; with
    rest_only, also those at which the cables were moving (at_rest), and each hold (a run of
    samples at rest) becomes one sample, its tracker samples and cable lengths averaged.
    """
    from tdcr.motion.files import read_table
    from tdcr.motion.validate import load_track
    table = read_table(path)
    count = robot.actuator_count
    missing = [f"l{i}" for i in range(count) if not table.has(f"l{i}")]
    if not table.has("t") or missing:
        raise UsageError(f"{path}: not a tdcr recording of this robot: missing column"
                         f"{'s' if len(missing) + (not table.has('t')) > 1 else ''} "
                         f"{', '.join((['t'] if not table.has('t') else []) + missing)} "
                         f"(columns: {', '.join(table.columns)})")
    if table.has(f"l{count}"):
        raise UsageError(f"{path}: the recording has more cables (l{count}, ...) than the robot's {count} "
                         f"tendons: is --robot the robot it was recorded with?")
    t = table.column("t")
    lengths = np.stack([table.column(f"l{i}") for i in range(count)], axis=1)
    keep = np.isfinite(t) & np.all(np.isfinite(lengths), axis=1)
    if keep.sum() < 2:
        raise UsageError(f"{path}: fewer than 2 rows with a time and every cable length")
    order = np.argsort(t[keep])
    t, lengths = t[keep][order], lengths[keep][order]
    track = load_track(tracker, tracker_axes=tracker_axes)
    how = ""
    if time_offset == "auto":
        offset, correlation = estimate_time_offset(t, lengths, track.t, track.xyz)
        if correlation < ALIGN_MIN_CORRELATION:
            raise UsageError(f"{tracker}: cannot line its clock up with {path}'s: the tip's motion and the "
                             f"cables' correlate at best {correlation:.2f} (at tracker t = t + {offset:.3f} s; "
                             f"need {ALIGN_MIN_CORRELATION}): is it the same motion? Give --time-offset S")
        how = f" (tracker t = t + {offset:.3f} s, found by motion, correlation {correlation:.2f})"
    elif time_offset is None:
        offset = track.t[0] - t[0]
    else:
        offset = float(time_offset)
    recording_time = track.t - offset
    inside = (recording_time >= t[0]) & (recording_time <= t[-1])
    after = np.clip(np.searchsorted(t, recording_time), 1, len(t) - 1)
    nearest = np.minimum(np.abs(recording_time - t[after - 1]), np.abs(t[after] - recording_time))
    inside &= nearest <= MAX_JOIN_GAP
    if not inside.any():
        raise UsageError(f"{tracker}: no tracker sample within {path}'s time range "
                         f"{t[0]:.2f} - {t[-1]:.2f} s after the time offset {offset:.3f} s "
                         f"(use --time-offset)")
    joined = np.stack([np.interp(recording_time, t, lengths[:, i]) for i in range(count)], axis=1)
    times, tips = track.t, track.xyz
    step = reading_step(lengths)
    if step > 0:
        how += f", cable readings in steps of {step * 1e3:.3g} mm"
    # The direction each cable last moved in before every tracker sample (the row at or before it).
    approach = last_move(lengths, step)[np.clip(np.searchsorted(t, recording_time, side="right") - 1, 0, len(t) - 1)]
    if rest_only:
        inside &= at_rest(t, lengths, recording_time)
        if not inside.any():
            raise UsageError(f"{tracker}: no tracker sample of {path} at which every cable was at rest for "
                             f"{REST_WINDOW:g} s either side (within {REST_SPAN * 1e3:g} mm): drop --at-rest, "
                             f"or record holds")
        # One hold is one measurement: the cables' readings through it share one error (the
        # encoders' resolution, a controller holding a count off), which averaging its tracker
        # samples does not shrink. Fitted sample by sample, a hold of 40 would count 40 times
        # and the fit's uncertainty would come out several times too small.
        holds = np.cumsum(np.diff(np.concatenate([[0], inside.astype(int)])) == 1) * inside
        ids = np.unique(holds[inside])
        how += f", {int(inside.sum())} samples at rest in {len(ids)} holds, each averaged"
        times = np.array([track.t[holds == h].mean() for h in ids])
        tips = np.array([_nanmean_columns(track.xyz[holds == h]) for h in ids])
        joined = np.array([joined[holds == h].mean(axis=0) for h in ids])
        approach = np.array([np.sign(approach[holds == h].mean(axis=0)) for h in ids])
        inside = np.ones(len(ids), dtype=bool)
    home = np.array([tendon.home_length for tendon in tendon_routing(robot)])
    rows = int(inside.sum())
    # A recording names no motions: cross-validation folds such data by file (or time).
    return Dataset(f"{path} + {tracker}{how}", times[inside], home[None, :] - joined[inside], tips[inside],
                   [""] * rows, 1.0, [str(path)] * rows, np.full(rows, step / math.sqrt(12.0)), approach[inside])


def _nanmean_columns(values: np.ndarray) -> np.ndarray:
    """Column means over finite entries; NaN for a column with none (an axis the tracker lacks)."""
    finite = np.isfinite(values)
    counts = finite.sum(axis=0)
    sums = np.where(finite, values, 0.0).sum(axis=0)
    return np.where(counts > 0, sums / np.maximum(counts, 1), np.nan)


def load(paths: list[str], robot: Robot, trackers: list[str] | None = None,
         time_offset: float | str | None = None, tracker_axes: str = "x,z", rest_only: bool = False) -> Dataset:
    """Every data file as one Dataset: ftdcr CSVs as they are; tdcr recordings joined in order
    with the tracker exports (the i-th recording with the i-th tracker file; rest_only: see
    read_recording)."""
    if not paths:
        raise UsageError("no data files given")
    trackers = list(trackers or [])
    for p in paths:
        if not pathlib.Path(p).is_file():
            raise UsageError(f"{p}: no such file")
        try:
            text = pathlib.Path(p).read_text(encoding="utf-8-sig")
        except (OSError, UnicodeDecodeError) as exc:
            raise UsageError(f"{p}: cannot read: {exc}") from None
        if not any(line.strip() and not line.startswith("#") for line in text.splitlines()):
            raise UsageError(f"{p}: empty file (expected a header row and samples)")
    recordings = [p for p in paths if not is_ftdcr(p)]
    if len(recordings) != len(trackers):
        raise UsageError(f"{len(recordings)} tdcr recording(s) ({', '.join(recordings) or 'none'}) but "
                         f"{len(trackers)} --tracker file(s): give one tracker export per recording, in "
                         f"order (files with tip_x,tip_y,tip_z columns need none)")
    pending = iter(trackers)
    parts = []
    for p in paths:
        if p in recordings:
            parts.append(read_recording(p, next(pending), robot, time_offset, tracker_axes, rest_only))
        else:
            parts.append(read_ftdcr(p, robot.actuator_count))
    return concatenate(parts)
