"""Validates protocol/tdcr.xml: MAVLink schema, mavparse, and the tdcr rules (id block, names, docs)."""

import contextlib
import io
import re
import xml.etree.ElementTree as ET
from pathlib import Path

from pymavlink.generator import mavgen, mavparse

# The tdcr id block (docs/protocol.md explains the choice). Messages and commands share the
# numbers, as the MAVLink dialects in all.xml do (e.g. storm32: 60000-60049 for both).
MSG_BLOCK = (31100, 31199)
CMD_BLOCK = (31100, 31199)
# Ranges no custom message may use whatever all.xml says (design.md section 3).
FORBIDDEN_MSG_RANGES = [(0, 255, "the MAVLink 1 / common range"),
                        (54000, 60000, "the range reserved by the design")]
CMD_RANGE = (31000, 31999)  # design.md: custom commands come from here


class DialectError(Exception):
    """A problem in a dialect XML file; str() is one line: 'file:line: problem'."""

    def __init__(self, path, line, problem):
        self.path, self.line, self.problem = str(path), line, problem
        where = f"{self.path}:{line}" if line else self.path
        super().__init__(f"{where}: {problem}")


def _quiet(fn, *args):
    """Run a pymavlink function with its progress prints captured (returned with the result)."""
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        result = fn(*args)
    return result, out.getvalue()


def check_syntax(path):
    """Well-formed XML, else DialectError with the line of the first syntax error."""
    try:
        ET.parse(path)
    except ET.ParseError as err:
        problem = str(err).rsplit(": line", 1)[0]  # the line is already in front
        raise DialectError(path, err.position[0], f"XML syntax error: {problem}") from None


def check_schema(path):
    """The same XSD validation mavgen does (with strict units). Returns False if lxml is missing."""
    try:
        from lxml import etree
    except ImportError:
        return False
    schema = etree.XMLSchema(etree.parse(mavgen.schemaFile))
    doc = etree.parse(str(path))
    if not schema.validate(doc):
        err = schema.error_log[0]
        # lxml lists every allowed unit in the message: keep the line readable
        message = re.sub(r" is not an element of the set \{.*\}", " is not a MAVLink unit (mavschema.xsd)", err.message)
        raise DialectError(path, err.line, f"schema: {message}")
    return True


def mavlink_units():
    """The unit names mavschema.xsd allows (read without lxml, so units are checked either way)."""
    ns = {"xs": "http://www.w3.org/2001/XMLSchema"}
    root = ET.parse(mavgen.schemaFile).getroot()
    unit_type = root.find("xs:simpleType[@name='SI_Unit']", ns)
    return {e.get("value") for e in unit_type.iter("{http://www.w3.org/2001/XMLSchema}enumeration")}


def parse(path):
    """mavparse's view of one file (its own checks included), as a MAVXML."""
    try:
        xml, log = _quiet(mavparse.MAVXML, str(path), mavparse.PROTOCOL_2_0)
    except mavparse.MAVParseError as err:
        raise DialectError(path, 0, f"mavparse: {err}") from None
    except Exception as err:  # mavparse reports many problems as bare exceptions (e.g. bad ints)
        raise DialectError(path, 0, f"mavparse: {type(err).__name__}: {err}") from None
    return xml


def _in(value, lo_hi):
    return lo_hi[0] <= value <= lo_hi[1]


def check_rules(path, xml):
    """The tdcr rules on a parsed tdcr.xml: id block, name prefixes, bitmasks, descriptions."""
    for m in xml.message:
        if not m.name.startswith("TDCR_"):
            raise DialectError(path, m.linenumber, f"message {m.name}: custom messages must be named TDCR_*")
        if not _in(m.id, MSG_BLOCK):
            raise DialectError(path, m.linenumber,
                               f"message {m.name}: id {m.id} is outside the tdcr block {MSG_BLOCK[0]}-{MSG_BLOCK[1]}")
        if not m.description.strip():
            raise DialectError(path, m.linenumber, f"message {m.name}: no description")
        units = mavlink_units()
        for f in m.fields:
            if not f.description.strip():
                raise DialectError(path, m.linenumber, f"message {m.name}: field {f.name} has no description")
            if f.units and f.units.strip("[]") not in units:
                raise DialectError(path, m.linenumber, f"message {m.name}: field {f.name}: unit {f.units.strip('[]')!r} "
                                                       "is not a MAVLink unit (mavschema.xsd)")
    for e in xml.enum:
        if e.name != "MAV_CMD" and not e.name.startswith("TDCR_"):
            raise DialectError(path, e.linenumber, f"enum {e.name}: custom enums must be named TDCR_* (or extend MAV_CMD)")
        if not e.description.strip() and e.name != "MAV_CMD":
            raise DialectError(path, e.linenumber, f"enum {e.name}: no description")
        for entry in e.entry:
            if entry.end_marker:
                continue
            line = entry.origin_line
            if e.name == "MAV_CMD":
                if not entry.name.startswith("MAV_CMD_TDCR_"):
                    raise DialectError(path, line, f"command {entry.name}: custom commands must be named MAV_CMD_TDCR_*")
                if not _in(entry.value, CMD_BLOCK):
                    raise DialectError(path, line, f"command {entry.name}: value {entry.value} is outside the tdcr "
                                                   f"command block {CMD_BLOCK[0]}-{CMD_BLOCK[1]}")
            elif not entry.name.startswith(e.name + "_"):
                raise DialectError(path, line, f"enum {e.name}: entry {entry.name} must start with {e.name}_")
            if entry.name.endswith("_ENUM_END"):
                raise DialectError(path, line, f"enum {e.name}: entry name {entry.name} is reserved by mavgen")
            if entry.autovalue:
                raise DialectError(path, line, f"enum {e.name}: entry {entry.name} needs an explicit value")
            if e.bitmask and (entry.value <= 0 or entry.value & (entry.value - 1)):
                raise DialectError(path, line, f"enum {e.name}: bitmask entry {entry.name} = {entry.value} is not a single bit")
            if not entry.description.strip():
                raise DialectError(path, line, f"enum {e.name}: entry {entry.name} has no description")


def taken_ids(all_xml):
    """Message ids, command values and declared message ranges of pymavlink's all.xml and its includes.

    Returns (message_ids, command_values, ranges) with ranges a list of (lo, hi, where). A
    dialect's declared range ("messages: A - B" comments) counts as taken; the open-ended
    "next range to allocate" (A - ?) runs to 59999, the last id before the storm32 block.
    """
    all_xml = Path(all_xml)
    text = all_xml.read_text(encoding="utf-8")
    ranges = []
    for lo, hi in re.findall(r"messages:\s*(\d+)\s*-\s*(\d+|\?)", text):
        ranges.append((int(lo), 59999 if hi == "?" else int(hi), f"{all_xml.name} comment"))
    msg_ids, cmd_values = {}, {}
    for inc in ET.parse(all_xml).getroot().iter("include"):
        f = all_xml.parent / inc.text.strip()
        root = ET.parse(f).getroot()
        for m in root.iter("message"):
            msg_ids[int(m.get("id"))] = f"{m.get('name')} ({f.name})"
        for e in root.iter("enum"):
            if e.get("name") == "MAV_CMD":
                for entry in e.iter("entry"):
                    cmd_values[int(entry.get("value"), 0)] = f"{entry.get('name')} ({f.name})"
    return msg_ids, cmd_values, ranges


def check_against_all(path, xml, all_xml):
    """No custom id may collide with all.xml: its ids, the 100-id block around each, its declared ranges."""
    msg_ids, cmd_values, ranges = taken_ids(all_xml)
    blocks = {i // 100 for i in msg_ids if i > 255}
    for m in xml.message:
        for lo, hi, why in FORBIDDEN_MSG_RANGES + ranges:
            if _in(m.id, (lo, hi)):
                raise DialectError(path, m.linenumber, f"message {m.name}: id {m.id} is in {lo}-{hi} ({why})")
        if m.id // 100 in blocks:
            users = sorted(msg_ids[i] for i in msg_ids if i // 100 == m.id // 100)
            raise DialectError(path, m.linenumber,
                               f"message {m.name}: id {m.id} shares a 100-id block with {users[0]} of {all_xml}")
    for e in xml.enum:
        if e.name != "MAV_CMD":
            continue
        for entry in e.entry:
            if entry.end_marker:
                continue
            if not _in(entry.value, CMD_RANGE):
                raise DialectError(path, entry.origin_line, f"command {entry.name}: value {entry.value} is outside "
                                                            f"{CMD_RANGE[0]}-{CMD_RANGE[1]}")
            if entry.value in cmd_values:
                raise DialectError(path, entry.origin_line, f"command {entry.name}: value {entry.value} is already "
                                                            f"{cmd_values[entry.value]}")


def check_includes(path, xml_dir):
    """mavgen's cross-file checks (duplicate ids and names with the included files)."""
    files, todo = [], [Path(path)]
    while todo:
        f = todo.pop()
        x = parse(f)
        files.append(x)
        todo += [Path(xml_dir) / i for i in x.include if all(Path(y.filename).name != i for y in files)]
    duplicate, log = _quiet(mavparse.check_duplicates, files)
    if duplicate:
        raise DialectError(path, 0, log.strip().splitlines()[-1].removeprefix("ERROR: "))


def validate(path, xml_dir, all_xml):
    """Every check, in order; returns (MAVXML of path, schema_checked). xml_dir holds its includes."""
    check_syntax(path)
    schema_checked = check_schema(path)
    xml = parse(path)
    check_rules(path, xml)
    check_against_all(path, xml, all_xml)
    check_includes(path, xml_dir)
    return xml, schema_checked
