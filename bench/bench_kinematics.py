#!/usr/bin/env python3
"""Kinematics benchmark: FK (public forward() vs its kernel; batch vs loop), position IK, pose IK against
a re-implemented CRVisToolkit Newton solver, and nearest-pose solves for unreachable targets against the
previous position solver, all in one run.

Per-solve times are the solving thread's CPU time (time.thread_time): the machine this runs on is
shared, and wall-clock medians there grew up to 2x with the neighbours' load; the wall-clock
median is printed beside it. On an idle machine the two agree.
"""

from __future__ import annotations

import math
import pathlib
import statistics
import sys
import time

import numpy as np
from rich.console import Console
from rich.table import Table

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))

from crvis_newton import CRVisNewton, random_start  # noqa: E402
from tdcr.kinematics.chain import ChainModel, _chain_pose, batch_forward, flatten, forward, unflatten  # noqa: E402
from tdcr.kinematics.ik import IKSolver  # noqa: E402
from tdcr.kinematics.ik.solvers.levenberg_marquardt import refine  # noqa: E402
from tdcr.kinematics.workspace import sample_feasible  # noqa: E402
from tdcr.robot import load_robot  # noqa: E402

REPO = pathlib.Path(__file__).resolve().parent.parent
THREE_SEGMENTS = str(REPO / "tests" / "system" / "three_segments.toml")
ROBOTS = {"1 segment": "prototype", "2 segments": "extended", "3 segments": THREE_SEGMENTS}

FK_BATCH = 100_000
FK_LOOP = 5_000  # the loop is slow; its rate is measured on fewer configurations
IK_TARGETS = 10_000
POSE_TARGETS = 10_000
BASELINE_TARGETS = 1_000  # CRVisToolkit's Newton takes up to 100 iterations per target
NEAREST_TARGETS = 300
IK_TOLERANCE = 1e-6  # m
ANGLE_TOLERANCE = 1e-6  # rad
TARGET_SUCCESS, TARGET_MEDIAN_MS, TARGET_P99_MS = 99.5, 0.5, 2.0
TARGET_POSE_SUCCESS, TARGET_POSE_MEDIAN_MS = 99.5, 1.0
TARGET_NEAREST_MEDIAN_MS = 5.0
TARGET_FORWARD_RATIO = 1.5  # forward() (a 4x4 array) against ChainModel.tip, the kernel IK uses


def _met(ok: bool) -> str:
    return "yes" if ok else "[red]NO[/red]"


def _per_call_us(function, items, repeat: int = 3) -> float:
    best = math.inf
    for _ in range(repeat):
        started = time.thread_time()
        for item in items:
            function(item)
        best = min(best, (time.thread_time() - started) / len(items))
    return best * 1e6


class _Clock:
    """CPU and wall time of each timed call."""

    def __init__(self):
        self.cpu: list[float] = []
        self.wall: list[float] = []

    def __call__(self, function, *args, **kwargs):
        wall, cpu = time.perf_counter(), time.thread_time()
        result = function(*args, **kwargs)
        self.cpu.append(time.thread_time() - cpu)
        self.wall.append(time.perf_counter() - wall)
        return result

    def median_ms(self, wall: bool = False) -> float:
        return 1000 * statistics.median(self.wall if wall else self.cpu)

    def percentile_ms(self, q: float) -> float:
        return 1000 * float(np.percentile(self.cpu, q))


def fk_table(console) -> bool:
    table = Table(title=f"FK per configuration: public forward() (a 4x4 array) vs the kernels under it "
                        f"({FK_LOOP} configurations, CPU us)")
    for column in ("robot", "forward()", "scalar kernel", "ChainModel.tip", "forward / tip", "target", "met"):
        table.add_column(column, justify="right")
    ok = True
    for label, name in ROBOTS.items():
        robot = load_robot(name)
        solver = IKSolver(robot)
        model = ChainModel(robot)
        q = sample_feasible(solver.limits, FK_LOOP, np.random.default_rng(1))
        flat = q.tolist()
        bends = [unflatten(row) for row in flat]
        forward_us = _per_call_us(forward, bends)
        kernel_us = _per_call_us(_chain_pose, flat)
        tip_us = _per_call_us(lambda x: model.tip(x, with_jacobian=False), flat)
        ratio = forward_us / tip_us
        met = ratio <= TARGET_FORWARD_RATIO
        ok &= met
        table.add_row(label, f"{forward_us:.1f}", f"{kernel_us:.1f}", f"{tip_us:.1f}", f"{ratio:.2f}x",
                      f"<= {TARGET_FORWARD_RATIO}x", _met(met))
    console.print(table)

    batch = Table(title=f"Batch FK vs a per-configuration loop ({FK_BATCH} / {FK_LOOP} configurations)")
    for column in ("robot", "batch (configs/s)", "loop (configs/s)", "ratio"):
        batch.add_column(column, justify="right")
    for label, name in list(ROBOTS.items())[:2]:
        solver = IKSolver(load_robot(name))
        q = sample_feasible(solver.limits, FK_BATCH, np.random.default_rng(1))
        u, v, s = q[:, 0::3], q[:, 1::3], q[:, 2::3]
        batch_forward(u[:100], v[:100], s[:100])  # warm-up
        started = time.perf_counter()
        batch_forward(u, v, s)
        batch_rate = FK_BATCH / (time.perf_counter() - started)
        loop_rate = 1e6 / _per_call_us(forward, [unflatten(row) for row in q[:FK_LOOP].tolist()], repeat=1)
        batch.add_row(label, f"{batch_rate:,.0f}", f"{loop_rate:,.0f}", f"{batch_rate / loop_rate:.0f}x")
    console.print(batch)
    return ok


def _reachable_targets(solver, count, seed):
    q = sample_feasible(solver.limits, count, np.random.default_rng(seed))
    positions, rotations = batch_forward(q[:, 0::3], q[:, 1::3], q[:, 2::3])
    return q, positions, rotations


def position_ik_table(console) -> bool:
    solver = IKSolver(load_robot("extended"))
    started = time.perf_counter()
    solver.prepare()  # one-off per robot, reported separately from per-solve times
    setup = time.perf_counter() - started
    # Targets: FK of random joints within every limit, drawn independently of the seed table.
    _, targets, _ = _reachable_targets(solver, IK_TARGETS, 2024)
    clock = _Clock()
    successes, worst_error, outside = 0, 0.0, 0
    for target in targets.tolist():
        result = clock(solver.solve, target, tolerance=IK_TOLERANCE)
        successes += result.reachable
        worst_error = max(worst_error, result.error_m)
        outside += not solver.limits.feasible(flatten(result.bends))
    times_ms = np.array(clock.cpu) * 1000
    success = 100.0 * successes / IK_TARGETS
    median, p99 = clock.median_ms(), clock.percentile_ms(99)
    table = Table(title=f"Position IK: {IK_TARGETS} random reachable targets, 2 segments, tolerance {IK_TOLERANCE:g} m")
    for column in ("metric", "measured", "target", "met"):
        table.add_column(column, justify="right")
    rows = [
        ("success", f"{success:.2f} %", f">= {TARGET_SUCCESS} %", success >= TARGET_SUCCESS),
        ("median solve", f"{median:.3f} ms", f"<= {TARGET_MEDIAN_MS} ms", median <= TARGET_MEDIAN_MS),
        ("p99 solve", f"{p99:.3f} ms", f"<= {TARGET_P99_MS} ms", p99 <= TARGET_P99_MS),
        ("answers outside limits", str(outside), "0", outside == 0),
    ]
    for metric, measured, target, met in rows:
        table.add_row(metric, measured, target, _met(met))
    console.print(table)
    console.print(f"slowest solve {times_ms.max():.2f} ms; worst error {worst_error:.2e} m; "
                  f"seed table built once in {setup * 1000:.0f} ms; wall-clock median {clock.median_ms(True):.3f} ms")
    return all(row[3] for row in rows)


def pose_ik_table(console) -> bool:
    table = Table(title=f"Pose IK: random reachable targets (FK of random configurations within every limit), "
                        f"tolerance {IK_TOLERANCE:g} m and {ANGLE_TOLERANCE:g} rad; "
                        f"tdcr on {POSE_TARGETS}, CRVisToolkit's Newton (re-implemented) on the first {BASELINE_TARGETS}")
    for column in ("robot", "target", "solver", "solved", "median ms", "p99 ms", "wall median", "outside limits",
                   "median ratio", "met"):
        table.add_column(column, justify="right")
    ok = True
    cases = [("2 segments", "extended", "position + direction"),
             ("3 segments", THREE_SEGMENTS, "position + direction"),
             ("3 segments", THREE_SEGMENTS, "position + rotation")]
    rng = np.random.default_rng(7)
    for label, name, kind in cases:
        robot = load_robot(name)
        solver = IKSolver(robot)
        solver.prepare()
        _, positions, rotations = _reachable_targets(solver, POSE_TARGETS, 2025)
        clock = _Clock()
        solved, outside = 0, 0
        for p, r in zip(positions, rotations):
            if kind == "position + direction":
                result = clock(solver.solve_pose, p, direction=r[:, 2], tolerance=IK_TOLERANCE,
                               angle_tolerance=ANGLE_TOLERANCE)
            else:
                result = clock(solver.solve_pose, p, rotation=r, tolerance=IK_TOLERANCE, angle_tolerance=ANGLE_TOLERANCE)
            solved += result.reachable
            outside += not solver.limits.feasible(flatten(result.bends))
        median = clock.median_ms()
        success = 100.0 * solved / POSE_TARGETS
        met = success >= TARGET_POSE_SUCCESS and median <= TARGET_POSE_MEDIAN_MS and outside == 0
        ok &= met
        # The baseline solves the full SE(3) pose: on 2 segments (4 DOF) a position and direction
        # made by FK fix the roll too, so both solvers face the same targets there.
        baseline = CRVisNewton(robot, IK_TOLERANCE, ANGLE_TOLERANCE)
        base_clock = _Clock()
        base_solved, base_outside = 0, 0
        for p, r in zip(positions[:BASELINE_TARGETS], rotations[:BASELINE_TARGETS]):
            done, _, q = base_clock(baseline.solve, r, p, random_start(robot, rng))
            base_solved += done
            base_outside += done and not solver.limits.feasible(q)
        base_median = base_clock.median_ms()
        table.add_row(label, kind.replace("position", "pos."), "tdcr", f"{success:.2f} %", f"{median:.3f}",
                      f"{clock.percentile_ms(99):.2f}", f"{clock.median_ms(True):.3f}", str(outside),
                      f"{base_median / median:.0f}x", _met(met))
        table.add_row("", "SE(3) pose", "CRVis Newton", f"{100.0 * base_solved / BASELINE_TARGETS:.1f} %",
                      f"{base_median:.3f}", f"{base_clock.percentile_ms(99):.2f}", f"{base_clock.median_ms(True):.3f}",
                      f"{base_outside} of the solved", "baseline", "")
    console.print(table)
    console.print(f"targets: tdcr >= {TARGET_POSE_SUCCESS} % solved, median <= {TARGET_POSE_MEDIAN_MS} ms, "
                  f"no answer outside the limits (CRVisToolkit's solver has no limits)")
    return ok


def _previous_position_solve(solver, target):
    """The position solver before pose IK, as a baseline: 8 hopeful attempts (warm start, then the
    seed table), then the best one's Gauss-Newton run to its constrained minimum."""
    best = None
    for guess in solver.seeds.nearest(target, 8):
        result = refine(solver.model, solver.limits, target, guess, IK_TOLERANCE, 60, patience=3)
        if best is None or result.error < best.error:
            best = result
        if best.error <= IK_TOLERANCE:
            return best.error
    final = refine(solver.model, solver.limits, target, best.q, IK_TOLERANCE, 60)
    return min(final.error, best.error)


def nearest_table(console) -> bool:
    table = Table(title=f"Nearest-pose solves for unreachable targets ({NEAREST_TARGETS} each)")
    for column in ("robot", "target", "unreached", "median ms", "p90 ms", "wall median", "previous ms", "ratio",
                   "target", "met"):
        table.add_column(column, justify="right")
    ok = True
    rng = np.random.default_rng(11)
    for label, name in list(ROBOTS.items())[1:]:
        solver = IKSolver(load_robot(name))
        solver.prepare()
        _, positions, rotations = _reachable_targets(solver, NEAREST_TARGETS, 31)
        reach = float(np.linalg.norm(solver.seeds._tips_array, axis=1).max())
        # Beyond the farthest reach, 5-50 mm, in directions the tip goes.
        beyond = [p / np.linalg.norm(p) * (reach + rng.uniform(0.005, 0.05)) for p in positions]
        directions = [d / np.linalg.norm(d) for d in rng.normal(size=(NEAREST_TARGETS, 3))]
        cases = [
            ("position 5-50 mm beyond reach", lambda i: solver.solve(beyond[i]), lambda i: _previous_position_solve(solver, beyond[i])),
            ("that, with a direction", lambda i: solver.solve_pose(beyond[i], direction=rotations[i][:, 2]), None),
            ("position held, random direction",
             lambda i: solver.solve_pose(positions[i], direction=directions[i], exact="position"), None),
        ]
        for kind, run, previous in cases:
            clock, unreached = _Clock(), 0
            for i in range(NEAREST_TARGETS):
                unreached += not clock(run, i).reachable
            median = clock.median_ms()
            old = ""
            ratio = ""
            if previous is not None:
                old_clock = _Clock()
                for i in range(NEAREST_TARGETS):
                    old_clock(previous, i)
                old_median = old_clock.median_ms()
                old, ratio = f"{old_median:.2f}", f"{old_median / median:.1f}x"
            met = median <= TARGET_NEAREST_MEDIAN_MS
            counted = not kind.startswith("position held")
            if counted:
                ok &= met
            table.add_row(label, kind, str(unreached), f"{median:.2f}", f"{clock.percentile_ms(90):.2f}",
                          f"{clock.median_ms(True):.2f}", old, ratio,
                          f"<= {TARGET_NEAREST_MEDIAN_MS}" if counted else "(none)",
                          _met(met) if counted else "-")
    console.print(table)
    console.print("previous: the position solver before pose IK (8 attempts, then Gauss-Newton to the minimum), "
                  "in this run. Position held: the direction error minimized over the configurations meeting the "
                  "position (a curve on 2 segments); reported, not counted toward the target.")
    return ok


def main() -> int:
    console = Console(width=132)  # the tables are wide; a pipe would get 80 columns
    results = [fk_table(console), position_ik_table(console), pose_ik_table(console), nearest_table(console)]
    return 0 if all(results) else 1


if __name__ == "__main__":
    sys.exit(main())
