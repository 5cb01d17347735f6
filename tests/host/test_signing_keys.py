"""Signing key files (tdcr.link.signing): where they are, refusing unsafe ones, new keys, and
timestamps that rise across host processes."""

from __future__ import annotations

import os
import pathlib

import pytest

from tdcr import robot as robot_description
from tdcr.link import signing


def test_the_default_key_path_is_in_the_users_config_folder(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path))
    assert signing.default_key_path("lab") == tmp_path / "tdcr" / "keys" / "lab.key"
    monkeypatch.setenv("XDG_CONFIG_HOME", "relative/ignored")  # the XDG spec: relative is invalid
    assert signing.default_key_path("lab") == pathlib.Path.home() / ".config" / "tdcr" / "keys" / "lab.key"
    with pytest.raises(signing.SigningKeyError, match="cannot name a key file"):
        signing.default_key_path("../x")


def test_the_robot_files_signing_key_is_relative_to_the_file(tmp_path):
    text = 'signing_key = "keys/lab.key"\n' + robot_description.builtin_robot_text("prototype")  # top level
    (tmp_path / "lab.toml").write_text(text)
    robot = robot_description.load_robot(tmp_path / "lab.toml")
    assert robot.signing_key == tmp_path / "keys" / "lab.key"
    assert signing.key_path(robot) == tmp_path / "keys" / "lab.key"
    with pytest.raises(signing.SigningKeyError, match="no signing key there"):
        signing.key_for(robot)  # named by the file: must exist
    with pytest.raises(robot_description.RobotFileError, match="signing_key"):
        robot_description.parse_robot("signing_key = 3\n" + robot_description.builtin_robot_text("prototype"))


def test_a_robot_without_a_key_file_talks_unsigned():
    assert signing.key_for(robot_description.load_robot("prototype")) is None


def test_a_new_key_is_32_random_bytes_readable_only_by_its_owner(tmp_path):
    path = tmp_path / "keys" / "lab.key"
    key = signing.new_key(path)
    assert len(key) == 32 and key != bytes(32)
    assert os.stat(path).st_mode & 0o777 == 0o600
    assert os.stat(path.parent).st_mode & 0o777 == 0o700
    assert signing.read_key(path) == key
    with pytest.raises(signing.SigningKeyError, match="already there"):
        signing.new_key(path)
    assert signing.read_key(path) == key  # not overwritten
    other = signing.new_key(path, replace=True)
    assert other != key and signing.read_key(path) == other
    assert signing.key_id(other) != signing.key_id(key) and len(signing.key_id(key)) == 16


@pytest.mark.parametrize("mode", [0o644, 0o640, 0o604, 0o660])
def test_a_key_file_others_can_read_is_refused_with_the_fix(tmp_path, mode):
    path = tmp_path / "lab.key"
    signing.new_key(path)
    os.chmod(path, mode)
    with pytest.raises(signing.SigningKeyError, match=f"readable by others \\(mode {mode:04o}\\).*chmod 600"):
        signing.read_key(path)


def test_a_key_file_of_the_wrong_size_a_link_or_all_zeros_is_refused(tmp_path):
    short = tmp_path / "short.key"
    short.write_bytes(b"x" * 31)
    os.chmod(short, 0o600)
    with pytest.raises(signing.SigningKeyError, match="32 bytes, this file has 31"):
        signing.read_key(short)
    long = tmp_path / "long.key"
    long.write_bytes(b"x" * 33)
    os.chmod(long, 0o600)
    with pytest.raises(signing.SigningKeyError, match="has 33 or more"):
        signing.read_key(long)
    zero = tmp_path / "zero.key"
    zero.write_bytes(bytes(32))
    os.chmod(zero, 0o600)
    with pytest.raises(signing.SigningKeyError, match="all-zero"):
        signing.read_key(zero)
    good = tmp_path / "good.key"
    signing.new_key(good)
    link = tmp_path / "link.key"
    link.symlink_to(good)
    with pytest.raises(signing.SigningKeyError, match="cannot open"):
        signing.read_key(link)
    with pytest.raises(signing.SigningKeyError, match="tdcr key new"):
        signing.read_key(tmp_path / "missing.key")


def test_timestamps_start_above_every_one_used_before_even_when_they_ran_ahead_of_the_clock():
    key = bytes(range(1, 33))
    first = signing.next_timestamp(key)
    assert abs(first - signing.wall_timestamp()) < 100_000  # the wall clock, within 1 s
    ahead = first + 50 * signing.UNITS_PER_SECOND  # a process that adopted a controller's later time
    signing.record_timestamp(key, ahead)
    assert signing.next_timestamp(key) == ahead + 1
    assert signing.next_timestamp(key) == ahead + 2
    signing.record_timestamp(key, first)  # never back
    assert signing.next_timestamp(key) == ahead + 3
    assert signing.next_timestamp(bytes(range(2, 34))) < ahead  # another key, another record


def test_a_signed_connection_signs_and_refuses_unsigned_frames():
    from tdcr import protocol
    mav = protocol.load_dialect()
    key = bytes(range(1, 33))
    host = mav.MAVLink(None, srcSystem=255, srcComponent=190)
    counter = signing.sign_connection(host, key)
    frame = host.heartbeat_encode(6, 8, 0, 0, 0).pack(host)
    assert frame[2] & 0x01 and len(frame) == 12 + 9 + 13
    controller = mav.MAVLink(None, srcSystem=1, srcComponent=25)
    unsigned = controller.heartbeat_encode(1, 8, 0, 0, 0).pack(controller)
    with pytest.raises(mav.MAVError, match="Invalid signature"):
        host.decode(bytearray(unsigned))
    assert counter.count == 1
    signing.sign_connection(controller, key)
    signed = controller.heartbeat_encode(1, 8, 0, 0, 0).pack(controller)
    assert host.decode(bytearray(signed)).get_type() == "HEARTBEAT"


def test_a_passphrase_key_is_mavproxys_and_a_short_one_is_refused(tmp_path):
    import hashlib
    key = signing.passphrase_key("correct horse battery")
    assert key == hashlib.sha256(b"correct horse battery").digest()  # MAVProxy's passphrase_to_key
    with pytest.raises(signing.SigningKeyError, match="at least 12"):
        signing.passphrase_key("short")
    path = tmp_path / "lab.key"
    assert signing.new_key(path, key=key) == key and signing.read_key(path) == key
