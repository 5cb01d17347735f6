"""The wheel: built from this checkout and installed in a venv outside it, it drives a sim the checkout started, touching nothing of the checkout."""

from __future__ import annotations

import json
import os
import pathlib
import re
import subprocess
import sys
import zipfile

import numpy as np
import pytest

from conftest import REPO
from tdcr import __version__, paramtable, protocol, sim
from tdcr.kinematics import Arc
from tdcr.motion import KinematicModel
from tdcr.robot import load_robot

# Runs the installed tdcr's CLI with an audit hook that records every file the process opens or
# lists and every program it starts, and every module it imported: any of them inside the
# checkout makes it exit 99 naming them.
GUARD = r'''
import os, sys
checkout = os.path.realpath(sys.argv.pop(1))
touched = []

def inside(path):
    if isinstance(path, int):
        return False
    try:
        real = os.path.realpath(os.fsdecode(path))
    except (TypeError, ValueError):
        return False
    return real == checkout or real.startswith(checkout + os.sep)

def audit(event, args):
    if event in ("open", "os.listdir", "os.scandir", "os.chdir", "os.mkdir", "os.remove", "os.rename",
                 "shutil.copyfile", "shutil.rmtree"):
        if args and isinstance(args[0], (str, bytes, os.PathLike)) and inside(args[0]):
            touched.append(f"{event} {args[0]}")
    elif event in ("subprocess.Popen", "os.exec", "os.posix_spawn"):
        for item in [args[0], *(args[1] or [])]:
            if isinstance(item, (str, bytes, os.PathLike)) and inside(item):
                touched.append(f"{event} {item}")

sys.addaudithook(audit)
from tdcr.cli import main
try:
    code = main()
finally:
    touched += [f"import {m.__file__}" for m in list(sys.modules.values())
                if isinstance(getattr(m, "__file__", None), str) and inside(m.__file__)]
    if touched:
        print("the installed tdcr touched the checkout: " + "; ".join(sorted(set(touched))[:12]), file=sys.stderr)
        sys.stderr.flush()
        os._exit(99)
sys.exit(code)
'''


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> dict:
    """`pip wheel host/` from the checkout, then `pip install` of it into a fresh venv elsewhere.

    pip runs as usual (with its own download cache, so the dependencies' wheels are not fetched
    again); bytecode is compiled on first use instead of at install, which is most of an
    install's time.
    """
    root = tmp_path_factory.mktemp("wheel")
    wheels, venv = root / "wheels", root / "venv"
    build = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-w", str(wheels), "host/"],
                           cwd=REPO, capture_output=True, text=True)
    assert build.returncode == 0, f"`pip wheel host/` failed:\n{build.stdout[-3000:]}{build.stderr[-3000:]}"
    (wheel,) = wheels.glob("tdcr-*.whl")
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    install = subprocess.run([sys.executable, "-m", "pip", "--python", str(venv / "bin" / "python"), "install",
                              "--no-compile", "--find-links", str(wheels), str(wheel)],
                             capture_output=True, text=True)
    assert install.returncode == 0, f"`pip install` of {wheel.name} failed:\n{install.stdout[-3000:]}{install.stderr[-3000:]}"
    home, work = root / "home", root / "work"
    home.mkdir()
    work.mkdir()
    guard = root / "guard.py"
    guard.write_text(GUARD)
    return {"venv": venv, "home": home, "work": work, "guard": guard, "wheel": wheel}


def _env(installed: dict, state: pathlib.Path) -> dict:
    """Nothing of the checkout's environment: its venv, PYTHONPATH, build or sim overrides."""
    return {"PATH": f"{installed['venv'] / 'bin'}{os.pathsep}/usr/bin{os.pathsep}/bin",
            "HOME": str(installed["home"]), "XDG_STATE_HOME": str(state), "LANG": "C.UTF-8"}


def installed_tdcr(installed: dict, state: pathlib.Path, *argv: str) -> subprocess.CompletedProcess:
    python = installed["venv"] / "bin" / "python"
    return subprocess.run([str(python), str(installed["guard"]), str(REPO), *argv], cwd=installed["work"],
                          env=_env(installed, state), capture_output=True, text=True, timeout=120)


def test_the_wheel_carries_the_generated_files_and_the_robots(installed):
    with zipfile.ZipFile(installed["wheel"]) as wheel:
        names = set(wheel.namelist())
        table = json.loads(wheel.read("tdcr/_generated/params.json"))
    assert {"tdcr/_generated/tdcr.py", "tdcr/_generated/params.json", "tdcr/robots/prototype.toml",
            "tdcr/robots/extended.toml", "tdcr/cli/__init__.py"} <= names
    assert not [n for n in names if n.startswith(("tests/", "host/", "build/")) or "__pycache__" in n]
    # The packaged table is the firmware's own, as the checkout reads it from the sources.
    assert [p["name"] for p in table["params"]] == list(paramtable.table())
    assert table["params"][0]["name"] == "SYSID"


def test_the_installed_tdcr_has_its_dialect_and_tables_and_no_checkout(installed, tmp_path):
    state = tmp_path / "state"
    # The console script pip made, as a user runs it.
    version = subprocess.run([str(installed["venv"] / "bin" / "tdcr"), "--version"], cwd=installed["work"],
                             env=_env(installed, state), capture_output=True, text=True)
    assert version.returncode == 0, version.stderr
    assert version.stdout.strip() == f"tdcr {__version__} (dialect 0x{protocol.dialect_hash():08x})"
    code = ("import tdcr, tdcr.checkout, tdcr.protocol, tdcr.paramtable as p;"
            "print(tdcr.__file__); print(tdcr.checkout.root()); print(tdcr.protocol.dialect_path());"
            "print(len(p.table()), p.lookup('PID_KP').range_text)")
    where = subprocess.run([str(installed["venv"] / "bin" / "python"), "-c", code], cwd=installed["work"],
                           env=_env(installed, state), capture_output=True, text=True)
    assert where.returncode == 0, where.stderr
    package, root, dialect, table = where.stdout.splitlines()
    site = installed["venv"] / "lib"
    assert pathlib.Path(package).is_relative_to(site) and root == "None"
    assert pathlib.Path(dialect).is_relative_to(site) and dialect.endswith("tdcr/_generated/tdcr.py")
    assert table == f"{len(paramtable.table())} 0..100"
    # Parameter docs without a board or a checkout.
    described = installed_tdcr(installed, state, "param", "describe", "ACT2_REV")
    assert described.returncode == 0, described.stderr
    assert "1: extending the actuator shortens the cable" in described.stdout
    # What needs a checkout says so, and how to do without one.
    no_sim = installed_tdcr(installed, state, "sim", "start")
    assert no_sim.returncode == 1 and "--binary PATH" in no_sim.stderr and "TDCR_SIM_BINARY" in no_sim.stderr
    no_image = installed_tdcr(installed, state, "flash", "--segment", "0")
    assert no_image.returncode == 2 and "--image FILE" in no_image.stderr


def test_the_installed_tdcr_drives_the_sim_the_checkout_started(installed, start_sim, monkeypatch, tmp_path):
    # Both find the sim in the default per-user state folder, not in a folder named for them.
    state = tmp_path / "state"
    monkeypatch.delenv("TDCR_SIM_DIR")
    monkeypatch.setenv("XDG_STATE_HOME", str(state))
    assert sim.state_dir() == state / "tdcr" / "sim"
    start_sim("prototype", assign=True)

    status = installed_tdcr(installed, state, "status", "--json")
    assert status.returncode == 0, status.stderr
    report = json.loads(status.stdout)
    assert [c["state"] for c in report["controllers"]] == ["DISARMED"]
    home = installed_tdcr(installed, state, "home", "--method", "current")
    assert home.returncode == 0, home.stderr

    model = KinematicModel(load_robot("prototype"))
    target = model.tip_from_cables(model.cables_from_arcs([Arc(0.22, 3.0, 0.5)]))
    move = installed_tdcr(installed, state, "move", "--position", ",".join(f"{v:.6f}" for v in target), "--arm")
    assert move.returncode == 0, move.stdout + move.stderr
    after = installed_tdcr(installed, state, "status", "--json")
    assert after.returncode == 0, after.stderr
    report = json.loads(after.stdout)
    assert np.linalg.norm(np.array(report["tip"]) - target) < 0.002, report["tip"]
    assert [c["state"] for c in report["controllers"]] == ["DISARMED"]  # a move disarms when done
    # The installed tdcr stops the sim the checkout started (it knows the processes by the
    # binary recorded in the state file).
    stop = installed_tdcr(installed, state, "sim", "stop")
    assert stop.returncode == 0 and "stopped 1 sim controller(s)" in stop.stdout, stop.stderr
    assert sim.running_connections() is None


def test_the_guard_catches_a_tdcr_that_reads_the_checkout(installed, tmp_path):
    """The check above can fail: the same runner, made to read a file of the checkout, exits 99."""
    guard = installed["guard"].read_text().replace(
        "from tdcr.cli import main", f"open({str(REPO / 'README.md')!r}).close()\nfrom tdcr.cli import main")
    leaky = tmp_path / "leaky_guard.py"
    leaky.write_text(guard)
    result = subprocess.run([str(installed["venv"] / "bin" / "python"), str(leaky), str(REPO), "--version"],
                            cwd=installed["work"], env=_env(installed, tmp_path / "state"), capture_output=True,
                            text=True)
    assert result.returncode == 99 and re.search(r"touched the checkout: open .*README\.md", result.stderr)
