"""Who this host process is on the link: a MAVLink (system id, component id) of its own.

Controllers take arm, setpoint, homing and parameter commands only from the host that armed them
(docs/protocol.md, "One commander"), and tell hosts apart by (system id, component id) alone.
Several `tdcr` processes on one laptop must therefore never share a pair: each process reserves
the lowest free component id of COMPONENT_POOL with an exclusive lock file (released by the OS
when the process ends, however it ends) and keeps it for its lifetime. The system id is 255 (the
ground-station convention); a second laptop on the same robot sets TDCR_HOST_SYSTEM_ID (e.g.
254) so its processes differ from the first one's even where their component ids coincide.
"""

from __future__ import annotations

import fcntl
import os
import tempfile
import threading
from pathlib import Path

from tdcr import protocol
from tdcr.errors import LinkError

SYSTEM_ID_ENV = "TDCR_HOST_SYSTEM_ID"
LOCK_DIR_ENV = "TDCR_HOST_LOCK_DIR"
# MAV_COMP_ID_MISSIONPLANNER (190) and the ids above it: far from the controllers' 25-99.
COMPONENT_POOL = range(protocol.HOST_COMPONENT_ID, 254)

_lock = threading.Lock()
_reserved: tuple[int, int] | None = None
_lock_file: int | None = None  # kept open: closing it would release the reservation
_owner_pid = 0  # the process that reserved: a forked child must reserve its own


def _lock_dir() -> Path:
    """One folder per machine, shared by every user, so two users' processes differ too."""
    folder = Path(os.environ.get(LOCK_DIR_ENV) or Path(tempfile.gettempdir()) / "tdcr-host-ids")
    try:
        folder.mkdir(mode=0o1777, exist_ok=True)
        if folder.stat().st_uid == os.getuid():
            folder.chmod(0o1777)  # sticky and writable by all, like /tmp (mkdir obeys the umask)
    except OSError as exc:
        raise LinkError(f"cannot use {folder} to reserve this process's MAVLink component id "
                        f"({exc.strerror}); set {LOCK_DIR_ENV} to a writable folder") from None
    return folder


def system_id() -> int:
    text = os.environ.get(SYSTEM_ID_ENV)
    if not text:
        return protocol.HOST_SYSTEM_ID
    try:
        value = int(text)
    except ValueError:
        value = 0
    if not 1 <= value <= 255:
        raise LinkError(f"{SYSTEM_ID_ENV}={text!r}: expected a MAVLink system id 1-255")
    return value


def _try_reserve(folder: Path, component: int) -> int | None:
    path = folder / f"component-{component}.lock"
    try:
        fd = os.open(path, os.O_RDONLY | os.O_CREAT, 0o644)
    except OSError:
        return None  # made by another user without read access for us: taken
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        return None
    os.set_inheritable(fd, False)  # a child process reserves its own
    return fd


def host_identity() -> tuple[int, int]:
    """(system id, component id) of this process on every link it opens, reserved on first use."""
    global _reserved, _lock_file, _owner_pid
    with _lock:
        if _reserved is not None and _owner_pid == os.getpid():
            return _reserved
        folder = _lock_dir()
        for component in COMPONENT_POOL:
            fd = _try_reserve(folder, component)
            if fd is not None:
                _lock_file = fd
                _reserved = (system_id(), component)
                _owner_pid = os.getpid()
                return _reserved
        raise LinkError(f"every host component id {COMPONENT_POOL.start}-{COMPONENT_POOL.stop - 1} "
                        f"is taken by another tdcr process on this machine (lock files in {folder}); "
                        f"end some of them")


def describe(system: int, component: int) -> str:
    """How a host is named to people: its ids, and whether it is this process."""
    ours = _owner_pid == os.getpid() and _reserved == (system, component)
    return f"host {system}/{component}" + (" (this tdcr)" if ours else "")
