#!/usr/bin/env python3
"""Calibration benchmark: `tdcr calibrate fit` time on real data (auto choice vs one model), its tip errors vs the nominal model's, IK cost on a calibrated robot vs the nominal one."""

from __future__ import annotations

import json
import pathlib
import resource
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np
from rich.console import Console
from rich.table import Table

from tdcr.kinematics import IKSolver
from tdcr.kinematics.chain import batch_forward
from tdcr.kinematics.workspace import sample_feasible
from tdcr.robot import builtin_robot_text, load_robot, parse_robot

DATA = pathlib.Path(__file__).resolve().parents[1] / "tests" / "data" / "ftdcr_v4"
TARGET_SECONDS = 60.0  # issue 16: the whole fit on the 1620 rows
TARGET_HELD_OUT = 4.0  # % of the length, cross-validated by motion class
IK_TARGETS = 1000
# A calibration of the 2-segment design: offsets, stretch and moved holes, as a fit would write.
CALIBRATION = """
[calibration]
model = "stretch+holes"
[[calibration.segments]]
length = 0.2185
tendon_radius = 0.0342
tendon_angles_deg = [92, 208, 333]
tendon_offsets = [0.001, -0.0005, 0.0]
tendon_stretch = 0.25
[[calibration.segments]]
length = 0.2230
tendon_radius = 0.0355
tendon_angles_deg = [28, 153, 269]
tendon_offsets = [0.0, 0.0008, -0.0004]
tendon_stretch = 0.2
"""


def fit_run(out: pathlib.Path, *extra: str) -> tuple[float, float, dict]:
    """(wall s, CPU s of the child, its --json report) of one `tdcr calibrate fit`."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    started = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "tdcr", "calibrate", "fit", str(DATA / "train.csv"),
                           "--robot", str(DATA / "nominal.toml"), "--out", str(out), "--json", *extra],
                          capture_output=True, text=True, check=True)
    wall = time.perf_counter() - started
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, json.loads(done.stdout)


def ik_times(robot) -> tuple[float, float, float]:
    """(median ms, p99 ms, success %) over IK_TARGETS reachable targets of one robot."""
    solver = IKSolver(robot)
    solver.prepare()
    q = sample_feasible(solver.limits, IK_TARGETS, np.random.default_rng(7))
    targets, _ = batch_forward(q[:, 0::3], q[:, 1::3], q[:, 2::3])
    times, reached = [], 0
    for target in targets.tolist():
        started = time.perf_counter()
        reached += solver.solve(target).reachable
        times.append((time.perf_counter() - started) * 1000)
    return statistics.median(times), float(np.percentile(times, 99)), 100.0 * reached / IK_TARGETS


def main() -> int:
    console = Console()
    with tempfile.TemporaryDirectory() as folder:
        auto_wall, auto_cpu, auto = fit_run(pathlib.Path(folder) / "auto.toml")
        one_wall, one_cpu, _ = fit_run(pathlib.Path(folder) / "one.toml", "--model", auto["model"])
    timing = Table(title=f"tdcr calibrate fit, {auto['samples']} rows of ftdcr_v4 (shared machine: CPU is the steadier number)")
    for column in ("run", "wall (s)", "CPU (s)", "target", "met"):
        timing.add_column(column, justify="right")
    timing.add_row(f"auto: {len(auto['candidates'])} candidates x 4 folds + fit", f"{auto_wall:.1f}", f"{auto_cpu:.1f}",
                   f"<= {TARGET_SECONDS:.0f} s", "yes" if auto_wall <= TARGET_SECONDS else "[red]NO[/red]")
    timing.add_row(f"--model {auto['model']}", f"{one_wall:.1f}", f"{one_cpu:.1f}", "", "")
    timing.add_row("ratio auto / one model", f"{auto_wall / one_wall:.1f}x", f"{auto_cpu / one_cpu:.1f}x", "", "")
    console.print(timing)

    chosen = next(c for c in auto["candidates"] if c["model"] == auto["model"])
    held = chosen["cross_validated"]
    errors = Table(title="tip error on ftdcr_v4 (mm, % of the 186.5 mm length)")
    for column in ("model", "mean", "median", "max", "target", "met"):
        errors.add_column(column, justify="right")
    nominal = auto["nominal"]
    errors.add_row("nominal, whole file", f"{nominal['mean_mm']:.2f} ({nominal['mean_percent']:.2f} %)",
                   f"{nominal['median_mm']:.2f}", f"{nominal['max_mm']:.1f}", "", "")
    errors.add_row(f"{auto['model']}, held out by class", f"{held['mean_mm']:.2f} ({held['mean_percent']:.2f} %)",
                   f"{held['median_mm']:.2f}", f"{held['max_mm']:.1f}", f"<= {TARGET_HELD_OUT} %",
                   "yes" if held["mean_percent"] <= TARGET_HELD_OUT else "[red]NO[/red]")
    fitted = auto["fit"]
    errors.add_row(f"{auto['model']}, fitted on all", f"{fitted['mean_mm']:.2f} ({fitted['mean_percent']:.2f} %)",
                   f"{fitted['median_mm']:.2f}", f"{fitted['max_mm']:.1f}", "", "")
    errors.add_row("ratio nominal / held out", f"{nominal['mean_mm'] / held['mean_mm']:.1f}x", "", "", "", "")
    console.print(errors)

    nominal_robot = load_robot("extended")
    calibrated = parse_robot(builtin_robot_text("extended") + CALIBRATION, "extended+calibration")
    ik = Table(title=f"IK, {IK_TARGETS} reachable targets of the 2-segment design: nominal vs calibrated (offsets, stretch)")
    for column in ("robot", "median (ms)", "p99 (ms)", "success"):
        ik.add_column(column, justify="right")
    rows = {}
    for label, robot in (("nominal", nominal_robot), ("calibrated", calibrated)):
        rows[label] = ik_times(robot)
        median, p99, success = rows[label]
        ik.add_row(label, f"{median:.3f}", f"{p99:.3f}", f"{success:.1f} %")
    ik.add_row("ratio calibrated / nominal", f"{rows['calibrated'][0] / rows['nominal'][0]:.2f}x",
               f"{rows['calibrated'][1] / rows['nominal'][1]:.2f}x", "")
    console.print(ik)
    return 0 if held["mean_percent"] <= TARGET_HELD_OUT else 1


if __name__ == "__main__":
    sys.exit(main())
