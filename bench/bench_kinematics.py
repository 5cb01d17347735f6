#!/usr/bin/env python3
"""Kinematics benchmark: batch FK throughput vs a per-configuration loop; 2-segment IK quality."""

from __future__ import annotations

import statistics
import sys
import time

import numpy as np
from rich.console import Console
from rich.table import Table

from tdcr.kinematics.chain import batch_forward, forward, unflatten
from tdcr.kinematics.ik import IKSolver
from tdcr.kinematics.workspace import sample_feasible
from tdcr.robot import load_robot

FK_BATCH = 100_000
FK_LOOP = 5_000  # the loop is slow; its rate is measured on fewer configurations
IK_TARGETS = 10_000
IK_TOLERANCE = 1e-6  # m
TARGET_SUCCESS, TARGET_MEDIAN_MS, TARGET_P99_MS = 99.5, 0.5, 2.0


def fk_rates(robot_name: str) -> tuple[float, float]:
    """(batch configs/s, loop configs/s) on random feasible configurations of one robot."""
    solver = IKSolver(load_robot(robot_name))
    q = sample_feasible(solver.limits, FK_BATCH, np.random.default_rng(1))
    u, v, s = q[:, 0::3], q[:, 1::3], q[:, 2::3]
    batch_forward(u[:100], v[:100], s[:100])  # warm-up
    started = time.perf_counter()
    batch_forward(u, v, s)
    batch_rate = FK_BATCH / (time.perf_counter() - started)
    configs = [unflatten(row) for row in q[:FK_LOOP].tolist()]
    started = time.perf_counter()
    for bends in configs:
        forward(bends)
    loop_rate = FK_LOOP / (time.perf_counter() - started)
    return batch_rate, loop_rate


def ik_stats() -> dict:
    """Solve IK_TARGETS random reachable targets of the 2-segment robot (inextensible)."""
    solver = IKSolver(load_robot("extended"))
    started = time.perf_counter()
    solver.seeds  # one-off per robot, reported separately from per-solve times
    setup = time.perf_counter() - started
    # Targets: FK of random joints within every limit, drawn independently of the seed table.
    q = sample_feasible(solver.limits, IK_TARGETS, np.random.default_rng(2024))
    targets, _ = batch_forward(q[:, 0::3], q[:, 1::3], q[:, 2::3])
    times, successes, worst_error, outside = [], 0, 0.0, 0
    for target in targets.tolist():
        started = time.perf_counter()
        result = solver.solve(target, tolerance=IK_TOLERANCE)
        times.append(time.perf_counter() - started)
        successes += result.reachable
        worst_error = max(worst_error, result.error_m)
        outside += not solver.limits.feasible([x for b in result.bends for x in b])
    times_ms = np.array(times) * 1000
    return {
        "setup_ms": setup * 1000,
        "success": 100.0 * successes / IK_TARGETS,
        "median_ms": statistics.median(times_ms),
        "p99_ms": float(np.percentile(times_ms, 99)),
        "max_ms": float(times_ms.max()),
        "worst_error": worst_error,
        "outside_limits": outside,
    }


def main() -> int:
    console = Console()
    fk = Table(title=f"Batch FK vs a per-configuration loop ({FK_BATCH} / {FK_LOOP} configurations)")
    for column in ("robot", "batch (configs/s)", "loop (configs/s)", "ratio"):
        fk.add_column(column, justify="right")
    for name, label in (("prototype", "1 segment"), ("extended", "2 segments")):
        batch_rate, loop_rate = fk_rates(name)
        fk.add_row(label, f"{batch_rate:,.0f}", f"{loop_rate:,.0f}", f"{batch_rate / loop_rate:.0f}x")
    console.print(fk)

    stats = ik_stats()
    ik = Table(title=f"IK: {IK_TARGETS} random reachable targets, 2 segments, tolerance {IK_TOLERANCE:g} m")
    for column in ("metric", "measured", "target", "met"):
        ik.add_column(column, justify="right")
    rows = [
        ("success", f"{stats['success']:.2f} %", f">= {TARGET_SUCCESS} %", stats["success"] >= TARGET_SUCCESS),
        ("median solve", f"{stats['median_ms']:.3f} ms", f"<= {TARGET_MEDIAN_MS} ms", stats["median_ms"] <= TARGET_MEDIAN_MS),
        ("p99 solve", f"{stats['p99_ms']:.3f} ms", f"<= {TARGET_P99_MS} ms", stats["p99_ms"] <= TARGET_P99_MS),
        ("answers outside limits", str(stats["outside_limits"]), "0", stats["outside_limits"] == 0),
    ]
    for metric, measured, target, met in rows:
        ik.add_row(metric, measured, target, "yes" if met else "[red]NO[/red]")
    console.print(ik)
    console.print(
        f"slowest solve {stats['max_ms']:.2f} ms; worst error {stats['worst_error']:.2e} m; "
        f"seed table built once in {stats['setup_ms']:.0f} ms"
    )
    return 0 if all(row[3] for row in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
