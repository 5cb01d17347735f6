"""The tdcr dialect on the host: golden frames byte for byte, bad-frame handling, id block, hash."""

import json
import re
import socket
import struct
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tdcr import protocol

REPO = Path(__file__).resolve().parents[2]
VECTORS = json.loads((REPO / "tests" / "vectors" / "tdcr_vectors.json").read_text())
BY_NAME = {v["name"]: v for v in VECTORS["vectors"]}
BY_FRAME = {bytes.fromhex(v["frame"]): v["name"] for v in VECTORS["vectors"]}
CASES = ("zeros", "typical", "max", "min", "tiny")


@pytest.fixture(scope="module")
def mav():
    return protocol.load_dialect()


def custom_classes(mav):
    return sorted((c for c in mav.mavlink_map.values() if c.msgname.startswith("TDCR_")), key=lambda c: c.id)


def bits(value):
    """A field value with floats as their bit patterns, so -0.0 != 0.0 and nothing is rounded."""
    if isinstance(value, list):
        return [bits(v) for v in value]
    if isinstance(value, float):
        return struct.pack("<f", value).hex()
    return value


def build(mav, vector):
    cls = mav.mavlink_map[vector["msgid"]]
    args = {k: (v.encode("ascii") if isinstance(v, str) else v) for k, v in vector["fields"].items()}
    return cls(**args)


def names_of(messages):
    return [BY_FRAME.get(bytes(m.get_msgbuf()), f"<not a vector: {m}>") for m in messages]


# --- golden vectors -----------------------------------------------------------------------------

def test_vectors_cover_every_custom_message_and_case(mav):
    expected = {f"{c.msgname}/{case}" for c in custom_classes(mav) for case in CASES}
    assert set(BY_NAME) == expected


def test_vectors_were_made_for_this_dialect():
    # A failure here means the wire format changed: re-run protocol/make_vectors.py on purpose
    # and reflash every controller (the firmware reports the new hash).
    assert VECTORS["dialect_hash"] == f"0x{protocol.DIALECT_HASH:08x}"


@pytest.mark.parametrize("name", sorted(BY_NAME))
def test_encoding_gives_exactly_the_vector_bytes(mav, name):
    v = BY_NAME[name]
    assert protocol.encode(build(mav, v), v["sysid"], v["compid"], v["seq"]).hex() == v["frame"]


@pytest.mark.parametrize("name", sorted(BY_NAME))
def test_decoding_the_vector_gives_its_values(mav, name):
    v = BY_NAME[name]
    [msg] = protocol.decode(bytes.fromhex(v["frame"]))
    assert (msg.get_msgId(), msg.get_srcSystem(), msg.get_srcComponent(), msg.get_seq()) == \
        (v["msgid"], v["sysid"], v["compid"], v["seq"])
    assert {k: bits(getattr(msg, k)) for k in v["fields"]} == {k: bits(x) for k, x in v["fields"].items()}


def test_pymavlinks_own_parser_decodes_every_vector_byte_by_byte(mav):
    link = protocol.new_link()
    got = []
    for v in VECTORS["vectors"]:
        frame = bytes.fromhex(v["frame"])
        for i, byte in enumerate(frame):
            msg = link.parse_char(bytes([byte]))
            assert (msg is not None) == (i == len(frame) - 1), v["name"]
        got.append(msg)
    assert names_of(got) == [v["name"] for v in VECTORS["vectors"]]


def test_zero_payload_is_truncated_to_one_byte_as_mavlink2_requires():
    for c in ("TDCR_CABLE_SETPOINT", "TDCR_CABLE_STATE", "TDCR_SEGMENT_INFO", "TDCR_CONTROLLER_STATUS"):
        frame = bytes.fromhex(BY_NAME[f"{c}/zeros"]["frame"])
        assert frame[1] == 1 and len(frame) == 13


# --- bad frames and garbage ---------------------------------------------------------------------

@pytest.mark.parametrize("stream", VECTORS["streams"], ids=lambda s: s["name"])
def test_reader_extracts_exactly_the_good_frames(stream):
    reader = protocol.FrameReader()
    assert names_of(reader.feed(bytes.fromhex(stream["bytes"]))) == stream["expect"]
    assert reader.rejected > 0


@pytest.mark.parametrize("stream", VECTORS["streams"], ids=lambda s: s["name"])
def test_reader_gives_the_same_fed_one_byte_at_a_time(stream):
    reader = protocol.FrameReader()
    got = [m for b in bytes.fromhex(stream["bytes"]) for m in reader.feed(bytes([b]))]
    assert names_of(got) == stream["expect"]


@pytest.mark.parametrize("stream", VECTORS["streams"], ids=lambda s: s["name"])
def test_pymavlink_parser_never_accepts_a_bad_frame(stream):
    # pymavlink may lose the frame after a truncated one (why FrameReader exists), but what it
    # accepts must be a good frame.
    link = protocol.new_link()
    got = []
    for b in bytes.fromhex(stream["bytes"]):
        msg = link.parse_char(bytes([b]))
        while msg is not None:
            if msg.get_type() != "BAD_DATA":
                got.append(msg)
            msg = link.parse_char(b"")
    assert all(name in BY_NAME for name in names_of(got))


def test_flipped_bit_truncation_and_wrong_crc_extra_are_each_rejected_alone():
    kinds = {s["name"].split("/")[0] for s in VECTORS["streams"]}
    assert {"flipped_bit", "truncated", "wrong_crc_extra", "garbage_between_frames"} <= kinds
    for s in VECTORS["streams"]:
        if s["name"].split("/")[0] in ("flipped_bit", "wrong_crc_extra", "bad_incompat_flags"):
            data = bytes.fromhex(s["bytes"])
            nxt = bytes.fromhex(BY_NAME[s["expect"][0]]["frame"])
            bad = data[:data.index(nxt, 1)]  # the bad frame by itself
            assert protocol.decode(bad + bytes(280)) == [], s["name"]


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.binary(max_size=300), st.sampled_from(sorted(BY_NAME))), min_size=1, max_size=12))
def test_no_garbage_between_frames_loses_a_frame(chunks):
    data = b"".join(junk + bytes.fromhex(BY_NAME[name]["frame"]) for junk, name in chunks) + bytes(280)
    assert names_of(protocol.decode(data)) == [name for _, name in chunks]


# --- id block ------------------------------------------------------------------------------------

def all_xml_ids():
    """Message ids, MAV_CMD values and declared message ranges of pymavlink's all.xml (independent of protocol/)."""
    import pymavlink
    base = Path(pymavlink.__file__).parent
    all_xml = next(p for p in (base / "message_definitions" / "v1.0" / "all.xml", base / "dialects" / "v20" / "all.xml")
                   if p.is_file())
    text = all_xml.read_text()
    ranges = [(int(a), 60000 if b == "?" else int(b)) for a, b in re.findall(r"messages:\s*(\d+)\s*-\s*(\d+|\?)", text)]
    msgs, cmds = set(), set()
    for inc in re.findall(r"<include>(.*?)</include>", re.sub(r"<!--.*?-->", "", text, flags=re.S)):
        root = ET.parse(all_xml.parent / inc).getroot()
        msgs |= {int(m.get("id")) for m in root.iter("message")}
        cmds |= {int(e.get("value")) for en in root.iter("enum") if en.get("name") == "MAV_CMD" for e in en.iter("entry")}
    return msgs, cmds, ranges


def test_message_ids_are_outside_every_block_in_all_xml(mav):
    msgs, _, ranges = all_xml_ids()
    assert len(msgs) > 200 and len(ranges) >= 5  # really read the file
    for cls in custom_classes(mav):
        assert not 0 <= cls.id <= 255 and not 54000 <= cls.id <= 60000, cls.msgname
        assert all(not lo <= cls.id <= hi for lo, hi in ranges), cls.msgname
        assert cls.id not in msgs, cls.msgname
        assert not any(i // 100 == cls.id // 100 for i in msgs if i > 255), f"{cls.msgname} shares a block"


def test_command_ids_are_in_31000_31999_and_unused_in_all_xml(mav):
    _, cmds, _ = all_xml_ids()
    ours = {e.name: v for v, e in mav.enums["MAV_CMD"].items() if e.name.startswith("MAV_CMD_TDCR_")}
    assert {"MAV_CMD_TDCR_HOME", "MAV_CMD_TDCR_CLEAR_FAULTS", "MAV_CMD_TDCR_ESTOP"} <= set(ours)
    for name, value in ours.items():
        assert 31000 <= value <= 31999 and value not in cmds, name


def test_controller_component_ids_are_the_mavlink_user_range(mav):
    assert protocol.CONTROLLER_COMPONENT_FIRST == mav.MAV_COMP_ID_USER1
    assert protocol.CONTROLLER_COMPONENT_LAST == mav.MAV_COMP_ID_USER75


# --- hash and helpers ----------------------------------------------------------------------------

def test_host_hash_equals_the_generated_header_and_the_xml_side():
    header = (protocol.build_dir() / "c" / "tdcr_dialect.h").read_text()
    assert int(re.search(r"TDCR_DIALECT_HASH 0x([0-9a-f]{8})u", header).group(1), 16) == protocol.DIALECT_HASH
    sys.path.insert(0, str(REPO / "protocol"))
    import dialect_hash
    import xmlcheck
    assert dialect_hash.from_mavxml(xmlcheck.parse(REPO / "protocol" / "tdcr.xml")) == protocol.DIALECT_HASH


def test_hash_text_follows_the_documented_definition(mav):
    sys.path.insert(0, str(REPO / "protocol"))
    import dialect_hash
    setpoint = mav.MAVLink_tdcr_cable_setpoint_message
    text = dialect_hash.canonical_text([(setpoint.id, setpoint.msgname, setpoint.crc_extra)],
                                       [("TDCR_X", "TDCR_X_B", 2), ("MAV_CMD", "MAV_CMD_TDCR_Y", 31100), ("TDCR_X", "TDCR_X_A", 1)])
    assert text == (f"message 31100 TDCR_CABLE_SETPOINT {setpoint.crc_extra}\n"
                    "enum MAV_CMD MAV_CMD_TDCR_Y 31100\nenum TDCR_X TDCR_X_A 1\nenum TDCR_X TDCR_X_B 2\n")


def test_a_controller_with_another_hash_is_refused_by_name():
    protocol.check_dialect_hash(protocol.DIALECT_HASH, segment=0)
    with pytest.raises(protocol.DialectError, match=r"segment 1 \(component 26\).*reflash.*board 'stm32f4'"):
        protocol.check_dialect_hash(protocol.DIALECT_HASH ^ 1, segment=1, board="stm32f4\0\0", component=26)


def test_enum_and_fault_names():
    assert protocol.enum_name("TDCR_CONTROLLER_STATE", protocol.TDCR_CONTROLLER_STATE_ESTOP) == "ESTOP"
    assert protocol.fault_names(protocol.TDCR_FAULT_ENCODER_STALL | protocol.TDCR_FAULT_NOT_HOMED | 1 << 31) == \
        ["ENCODER_STALL", "NOT_HOMED", "BIT31"]
    assert "Remedy" in protocol.fault_help(protocol.TDCR_FAULT_WATCHDOG_EXPIRED)


def test_every_fault_bit_documents_meaning_and_remedy(mav):
    for value, entry in mav.enums["TDCR_FAULT"].items():
        if not entry.name.endswith("_ENUM_END"):
            assert value & (value - 1) == 0 and "Remedy" in entry.description, entry.name


def test_unknown_attribute_is_an_attribute_error():
    with pytest.raises(AttributeError):
        protocol.TDCR_NO_SUCH_THING  # noqa: B018


def test_standard_mavutil_connection_speaks_the_dialect(mav):
    from pymavlink import mavutil
    protocol.use_with_mavutil()
    rx_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx_sock.bind(("127.0.0.1", 0))
    port = rx_sock.getsockname()[1]
    rx_sock.close()
    rx = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", dialect="tdcr")
    tx = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", dialect="tdcr", source_system=1, source_component=25)
    try:
        v = BY_NAME["TDCR_CABLE_STATE/typical"]
        tx.mav.send(build(mav, v))
        msg = rx.recv_match(type="TDCR_CABLE_STATE", blocking=True, timeout=2)
        assert msg is not None and msg.encoder_count == v["fields"]["encoder_count"]
    finally:
        rx.close()
        tx.close()
