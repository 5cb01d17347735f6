#!/usr/bin/env python3
"""CAN bus load of a robot's default traffic at 1 Mbit/s (docs/can.md, "Bus load"), and the
highest setpoint rate that keeps the bus at or below 50 %.

Per segment (one 3-actuator controller each): TDCR_CABLE_SETPOINT at the setpoint rate (host to
controller), TDCR_CABLE_STATE at 20 Hz; per controller TDCR_CONTROLLER_STATUS and HEARTBEAT at
1 Hz. MAVLink frame sizes come from the generated dialect, untruncated (worst case); every CAN
frame is counted with worst-case bit stuffing.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "host"))

from tdcr import protocol  # noqa: E402
from tdcr.can import framing  # noqa: E402

BITRATE = 1_000_000
SETPOINT_HZ = 50.0
LOAD_LIMIT = 0.50
SEGMENTS = (1, 2, 4, 8)
MAVLINK2_OVERHEAD = 12  # header 10 + CRC 2 (no signature)

# (message, rate in Hz, per "segment" or per "controller"); setpoints are added separately.
TELEMETRY = (("TDCR_CABLE_STATE", 20.0, "segment"),
             ("TDCR_CONTROLLER_STATUS", 1.0, "controller"),
             ("HEARTBEAT", 1.0, "controller"))


def mavlink_frame_length(mav, name: str) -> int:
    """Bytes of one MAVLink 2 frame of a message, payload not truncated."""
    return MAVLINK2_OVERHEAD + mav.mavlink_map[getattr(mav, f"MAVLINK_MSG_ID_{name}")].unpacker.size


def can_cost(frame_len: int, max_data: int = framing.CLASSIC_MAX_DATA) -> tuple[int, int]:
    """(CAN frames, bus bits) to carry one MAVLink frame of frame_len bytes."""
    full, rest = divmod(frame_len, max_data)
    bits = full * framing.classic_frame_bits(max_data) + (framing.classic_frame_bits(rest) if rest else 0)
    return full + (1 if rest else 0), bits


def main() -> int:
    mav = protocol.load_dialect()
    sp_frames, sp_bits = can_cost(mavlink_frame_length(mav, "TDCR_CABLE_SETPOINT"))
    print(f"classic CAN 2.0B, 29-bit ids, {BITRATE / 1e6:g} Mbit/s, worst-case stuffing "
          f"({framing.classic_frame_bits(8)} bits per 8-byte frame)")
    for name in ("TDCR_CABLE_SETPOINT",) + tuple(t[0] for t in TELEMETRY):
        length = mavlink_frame_length(mav, name)
        frames, bits = can_cost(length)
        print(f"  {name:<24} {length:4d} B -> {frames:2d} CAN frames, {bits:5d} bits")
    print()
    header = (f"{'segments':>8} {'frames/s':>9} {'kbit/s':>8} {'load %':>7}   "
              f"{'max setpoint Hz at 50 %':>23}")
    print(f"setpoints at {SETPOINT_HZ:g} Hz per segment + default telemetry")
    print(header)
    print("-" * len(header))
    for segments in SEGMENTS:
        controllers = segments
        tele_frames = tele_bits = 0.0
        for name, rate, per in TELEMETRY:
            frames, bits = can_cost(mavlink_frame_length(mav, name))
            count = segments if per == "segment" else controllers
            tele_frames += rate * count * frames
            tele_bits += rate * count * bits
        frames_s = tele_frames + SETPOINT_HZ * segments * sp_frames
        bits_s = tele_bits + SETPOINT_HZ * segments * sp_bits
        max_rate = (LOAD_LIMIT * BITRATE - tele_bits) / (segments * sp_bits)
        print(f"{segments:>8} {frames_s:>9.0f} {bits_s / 1e3:>8.1f} {100 * bits_s / BITRATE:>7.1f}   "
              f"{max(0.0, max_rate):>23.0f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
