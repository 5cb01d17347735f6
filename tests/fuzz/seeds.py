#!/usr/bin/env python3
"""Writes the link fuzzer's seed corpus in fuzz_link.c's input grammar: every message id of the
dialect cut short by 1 to 12 bytes (a USART overrun costs 1-11), each followed by the harness's
final e-stop, plus a few well-framed command and setpoint sequences, unsigned and signed.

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
# Signed ops: signed_ids[op % 7] (fuzz_link.c).
SIGNED_SETPOINT_OP = 0x40  # 64 % 7 = 1
SIGNED_PARAM_SET_OP = 0x41  # 2
SIGNED_SETUP_OP = 0x42  # 3: SETUP_SIGNING
SIGNED_COMMAND_LONG_OP = 0x46  # 0


def command_long(param1: float, param2: float = 0.0, pick: int = 0) -> bytes:
    # COMMAND_LONG payload: param1..6, param7 (its first byte picks the command: commands[pick]
    # in fuzz_link.c, 0 ARM_DISARM, 1 HOME), command (set by the harness), target.
    return struct.pack("<6f", param1, param2, 0, 0, 0, 0) + bytes([pick, 0, 0, 0]) + bytes(4)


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
    # Key the controller (SETUP_SIGNING unsigned: it has none yet; payload: initial timestamp,
    # targets, key), then signed home, arm and setpoints, a replay, a wrongly signed arm, an
    # unsigned arm, and a signed SETUP_SIGNING that removes the key.
    key = bytes(rng.randrange(1, 256) for _ in range(32))
    # A signed op is: op, s (how it is signed: 0 correctly, 0x40 a wrong key, 0x20 a replay,
    # 0x02 unsigned for SETUP_SIGNING), payload.
    setup = bytes([SIGNED_SETUP_OP, 0]) + struct.pack("<Q", 0x100) + bytes(2) + key
    signed_home = bytes([SIGNED_COMMAND_LONG_OP, 1]) + command_long(-1.0, 1.0, pick=1)
    signed_arm = bytes([SIGNED_COMMAND_LONG_OP, 0]) + command_long(1.0)
    signed_setpoint = bytes([SIGNED_SETPOINT_OP, 0]) + setpoint[1:]
    replay = bytes([SIGNED_COMMAND_LONG_OP, 0x20]) + command_long(1.0)
    wrong_home = bytes([SIGNED_COMMAND_LONG_OP, 0x41]) + command_long(-1.0, 1.0, pick=1)
    wrong_arm = bytes([SIGNED_COMMAND_LONG_OP, 0x40]) + command_long(1.0)
    unsigned_home = bytes([COMMAND_LONG_OP]) + command_long(-1.0, 1.0, pick=1)
    remove = bytes([SIGNED_SETUP_OP, 0]) + struct.pack("<Q", 0) + bytes(2) + bytes(32)
    (out / "seed-signed-session").write_bytes(setup + signed_home + signed_arm + signed_setpoint * 3 + replay
                                              + arm + remove + arm)
    (out / "seed-signed-refused").write_bytes(setup + wrong_home + unsigned_home + wrong_arm + arm
                                              + signed_home + unsigned_home + arm)
    (out / "seed-signed-cut").write_bytes(setup + signed_arm + bytes([CUT_OP | 7, 0x4C, 0, 5]) + signed_setpoint)


if __name__ == "__main__":
    main()
