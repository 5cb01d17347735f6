"""tdcr.can.framing: round trips, loss handling, the golden vectors, the priority table vs the dialect."""

import json
import random
from pathlib import Path

import pytest

from tdcr import protocol
from tdcr.can import framing
from tdcr.can.framing import CanFrame, CanId, Reassembler

VECTORS = Path(__file__).resolve().parents[1] / "vectors" / "can_frames.json"


def make_frame(total, msgid=31101, seq=0):
    """A MAVLink 2 frame of exactly total bytes (the CRC is not checked by the transport)."""
    signed = total > 12 + 255
    payload = total - 12 - (13 if signed else 0)
    head = bytes([0xFD, payload, 1 if signed else 0, 0, seq, 1, 25, msgid & 0xFF, msgid >> 8 & 0xFF, msgid >> 16])
    return head + bytes((i * 7 + seq) & 0xFF for i in range(10, total))


def feed_all(reassembler, frames, now=0.0):
    return [out for f in frames if (out := reassembler.feed(f, now))]


@pytest.mark.parametrize("max_data", [8, 64])
def test_round_trip_every_size(max_data):
    rx = Reassembler()
    for size in range(1, framing.MAVLINK_FRAME_MAX + 1):
        if size < framing.MAVLINK_FRAME_MIN:
            with pytest.raises(ValueError):
                framing.fragment(bytes([0xFD]) * size, 1, 0, max_data)
            continue
        frame = make_frame(size, seq=size & 0xFF)
        frags = framing.fragment(frame, 1, 0, max_data)
        assert len(frags) == -(-size // max_data)
        assert all(len(f.data) <= max_data for f in frags)
        assert feed_all(rx, frags) == [(1, frame)]
    assert rx.stats.frames_lost == 0


def test_id_layout_and_reserved_bits():
    can_id = CanId(priority=5, source=3, destination=0, kind=framing.KIND_END, counter=17).pack()
    assert can_id == (5 << 26) | (3 << 18) | (2 << 9) | (17 << 4)
    assert CanId.unpack(can_id) == CanId(5, 3, 0, framing.KIND_END, 17)
    assert CanId.unpack(can_id | 1) is None
    assert CanId.unpack(can_id | 1 << 29) is None
    service = CanId(7, 126, 0, service=True, tag=0x6E1)
    assert CanId.unpack(service.pack()) == service


def test_priority_table_names_match_the_dialect():
    mav = protocol.load_dialect()
    for name, msgid in framing.MSGID_BY_NAME.items():
        assert getattr(mav, f"MAVLINK_MSG_ID_{name}") == msgid, name
    order = [framing.priority_for_msgid(framing.MSGID_BY_NAME[n])
             for n in ("COMMAND_LONG", "TDCR_CABLE_SETPOINT", "TDCR_CABLE_STATE", "PARAM_VALUE")]
    assert order == sorted(order) and len(set(order)) == 4


def test_loss_of_a_middle_fragment_drops_only_that_frame():
    rx = Reassembler()
    a, b = make_frame(52, seq=1), make_frame(52, seq=2)
    fa, fb = framing.fragment(a, 1, 0), framing.fragment(b, 1, 0)
    assert feed_all(rx, fa[:3] + fa[4:]) == []
    assert feed_all(rx, fb) == [(1, b)]
    assert (rx.stats.dropped_gap, rx.stats.frames_lost, rx.stats.loss_rate) == (1, 1, 0.5)


def test_reordering_duplicates_and_restart():
    rx = Reassembler()
    a, b, c = make_frame(60, seq=1), make_frame(60, seq=2), make_frame(30, seq=3)
    fa, fb, fc = (framing.fragment(x, 2, 0) for x in (a, b, c))
    assert feed_all(rx, [fa[0], fa[2], fa[1], *fa[3:]]) == []          # reordered: dropped
    assert feed_all(rx, [f for f in fb for _ in range(2)]) == [(2, b)]  # every fragment twice
    assert feed_all(rx, fa[:3] + fc) == [(2, c)]                        # start while partial
    s = rx.stats
    assert (s.dropped_gap, s.duplicates, s.dropped_restart, s.frames_lost) == (1, len(fb), 1, 2)


def test_timeout_drops_a_stalled_partial():
    rx = Reassembler(timeout=0.1)
    a = make_frame(40)
    fa = framing.fragment(a, 1, 0)
    assert feed_all(rx, fa[:2], now=1.0) == []
    assert feed_all(rx, fa[2:], now=1.2) == []
    assert (rx.stats.dropped_timeout, rx.stats.frames_lost, rx.stats.orphans) == (1, 1, 0)
    assert feed_all(rx, fa, now=2.0) == [(1, a)]


def test_interleaved_sources_under_random_loss_never_deliver_a_wrong_frame():
    rng = random.Random(8)
    rx = Reassembler()
    sent = {}
    streams = {}
    for source in range(1, 6):
        frames = [make_frame(rng.randint(12, 280), seq=i) for i in range(40)]
        sent[source] = set(frames)
        streams[source] = [f for frame in frames for f in framing.fragment(frame, source, 0)]
    wire = []
    while any(streams.values()):  # a random interleaving that keeps each source's order
        source = rng.choice([s for s, left in streams.items() if left])
        wire.append(streams[source].pop(0))
    kept = [f for f in wire if rng.random() > 0.01]
    delivered = feed_all(rx, kept)
    rx.expire(now=1.0)  # a frame whose end was the lost fragment counts once it times out
    assert all(frame in sent[source] for source, frame in delivered)
    assert rx.stats.frames_delivered + rx.stats.frames_lost == 200  # every frame accounted for once
    assert 0 < rx.stats.frames_lost < 60


def test_golden_vectors():
    vectors = json.loads(VECTORS.read_text())
    for case in vectors["fragment_cases"]:
        frame = bytes.fromhex(case["frame"])
        frags = framing.fragment(frame, case["source"], case["destination"], case["max_data"])
        assert [[f.can_id, f.data.hex()] for f in frags] == case["can_frames"], case["name"]
        assert feed_all(Reassembler(case["destination"]), frags) == [(case["source"], frame)]
    scenario = vectors["scenarios"][0]
    rx = Reassembler()
    delivered = feed_all(rx, [CanFrame(i, bytes.fromhex(d)) for i, d in scenario["can_frames"]])
    assert [[s, d.hex()] for s, d in delivered] == scenario["delivered"]
    assert (rx.stats.frames_lost, rx.stats.duplicates) == (scenario["frames_lost"], scenario["duplicates"])
    for ident in vectors["identity"]:
        uid = bytes.fromhex(ident["uid"])
        assert framing.uid_tag(uid) == ident["tag"]
        assert [[f.can_id, f.data.hex()] for f in framing.service_announce(uid, 126)] == ident["announce_unassigned"]
        assert [[f.can_id, f.data.hex()] for f in framing.service_assign(uid, ident["assign_node"])] == ident["assign"]
    assert {int(k): v for k, v in vectors["priorities"].items()} == {
        **framing.PRIORITY_BY_MSGID, 12345: framing.PRIORITY_OTHER}


def test_vectors_file_is_what_the_generator_writes():
    import importlib.util
    spec = importlib.util.spec_from_file_location("can_vectors", VECTORS.parents[2] / "tools" / "can_vectors.py")
    gen = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(gen)
    assert json.loads(VECTORS.read_text()) == gen.build_vectors()


def test_announce_collector_pairs_halves_by_id():
    uid_a, uid_b = bytes(range(12)), bytes(range(100, 112))
    collector = framing.AnnounceCollector()
    a, b = framing.service_announce(uid_a, 126), framing.service_announce(uid_b, 4)
    assert collector.feed(a[0]) is None and collector.feed(b[0]) is None
    assert collector.feed(b[1]) == (uid_b, 4)
    assert collector.feed(a[1]) == (uid_a, 126)
    assert collector.nodes == {uid_a: 126, uid_b: 4}
