#!/usr/bin/env python3
"""Cost of one firmware control tick for 6 actuators (baseline: 3) on the native build:
instructions per tick from valgrind's callgrind, wall time per tick, and the flash/RAM the core
needs (text/data/bss of the core objects, host x86-64 and Cortex-M4F when arm-none-eabi-gcc is
installed)."""

from __future__ import annotations

import pathlib
import re
import shutil
import subprocess
import sys
import tempfile

ROOT = pathlib.Path(__file__).resolve().parent.parent
OUT = ROOT / "build" / "bench_firmware"
MAVLINK = ROOT / "build" / "mavlink" / "c"
CORE = sorted((ROOT / "firmware" / "core").glob("*.c"))
NATIVE = sorted((ROOT / "firmware" / "ports" / "native").glob("*.c"))
FLAGS = ["-std=c11", "-O2", "-Wall", "-Wextra", "-Werror", f"-I{ROOT / 'firmware'}",
         "-isystem", str(MAVLINK)]
CALLGRIND_TICKS = 5000
WALL_TICKS = 200000
GOAL_INSTRUCTIONS_6 = 2000  # issue 19: a 6-actuator tick within 2000 instructions


def run(cmd: list[str], **kw) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, check=True, capture_output=True, text=True, **kw)


def build_native() -> pathlib.Path:
    exe = OUT / "tdcr_native"
    run(["gcc", *FLAGS, *map(str, CORE + NATIVE), "-lm", "-o", str(exe)])
    return exe


def callgrind_instructions(exe: pathlib.Path, actuators: int) -> float:
    """Instructions inside control_tick (inclusive: what the timer interrupt runs) per tick."""
    with tempfile.TemporaryDirectory() as tmp:
        out = pathlib.Path(tmp) / "callgrind.out"
        run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}",
             "--toggle-collect=control_tick", str(exe), "--actuators", str(actuators),
             "--ticks", str(CALLGRIND_TICKS)])
        summary = re.search(r"^(?:summary|totals):\s*(\d+)", out.read_text(), re.M)
        if summary is None:
            raise RuntimeError("no summary line in callgrind output")
        return int(summary.group(1)) / CALLGRIND_TICKS


def wall_ns_per_tick(exe: pathlib.Path, actuators: int) -> float:
    """Best mean of 3 runs (the mean of each run is over WALL_TICKS ticks)."""
    best = float("inf")
    for _ in range(3):
        line = run([str(exe), "--actuators", str(actuators), "--ticks", str(WALL_TICKS)]).stdout
        best = min(best, float(re.search(r"tick_ns_mean=([\d.]+)", line).group(1)))
    return best


def core_sizes(cc: str, size_tool: str, extra: list[str]) -> tuple[int, int, int]:
    """text/data/bss summed over the core objects compiled with cc."""
    objdir = OUT / f"obj-{pathlib.Path(cc).name}"
    objdir.mkdir(parents=True, exist_ok=True)
    objs = []
    for src in CORE:
        obj = objdir / (src.stem + ".o")
        run([cc, *FLAGS, *extra, "-c", str(src), "-o", str(obj)])
        objs.append(str(obj))
    text = data = bss = 0
    for line in run([size_tool, *objs]).stdout.splitlines()[1:]:
        t, d, b = (int(x) for x in line.split()[:3])
        text, data, bss = text + t, data + d, bss + b
    return text, data, bss


def main() -> int:
    if not (MAVLINK / "tdcr" / "mavlink.h").exists():
        print("bench_firmware: generated MAVLink headers missing: run `make protocol`",
              file=sys.stderr)
        return 1
    for tool in ("gcc", "valgrind", "size"):
        if shutil.which(tool) is None:
            print(f"bench_firmware: `{tool}` not found (apt-get install gcc valgrind binutils)",
                  file=sys.stderr)
            return 1
    OUT.mkdir(parents=True, exist_ok=True)
    exe = build_native()

    rows = []
    ir = {n: callgrind_instructions(exe, n) for n in (3, 6)}
    ns = {n: wall_ns_per_tick(exe, n) for n in (3, 6)}
    print("Control tick (native gcc -O2, armed, streaming; control_tick inclusive)")
    print(f"{'actuators':>10} {'instr/tick':>12} {'ns/tick':>10} {'% of 1 ms':>10}")
    for n in (3, 6):
        print(f"{n:>10} {ir[n]:>12.0f} {ns[n]:>10.0f} {ns[n] / 1e4:>9.3f}%")
    print(f"ratio 6/3: instructions {ir[6] / ir[3]:.2f}x, wall time {ns[6] / ns[3]:.2f}x")
    tick_met = ir[6] <= GOAL_INSTRUCTIONS_6
    print(f"goal: 6 actuators <= {GOAL_INSTRUCTIONS_6} instructions: "
          f"{ir[6]:.0f} ({ir[6] / GOAL_INSTRUCTIONS_6:.2f}x the goal), {'met' if tick_met else 'NOT MET'}")

    rows.append(("x86-64 gcc -O2", *core_sizes("gcc", "size", [])))
    if shutil.which("arm-none-eabi-gcc") and shutil.which("arm-none-eabi-size"):
        rows.append(("cortex-m4f gcc -Os", *core_sizes(
            "arm-none-eabi-gcc", "arm-none-eabi-size",
            ["-Os", "-mcpu=cortex-m4", "-mthumb", "-mfloat-abi=hard", "-mfpu=fpv4-sp-d16",
             "-ffunction-sections", "-fdata-sections"])))
    print(f"\nCore objects ({len(CORE)} files in firmware/core; before linking, so unused "
          "functions still count)")
    print(f"{'build':<20} {'text':>8} {'data':>6} {'bss':>7} {'flash':>8} {'RAM':>7}")
    for name, text, data, bss in rows:
        print(f"{name:<20} {text:>8} {data:>6} {bss:>7} {text + data:>8} {data + bss:>7}")
    return 0 if tick_met else 1


if __name__ == "__main__":
    sys.exit(main())
