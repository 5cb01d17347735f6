#!/usr/bin/env python3
"""Budget check of the STM32F4 release image: flash and RAM limits, and no dynamic allocation.

Usage: check_size.py [ELF] [--flash-limit BYTES] [--ram-limit BYTES]
       (default ELF: .pio/build/nucleo_f446re/firmware.elf, built by `pio run -e nucleo_f446re`)

- Prints `arm-none-eabi-size` of the image (Berkeley format, as the issue asks to report).
- Flash = what is programmed: vector table and port code (sector 0), code and constants, and the
  initial values of .data. RAM = stack reservation + .data + .bss + .noinit. Fails when flash
  reaches 64 KiB or RAM 16 KiB. The core's arrays are sized at compile time for HAL_MAX_CHANNELS
  actuators, so the image is the 6-actuator configuration whatever ACT_COUNT says; the check
  confirms HAL_MAX_CHANNELS is 6.
- Fails when `arm-none-eabi-nm` finds an allocator in the image (malloc, free, calloc, realloc,
  their newlib _r variants, or _sbrk): nothing may allocate at run time, not even a library
  function linked in by accident (newlib-nano's printf family does; the port supplies its own).
Exit code 0 = within budget, 1 = over budget or allocator present, 2 = cannot check.
"""

from __future__ import annotations

import argparse
import pathlib
import re
import shutil
import subprocess
import sys

REPO = pathlib.Path(__file__).resolve().parent.parent
DEFAULT_ELF = REPO / ".pio" / "build" / "nucleo_f446re" / "firmware.elf"
FLASH_LIMIT = 64 * 1024
RAM_LIMIT = 16 * 1024
ACTUATORS = 6

FLASH_SECTIONS = (".isr_vector", ".text", ".ARM.exidx", ".data")  # .data: its load image
RAM_SECTIONS = (".stack", ".data", ".bss", ".noinit")
ALLOCATORS = ("malloc", "free", "calloc", "realloc", "_malloc_r", "_free_r", "_calloc_r", "_realloc_r",
              "_sbrk", "_sbrk_r", "memalign", "_memalign_r")


def tool(name: str) -> str:
    path = shutil.which(name)
    if path is None:
        print(f"check_size: {name} not found: apt-get install -y binutils-arm-none-eabi", file=sys.stderr)
        sys.exit(2)
    return path


def section_sizes(elf: pathlib.Path) -> dict[str, int]:
    out = subprocess.run([tool("arm-none-eabi-size"), "-A", "-d", str(elf)], check=True,
                         capture_output=True, text=True).stdout
    sizes = {}
    for line in out.splitlines():
        parts = line.split()
        if len(parts) == 3 and parts[0].startswith(".") and parts[1].isdigit():
            sizes[parts[0]] = int(parts[1])
    return sizes


def allocators_in(elf: pathlib.Path) -> list[str]:
    out = subprocess.run([tool("arm-none-eabi-nm"), str(elf)], check=True, capture_output=True,
                         text=True).stdout
    present = {line.split()[-1] for line in out.splitlines() if line.strip()}
    return sorted(present.intersection(ALLOCATORS))


def channels_configured() -> int | None:
    hal = (REPO / "firmware" / "hal" / "hal.h").read_text()
    match = re.search(r"#define\s+HAL_MAX_CHANNELS\s+(\d+)", hal)
    return int(match.group(1)) if match else None


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    parser.add_argument("elf", nargs="?", type=pathlib.Path, default=DEFAULT_ELF)
    parser.add_argument("--flash-limit", type=int, default=FLASH_LIMIT)
    parser.add_argument("--ram-limit", type=int, default=RAM_LIMIT)
    args = parser.parse_args()
    if not args.elf.is_file():
        print(f"check_size: {args.elf} does not exist: build it with `pio run -e nucleo_f446re`",
              file=sys.stderr)
        return 2

    print(subprocess.run([tool("arm-none-eabi-size"), "-B", "-d", str(args.elf)], check=True,
                         capture_output=True, text=True).stdout, end="")
    sizes = section_sizes(args.elf)
    flash = sum(sizes.get(name, 0) for name in FLASH_SECTIONS)
    ram = sum(sizes.get(name, 0) for name in RAM_SECTIONS)
    problems = []
    channels = channels_configured()
    if channels != ACTUATORS:
        problems.append(f"HAL_MAX_CHANNELS is {channels}, the budget is for {ACTUATORS} actuators")
    if flash >= args.flash_limit:
        problems.append(f"flash {flash} B is not under {args.flash_limit} B")
    if ram >= args.ram_limit:
        problems.append(f"RAM {ram} B is not under {args.ram_limit} B")
    found = allocators_in(args.elf)
    if found:
        problems.append(f"dynamic allocation linked in: {', '.join(found)} "
                        f"(find who pulls it in: -Wl,--trace-symbol=NAME)")
    detail = ", ".join(f"{name} {sizes[name]}" for name in RAM_SECTIONS if name in sizes)
    print(f"flash {flash} B of {args.flash_limit} ({100 * flash / args.flash_limit:.0f} %), "
          f"RAM {ram} B of {args.ram_limit} ({100 * ram / args.ram_limit:.0f} %: {detail}), "
          f"{channels} actuator channels, allocator symbols: {', '.join(found) or 'none'}")
    for problem in problems:
        print(f"check_size: FAIL: {problem}", file=sys.stderr)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
