"""TDCR_DIALECT_HASH from a parsed tdcr.xml (host/tdcr/protocol.py computes it from the generated module).

Definition (docs/protocol.md, "Dialect hash"): CRC-32 (zlib, IEEE 802.3) of the ASCII text made of
  one line "message <id> <NAME> <crc_extra>" per TDCR_* message, in ascending id, then
  one line "enum <ENUM> <ENTRY> <value>" per entry of every TDCR_* enum and per MAV_CMD_TDCR_*
  entry of MAV_CMD, sorted by (enum name, value), mavgen's *_ENUM_END entries excluded,
each line ending in "\n". CRC_EXTRA covers the message name and field types, names and order, so
the hash changes with any change of the wire format or of an enum value.
"""

import zlib


def canonical_text(messages, entries):
    """messages: iterable of (id, name, crc_extra); entries: iterable of (enum, entry, value)."""
    lines = [f"message {i} {name} {crc}" for i, name, crc in sorted(messages)]
    lines += [f"enum {enum} {entry} {value}" for enum, value, entry in
              sorted((enum, value, entry) for enum, entry, value in entries)]
    return "".join(line + "\n" for line in lines)


def dialect_hash(messages, entries):
    return zlib.crc32(canonical_text(messages, entries).encode("ascii")) & 0xFFFFFFFF


def is_custom_entry(enum_name, entry_name):
    """Which enum entries the hash covers (by the naming rules generate.py enforces)."""
    if entry_name.endswith("_ENUM_END"):
        return False
    return enum_name.startswith("TDCR_") or (enum_name == "MAV_CMD" and entry_name.startswith("MAV_CMD_TDCR_"))


def from_mavxml(xml):
    """The hash of a mavparse.MAVXML of tdcr.xml (its own messages and enums only)."""
    messages = [(m.id, m.name, m.crc_extra) for m in xml.message]
    entries = [(e.name, en.name, en.value) for e in xml.enum for en in e.entry
               if not en.end_marker and is_custom_entry(e.name, en.name)]
    return dialect_hash(messages, entries)
