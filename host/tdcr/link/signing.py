"""MAVLink 2 signing keys of a robot: where the key file is, reading it safely, making a new one,
and setting a pymavlink connection up to sign with it (docs/signing.md).

The secret is 32 random bytes in a file only its owner can read (mode 0600). Its path is the robot
file's `signing_key` (relative to the robot file), else $XDG_CONFIG_HOME/tdcr/keys/<robot>.key
(~/.config/tdcr/keys/<robot>.key). A robot without a key file talks unsigned, as before.

Timestamps: pymavlink starts each connection's signing timestamp at the wall clock and adds one per
frame. A controller refuses a frame whose timestamp is not above the last one of its stream
(link id, system, component), and tdcr processes reuse component ids (tdcr.link.host_identity), so
a process that started while its predecessor's timestamps ran ahead of the clock would be taken
for a replay. The newest timestamp used with a key is therefore kept in
$XDG_STATE_HOME/tdcr/signing/<key id>.stamp and every connection starts above it.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import os
import pathlib
import secrets
import stat
import time

from tdcr.errors import TdcrError

KEY_BYTES = 32
EPOCH_2015 = 1420070400  # MAVLink signing timestamps count 10 us units from 2015-01-01 UTC
UNITS_PER_SECOND = 100_000


class SigningKeyError(TdcrError):
    """A signing key file that is missing, malformed or readable by others."""

    exit_code = 2


def _xdg(variable: str, fallback: tuple[str, ...]) -> pathlib.Path:
    value = os.environ.get(variable, "")
    # The XDG spec: a relative value is invalid and ignored.
    return pathlib.Path(value) if os.path.isabs(value) else pathlib.Path.home().joinpath(*fallback)


def default_key_path(robot_name: str) -> pathlib.Path:
    """$XDG_CONFIG_HOME/tdcr/keys/<robot_name>.key (~/.config/... when unset)."""
    if not robot_name or "/" in robot_name or robot_name.startswith("."):
        raise SigningKeyError(f"robot name {robot_name!r} cannot name a key file; give the robot file "
                              f"a `signing_key = \"PATH\"`")
    return _xdg("XDG_CONFIG_HOME", (".config",)) / "tdcr" / "keys" / f"{robot_name}.key"


def key_path(robot) -> pathlib.Path:
    """Where the robot's key lives: its file's signing_key, else the default for its name."""
    if getattr(robot, "signing_key", None) is not None:
        return pathlib.Path(robot.signing_key)
    return default_key_path(robot.name)


def read_key(path: pathlib.Path) -> bytes:
    """The 32-byte secret in path; SigningKeyError when it is not a regular file of the owner's,
    readable by nobody else, holding exactly 32 bytes."""
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0))
    except FileNotFoundError:
        raise SigningKeyError(f"{path}: no signing key there (make one with `tdcr key new`)") from None
    except OSError as exc:
        raise SigningKeyError(f"{path}: cannot open the signing key: {exc.strerror}") from None
    with os.fdopen(fd, "rb") as f:
        info = os.fstat(f.fileno())
        if not stat.S_ISREG(info.st_mode):
            raise SigningKeyError(f"{path}: the signing key must be a regular file")
        if info.st_uid != os.getuid():
            raise SigningKeyError(f"{path}: the signing key belongs to another user (uid {info.st_uid}); "
                                  f"it must be yours")
        if info.st_mode & 0o077:
            raise SigningKeyError(f"{path}: the signing key is readable by others (mode "
                                  f"{stat.S_IMODE(info.st_mode):04o}); anyone who reads it can drive the "
                                  f"robot: run `chmod 600 {path}` (and make a new key if it was shared)")
        key = f.read(KEY_BYTES + 1)
    if len(key) != KEY_BYTES:
        raise SigningKeyError(f"{path}: a signing key is {KEY_BYTES} bytes, this file has {len(key)}"
                              f"{' or more' if len(key) > KEY_BYTES else ''}")
    if key == bytes(KEY_BYTES):
        raise SigningKeyError(f"{path}: an all-zero key means 'no signing' in MAVLink; make a new one")
    return key


def key_for(robot) -> bytes | None:
    """The robot's signing key, None when it has none (no signing_key and no default file).
    A signing_key the robot file names must exist."""
    path = key_path(robot)
    if getattr(robot, "signing_key", None) is None and not os.path.lexists(path):
        return None
    return read_key(path)


def passphrase_key(passphrase: str) -> bytes:
    """The key MAVProxy's signing module makes of a passphrase (`signing key PASSPHRASE`): its
    SHA-256. Only as strong as the passphrase: for labs that also use MAVProxy."""
    if len(passphrase) < 12:
        raise SigningKeyError("a passphrase for a signing key needs at least 12 characters (a random key, "
                              "`tdcr key new` without --passphrase, is stronger)")
    try:
        return hashlib.sha256(passphrase.encode("ascii")).digest()
    except UnicodeEncodeError:
        raise SigningKeyError("MAVProxy hashes ASCII passphrases only: use ASCII characters") from None


def new_key(path: pathlib.Path, replace: bool = False, key: bytes | None = None) -> bytes:
    """Write a new key to path (random unless given; mode 0600, its folder 0700 when created);
    refuses to overwrite one unless replace."""
    path.parent.mkdir(parents=True, exist_ok=True, mode=0o700)
    key = secrets.token_bytes(KEY_BYTES) if key is None else key
    while key == bytes(KEY_BYTES):  # pragma: no cover - 2^-256
        key = secrets.token_bytes(KEY_BYTES)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(key)
            f.flush()
            os.fsync(f.fileno())
        if replace:
            os.replace(tmp, path)
        else:
            try:
                os.link(tmp, path)  # fails if the key exists: never overwritten by accident
            except FileExistsError:
                raise SigningKeyError(f"{path}: a key is already there; `tdcr key new --replace` makes "
                                      f"another (controllers keyed with the old one then need "
                                      f"`tdcr key install`)") from None
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
    return key


def key_id(key: bytes) -> str:
    """A short name of a key that says nothing about it: the first 8 bytes of its SHA-256, hex."""
    return hashlib.sha256(key).hexdigest()[:16]


def wall_timestamp(now: float | None = None) -> int:
    """The MAVLink signing timestamp of the wall clock now (10 us units since 2015-01-01 UTC)."""
    now = time.time() if now is None else now
    return int(max(now - EPOCH_2015, 0) * UNITS_PER_SECOND)


def _stamp_path(key: bytes) -> pathlib.Path:
    return _xdg("XDG_STATE_HOME", (".local", "state")) / "tdcr" / "signing" / f"{key_id(key)}.stamp"


@contextlib.contextmanager
def _locked_stamp(key: bytes):
    path = _stamp_path(key)
    path.parent.mkdir(parents=True, exist_ok=True, mode=0o700)
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o600)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield fd
    finally:
        os.close(fd)


def _read_stamp(fd: int) -> int:
    os.lseek(fd, 0, os.SEEK_SET)
    text = os.read(fd, 64).decode("ascii", "replace").strip()
    return int(text) if text.isdigit() else 0


def _write_stamp(fd: int, value: int) -> None:
    os.lseek(fd, 0, os.SEEK_SET)
    os.ftruncate(fd, 0)
    os.write(fd, f"{value}\n".encode())


def next_timestamp(key: bytes) -> int:
    """A starting timestamp above every one used with this key so far (and at least the wall
    clock's), recorded so that the next connection starts above it in turn."""
    try:
        with _locked_stamp(key) as fd:
            start = max(wall_timestamp(), _read_stamp(fd) + 1)
            _write_stamp(fd, start)
            return start
    except OSError:
        return wall_timestamp()  # a read-only home: the wall clock alone (docs/signing.md)


def record_timestamp(key: bytes, timestamp: int) -> None:
    """Remember that timestamps up to `timestamp` were used with this key."""
    try:
        with _locked_stamp(key) as fd:
            if timestamp > _read_stamp(fd):
                _write_stamp(fd, timestamp)
    except OSError:
        pass


class _UnsignedCounter:
    """pymavlink's allow_unsigned_callback: refuses every unsigned frame, and counts them, so a
    link that hears only unsigned controllers can say they have no key."""

    def __init__(self):
        self.count = 0

    def __call__(self, mav, msg_id) -> bool:
        self.count += 1
        return False


def sign_connection(mav, key: bytes, link_id: int = 0) -> _UnsignedCounter:
    """Sign every frame mav (a pymavlink MAVLink object) sends with key, verify every frame it
    receives (unsigned ones refused and counted in the returned counter)."""
    unsigned = _UnsignedCounter()
    mav.signing.secret_key = key
    mav.signing.sign_outgoing = True
    mav.signing.link_id = link_id & 0xFF
    mav.signing.timestamp = next_timestamp(key)
    mav.signing.allow_unsigned_callback = unsigned
    return unsigned


def finish_connection(mav) -> None:
    """Record how far the connection's timestamps went (call when closing it)."""
    key = getattr(mav.signing, "secret_key", None)
    if key:
        record_timestamp(key, int(mav.signing.timestamp))
