"""What tdcr finds with a checkout and without one (an installed wheel): dialect, sim binary and state folder, firmware images.

tests/system/test_wheel.py builds and installs the real wheel; these tests check each decision
quickly, with the checkout hidden (checkout.root() -> None) where the wheel has none.
"""

from __future__ import annotations

import pathlib
import shutil
import subprocess

import pytest

from tdcr import checkout, protocol, sim
from tdcr.cli import flash, main

REPO = pathlib.Path(__file__).resolve().parents[2]


@pytest.fixture
def no_checkout(monkeypatch):
    """As in an installed wheel: no checkout, no build folder override."""
    monkeypatch.setattr(checkout, "root", lambda: None)
    monkeypatch.delenv("TDCR_BUILD_DIR", raising=False)
    monkeypatch.delenv("TDCR_SIM_BINARY", raising=False)


def test_this_is_a_checkout():
    assert checkout.root() == REPO
    assert protocol.REPO == REPO and flash.REPO == REPO


def test_without_a_checkout_the_packaged_dialect_is_loaded(monkeypatch, tmp_path):
    packaged = tmp_path / "_generated" / "tdcr.py"
    monkeypatch.setattr(protocol, "REPO", None)
    monkeypatch.setattr(protocol, "GENERATOR", None)
    monkeypatch.setattr(protocol, "PACKAGED_MODULE", packaged)
    monkeypatch.delenv("TDCR_BUILD_DIR", raising=False)
    with pytest.raises(protocol.DialectError, match=r"was installed without the build step .* `pip wheel host/`"):
        protocol.dialect_path()
    packaged.parent.mkdir()
    shutil.copyfile(REPO / "build" / "mavlink" / "python" / "tdcr.py", packaged)
    assert protocol.dialect_path() == packaged
    # TDCR_BUILD_DIR still wins, as in a checkout.
    monkeypatch.setenv("TDCR_BUILD_DIR", str(REPO / "build" / "mavlink"))
    assert protocol.dialect_path(generate=False) == REPO / "build" / "mavlink" / "python" / "tdcr.py"


def test_version_prints_package_version_and_dialect_hash(capsys):
    with pytest.raises(SystemExit) as exited:
        main(["--version"])
    assert exited.value.code == 0
    from tdcr import __version__
    assert capsys.readouterr().out == f"tdcr {__version__} (dialect 0x{protocol.dialect_hash():08x})\n"


def test_version_when_the_dialect_is_missing_is_a_one_line_error(capsys, monkeypatch):
    def missing():
        raise protocol.DialectError("no dialect here")
    monkeypatch.setattr(protocol, "dialect_hash", missing)
    with pytest.raises(SystemExit) as exited:
        main(["--version"])
    assert exited.value.code == 1 and capsys.readouterr().err == "tdcr: error: no dialect here\n"


# -- the sim's state folder and binary --------------------------------------------------------

def test_the_sim_state_folder_is_per_user(monkeypatch, tmp_path):
    monkeypatch.delenv("TDCR_SIM_DIR")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    monkeypatch.delenv("XDG_STATE_HOME", raising=False)
    assert sim.state_dir() == tmp_path / "home" / ".local" / "state" / "tdcr" / "sim"
    monkeypatch.setenv("XDG_STATE_HOME", str(tmp_path / "state"))
    assert sim.state_dir() == tmp_path / "state" / "tdcr" / "sim"
    monkeypatch.setenv("XDG_STATE_HOME", "relative/state")  # invalid by the XDG spec: ignored
    assert sim.state_dir() == tmp_path / "home" / ".local" / "state" / "tdcr" / "sim"
    monkeypatch.setenv("TDCR_SIM_DIR", str(tmp_path / "mine"))
    assert sim.state_dir() == tmp_path / "mine"


def test_make_demo_keeps_its_sim_state_out_of_the_users_folder(monkeypatch):
    """The demo's sims (assigned, with flash files) must not be found by a later `tdcr sim start`."""
    import importlib.util
    spec = importlib.util.spec_from_file_location("tdcr_demo", REPO / "tools" / "demo.py")
    demo = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(demo)
    seen = []
    monkeypatch.setattr(demo.subprocess, "run", lambda argv, **kw: seen.append(kw["env"]) or
                        subprocess.CompletedProcess(argv, 0, stdout=""))
    demo.run("sim", "start", "--robot", "prototype")
    assert seen[0]["TDCR_SIM_DIR"] == str(REPO / "out" / "demo" / "sim")


def test_sim_start_without_a_checkout_asks_for_a_binary(no_checkout, capsys):
    assert sim.sim_binary() is None
    assert main(["sim", "start"]) == 1
    err = capsys.readouterr().err
    assert "without a checkout, so it cannot build the sim firmware" in err
    assert "`tdcr sim start --binary PATH` or TDCR_SIM_BINARY=PATH" in err


def test_sim_start_checks_the_binary_given(no_checkout, capsys, tmp_path, monkeypatch):
    assert main(["sim", "start", "--binary", str(tmp_path / "program")]) == 1
    assert f"sim firmware {tmp_path / 'program'} does not exist" in capsys.readouterr().err
    (tmp_path / "program").write_text("not a program")
    monkeypatch.setenv("TDCR_SIM_BINARY", str(tmp_path / "program"))
    assert main(["sim", "start"]) == 1
    assert "is not executable" in capsys.readouterr().err


def test_sim_stop_knows_the_processes_by_the_recorded_binary(tmp_path):
    """A sim started by one tdcr (its binary anywhere) is stopped by another, and an unrelated
    process that reused a recorded pid is left alone."""
    binary = tmp_path / "sim-firmware"
    shutil.copy(shutil.which("sleep"), binary)  # a program of its own name, as the sim's is
    proc = subprocess.Popen([str(binary), "30"])
    other = subprocess.Popen(["sleep", "30"])
    try:
        assert sim._is_sim_process(proc.pid, str(binary))
        assert not sim._is_sim_process(other.pid, str(binary))
    finally:
        proc.kill()
        other.kill()
        proc.wait()
        other.wait()


# -- firmware images for `tdcr flash` ---------------------------------------------------------

def test_flash_without_a_checkout_says_how_to_give_an_image(no_checkout, monkeypatch, capsys):
    monkeypatch.setattr(flash, "REPO", None)
    assert main(["flash", "--segment", "0"]) == 2
    err = capsys.readouterr().err
    assert "installed without a checkout" in err and "--image FILE" in err and "--project-dir DIR" in err
    assert "`tdcr provision --segment N`" in err


def test_flash_image_is_uploaded_as_it_is(monkeypatch, capsys, tmp_path):
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    for tool in ("openocd",):
        (bin_dir / tool).write_text("#!/bin/sh\n")
        (bin_dir / tool).chmod(0o755)
    monkeypatch.setenv("PATH", str(bin_dir))
    image = tmp_path / "firmware.elf"
    image.write_bytes(b"\x7fELF")
    assert main(["flash", "--segment", "0", "--image", str(image), "--dry-run"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == f"openocd -f interface/stlink.cfg -f target/stm32f4x.cfg -c 'program {image} verify reset exit'"
    assert out[1].startswith("then: wait for the board's heartbeat")
    # A .bin goes to openocd with its address (st-flash and dfu-util are not installed here).
    raw = tmp_path / "firmware.bin"
    raw.write_bytes(b"\0" * 16)
    assert main(["flash", "--segment", "0", "--image", str(raw), "--dry-run"]) == 0
    assert f"program {raw} 0x08000000 verify reset exit" in capsys.readouterr().out


@pytest.mark.parametrize("argv, code, message", [
    (["--image", "firmware.hex"], 2, "give the firmware.bin"),
    (["--image", "missing.bin"], 2, "--image missing.bin: no such file"),
    (["--image", "firmware.bin", "--env", "sim"], 2, "give --image alone"),
])
def test_flash_image_mistakes(argv, code, message, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "firmware.bin").write_bytes(b"\0")
    (tmp_path / "firmware.hex").write_text(":00000001FF\n")
    assert main(["flash", "--segment", "0", *argv, "--dry-run"]) == code
    assert message in capsys.readouterr().err


def test_an_elf_image_without_openocd(capsys, tmp_path, monkeypatch):
    monkeypatch.setenv("PATH", str(tmp_path))  # no uploader at all
    (tmp_path / "firmware.elf").write_bytes(b"\x7fELF")
    assert main(["flash", "--segment", "0", "--image", str(tmp_path / "firmware.elf"), "--dry-run"]) == 1
    assert "openocd is not installed, and it is what uploads an .elf" in capsys.readouterr().err
