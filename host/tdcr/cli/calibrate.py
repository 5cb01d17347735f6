"""Calibration commands: fit a robot file's [calibration] to recorded data, evaluate a robot file on data."""

from __future__ import annotations

import argparse
import csv
import json
import shlex

import numpy as np

from tdcr.errors import UsageError


def register(subparsers) -> None:
    calibrate = subparsers.add_parser(
        "calibrate", help="fit the robot's real geometry, tendon offsets and stretch to tracked tip data")
    sub = calibrate.add_subparsers(dest="calibrate_command", metavar="SUBCOMMAND", required=True)

    fit = sub.add_parser("fit", help="fit a calibration and write it into a copy of the robot file")
    fit.add_argument("data", nargs="+", metavar="DATA.csv",
                     help="ftdcr-format CSVs (pulls and tip in mm), or tdcr recordings joined with --tracker")
    _data_options(fit)
    fit.add_argument("--robot", required=True, metavar="NOMINAL.toml",
                     help="the nominal robot file (or built-in name); its [[segments]] are the start")
    fit.add_argument("--out", required=True, metavar="CALIBRATED.toml",
                     help="where to write the robot file with its [calibration] (may be NOMINAL.toml itself)")
    fit.add_argument("--model", default="auto", metavar="NAME",
                     help="auto (default): choose among the candidates by cross-validation by motion; or one "
                          "of " + ", ".join(_model_names()) + " (no cross-validation, faster)")
    fit.add_argument("--plot", metavar="FILE.png", help="also write residual plots")
    fit.add_argument("--json", action="store_true", help="machine-readable report")
    fit.set_defaults(func=run_fit)

    motion = sub.add_parser("motion", help="write a calibration motion: a play file of cable patterns, "
                                           "releases included, for `tdcr play --record` under a tracker")
    motion.add_argument("--robot", required=True, metavar="NOMINAL.toml",
                        help="the robot file (or built-in name) to play it with; its nominal geometry is used")
    motion.add_argument("--out", required=True, metavar="MOTION.csv", help="the play file to write")
    motion.add_argument("--bend", type=float, default=25.0, metavar="DEG",
                        help="bend of a segment in the bend patterns (default 25); single-tendon pulls bend "
                             "0.6 of it")
    motion.add_argument("--families", default=",".join(("pull", "pair", "bend", "combined")), metavar="LIST",
                        help="pattern families, comma-separated (default pull,pair,bend,combined; "
                             "docs/calibration.md says what each shows)")
    motion.add_argument("--directions", type=int, default=6, metavar="N",
                        help="bend directions per segment (default 6)")
    motion.add_argument("--combinations", type=int, default=6, metavar="N",
                        help="random poses bending every segment at once (default 6; robots of 2+ segments)")
    motion.add_argument("--seed", type=int, default=1, help="seed of the combined poses (default 1)")
    motion.add_argument("--hold", type=float, default=1.0, metavar="S",
                        help="seconds (robot clock) to hold each pattern (default 1; longer on a robot "
                             "that takes time to settle)")
    motion.add_argument("--speed-scale", type=float, default=1.0, metavar="F",
                        help="fraction of the actuators' rated speed for the ramps (default 1)")
    motion.set_defaults(func=run_motion)

    evaluate = sub.add_parser("evaluate", help="predict the tip for every row of a data file with a robot file")
    evaluate.add_argument("data", metavar="DATA.csv")
    _data_options(evaluate)
    evaluate.add_argument("--robot", required=True, metavar="CALIBRATED.toml", help="robot file to evaluate")
    evaluate.add_argument("--predictions", required=True, metavar="OUT.csv",
                          help="write timestamp,tip_x,tip_y,tip_z per row, in the data's frame and units")
    evaluate.add_argument("--json", action="store_true",
                          help="print mean, median and max error (mm and %% of the robot's length) as JSON")
    evaluate.set_defaults(func=run_evaluate)


def _model_names() -> list[str]:
    from tdcr.calibration.model import MODELS
    return list(MODELS)


def _data_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--tracker", action="append", metavar="TRACK.csv",
                        help="tracker export (Tracker text export or t,x,y,z CSV) of a tdcr recording in DATA; "
                             "one per recording, in order")
    parser.add_argument("--time-offset", type=_time_offset, metavar="S|auto",
                        help="recording t + S = tracker t (default: they start together); auto: found from "
                             "when the tip and the cables move (a tracker with its own clock, tdcr sim track)")
    parser.add_argument("--tracker-axes", default="x,z", metavar="A,B",
                        help="robot axes of a 2-D Tracker export's x and y (default x,z)")
    parser.add_argument("--at-rest", action="store_true",
                        help="of a tdcr recording, only the tracker samples at which every cable was at rest "
                             "(within 0.1 mm for 0.25 s either side): the holds of a calibration motion, free "
                             "of the two clocks' misalignment")


def _time_offset(text: str) -> float | str:
    if text == "auto":
        return text
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected seconds or auto, got {text!r}") from None
    if not np.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected finite seconds or auto, got {text!r}")
    return value


def _load(args, robot):
    from tdcr.calibration import data
    paths = args.data if isinstance(args.data, list) else [args.data]
    return data.load(paths, robot, args.tracker, args.time_offset, args.tracker_axes, args.at_rest)


def _data_arguments(args) -> list[str]:
    """The data options as given, for the command line a calibrated file records."""
    out = []
    for tracker in args.tracker or []:
        out += ["--tracker", tracker]
    if args.time_offset is not None:
        out += ["--time-offset", str(args.time_offset)]
    if args.tracker_axes != "x,z":
        out += ["--tracker-axes", args.tracker_axes]
    return out + (["--at-rest"] if args.at_rest else [])


def run_fit(args) -> int:
    from tdcr.calibration import fit, model, report, store
    from tdcr.robot import parse_robot
    text = store.nominal_text(args.robot)
    robot = parse_robot(text, args.robot)
    dataset = _load(args, robot)
    if args.model == "auto":
        candidates = model.CANDIDATES
    elif args.model in model.MODELS:
        candidates = (model.MODELS[args.model],)
    else:
        raise UsageError(f"--model {args.model!r}: expected auto or one of {', '.join(model.MODELS)}")
    result = fit.calibrate(robot, dataset, candidates)
    summary = report.summary(result, report.nominal_errors(robot, dataset))
    command = " ".join(shlex.quote(a) for a in ["tdcr", "calibrate", "fit", *args.data, *_data_arguments(args), "--robot", args.robot,
                                                 "--out", args.out, "--model", args.model])
    store.write(args.out, store.calibrated_text(text, result, command))
    if args.plot:
        report.plot(result, args.plot)
    summary["out"] = args.out
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    for line in report.text(summary):
        print(line)
    print(f"wrote {args.out}" + (f"; plots in {args.plot}" if args.plot else ""))
    return 0


def run_motion(args) -> int:
    from tdcr.calibration import motion
    from tdcr.robot import load_robot
    robot = load_robot(args.robot)
    families = tuple(f.strip() for f in args.families.split(",") if f.strip())
    patterns = motion.patterns(robot, args.bend, args.directions, args.combinations, families, args.seed)
    timed = motion.timed(robot, patterns, args.hold, args.speed_scale)
    command = " ".join(shlex.quote(a) for a in ["tdcr", "calibrate", "motion", "--robot", args.robot, "--out",
                                                 args.out, "--bend", f"{args.bend:g}", "--families", ",".join(families),
                                                 "--directions", str(args.directions), "--combinations",
                                                 str(args.combinations), "--seed", str(args.seed), "--hold",
                                                 f"{args.hold:g}", "--speed-scale", f"{args.speed_scale:g}"])
    motion.write(timed, args.out, command)
    counts = {f: sum(p.label.startswith(f + ":") for p in patterns) for f in families}
    print(f"{len(patterns)} patterns (" + ", ".join(f"{n} {f}" for f, n in counts.items()) +
          f"), {timed.duration:.1f} s on the robot's clock, written to {args.out}")
    if robot.calibration is not None:
        print(f"note: {args.robot} has a [calibration]; the motion is for its nominal geometry: play it with "
              f"the nominal file, or the calibrated cable lengths change the pulls")
    print(f"play it under the tracker: tdcr play {args.out} --arm --record REC.csv")
    return 0


def run_evaluate(args) -> int:
    from tdcr.calibration import report
    from tdcr.calibration.fit import tip_errors
    from tdcr.calibration.model import predict_tips
    from tdcr.robot import load_robot
    robot = load_robot(args.robot)
    dataset = _load(args, robot)
    predicted = predict_tips(robot, dataset.pulls)
    errors = tip_errors(predicted, dataset.tips)
    try:
        with open(args.predictions, "w", newline="", encoding="utf-8") as handle:
            writer = csv.writer(handle)
            writer.writerow(["timestamp", "tip_x", "tip_y", "tip_z"])
            for t, tip in zip(dataset.times, predicted * dataset.unit):
                writer.writerow([repr(float(t))] + [f"{v:.6f}" for v in tip])
    except OSError as exc:
        raise UsageError(f"{args.predictions}: cannot write: {exc}") from None
    stats = report.evaluation(robot, errors)
    if args.json:
        print(json.dumps(stats, indent=2))
        return 0
    if robot.calibration is None:
        print(f"note: {args.robot} has no [calibration]: the nominal model, tips in the robot's base frame")
    print(f"{stats['n']} rows of {args.data}: tip error mean {stats['mean_mm']:.2f} mm "
          f"({stats['mean_percent']:.2f} % of {robot.name}'s length), median {stats['median_mm']:.2f} mm, "
          f"max {stats['max_mm']:.1f} mm; predictions in {args.predictions}")
    return 0
