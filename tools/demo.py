#!/usr/bin/env python3
"""`make demo`: the seed paper's experiment end to end on SITL, with the commands a user would type.

Part 1, the seed's 1-segment prototype: planar bend (phi = 0, s = 0.22 m) with kappa from 0 to
1/0.14 m^-1 and back, within the actuators' 5.7 mm/s, three times like the seed's three tests;
each run recorded, the RMSE of the seed's Eq. 8 printed beside the seed's Table 2, a plot like
its Fig. 9 written. Part 2, the 2-segment extended design: a 3D tip path through inverse
kinematics, recorded and validated the same way. Part 3, a calibration on a miscalibrated sim
(issue 16): the extended design whose [plant] differs from its drawing (tendon offsets, holes,
lengths, radii, cable stretch, a tracker frame; docs/calibration.md), a calibration motion
recorded under the simulated tracker, `tdcr calibrate fit`, the fitted parameters beside the
hidden ones, and tip targets driven with the nominal and the calibrated file, judged on where
the sim's tip really went. SITL is stopped at the end of each part, also on failure.
The demo's sim keeps its state (flash files, logs) in out/demo/sim, not in the user's sim folder,
so it leaves nothing behind that a later `tdcr sim start` would find (docs/quickstart.md).
"""

from __future__ import annotations

import json
import math
import os
import pathlib
import shlex
import subprocess
import sys
import time

REPO = pathlib.Path(__file__).resolve().parent.parent
OUT = REPO / "out" / "demo"
SIM_STATE = OUT / "sim"
TDCR = [sys.executable, "-m", "tdcr"]

# The sim runs this many times faster than real time so the demo stays short; every speed limit
# holds on the controllers' clock (rates, leads and durations are all in robot time).
TIME_SCALE = 3.0
KAPPA_MAX = 1 / 0.14          # 1/m, the seed's largest curvature
BEND_SECONDS = 15.0           # 0 -> KAPPA_MAX; the busiest cable then peaks near 5.0 mm/s
SEED_TABLE_2_RMSE_M = (0.0156, 0.0352, 0.0016)  # the seed's three tests, in m

# Part 3's hidden truth: the extended design as built, each value off its drawing by what a lab
# meets (a mm or two of tendon slack or preload, holes a few degrees off, a few mm of length and
# radius, 12-18 % of each pull lost to cable stretch) and a tracker standing elsewhere.
PLANT = """
[plant]   # the sim's hidden truth (docs/robot.md); only `tdcr sim` reads it
frame_rotation_deg = [4.0, -3.0, 25.0]
frame_translation = [0.12, -0.05, 0.03]
tracker_noise = 0.0003

[[plant.segments]]
length = 0.224
tendon_radius = 0.0335
tendon_angles_deg = [93, 207, 334]
tendon_offsets = [0.0015, -0.001, 0.0005]
tendon_stretch = 0.12

[[plant.segments]]
length = 0.217
tendon_radius = 0.0362
tendon_angles_deg = [28, 154, 268]
tendon_offsets = [-0.0005, 0.002, 0.001]
tendon_stretch = 0.18
"""
# Tip targets (base frame, m) driven with the nominal and with the calibrated file.
TARGETS = ((0.06, 0.03, 0.41), (-0.05, 0.05, 0.415), (0.0, -0.07, 0.405), (0.04, -0.04, 0.425))
# The recovery fails the demo when the fit is off beyond its uncertainty by tests a right fit
# fails this often (recovery.verdict: all quantities together, and each one).
RECOVERY_CHANCE = 1e-3
MIN_IMPROVEMENT = 5.0  # the calibrated model's mean tip error at most a fifth of the nominal's


def run(*args: str, capture: bool = False) -> str:
    print(f"$ tdcr {' '.join(shlex.quote(a) for a in args)}", flush=True)
    result = subprocess.run([*TDCR, *args], cwd=REPO, text=True, env={**os.environ, "TDCR_SIM_DIR": str(SIM_STATE)},
                            stdout=subprocess.PIPE if capture else None)
    if result.returncode != 0:
        raise SystemExit(f"demo: `tdcr {' '.join(args)}` failed with exit code {result.returncode}")
    return result.stdout if capture else ""


def write_planar_experiment(path: pathlib.Path) -> None:
    """t,kappa1,phi1: a smooth (cosine) bend up to KAPPA_MAX and back, sampled every 0.25 s."""
    rows = ["t,kappa1,phi1"]
    steps = int(2 * BEND_SECONDS / 0.25)
    for i in range(steps + 1):
        t = i * 0.25
        kappa = KAPPA_MAX * (1 - math.cos(math.pi * t / BEND_SECONDS)) / 2
        rows.append(f"{t:.2f},{kappa:.6f},0")
    path.write_text("\n".join(rows) + "\n")


def write_3d_path(path: pathlib.Path) -> None:
    """t,x,y,z: a tilted circle around the 2-segment robot's axis, reached from straight."""
    rows = ["t,x,y,z"]
    radius, z0, tilt = 0.06, 0.42, 0.01  # inside the stroke-limited workspace
    lead_in = 10.0
    rows.append(f"0,0,0,{0.44:.4f}")
    for i in range(41):
        a = 2 * math.pi * i / 40
        t = lead_in + i * 1.0
        rows.append(f"{t:.2f},{radius * math.cos(a):.5f},{radius * math.sin(a):.5f},"
                    f"{z0 + tilt * math.sin(a):.5f}")
    path.write_text("\n".join(rows) + "\n")


def rmse_of(recording: pathlib.Path, plot: pathlib.Path) -> dict:
    out = run("validate", str(recording), "--plot", str(plot), "--json", capture=True)
    return next(iter(json.loads(out).values()))


def part_prototype() -> list[dict]:
    print("\n== Part 1: the seed's 1-segment prototype, planar experiment ==", flush=True)
    plan = OUT / "seed_planar.csv"
    write_planar_experiment(plan)
    # Encoder count jitter makes the three runs differ a little, as real tests do.
    run("sim", "start", "--robot", "prototype", "--fresh", "--time-scale", str(TIME_SCALE),
        "--noise", "2")
    try:
        run("home", "--method", "current")
        results = []
        for test in (1, 2, 3):
            recording = OUT / f"prototype_test{test}.csv"
            run("arm")
            run("play", str(plan), "--record", str(recording))
            results.append(rmse_of(recording, OUT / f"prototype_test{test}.png"))
        run("validate", *(str(OUT / f"prototype_test{t}.csv") for t in (1, 2, 3)),
            "--plot", str(OUT / "prototype_fig9.png"))
    finally:
        run("sim", "stop")
    print("\nRMSE (Eq. 8), tdcr on SITL beside the seed's Table 2 (video-tracked prototype):")
    print(f"{'test':>6}  {'tdcr SITL (m)':>14}  {'seed (m)':>9}")
    for test, (ours, theirs) in enumerate(zip(results, SEED_TABLE_2_RMSE_M), start=1):
        print(f"{test:>6}  {ours['total']:14.5f}  {theirs:9.4f}")
    mean_ours = sum(r["total"] for r in results) / len(results)
    mean_seed = sum(SEED_TABLE_2_RMSE_M) / 3
    print(f"{'mean':>6}  {mean_ours:14.5f}  {mean_seed:9.4f}   (the seed prints 0.0023, which does not "
          f"follow from its own three values)")
    print("SITL measures the tip through the encoders and the model, so its error is the control "
          "loop's; the seed's includes the model's error against the real robot.")
    return results


def part_extended() -> dict:
    print("\n== Part 2: the 2-segment extended design, 3D tip path through IK ==", flush=True)
    plan = OUT / "extended_circle.csv"
    write_3d_path(plan)
    run("sim", "start", "--robot", "extended", "--fresh", "--time-scale", str(TIME_SCALE))
    try:
        run("home", "--method", "current")
        run("arm")
        recording = OUT / "extended_circle_run.csv"
        run("play", str(plan), "--stretch", "--record", str(recording))
        result = rmse_of(recording, OUT / "extended_circle.png")
        run("status")
    finally:
        run("sim", "stop")
    print(f"\n2-segment tip path: RMSE {result['total']:.5f} m over {result['n']} samples")
    return result


def true_tip() -> tuple[float, float, float]:
    """Where the sim's tip really is, in the robot's base frame (the simulated tracker's truth)."""
    out = run("sim", "track", "--now", "--base-frame", "--json", capture=True)
    return tuple(json.loads(out)["tip"])


def part_calibration() -> dict:
    print("\n== Part 3: calibration of a miscalibrated sim (the extended design as built) ==", flush=True)
    import numpy as np

    from tdcr.calibration import data, fit, model, recovery, report
    from tdcr.robot import load_robot
    robot_file = OUT / "extended_as_built.toml"
    nominal_text = (REPO / "host" / "tdcr" / "robots" / "extended.toml").read_text()
    robot_file.write_text(nominal_text + PLANT)
    print(f"{robot_file.relative_to(REPO)}: extended.toml plus its hidden truth:{PLANT}")
    motion, recording, track = OUT / "calibration_motion.csv", OUT / "calibration_run.csv", OUT / "calibration_track.csv"
    calibrated = OUT / "extended_calibrated.toml"
    run("sim", "start", "--robot", str(robot_file), "--fresh", "--time-scale", str(TIME_SCALE))
    try:
        run("home", "--method", "current")
        run("calibrate", "motion", "--robot", "extended", "--out", str(motion), "--hold", "2")
        run("play", str(motion), "--arm", "--record", str(recording))
        run("sim", "track", str(track))
        fit_args = [str(recording), "--tracker", str(track), "--time-offset", "auto", "--at-rest",
                    "--robot", "extended"]
        run("calibrate", "fit", *fit_args, "--out", str(calibrated), "--plot", str(OUT / "calibration_residuals.png"))
        driven = {}
        for name, robot_arg in (("nominal", "extended"), ("calibrated", str(calibrated))):
            errors = []
            for target in TARGETS:
                run("move", "--robot", robot_arg, "--position", ",".join(f"{v:g}" for v in target), "--arm")
                errors.append(math.dist(true_tip(), target))
            driven[name] = errors
    finally:
        run("sim", "stop")
    # The hidden truth against what the fit found: the same fit again, in this process, for the
    # covariance behind the report's sigmas.
    nominal = load_robot("extended")
    truth = load_robot(robot_file).plant.robot(nominal)
    dataset = data.load([str(recording)], nominal, [str(track)], "auto", rest_only=True)
    chosen = load_robot(calibrated).calibration.model
    result = fit.fit(nominal, dataset, model.MODELS[chosen])
    quantities = recovery.compare(result, truth)
    print(f"\nthe fitted robot ({chosen}) beside the [plant] it never saw (the common turn of every "
          f"tendon about the base axis, which no tip data shows, taken out; docs/calibration.md):")
    for line in recovery.table(quantities):
        print(line)
    z = np.array([abs(q.z) for q in quantities])
    before = report.nominal_errors(nominal, dataset)
    after = result.errors
    print(f"\n{len(z)} quantities: {np.mean(z <= 1):.0%} within 1 sigma, {np.mean(z <= 2):.0%} within 2, "
          f"largest {z.max():.2f} sigma (a Gaussian fit: 68 %, 95 %)")
    check = recovery.consistency(result, truth)
    print(f"all together: chi-square {check.distance2:.1f} on {check.dof} degrees of freedom, p = {check.p:.2f} "
          f"(a fit with a right covariance: p uniform in 0..1)")
    print(f"tip error on the calibration data (tracker frame, {len(dataset)} samples at rest): nominal model "
          f"(its best rigid frame) {np.mean(before) * 1e3:.2f} mm, calibrated {np.mean(after) * 1e3:.2f} mm, "
          f"{np.mean(before) / np.mean(after):.1f}x less")
    print("driven to tip targets, true tip error (base frame), mm:")
    print(f"  {'target':>24}  {'nominal':>8}  {'calibrated':>10}")
    for target, a, b in zip(TARGETS, driven["nominal"], driven["calibrated"]):
        print(f"  {str(target):>24}  {a * 1e3:8.2f}  {b * 1e3:10.2f}")
    mean_before, mean_after = np.mean(driven["nominal"]), np.mean(driven["calibrated"])
    print(f"  {'mean':>24}  {mean_before * 1e3:8.2f}  {mean_after * 1e3:10.2f}   "
          f"{mean_before / mean_after:.1f}x less")
    problems = recovery.verdict(result, truth, RECOVERY_CHANCE)
    if np.mean(before) < MIN_IMPROVEMENT * np.mean(after):
        problems.append(f"the calibration cut the tip error only {np.mean(before) / np.mean(after):.1f}x")
    if problems:
        raise SystemExit("demo: calibration in SITL: " + "; ".join(problems))
    return {"recovery": quantities, "before": before, "after": after, "driven": driven}


def main() -> int:
    OUT.mkdir(parents=True, exist_ok=True)
    started = time.monotonic()
    part_prototype()
    part_extended()
    part_calibration()
    print(f"\ndemo done in {time.monotonic() - started:.0f} s; plots and recordings in {OUT.relative_to(REPO)}/")
    return 0


if __name__ == "__main__":
    os.environ.setdefault("MPLBACKEND", "Agg")
    sys.exit(main())
