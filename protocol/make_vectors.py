#!/usr/bin/env python3
"""Writes the golden frames tests/vectors/tdcr_vectors.json once, with the host's pymavlink encoder.

The file is committed test data: both the host tests and the firmware's Unity suite check their
codecs against it byte for byte. Re-run it only on purpose (after a deliberate wire change, which
also changes the dialect hash), and review the diff.

Per custom message: "zeros" (MAVLink 2 sends a 1-byte payload), "typical" (values from a real
robot), "max" (every integer at its maximum, floats at FLT_MAX, full-length strings), "min"
(integers at their minimum, floats at -FLT_MAX, empty strings) and "tiny" (-0.0, the smallest
normal and subnormal floats, +-1). Then "streams": byte sequences mixing good frames with a
flipped bit, a truncated frame, a wrong CRC_EXTRA, a bad header and random garbage, with the
vectors a receiver must extract from them.
"""

import json
import random
import struct
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / "host"))

from tdcr import protocol  # noqa: E402

OUT = REPO / "tests" / "vectors" / "tdcr_vectors.json"
FLT_MAX = struct.unpack("<f", bytes.fromhex("ffff7f7f"))[0]
FLT_MIN = struct.unpack("<f", bytes.fromhex("00008000"))[0]  # smallest normal
FLT_TRUE_MIN = struct.unpack("<f", bytes.fromhex("01000000"))[0]  # smallest subnormal
INT_RANGE = {"int8_t": (-2**7, 2**7 - 1), "uint8_t": (0, 2**8 - 1), "int16_t": (-2**15, 2**15 - 1),
             "uint16_t": (0, 2**16 - 1), "int32_t": (-2**31, 2**31 - 1), "uint32_t": (0, 2**32 - 1),
             "int64_t": (-2**63, 2**63 - 1), "uint64_t": (0, 2**64 - 1)}
IDLE = bytes(280)  # more than the longest MAVLink 2 frame (280 bytes with signature)
CONTROLLER = (1, 25)  # robot system id, MAV_COMP_ID_USER1
HOST = (protocol.HOST_SYSTEM_ID, protocol.HOST_COMPONENT_ID)

# Values a real 2-segment robot would send (segment 1 of a 6-actuator controller).
TYPICAL = {
    "TDCR_CABLE_SETPOINT": dict(time_usec=12_345_678_901, seq=4242, length=[0.2195, 0.2207, 0.2198],
                                velocity=[-0.0057, 0.0028, 0.0029], target_system=1, target_component=25,
                                segment=1, flags=1),
    "TDCR_CABLE_STATE": dict(time_usec=12_345_700_000, length=[0.21951, 0.22069, 0.21982],
                             length_setpoint=[0.2195, 0.2207, 0.2198], velocity=[-0.00561, 0.00279, 0.00284],
                             encoder_count=[-1234, 56789, 100000], fault_flags=0x100, setpoint_seq=4242,
                             pwm=[-9876, 4321, 0], segment=1, state=3, queue_depth=5),
    "TDCR_SEGMENT_INFO": dict(uid=[0x00350038, 0x3036510D, 0x37363934], firmware_version=0x000100FF,
                              dialect_hash=0x5324922A, length=0.22, tendon_radius=0.035,
                              tendon_angle=[1.5707964, 3.6651914, 5.7595863], length_min=[0.12, 0.12, 0.12],
                              length_max=[0.27, 0.27, 0.27], speed_max=0.0057, segment=1, segment_count=2,
                              actuator_count=6, sections=7, build_flags=2, board="sim",
                              queue_capacity=32, lead_max=2000),
    "TDCR_CONTROLLER_STATUS": dict(time_usec=3_600_000_123, tick=3_600_000, fault_flags=0x301,
                                   loop_time_max=412, setpoints_accepted=180_000, setpoints_rejected=3, setpoints_dropped=12,
                                   loop_period=1000, loop_time_avg=87, state=4, reset_cause=3,
                                   rx_crc_errors=2, rx_parser_drops=5, rx_overruns=17, can_errors=0,
                                   events_dropped=1, tx_dropped=40, commander_system=255,
                                   commander_component=191, tick_late_max=1750, tick_late_p99=23,
                                   ticks_missed=2, signing=1, rx_unsigned_refused=4,
                                   rx_signature_refused=1),
}


def f32(x):
    """x rounded to float32 (what the wire carries), as a Python float."""
    return struct.unpack("<f", struct.pack("<f", x))[0]


def extreme(ftype, length, case):
    """One field's value for the generic cases."""
    if ftype == "char":
        return {"zeros": "", "max": "ABCDEFGHIJKLMNOP~!"[:length], "min": "", "tiny": "a"}[case]
    if ftype in ("float", "double"):
        values = {"zeros": [0.0] * 3, "max": [FLT_MAX] * 3, "min": [-FLT_MAX] * 3,
                  "tiny": [-0.0, FLT_MIN, FLT_TRUE_MIN]}[case]
    else:
        lo, hi = INT_RANGE[ftype]
        values = {"zeros": [0] * 3, "max": [hi] * 3, "min": [lo] * 3,
                  "tiny": [-1 if lo < 0 else 1, 1, 0 if lo == 0 else -1]}[case]
    if not length:
        return values[1] if case == "tiny" else values[0]
    return [values[i % 3] for i in range(length)]


def field_values(cls, case):
    if case == "typical":
        values = dict(TYPICAL[cls.msgname])
    else:
        values = {name: extreme(t, n, case) for name, t, n in zip(cls.fieldnames, cls.fieldtypes, cls.array_lengths)}
    for name, ftype in zip(cls.fieldnames, cls.fieldtypes):
        if ftype == "float":
            v = values[name]
            values[name] = [f32(x) for x in v] if isinstance(v, list) else f32(v)
    return values


def build_message(mav, cls, values):
    args = {k: (v.encode("ascii") if isinstance(v, str) else v) for k, v in values.items()}
    return cls(**args)


def frames(mav):
    """Every (name, record) vector, in message id order."""
    vectors = []
    seq = 0
    for cls in sorted((c for c in mav.mavlink_map.values() if c.msgname.startswith("TDCR_")), key=lambda c: c.id):
        sysid, compid = HOST if cls.msgname == "TDCR_CABLE_SETPOINT" else CONTROLLER
        for case in ("zeros", "typical", "max", "min", "tiny"):
            values = field_values(cls, case)
            frame = protocol.encode(build_message(mav, cls, values), sysid, compid, seq)
            vectors.append({"name": f"{cls.msgname}/{case}", "message": cls.msgname, "msgid": cls.id,
                            "sysid": sysid, "compid": compid, "seq": seq, "fields": values, "frame": frame.hex()})
            seq = (seq + 51) % 256  # varied sequence numbers, 255 included
    return vectors


def with_crc(mav, frame, crc_extra):
    """frame re-checksummed with another CRC_EXTRA (what a peer built from another dialect sends)."""
    crc = mav.x25crc(frame[1:-2])
    crc.accumulate(bytes([crc_extra]))
    return frame[:-2] + struct.pack("<H", crc.crc)


def streams(mav, vectors):
    """Byte streams with bad frames and garbage; 'expect' lists the vectors a receiver must return."""
    rng = random.Random(20240611)
    typical = [v for v in vectors if v["name"].endswith("/typical")]
    good = [bytes.fromhex(v["frame"]) for v in typical]
    names = [v["name"] for v in typical]
    out = []

    def add(name, parts, expect, why):
        # 280 zero bytes (an idle line) end every stream: a bad frame start claiming more bytes than
        # follow it is only resolved once that many bytes have arrived, on a live link or here.
        out.append({"name": name, "why": why, "bytes": (b"".join(parts) + IDLE).hex(), "expect": expect})

    for i, (frame, name) in enumerate(zip(good, names)):
        nxt, nxt_name = good[(i + 1) % len(good)], names[(i + 1) % len(good)]
        bit = rng.randrange(8 * (len(frame) - 1)) + 8  # any bit after the start byte
        flipped = bytearray(frame)
        flipped[bit // 8] ^= 1 << (bit % 8)
        add(f"flipped_bit/{name}", [bytes(flipped), nxt], [nxt_name], f"bit {bit} flipped: CRC fails, next frame kept")
        add(f"truncated/{name}", [frame[:len(frame) // 2], nxt], [nxt_name],
            "first half of a frame, then a good frame that the truncated one's claimed length overlaps")
        cls = mav.mavlink_map[typical[i]["msgid"]]
        add(f"wrong_crc_extra/{name}", [with_crc(mav, frame, cls.crc_extra ^ 0x5A), nxt], [nxt_name],
            "valid CRC for another CRC_EXTRA (a peer built from another dialect version)")
    bad_flags = bytearray(good[0])
    bad_flags[2] = 0x80  # an incompatibility flag nobody defines
    add("bad_incompat_flags", [bytes(bad_flags), good[1]], [names[1]], "unknown incompat flag: frame refused")
    parts, expect = [], []
    for k in range(3):
        for frame, name in zip(good, names):
            junk = bytearray(rng.randrange(256) for _ in range(rng.randrange(1, 40)))
            junk[rng.randrange(len(junk))] = 0xFD  # a false start byte in every gap
            parts += [bytes(junk), frame]
            expect.append(name)
    add("garbage_between_frames", parts, expect, "random bytes with a false start byte between every frame")
    return out


def main():
    mav = protocol.load_dialect()
    vectors = frames(mav)
    data = {
        "about": "Golden MAVLink 2 frames of the tdcr dialect, made by protocol/make_vectors.py; "
                 "checked by tests/host/test_protocol.py and tests/firmware/test_protocol. Fields are in "
                 "the XML's order; floats are float32 values; char fields are ASCII strings.",
        "dialect_hash": f"0x{protocol.dialect_hash(mav):08x}",
        "vectors": vectors,
        "streams": streams(mav, vectors),
    }
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(data, indent=1) + "\n", encoding="utf-8")
    print(f"make_vectors.py: wrote {len(vectors)} vectors and {len(data['streams'])} streams to {OUT}")


if __name__ == "__main__":
    main()
