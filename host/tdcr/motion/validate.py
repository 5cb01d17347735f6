"""Tracking error of measured tip trajectories against a desired one: the seed's Eq. 8 RMSE and Fig. 9 plot.

Eq. 8: RMSE = sqrt(1/n sum_i ||Z_theo,i - Z_exp,i||^2) over the n measured samples, with the
desired trajectory interpolated at the measured times. Per axis the norm is that axis alone;
"total" uses every axis both trajectories have (a Tracker video gives two).
"""

from __future__ import annotations

import pathlib
from dataclasses import dataclass

import numpy as np

from tdcr.errors import UsageError
from tdcr.motion.files import read_table

AXES = ("x", "y", "z")


@dataclass
class Track:
    label: str
    t: np.ndarray  # s
    xyz: np.ndarray  # (n, 3) m, NaN for an axis the source does not have


def _parse_axes(text: str) -> tuple[int, int]:
    names = [a.strip() for a in text.split(",")]
    if len(names) != 2 or any(n not in AXES for n in names) or names[0] == names[1]:
        raise UsageError(f"--tracker-axes {text!r}: expected two of x,y,z, e.g. x,z")
    return AXES.index(names[0]), AXES.index(names[1])


def load_track(path: str | pathlib.Path, reference: bool = False, tracker_axes: str = "x,z") -> Track:
    """A tip trajectory from a tdcr recording (x,y,z; the reference uses x_target.. when present),
    a play file of poses (t,x,y,z) or a Tracker export (t,x,y: video plane, mapped by tracker_axes)."""
    table = read_table(path)
    t = table.column("t")
    label = table.title if table.title and not table.title.startswith("tdcr") else pathlib.Path(path).stem
    xyz = np.full((len(t), 3), np.nan)
    if reference and table.has("x_target", "y_target", "z_target"):
        for i, axis in enumerate(AXES):
            xyz[:, i] = table.column(f"{axis}_target")
    elif table.has("x", "y", "z"):
        for i, axis in enumerate(AXES):
            xyz[:, i] = table.column(axis)
    elif table.has("x", "y"):
        first, second = _parse_axes(tracker_axes)
        xyz[:, first] = table.column("x")
        xyz[:, second] = table.column("y")
    else:
        raise UsageError(f"{path}: no tip columns (t,x,y,z or a Tracker t,x,y table); columns: "
                         f"{', '.join(table.columns)}")
    keep = np.isfinite(t) & np.any(np.isfinite(xyz), axis=1)
    if keep.sum() < 2:
        raise UsageError(f"{path}: fewer than 2 usable samples")
    order = np.argsort(t[keep])
    return Track(label, t[keep][order], xyz[keep][order])


def align(measured: Track, reference: Track, time_offset: float | None = None,
          origin_from_first: bool = False) -> Track:
    """The measured track on the reference's time axis (start times matched unless time_offset
    is given: measured t + offset = reference t) and, optionally, shifted so that its first sample
    lies on the reference (a video's origin is wherever the user clicked)."""
    offset = reference.t[0] - measured.t[0] if time_offset is None else time_offset
    t = measured.t + offset
    xyz = measured.xyz.copy()
    if origin_from_first:
        start = np.array([np.interp(t[0], reference.t, reference.xyz[:, i]) for i in range(3)])
        xyz = xyz - (xyz[0] - start)
    return Track(measured.label, t, xyz)


def rmse(measured: Track, reference: Track) -> dict[str, float]:
    """Eq. 8 per axis and total over the samples inside the reference's time range."""
    inside = (measured.t >= reference.t[0]) & (measured.t <= reference.t[-1])
    if inside.sum() == 0:
        raise UsageError(f"{measured.label}: no sample within the reference's time range "
                         f"{reference.t[0]:.2f} - {reference.t[-1]:.2f} s (use --time-offset)")
    t = measured.t[inside]
    desired = np.stack([np.interp(t, reference.t, reference.xyz[:, i]) for i in range(3)], axis=1)
    error = measured.xyz[inside] - desired
    result: dict[str, float] = {}
    used = []
    for i, axis in enumerate(AXES):
        d = error[:, i]
        d = d[np.isfinite(d)]
        if len(d):
            result[axis] = float(np.sqrt(np.mean(d ** 2)))
            used.append(i)
    if not used:
        raise UsageError(f"{measured.label}: no axis in common with the reference")
    rows = error[:, used]
    rows = rows[np.all(np.isfinite(rows), axis=1)]
    result["total"] = float(np.sqrt(np.mean(np.sum(rows ** 2, axis=1))))
    result["n"] = int(len(rows))
    return result


def average(tracks: list[Track], reference: Track) -> Track:
    """The mean of several measured tracks, at the reference's times (Fig. 9's 'average')."""
    t = reference.t
    stacked = np.stack([np.stack([np.interp(t, tr.t, tr.xyz[:, i], left=np.nan, right=np.nan)
                                  for i in range(3)], axis=1) for tr in tracks])
    with np.errstate(invalid="ignore"):
        mean = np.nanmean(stacked, axis=0) if len(tracks) > 1 else stacked[0]
    keep = np.any(np.isfinite(mean), axis=1)
    return Track("average", t[keep], mean[keep])


def plot(reference: Track, tracks: list[Track], mean: Track | None, out: str | pathlib.Path) -> None:
    """Like the seed's Fig. 9: paths in the bending plane, and the tracking error over time."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    both = [i for i in range(3) if np.any(np.isfinite(reference.xyz[:, i]))
            and all(np.any(np.isfinite(tr.xyz[:, i])) for tr in tracks)]
    # The plane with the most motion (x-z for the seed's phi = 0 bend).
    spread = {i: np.nanmax(reference.xyz[:, i]) - np.nanmin(reference.xyz[:, i]) for i in both}
    ranked = sorted(both, key=lambda i: -spread[i])
    horizontal, vertical = sorted(ranked[:2]) if len(ranked) >= 2 else (0, 2)
    fig, (path_ax, error_ax) = plt.subplots(1, 2, figsize=(11, 4.5))
    path_ax.plot(reference.xyz[:, horizontal], reference.xyz[:, vertical], "k-", lw=2, label="desired")
    for tr in tracks:
        path_ax.plot(tr.xyz[:, horizontal], tr.xyz[:, vertical], ".", ms=3, label=tr.label)
    if mean is not None and len(tracks) > 1:
        path_ax.plot(mean.xyz[:, horizontal], mean.xyz[:, vertical], "r--", lw=1.5, label="average")
    path_ax.set_xlabel(f"{AXES[horizontal]} (m)")
    path_ax.set_ylabel(f"{AXES[vertical]} (m)")
    path_ax.set_aspect("equal", adjustable="datalim")
    path_ax.set_title("tip trajectory")
    path_ax.legend(fontsize=8)
    for tr in tracks:
        desired = np.stack([np.interp(tr.t, reference.t, reference.xyz[:, i]) for i in range(3)], axis=1)
        distance = np.sqrt(np.nansum((tr.xyz[:, both] - desired[:, both]) ** 2, axis=1))
        error_ax.plot(tr.t, distance * 1000, lw=1, label=tr.label)
    error_ax.set_xlabel("t (s)")
    error_ax.set_ylabel("tip error (mm)")
    error_ax.set_title("tracking error (Eq. 8 integrand)")
    error_ax.legend(fontsize=8)
    fig.tight_layout()
    try:
        fig.savefig(out, dpi=120)
    except OSError as exc:
        raise UsageError(f"{out}: cannot write the plot: {exc}") from None
    finally:
        plt.close(fig)
