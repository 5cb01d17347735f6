"""Fixtures of the SITL system tests: real sim firmware processes, each test with its own state dir."""

from __future__ import annotations

import os
import pathlib
import shutil
import subprocess

import pytest

from tdcr import robot as robot_description
from tdcr import sim

REPO = pathlib.Path(__file__).resolve().parents[2]

# Fast enough to keep the suite short, slow enough that a loaded 2-core CI machine keeps up
# with the 1 kHz control loop (each sim process then needs about TIME_SCALE x real-time CPU).
TIME_SCALE = 4.0

# Under pytest-xdist (`make test-system` runs three workers) each worker's sims, and those of the
# `tdcr sim start` it runs, take their UDP ports from a range of its own: two sims started at the
# same moment would find the same ports free, and one worker's host could talk to the other's sim.
_WORKER = os.environ.get("PYTEST_XDIST_WORKER", "")
if _WORKER.startswith("gw"):
    os.environ[sim.FIRST_PORT_ENV] = str(sim.FIRST_PORT + 200 * (int(_WORKER[2:]) + 1))


# The files in the order the workers take them, longest first (seconds each with 2 workers and a
# busy loop, 2026-12-24: 91 87 77 69 61 56 52 50 42 37 34 31 22 20 12), so no long file starts
# last while the other workers run out of work (the Makefile turns off xdist's own reordering, by
# number of tests). With three workers it measured the same as xdist's order (327 s against
# 325 s beside a busy loop): kept as insurance for when a file grows. Files not named here run
# after these, in name order.
LONGEST_FIRST = ("test_motion.py", "test_host_safety.py", "test_can_cli.py", "test_signing.py",
                 "test_firmware_safety.py", "test_chain.py", "test_ui.py", "test_jog.py", "test_wheel.py",
                 "test_api.py", "test_sim_calibration.py", "test_flash.py", "test_can.py", "test_safety.py",
                 "test_soak.py")


def pytest_collection_modifyitems(items) -> None:
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: a file's tests keep their order


@pytest.fixture(scope="session", autouse=True)
def sim_binary() -> pathlib.Path:
    """The sim firmware, built once per session through the project's PlatformIO setup.

    Every sim the session starts, in-process or by a `tdcr sim start` it runs, then runs this
    program: left to the default, each would ask PlatformIO whether the build is up to date
    (about 2 s of wall and 1 s of CPU, under the build lock: 78 times a suite, 2026-12-24)."""
    binary = sim.build_sim_binary()
    os.environ[sim.BINARY_ENV] = str(binary)
    return binary


@pytest.fixture(autouse=True)
def own_config(tmp_path, monkeypatch) -> pathlib.Path:
    """Each test's own config and state folders: a signing key the user keeps for a robot
    (~/.config/tdcr/keys/<robot>.key) must not make the tests sign, nor a test's key reach the user."""
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "config"))
    monkeypatch.setenv("XDG_STATE_HOME", str(tmp_path / "state"))
    return tmp_path / "config"


@pytest.fixture(autouse=True)
def sim_dir(tmp_path, monkeypatch) -> pathlib.Path:
    """Each test's own sim state folder: never the user's (~/.local/state/tdcr/sim), never another test's."""
    folder = tmp_path / "sim"
    monkeypatch.setenv("TDCR_SIM_DIR", str(folder))
    return folder


@pytest.fixture
def start_sim(sim_binary, sim_dir):
    """start_sim(robot_name_or_path, time_scale=TIME_SCALE, **kw) -> SimState; stopped afterwards.

    Unlike `tdcr sim start`, controllers stay unassigned (like unboxed boards) unless the test
    passes assign=True.
    """
    started = []

    def start(robot: str = "prototype", time_scale: float = TIME_SCALE, assign: bool = False,
              **kwargs) -> sim.SimState:
        state = sim.start(robot_description.load_robot(robot), robot, time_scale=time_scale,
                          assign=assign, **kwargs)
        started.append(state)
        return state

    yield start
    sim.stop()


@pytest.hookimpl(wrapper=True)
def pytest_runtest_makereport(item, call):
    """A failed system test shows what the sim boards logged (every STATUSTEXT they posted, also
    those a lossy link lost on the way to the host)."""
    report = yield
    # The folder the test's sim ran in: its sim_dir, or the default one a test chose instead.
    folder = sim.state_dir() if "sim_dir" in getattr(item, "funcargs", {}) else None
    if report.failed and folder is not None and pathlib.Path(folder).is_dir():
        for log in sorted(pathlib.Path(folder).glob("*.log")):
            lines = log.read_text(errors="replace").splitlines()
            report.sections.append((f"sim log {log.name} (last 40 lines)", "\n".join(lines[-40:])))
    return report
