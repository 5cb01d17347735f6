#!/usr/bin/env python3
"""The Debian packages the build and tests need: one list for .ci/run, `make deps` and checks.

Usage:
  check_deps.py --list        every package name, one line (what .ci/run installs)
  check_deps.py --print-apt   the apt-get line for the ones missing on this machine
  check_deps.py --require W   exit 1 with the apt-get line if what W needs is missing
"""

from __future__ import annotations

import argparse
import shutil
import sys

# package -> (a program it provides that we check for, what needs it)
PACKAGES: dict[str, tuple[str, str]] = {
    "python3-venv": ("", "make's .venv bootstrap"),
    "gcc": ("gcc", "native and sim firmware builds"),
    "make": ("make", "the Makefile"),
    "gcc-arm-none-eabi": ("arm-none-eabi-gcc", "STM32F4 firmware image"),
    "libnewlib-arm-none-eabi": ("", "C library of the STM32F4 image"),
    "libstdc++-arm-none-eabi-newlib": ("", "the PlatformIO ststm32 link step"),
    "qemu-system-arm": ("qemu-system-arm", "running the STM32F4 image in tests"),
    "clang": ("clang", "libFuzzer harness of the MAVLink link"),
    "libclang-rt-14-dev": ("", "libFuzzer and sanitizer runtimes"),
    "valgrind": ("valgrind", "control-tick instruction counts in make bench"),
    "socat": ("socat", "pty links in system tests"),
    "chromium": ("chromium", "the dashboard's browser tests and benchmark (headless)"),
    "chromium-driver": ("chromedriver", "selenium's driver for that chromium"),
}

# Programs that are no Debian package of ours: npm comes with Node.js (a machine's nodejs
# package may bundle it, and Debian's separate npm package then conflicts with it).
PROGRAMS: dict[str, str] = {
    "npm": "Node.js with npm, to install three.js for `tdcr ui` (Debian: apt-get install -y nodejs npm)",
}

# which packages each use needs
USES = {
    "firmware": ["gcc"],
    "arm": ["gcc-arm-none-eabi", "libnewlib-arm-none-eabi", "libstdc++-arm-none-eabi-newlib"],
    "qemu": ["qemu-system-arm"],
    "fuzz": ["clang", "libclang-rt-14-dev"],
    "bench": ["valgrind"],
    "browser": ["chromium", "chromium-driver"],
    "ui": [],
}
USES_PROGRAMS = {"ui": ["npm"]}


def missing(names: list[str]) -> list[str]:
    return [n for n in names if PACKAGES[n][0] and shutil.which(PACKAGES[n][0]) is None]


def apt_line(names: list[str]) -> str:
    return "apt-get install -y " + " ".join(names)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument("--list", action="store_true")
    group.add_argument("--print-apt", action="store_true")
    group.add_argument("--require", choices=sorted(USES))
    args = parser.parse_args()
    if args.list:
        print("\n".join(PACKAGES))
        return 0
    if args.print_apt:
        absent = missing(list(PACKAGES))
        print(apt_line(absent) if absent else "all system packages are present")
        return 0
    absent = missing(USES[args.require])
    if absent:
        print(f"missing system packages for {args.require}: {', '.join(absent)}\n"
              f"  run as root: {apt_line(USES[args.require])}", file=sys.stderr)
        return 1
    programs = [p for p in USES_PROGRAMS.get(args.require, []) if shutil.which(p) is None]
    for program in programs:
        print(f"missing {program} for {args.require}: {PROGRAMS[program]}", file=sys.stderr)
    return 1 if programs else 0


if __name__ == "__main__":
    sys.exit(main())
