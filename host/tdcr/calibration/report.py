"""Reports of a calibration: error statistics, the parameter table with uncertainties, JSON, residual plots.

Errors are tip distances over the axes the tracker measured, in mm and in % of the robot's
nominal length (the sum of its segment lengths).
"""

from __future__ import annotations

import pathlib

import numpy as np

from tdcr.calibration.fit import Calibration, CrossValidation, FitResult
from tdcr.calibration.model import robot_length
from tdcr.errors import UsageError
from tdcr.robot import Robot


def error_stats(errors: np.ndarray, length: float) -> dict[str, float]:
    """mean, median, max and RMS of tip errors (m), in mm and % of length; n samples."""
    e = np.asarray(errors, dtype=float)
    mm = e * 1e3
    return {
        "n": int(len(e)),
        "mean_mm": float(np.mean(mm)), "median_mm": float(np.median(mm)), "max_mm": float(np.max(mm)),
        "rms_mm": float(np.sqrt(np.mean(mm ** 2))),
        "mean_percent": float(100.0 * np.mean(e) / length), "median_percent": float(100.0 * np.median(e) / length),
        "max_percent": float(100.0 * np.max(e) / length),
    }


def parameter_rows(result: FitResult, spread: dict[str, np.ndarray] | None = None) -> list[dict]:
    """One row per parameter: nominal, fitted, 1-sigma, and whether the prior or a bound held it."""
    rows = []
    values = np.array(list(spread.values())) if spread else None
    for j, p in enumerate(result.model.parameters):
        row = {
            "name": p.name, "unit": p.unit, "nominal": p.shown(p.nominal), "value": p.shown(result.x[j]),
            "sigma": p.shown(result.sigma[j]),
            "held_by_prior": bool(result.prior_bound[j]) if len(result.prior_bound) else False,
            "at_bound": bool(np.isclose(result.x[j], p.lower, rtol=0, atol=1e-9 * max(1.0, abs(p.lower)))
                             or np.isclose(result.x[j], p.upper, rtol=0, atol=1e-9 * max(1.0, abs(p.upper)))),
        }
        if values is not None:
            row["fold_min"] = p.shown(float(values[:, j].min()))
            row["fold_max"] = p.shown(float(values[:, j].max()))
        rows.append(row)
    return rows


def summary(calibration: Calibration, nominal_errors: np.ndarray | None = None) -> dict:
    """Everything `tdcr calibrate fit --json` prints."""
    result = calibration.fit
    length = robot_length(result.model.nominal)
    chosen = calibration.chosen
    out = {
        "data": calibration.data.source,
        "samples": len(calibration.data),
        "robot_length_mm": length * 1e3,
        "model": result.spec.name,
        "fit": error_stats(result.errors, length),
        "fit_seconds": result.seconds,
        "total_seconds": calibration.seconds,
        "evaluations": result.evaluations,
        "parameters": parameter_rows(result, chosen.fold_parameters if chosen else None),
        "noise_mm": result.noise * 1e3,
        "overshoot_mm": [result.overshoot * 1e3, result.overshoot_sigma * 1e3],
        "unseen": [{result.model.parameters[i].name: w for i, w in direction.items()}
                   for direction in result.unseen],
        "candidates": [_validation(v, length) for v in calibration.validations],
    }
    if nominal_errors is not None:
        out["nominal"] = error_stats(nominal_errors, length)
    return out


def _validation(v: CrossValidation, length: float) -> dict:
    return {"model": v.spec.name, "cross_validated": error_stats(v.errors, length),
            "by_fold": {g: error_stats(e, length) for g, e in v.by_group().items()}, "seconds": v.seconds}


def text(summary_: dict) -> list[str]:
    """The report as lines for a terminal."""
    out = [f"calibration of {summary_['samples']} samples ({summary_['data']}), robot length "
           f"{summary_['robot_length_mm']:.1f} mm"]
    if "nominal" in summary_:
        n = summary_["nominal"]
        out.append(f"nominal model:     mean {n['mean_mm']:.2f} mm ({n['mean_percent']:.2f} %), median "
                   f"{n['median_mm']:.2f}, max {n['max_mm']:.1f} mm")
    if summary_["candidates"]:
        out.append("candidate models, each fitted without one motion class and predicting it "
                   "(mean tip error over the held-out samples):")
        folds = list(summary_["candidates"][0]["by_fold"])
        out.append(f"  {'model':<32} {'all':>15} " + " ".join(f"{f[:10]:>10}" for f in folds))
        for c in summary_["candidates"]:
            cv = c["cross_validated"]
            mark = " <- chosen" if c["model"] == summary_["model"] else ""
            out.append(f"  {c['model']:<32} {cv['mean_mm']:6.2f} mm {cv['mean_percent']:4.2f}% "
                       + " ".join(f"{c['by_fold'][f]['mean_mm']:10.2f}" for f in folds) + mark)
    f = summary_["fit"]
    out.append(f"model {summary_['model']} fitted on every sample: mean {f['mean_mm']:.2f} mm "
               f"({f['mean_percent']:.2f} %), median {f['median_mm']:.2f}, max {f['max_mm']:.1f} mm "
               f"({summary_['evaluations']} evaluations, {summary_['fit_seconds']:.1f} s; all "
               f"{summary_['total_seconds']:.1f} s)")
    out.append(f"parameters (1-sigma, for a tip noise of {summary_['noise_mm']:.2f} mm per axis; 'prior' = the "
               f"data did not pin it, its prior did; folds = range over the cross-validation fits):")
    for row in summary_["parameters"]:
        unit = f" {row['unit']}" if row["unit"] else ""
        flags = (" prior" if row["held_by_prior"] else "") + (" AT BOUND" if row["at_bound"] else "")
        folds = f"  folds {row['fold_min']:.3f} .. {row['fold_max']:.3f}" if "fold_min" in row else ""
        start = "start" if row["name"].startswith("frame") else "nominal"
        out.append(f"  {row['name']:<30} {row['value']:10.3f} +- {row['sigma']:.3f}{unit:<4} "
                   f"({start} {row['nominal']:.3f}){flags}{folds}")
    overshoot, overshoot_sigma = summary_["overshoot_mm"]
    if overshoot_sigma > 0:
        out.append(f"  {'(of the data) reading overshoot':<30} {overshoot:10.4f} +- {overshoot_sigma:.4f} mm  "
                   f"(how far past its count reading an actuator rests, in the direction it last moved)")
    for direction in summary_["unseen"]:
        out.append("not seen by the data (held by the priors): " + " ".join(
            f"{w:+.2f} {name}" for name, w in direction.items()))
    return out


def plot(calibration: Calibration, out: str | pathlib.Path) -> None:
    """Residual plots: measured and predicted tips, the error of every sample (fitted and held
    out) by motion class, residual histograms per axis, error against how far the tip moved."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data, result = calibration.data, calibration.fit
    predicted = result.model.predict(result.x, result.true_pulls(data))
    scale = data.unit
    unit = "mm" if scale == 1000.0 else "m"
    chosen = calibration.chosen
    groups = chosen.groups if chosen else ["all"] * len(data)
    names = list(dict.fromkeys(groups))
    colors = {g: plt.cm.tab10(i % 10) for i, g in enumerate(names)}
    fig, axes = plt.subplots(2, 2, figsize=(12, 9))
    ax = axes[0, 0]
    ax.plot(data.tips[:, 0] * scale, data.tips[:, 1] * scale, ".", ms=2, color="k", label="measured")
    ax.plot(predicted[:, 0] * scale, predicted[:, 1] * scale, ".", ms=2, color="tab:red", label="calibrated model")
    ax.set_xlabel(f"x ({unit})")
    ax.set_ylabel(f"y ({unit})")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title("tip, tracker frame (top view)")
    ax.legend(fontsize=8)
    ax = axes[0, 1]
    index = np.arange(len(data))
    for g in names:
        rows = np.array([x == g for x in groups])
        ax.plot(index[rows], result.errors[rows] * 1e3, ".", ms=3, color=colors[g], label=f"{g} (fitted)")
        if chosen is not None:
            ax.plot(index[rows], chosen.errors[rows] * 1e3, "x", ms=3, color=colors[g], alpha=0.5)
    ax.set_xlabel("sample")
    ax.set_ylabel("tip error (mm)")
    ax.set_title("error per sample: dots fitted on all, crosses held out" if chosen else "error per sample")
    ax.legend(fontsize=7, ncol=2)
    ax = axes[1, 0]
    residual = (predicted - data.tips) * 1e3
    for i, axis in enumerate("xyz"):
        r = residual[:, i][np.isfinite(residual[:, i])]
        if len(r):
            ax.hist(r, bins=50, histtype="step", label=f"{axis}: mean {r.mean():+.2f}, sd {r.std():.2f} mm")
    ax.set_xlabel("predicted - measured (mm)")
    ax.set_ylabel("samples")
    ax.set_title("residuals per axis")
    ax.legend(fontsize=8)
    ax = axes[1, 1]
    straight = np.nanmedian(data.tips[np.argsort(np.abs(data.pulls).sum(axis=1))[:max(3, len(data) // 50)]], axis=0)
    moved = np.sqrt(np.nansum((data.tips - straight) ** 2, axis=1)) * 1e3
    ax.plot(moved, result.errors * 1e3, ".", ms=3)
    ax.set_xlabel("tip distance from its rest position (mm)")
    ax.set_ylabel("tip error (mm)")
    ax.set_title("error against deflection")
    fig.suptitle(f"calibration, model {result.spec.name}: mean {result.errors.mean() * 1e3:.2f} mm fitted"
                 + (f", {chosen.mean * 1e3:.2f} mm held out" if chosen else ""))
    fig.tight_layout()
    try:
        fig.savefig(out, dpi=110)
    except OSError as exc:
        raise UsageError(f"{out}: cannot write the plot: {exc}") from None
    finally:
        plt.close(fig)


def evaluation(robot: Robot, errors: np.ndarray) -> dict:
    """`tdcr calibrate evaluate --json`: tip error statistics of a robot file on a data file."""
    return error_stats(errors, robot_length(robot))


def nominal_errors(robot: Robot, dataset) -> np.ndarray | None:
    """The uncalibrated model's tip errors (taut cables, the file's geometry), its frame the best
    rigid fit: the 'before' of the report."""
    from dataclasses import replace

    from tdcr.calibration.fit import tip_errors
    from tdcr.calibration.model import kabsch
    from tdcr.kinematics import bends_from_cables, forward, tendon_routing
    nominal = replace(robot, segments=robot.nominal_segments, calibration=None, nominal=None)
    home = np.array([t.home_length for t in tendon_routing(nominal)])
    try:
        tips = np.array([forward(bends_from_cables(nominal, list(home - p)))[:3, 3] for p in dataset.pulls])
    except ValueError:
        return None
    full = np.all(np.isfinite(dataset.tips), axis=1)
    if full.sum() < 3:
        return None
    rotation, translation = kabsch(tips[full], dataset.tips[full])
    return tip_errors(tips @ rotation.T + translation, dataset.tips)
