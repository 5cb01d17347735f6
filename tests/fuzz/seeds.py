#!/usr/bin/env python3
"""Writes the link fuzzer's seed corpus in fuzz_link.c's input grammar: every message id of the
dialect cut short by 1 to 12 bytes (a USART overrun costs 1-11), each followed by the harness's
final e-stop, plus a few well-framed command and setpoint sequences.

Usage: seeds.py DIR   (rewrites DIR/seed-*; libFuzzer runs every seed before it mutates them)
"""

import random
import struct
import sys
from pathlib import Path

# The harness picks entry sel % (number of messages in the dialect, about 250): 0..299 covers
# every message whatever that number is.
SELECTORS = range(300)
CUTS = range(12)  # the frame loses 1 + cut bytes
CUT_OP = 0xC0
COMMAND_LONG_OP = 0x84  # handled_ids[0x84 % 8]: COMMAND_LONG
SETPOINT_OP = 0x87  # handled_ids[7]: TDCR_CABLE_SETPOINT


def command_long(param1: float) -> bytes:
    # COMMAND_LONG payload: param1..7, command (set by the harness from the first byte), target.
    return struct.pack("<7f", param1, 0, 0, 0, 0, 0, 0) + bytes(4)


def main() -> None:
    out = Path(sys.argv[1])
    out.mkdir(parents=True, exist_ok=True)
    for old in out.glob("seed-*"):
        old.unlink()
    rng = random.Random(12)
    for sel in SELECTORS:
        payload = bytes(rng.randrange(1, 256) for _ in range(64))
        for cut in CUTS:
            (out / f"seed-cut-{sel:03d}-{cut:02d}").write_bytes(
                bytes([CUT_OP, sel & 0xFF, sel >> 8, cut]) + payload)
    # Arm (selector byte 0 -> command 0, ARM_DISARM, param1 1.0) then stream setpoints, with a
    # cut frame in between; and noise before an arm.
    arm = bytes([COMMAND_LONG_OP]) + command_long(1.0)
    setpoint = bytes([SETPOINT_OP]) + struct.pack("<Qi3f3f4B", 0, 1, 0.22, 0.22, 0.22, 0, 0, 0, 1, 25, 0, 0)
    (out / "seed-arm-stream").write_bytes(arm + setpoint * 4)
    (out / "seed-arm-cut-stream").write_bytes(arm + bytes([CUT_OP | 7, 7, 0, 3]) + setpoint * 2)
    (out / "seed-noise-arm").write_bytes(bytes([0x3F]) + bytes([0xFD] * 64) + arm)


if __name__ == "__main__":
    main()
