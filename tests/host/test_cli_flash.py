"""`tdcr flash` for a hardware env: a stand-in `pio` (or st-flash) on PATH records its arguments; a fake board answers."""

from __future__ import annotations

import json
import os
import pathlib
import re
import shlex
import stat
import sys

import pytest

from param_fake import ParamTableController
from tdcr.cli import flash, main
from tdcr.robot import builtin_robot_text, load_robot

PLATFORMIO_INI = """
[platformio]
src_dir = firmware

[env:native]
platform = native

[env:sim]
platform = native

[env:nucleo_f446re]
platform = ststm32
board = nucleo_f446re
"""


def _stand_in(folder: pathlib.Path, name: str, log: pathlib.Path, exit_code: int = 0) -> None:
    """An executable that appends its argv and PLATFORMIO_CORE_DIR to log as one JSON line."""
    script = folder / name
    script.write_text(f"""#!{sys.executable}
import json, os, sys
with open({str(log)!r}, "a") as f:
    f.write(json.dumps({{"argv": sys.argv, "core": os.environ.get("PLATFORMIO_CORE_DIR")}}) + "\\n")
sys.exit({exit_code})
""")
    script.chmod(script.stat().st_mode | stat.S_IXUSR)


def _calls(log: pathlib.Path) -> list[dict]:
    return [json.loads(line) for line in log.read_text().splitlines()] if log.exists() else []


@pytest.fixture
def project(tmp_path, monkeypatch):
    """A PlatformIO project with one board env, a bin folder on PATH and a robot file."""
    folder = tmp_path / "project"
    folder.mkdir()
    (folder / "platformio.ini").write_text(PLATFORMIO_INI)
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    monkeypatch.setenv("PATH", f"{bin_dir}{os.pathsep}{os.environ['PATH']}")
    monkeypatch.setenv("TDCR_SIM_DIR", str(tmp_path / "sim"))  # no sim: the default robot is prototype
    return folder, bin_dir, tmp_path / "calls.jsonl"


def _robot_file(tmp_path: pathlib.Path, connection: str) -> pathlib.Path:
    path = tmp_path / "robot.toml"
    path.write_text(builtin_robot_text("extended") + f'''
[[controllers]]
segments = [0]
connection = "{connection}"

[[controllers]]
segments = [1]
connection = "{connection}"
''')
    return path


def test_flash_uploads_with_pio_then_provisions_and_reboots_a_fresh_board(capsys, project, monkeypatch):
    folder, bin_dir, log = project
    _stand_in(bin_dir, "pio", log)
    monkeypatch.setenv("PIO_ONLINE", "1")
    with ParamTableController(index=None) as board:  # factory fresh: component 99
        robot = _robot_file(folder.parent, board.connection)
        code = main(["flash", "--segment", "1", "--env", "nucleo_f446re", "--port", "/dev/ttyACM7",
                     "--robot", str(robot), "--project-dir", str(folder), "--timeout", "3"])
        out = capsys.readouterr().out
        assert code == 0, out
        (call,) = _calls(log)
        assert call["argv"][1:] == ["run", "-d", str(folder), "-e", "nucleo_f446re", "-t", "upload",
                                    "--upload-port", "/dev/ttyACM7"]
        assert call["core"] is None  # PIO_ONLINE=1: the user's own PlatformIO core
        assert "found controller ? (component 99)" in out and "unassigned" in out
        assert "CTRL_INDEX: 255 -> 1" in out and "SEG_INDEX: 255 -> 1" in out
        assert "rebooted it so that CTRL_INDEX take effect" in out
        assert "segment 1: controller 1 flashed (nucleo_f446re) and provisioned" in out
        # The board kept its identity through the reboot and answers under its new id.
        assert board.reboots == 1 and board.component == 26
        assert board.value("SEG_INDEX") == 1 and board.value("ACT1_CABLE0") == pytest.approx(365)


def test_offline_by_default_prepares_the_project_core_first(capsys, project, monkeypatch):
    folder, bin_dir, log = project
    _stand_in(bin_dir, "pio", log)
    monkeypatch.delenv("PIO_ONLINE", raising=False)
    monkeypatch.delenv("PLATFORMIO_CORE_DIR", raising=False)
    code = main(["flash", "--segment", "0", "--env", "nucleo_f446re", "--project-dir", str(folder), "--dry-run"])
    lines = capsys.readouterr().out.splitlines()
    assert code == 0 and _calls(log) == []  # a dry run runs nothing
    core = flash.REPO / ".pio-core"
    assert lines[0] == f"PLATFORMIO_CORE_DIR={core} {sys.executable} {flash.REPO / 'tools' / 'pio_offline.py'}"
    assert lines[1] == f"PLATFORMIO_CORE_DIR={core} {bin_dir / 'pio'} run -d {folder} -e nucleo_f446re -t upload"
    assert lines[2].startswith("then: wait for the board's heartbeat on (its MAVLink port: give --connect CONN)")
    assert "CTRL_INDEX=0 SEG_INDEX=0 ACT_COUNT=3" in lines[3] and "ACT3_HOME=220" in lines[3]

    # Run for real (the preparation script is quick and idempotent): pio gets the offline core.
    with ParamTableController(index=0, seg_index=0) as board:
        code = main(["flash", "--segment", "0", "--env", "nucleo_f446re", "--project-dir", str(folder),
                     "--connect", board.connection, "--timeout", "3"])
        out = capsys.readouterr().out
    assert code == 0, out
    (call,) = _calls(log)
    assert call["core"] == str(core)
    assert "all 22 parameters already as the robot file says, saved to flash" in out
    assert "rebooted" not in out  # nothing that needs one changed


def test_without_platformio_the_built_image_goes_up_with_st_flash(capsys, project, monkeypatch):
    folder, bin_dir, log = project
    monkeypatch.setattr(flash, "find_pio", lambda: None)
    _stand_in(bin_dir, "st-flash", log)
    code = main(["flash", "--segment", "0", "--env", "nucleo_f446re", "--project-dir", str(folder), "--dry-run"])
    assert code == 1 and "no built image" in capsys.readouterr().err
    image = folder / ".pio" / "build" / "nucleo_f446re" / "firmware.bin"
    image.parent.mkdir(parents=True)
    image.write_bytes(b"\0" * 64)
    with ParamTableController(index=0) as board:
        code = main(["flash", "--segment", "0", "--env", "nucleo_f446re", "--project-dir", str(folder),
                     "--port", "0670FF48", "--connect", board.connection, "--timeout", "3"])
        out = capsys.readouterr().out
        assert code == 0, out
        assert board.value("SEG_INDEX") == 0
    (call,) = _calls(log)
    assert call["argv"][1:] == ["--reset", "--serial", "0670FF48", "write", str(image), "0x08000000"]


def test_no_uploader_at_all_says_what_to_install(capsys, project, monkeypatch):
    folder, bin_dir, _ = project
    monkeypatch.setattr(flash, "find_pio", lambda: None)
    monkeypatch.setenv("PATH", str(bin_dir))  # nothing in it
    code = main(["flash", "--segment", "0", "--env", "nucleo_f446re", "--project-dir", str(folder)])
    assert code == 1 and "apt-get install stlink-tools" in capsys.readouterr().err


def test_a_failing_upload_stops_before_provisioning(capsys, project, monkeypatch):
    folder, bin_dir, log = project
    _stand_in(bin_dir, "pio", log, exit_code=1)
    monkeypatch.setenv("PIO_ONLINE", "1")
    with ParamTableController(index=0) as board:
        code = main(["flash", "--segment", "0", "--env", "nucleo_f446re", "--project-dir", str(folder),
                     "--connect", board.connection])
        assert code == 1 and "failed with exit code 1" in capsys.readouterr().err
        assert board.set_log == []


@pytest.mark.parametrize("argv, message", [
    (["--env", "native"], "--env native is the unit-test build of the core, nothing to flash"),
    (["--env", "nucleo_f401re"], "--env nucleo_f401re: not in"),
    ([], None),  # the only board env is the default
    (["--segment", "4"], "no segment 4"),
])
def test_env_and_segment_checks(capsys, project, monkeypatch, argv, message):
    folder, bin_dir, log = project
    _stand_in(bin_dir, "pio", log)
    argv = ["flash", "--project-dir", str(folder), "--dry-run"] + (argv if "--segment" in argv else
                                                                   ["--segment", "0"] + argv)
    code = main(argv)
    captured = capsys.readouterr()
    if message is None:
        assert code == 0 and "-e nucleo_f446re -t upload" in captured.out
    else:
        assert code != 0 and message in captured.err


def test_a_board_that_does_not_answer(capsys, project, monkeypatch):
    folder, bin_dir, log = project
    _stand_in(bin_dir, "pio", log)
    monkeypatch.setenv("PIO_ONLINE", "1")
    code = main(["flash", "--segment", "0", "--env", "nucleo_f446re", "--project-dir", str(folder),
                 "--connect", "udpout:127.0.0.1:9", "--timeout", "0.3"])
    assert code == 3 and "no heartbeat on udpout:127.0.0.1:9" in capsys.readouterr().err


def test_quickstart_hardware_commands(capsys, project, monkeypatch, tmp_path):
    """The `sh hardware` lines of docs/quickstart.md, in order, against fake boards behind the ports it names."""
    _, bin_dir, log = project
    _stand_in(bin_dir, "pio", log)
    monkeypatch.setenv("PIO_ONLINE", "1")
    monkeypatch.chdir(tmp_path)
    text = (flash.REPO / "docs" / "quickstart.md").read_text()
    lines = [line.partition("#")[0].strip() for block in re.findall(r"^```sh hardware\n(.*?)^```", text, re.S | re.M)
             for line in block.splitlines()]
    commands = [shlex.split(line) for line in lines if line]
    assert len(commands) == 4 and all(argv[0] == "tdcr" for argv in commands)
    assert main(["chain", "init", "mine.toml"]) == 0  # from the SITL part of the walkthrough
    with ParamTableController(index=None) as first, ParamTableController(index=None) as second:
        ports = {"/dev/ttyACM0,115200": first.connection, "/dev/ttyACM1,115200": second.connection}
        for argv in commands:
            argv = [ports.get(arg, arg) for arg in argv[1:]]
            code = main(argv)
            out = capsys.readouterr().out
            assert code == 0, f"tdcr {shlex.join(argv)}:\n{out}"
        assert first.component == 25 and first.value("SEG_INDEX") == 0  # flashed, provisioned, rebooted
        assert second.set_log == []  # only dry-run so far for the second board
    robot = load_robot("mine.toml")
    assert robot.controller_of(1).connection == second.connection
    uploads = [call["argv"][1:] for call in _calls(log)]
    assert uploads == [["run", "-d", str(flash.REPO), "-e", "nucleo_f446re", "-t", "upload"]]
