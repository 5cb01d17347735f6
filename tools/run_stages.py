#!/usr/bin/env python3
"""Runs `make STAGE` for each stage in order, stops at the first that fails, and prints how long
each took (CI logs and `make test` then show where the time goes)."""

import os
import subprocess
import sys
import time


def main(stages: list[str]) -> int:
    make = os.environ.get("MAKE", "make")
    times: list[tuple[str, float, int]] = []
    for stage in stages:
        started = time.monotonic()
        code = subprocess.call([make, "--no-print-directory", stage])
        times.append((stage, time.monotonic() - started, code))
        if code != 0:
            break
    width = max(len(stage) for stage in stages)
    print(f"\n{'stage':<{width}}  seconds  result")
    for stage, seconds, code in times:
        print(f"{stage:<{width}}  {seconds:7.1f}  {'ok' if code == 0 else f'FAILED ({code})'}")
    for stage in stages[len(times):]:
        print(f"{stage:<{width}}        -  not run")
    print(f"{'total':<{width}}  {sum(s for _, s, _ in times):7.1f}")
    return times[-1][2]


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
