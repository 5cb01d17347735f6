"""The tdcr MAVLink dialect on the host: loads the generated module, its hash, frame encode/decode helpers.

In a checkout the Python code is generated from protocol/tdcr.xml into the build folder (never
committed) and loaded with importlib; load_dialect() runs the generator first when the XML or the
generator changed. An installed wheel has no generator: its build step (host/setup.py) generated
the module into the package, and that one is loaded. Enum constants and DIALECT_HASH are module
attributes resolved on first use, e.g. `protocol.TDCR_FAULT_ENCODER_STALL`, so importing this
module never generates anything.
"""

import importlib.util
import os
import sys
import threading
import zlib
from pathlib import Path

from tdcr import checkout
from tdcr.errors import TdcrError

REPO = checkout.root()  # None in an installed wheel
GENERATOR = REPO / "protocol" / "generate.py" if REPO is not None else None
PACKAGED_MODULE = checkout.packaged("tdcr.py")  # the wheel's copy, generated when it was built
MODULE_NAME = "pymavlink.dialects.v20.tdcr"  # where mavutil looks for dialect "tdcr"

# Ids the host uses on the link (design.md section 3): the host is a ground station, controller
# k answers as component MAV_COMP_ID_USER1 + k.
HOST_SYSTEM_ID = 255
HOST_COMPONENT_ID = 190  # MAV_COMP_ID_MISSIONPLANNER
CONTROLLER_COMPONENT_FIRST = 25  # MAV_COMP_ID_USER1
CONTROLLER_COMPONENT_LAST = 99  # MAV_COMP_ID_USER75

_lock = threading.Lock()
_dialect = None


class DialectError(TdcrError):
    """The dialect cannot be generated or loaded, or a controller speaks another one."""


def build_dir():
    """The generator's output folder: $TDCR_BUILD_DIR, else build/mavlink in the checkout (None
    in an installed wheel without TDCR_BUILD_DIR)."""
    override = os.environ.get("TDCR_BUILD_DIR")
    if override:
        return Path(override)
    return REPO / "build" / "mavlink" if REPO is not None else None


def dialect_path(generate=True):
    """The generated module's file: the checkout's build folder (generated first when stale and
    generate=True), $TDCR_BUILD_DIR's, else the copy packaged in the wheel."""
    out = build_dir()
    if out is None:
        if not PACKAGED_MODULE.is_file():
            raise DialectError(f"{PACKAGED_MODULE} does not exist: this tdcr was installed without the build "
                               f"step that generates its dialect; build the wheel from a checkout with "
                               f"`pip wheel host/` and install that")
        return PACKAGED_MODULE
    if generate and GENERATOR is not None and GENERATOR.is_file():
        _run_generator(out)
    path = out / "python" / "tdcr.py"
    if not path.is_file():
        raise DialectError(f"{path} does not exist: run `make protocol` (python protocol/generate.py)")
    return path


def _run_generator(out):
    """Generate into out when stale (in-process: the generator returns in ms when up to date)."""
    spec = importlib.util.spec_from_file_location("tdcr_protocol_generate", GENERATOR)
    gen = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(gen)
    import xmlcheck  # put on sys.path by the generator module
    try:
        gen.ensure(out=out)
    except xmlcheck.DialectError as err:
        raise DialectError(f"invalid dialect: {err}") from None
    except SystemExit as err:
        raise DialectError(f"cannot generate the dialect: {err}") from None


def load_dialect(generate=True):
    """The generated pymavlink module of the tdcr dialect (cached per process).

    generate=False loads whatever the build folder holds, without checking it against the XML;
    an installed wheel loads the module generated into it when it was built.
    """
    global _dialect
    with _lock:
        if _dialect is not None:
            return _dialect
        path = dialect_path(generate)
        spec = importlib.util.spec_from_file_location(MODULE_NAME, path)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        _dialect = module
        return module


def dialect_hash(module=None):
    """TDCR_DIALECT_HASH computed from a generated module, by the definition in docs/protocol.md.

    protocol/dialect_hash.py computes the same from the XML; the tests check that both agree.
    """
    mav = module or load_dialect()
    lines = [f"message {cls.id} {cls.msgname} {cls.crc_extra}"
             for cls in sorted(mav.mavlink_map.values(), key=lambda c: c.id) if cls.msgname.startswith("TDCR_")]
    entries = []
    for enum_name, values in mav.enums.items():
        for value, entry in values.items():
            if entry.name.endswith("_ENUM_END"):
                continue
            if enum_name.startswith("TDCR_") or (enum_name == "MAV_CMD" and entry.name.startswith("MAV_CMD_TDCR_")):
                entries.append((enum_name, value, entry.name))
    lines += [f"enum {enum} {name} {value}" for enum, value, name in sorted(entries)]
    return zlib.crc32("".join(line + "\n" for line in lines).encode("ascii")) & 0xFFFFFFFF


def check_dialect_hash(reported, segment, board="", component=None):
    """Raise DialectError naming the controller when its TDCR_SEGMENT_INFO.dialect_hash is not ours."""
    ours = dialect_hash()
    if reported == ours:
        return
    who = f"segment {segment}" + (f" (component {component})" if component is not None else "")
    board = board.rstrip("\0") or "unknown"
    raise DialectError(f"{who} runs firmware built for dialect 0x{reported:08x}, the host has 0x{ours:08x}: "
                       f"rebuild and reflash that controller (board '{board}') from this checkout")


def enum_name(enum, value):
    """Name of one enum value, e.g. enum_name('TDCR_CONTROLLER_STATE', 3) == 'ARMED'."""
    entry = load_dialect().enums[enum].get(value)
    return entry.name.removeprefix(enum + "_") if entry else f"{enum}({value})"


def fault_names(flags):
    """Short names of the TDCR_FAULT bits set in flags, lowest bit first; unknown bits as BIT<n>."""
    known = load_dialect().enums["TDCR_FAULT"]
    names = []
    for bit in range(32):
        if flags >> bit & 1:
            entry = known.get(1 << bit)
            names.append(entry.name.removeprefix("TDCR_FAULT_") if entry else f"BIT{bit}")
    return names


def fault_help(bit):
    """The XML's description of one TDCR_FAULT bit: what it means and the remedy."""
    entry = load_dialect().enums["TDCR_FAULT"].get(bit)
    return entry.description if entry else f"unknown fault bit 0x{bit:x}"


def new_link(srcsystem=HOST_SYSTEM_ID, srccomponent=HOST_COMPONENT_ID):
    """A MAVLink 2 encoder/decoder of the dialect (no I/O); bad frames are skipped, not raised."""
    mav = load_dialect()
    link = mav.MAVLink(None, srcSystem=srcsystem, srcComponent=srccomponent, use_native=False)
    link.robust_parsing = True
    return link


def encode(msg, srcsystem=HOST_SYSTEM_ID, srccomponent=HOST_COMPONENT_ID, seq=0):
    """The exact frame bytes of msg sent with the given system id, component id and sequence."""
    link = new_link(srcsystem, srccomponent)
    link.seq = seq
    return bytes(msg.pack(link))


class FrameReader:
    """Splits a MAVLink 2 byte stream into verified messages, resynchronizing after every bad frame.

    A frame that fails (bad header, CRC, CRC_EXTRA, unknown id) is dropped by one byte only and
    the search for the next start byte (0xFD) resumes right after its start, so a truncated or
    corrupt frame never takes the next good frame with it (pymavlink's own parser consumes the
    whole claimed length). protocol/c/tdcr_rx.h does the same on the firmware side. MAVLink 1
    frames are not accepted: the dialect's messages need MAVLink 2.
    """

    STX = 0xFD

    def __init__(self, link=None):
        self.link = link or new_link()
        self.buf = bytearray()
        self.rejected = 0  # candidate frames dropped

    def feed(self, data):
        """Add received bytes; returns the messages they completed, in order."""
        mav = load_dialect()
        self.buf += data
        out = []
        while True:
            start = self.buf.find(self.STX)
            if start < 0:
                self.buf.clear()
                return out
            del self.buf[:start]
            if len(self.buf) < 3:
                return out
            length, incompat = self.buf[1], self.buf[2]
            if incompat & ~mav.MAVLINK_IFLAG_SIGNED:
                self._reject()
                continue
            total = 12 + length + (mav.MAVLINK_SIGNATURE_BLOCK_LEN if incompat & mav.MAVLINK_IFLAG_SIGNED else 0)
            if len(self.buf) < total:
                return out
            try:
                msg = self.link.decode(self.buf[:total])
            except mav.MAVError:
                msg = None
            if msg is None or isinstance(msg, mav.MAVLink_unknown):  # unknown id: CRC not checkable
                self._reject()
                continue
            del self.buf[:total]
            out.append(msg)

    def _reject(self):
        del self.buf[:1]
        self.rejected += 1


def decode(data):
    """Every verified message in a byte string (garbage and corrupt frames skipped), in order."""
    return FrameReader().feed(data)


def use_with_mavutil():
    """Make the generated module pymavlink's dialect "tdcr", so mavutil.mavlink_connection(..., dialect="tdcr")
    works. Sets MAVLINK20=1 in the environment (mavutil reads it to pick MAVLink 2)."""
    import pymavlink.dialects.v20 as v20
    from pymavlink import mavutil
    module = load_dialect()
    os.environ["MAVLINK20"] = "1"
    sys.modules[MODULE_NAME] = module
    v20.tdcr = module
    mavutil.set_dialect("tdcr")
    return module


def __getattr__(name):
    """DIALECT_HASH and the dialect's constants (TDCR_*, MAV_*, MAVLINK_MSG_ID_*), loaded on first use."""
    if name == "DIALECT_HASH":
        return dialect_hash()
    if name.isupper():
        mav = load_dialect()
        if hasattr(mav, name):
            return getattr(mav, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
