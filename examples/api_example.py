"""A script with the tdcr Python API: home, move by position, read the tip, play and record a path.

Run it against the sim (`tdcr sim start` first) or a robot file's controllers:
    python examples/api_example.py [--robot lab.toml] [--out folder]
"""

import argparse
import pathlib

import numpy as np

import tdcr
from tdcr.kinematics import Arc, arc_to_bend, forward


def bent_tip(robot, kappa: float, phi: float) -> np.ndarray:
    """A tip position the robot reaches: its base segment bent at kappa (1/m) towards phi (rad)."""
    bends = [arc_to_bend(Arc(seg.length, kappa if k == 0 else 0.0, phi)) for k, seg in enumerate(robot.segments)]
    return forward(bends)[:3, 3]


def write_arc_path(path: pathlib.Path, robot) -> None:
    """t,kappa1,phi1[,kappa2,phi2...]: the base segment sweeps a quarter turn at kappa 2 1/m."""
    columns = ["t"] + [f"{name}{k + 1}" for k in range(len(robot.segments)) for name in ("kappa", "phi")]
    rows = [",".join(columns)]
    for i in range(11):
        row = [2.0 + i * 0.5] + [v for k in range(len(robot.segments)) for v in ((2.0, i * 0.157) if k == 0 else (0.0, 0.0))]
        rows.append(",".join(f"{v:.4f}" for v in row))
    path.write_text("\n".join(rows) + "\n")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot", help="robot file or built-in name (default: the running sim's)")
    parser.add_argument("--out", default="example_out", help="folder for the path and the recording")
    args = parser.parse_args()
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    with tdcr.connect(args.robot) as robot:   # leaving the block disarms whatever it armed
        robot.home()                          # end stops; the sim may also use method="current"
        target = bent_tip(robot.robot, 2.0, 0.0)
        report = robot.move(position=target)  # checks limits, arms, streams, disarms
        print(report.summary())
        print("tip", np.round(robot.tip(), 4), "m")
        write_arc_path(out / "path.csv", robot.robot)
        report = robot.play(out / "path.csv", record=out / "run.csv")
        print(report.summary())
        print("PID_KP of segment 0:", robot.params(segment=0)["PID_KP"])


if __name__ == "__main__":
    main()
