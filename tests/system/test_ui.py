"""The dashboard (`tdcr ui`) in a real browser against SITL: page, 3D view, jog, e-stop, faults, /api/status.

Headless Debian chromium driven by selenium. Everything is judged on what the sim controllers
report to a second, watching link of the test's own (the sim's true state), not on what the page
or the dashboard's server believe.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
import urllib.request

import numpy as np
import pytest

from tdcr import protocol
from tdcr import robot as robot_description
from tdcr.kinematics import Arc
from tdcr.motion import KinematicModel

from browser import Browser, UiServer, missing
from helpers import STATE, connect, wait_for

ROBOT = "extended"  # 2 segments: a 4-DOF tip that can step in any direction
# Real time, as a robot runs: the dashboard's promises (e-stop within 200 ms, the page within
# 100 ms of the telemetry) are in wall time, and a jog's 0.1 s lead and the controllers' 200 ms
# watchdog are too. A faster sim divides those margins, not the machine's scheduling delays.
TIME_SCALE = 1.0


@pytest.fixture(scope="module")
def browser():
    problem = missing()
    if problem:
        pytest.fail(f"the dashboard's browser tests need chromium: {problem}")
    with Browser() as b:
        yield b


@pytest.fixture
def dashboard(start_sim, tmp_path):
    """A fresh 2-segment sim, `tdcr ui` serving it, and a watching link of the test's own."""
    state = start_sim(ROBOT, time_scale=TIME_SCALE, fresh=True, assign=True)
    server = UiServer("--record-dir", str(tmp_path))
    link = connect(state)
    try:
        yield server, link
    finally:
        link.close()
        code, out, err = server.stop()
        assert code == 0, f"tdcr ui exited {code}: {out}\n{err}"
        assert "stopped" in out


def page(browser, server):
    """The dashboard in the browser; console entries of earlier pages (an old page retrying its
    socket after its server stopped) are left behind."""
    from selenium.webdriver.common.by import By
    browser.driver.get("about:blank")
    browser.logs()
    browser.console.clear()
    browser.driver.get(server.url)
    wait_for(lambda: browser.driver.execute_script("return window.tdcr && tdcr.stats.frames > 3"), 20.0,
             "telemetry frames on the page")
    return lambda element_id: browser.driver.find_element(By.ID, element_id)


def tip_of(link) -> np.ndarray:
    model = KinematicModel(robot_description.load_robot(ROBOT), link.segments)
    states = link.telemetry.newest_cable_states()
    return model.tip_from_cables(np.concatenate([np.asarray(states[k].length) for k in range(2)]))


def settled_tip(link, timeout: float = 30.0, still: float = 0.0002, near=None, within: float = 0.001) -> np.ndarray:
    """The tip once it has stopped moving (and is within `within` of `near`, if given)."""
    deadline = time.monotonic() + timeout
    previous = tip_of(link)
    while time.monotonic() < deadline:
        time.sleep(0.25)
        tip = tip_of(link)
        if np.linalg.norm(tip - previous) < still and (near is None or np.linalg.norm(tip - near) < within):
            return tip
        previous = tip
    raise AssertionError(f"tip still moving or not at {near} after {timeout} s: {tip_of(link)}")


def click(find, element_id: str) -> None:
    try:
        wait_for(lambda: find(element_id).is_enabled(), 15.0, f"#{element_id} to be enabled")
    except AssertionError as exc:
        raise AssertionError(f"{exc}; the page's log:\n{find('log').text}\nits header: "
                             f"{find('command-result').text}") from None
    find(element_id).click()


def take_control_and_arm(browser, find, link) -> None:
    click(find, "take-control")
    wait_for(lambda: "you drive" in find("control-state").text, 5.0, "control")
    home = browser.driver.find_element("css selector", "[data-op=home][data-method=current]")
    home.click()
    for c in link.controllers:
        wait_for(lambda c=c: link.state(c) == STATE["DISARMED"]
                 and not link.fault_flags(c) & protocol.TDCR_FAULT_NOT_HOMED, 10.0, f"{c.name} homed")
    click(find, "arm")
    for c in link.controllers:
        wait_for(lambda c=c: link.state(c) == STATE["ARMED"], 10.0, f"{c.name} armed")
    wait_for(lambda: browser.driver.execute_script("return tdcr.state.frame.session.active"), 10.0,
             "the page to show the robot armed")


def move_on_page(find, point) -> None:
    for axis, value in zip("xyz", point):
        box = find(f"move-{axis}")
        box.clear()
        box.send_keys(f"{value * 1000:.2f}")
    click(find, "move")


def estop_latency(browser, first_estop: dict[int, float]) -> float:
    """s from the press reaching the page (its input event's time: WebDriver's own click
    takes 0.2-0.8 s to deliver one on a loaded machine, which no user waits for) to the last
    controller's first report of ESTOP at the watching link, on the shared wall clock."""
    pressed = browser.driver.execute_script("return tdcr.stats.estops.at(-1).pressed") / 1000.0
    to_wall = time.time() - time.monotonic()
    return max(first_estop.values()) + to_wall - pressed


def changed_fraction(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.mean(np.any(np.abs(a.astype(int) - b.astype(int)) > 24, axis=2)))


def test_page_shows_the_robot_jogs_it_by_the_step_and_stops_it_within_200_ms(browser, dashboard):
    server, link = dashboard
    find = page(browser, server)
    assert find("robot-name").text == ROBOT
    rows = find("controllers").find_elements("css selector", "tbody tr")
    assert len(rows) == 2 and "DISARMED" in rows[0].text and "NOT_HOMED" in rows[0].text

    # The 3D view is drawn: far from one flat colour.
    before = browser.pixels("scene")
    background = np.array([0xE9, 0xED, 0xF2])
    drawn = np.mean(np.any(np.abs(before.astype(int) - background) > 30, axis=2))
    assert drawn > 0.03, f"only {drawn:.1%} of the canvas differs from the background"
    assert len(np.unique(before.reshape(-1, 3), axis=0)) > 50

    take_control_and_arm(browser, find, link)
    model = KinematicModel(robot_description.load_robot(ROBOT), link.segments)
    bent = model.tip_from_cables(model.cables_from_arcs([Arc(0.22, 1.2, 0.0), Arc(0.22, 1.5, 0.6)]))
    move_on_page(find, bent)
    start = settled_tip(link, near=bent, within=0.0015)
    time.sleep(0.5)
    after_move = browser.pixels("scene")
    assert changed_fraction(before, after_move) > 0.005, "the 3D view did not change when the robot moved"

    # One jog step of 5 mm toward +x moves the sim's tip 5 mm toward +x.
    step = find("step")
    step.clear()
    step.send_keys("5\n")
    wait_for(lambda: abs(browser.driver.execute_script("return tdcr.state.frame.session.steps.translate") - 0.005)
             < 1e-9, 5.0, "the step setting")
    assert browser.driver.execute_script("return tdcr.state.frame.session.active"), \
        browser.driver.execute_script("return tdcr.state.frame.session")
    browser.driver.find_element("css selector", ".jog[data-axis='+x']").click()
    moved = settled_tip(link, near=start + [0.005, 0, 0], within=0.0007) - start
    assert 0.0043 < moved[0] < 0.0057 and abs(moved[1]) < 0.0007 and abs(moved[2]) < 0.0007, moved
    page_tip = np.array(browser.driver.execute_script("return tdcr.state.frame.shape.tip"))
    assert np.linalg.norm(page_tip - tip_of(link)) < 0.001  # the page shows where the sim is

    # The stop button while the robot moves: every controller in ESTOP within 200 ms.
    first_estop: dict[int, float] = {}

    def on_record(record) -> None:
        if getattr(record, "state", None) == STATE["ESTOP"]:
            first_estop.setdefault(record.component_id, record.received)
    link.telemetry.subscribe(on_record)
    click(find, "straight")
    wait_for(lambda: np.linalg.norm(tip_of(link) - start - moved) > 0.003, 10.0, "the move to straight to start")
    find("estop").click()
    wait_for(lambda: len(first_estop) == 2, 3.0, "both controllers in ESTOP")
    latency = estop_latency(browser, first_estop)
    assert latency < 0.200, f"e-stop took {latency * 1000:.0f} ms from the click"
    time.sleep(0.3)  # the actuators coast to a stop (the plant's speed lag) once the outputs are off
    held = tip_of(link)
    time.sleep(0.5)
    assert np.linalg.norm(tip_of(link) - held) < 0.0002  # outputs off: nothing moves on
    wait_for(lambda: "ESTOP" in find("faults").text and "Remedy:" in find("faults").text, 5.0,
             "the e-stop on the page with its remedy")
    link.telemetry.unsubscribe(on_record)
    assert not [e for e in browser.errors()], browser.errors()


def test_space_bar_estops_from_a_watching_page(browser, dashboard):
    server, link = dashboard
    find = page(browser, server)
    assert "nobody drives" in find("control-state").text  # this page only watches
    first_estop: dict[int, float] = {}
    link.telemetry.subscribe(lambda r: getattr(r, "state", None) == STATE["ESTOP"]
                             and first_estop.setdefault(r.component_id, r.received))
    body = find("log")  # any element: the key goes to the page
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.keys import Keys
    ActionChains(browser.driver).move_to_element(body).send_keys(Keys.SPACE).perform()
    wait_for(lambda: len(first_estop) == 2, 3.0, "both controllers in ESTOP")
    latency = estop_latency(browser, first_estop)
    assert latency < 0.200, f"e-stop took {latency * 1000:.0f} ms from the key press"
    assert not browser.errors(), browser.errors()


def test_a_fault_shows_on_the_page_with_its_remedy(browser, dashboard):
    """A homing that cannot finish (HOME_TIMEOUT_S set from the page's parameter table)."""
    server, link = dashboard
    find = page(browser, server)
    click(find, "take-control")
    wait_for(lambda: "you drive" in find("control-state").text, 5.0, "control")
    click(find, "params-read")
    row_of = lambda name: browser.driver.find_element("css selector", f"#params tr[data-name='{name}']")
    wait_for(lambda: browser.driver.find_elements("css selector", "#params tr[data-name='HOME_TIMEOUT_S']"),
             20.0, "the parameter table")

    def set_param(name, value):
        row = row_of(name)
        box = row.find_element("css selector", "input")
        box.clear()
        box.send_keys(value)
        row.find_element("css selector", "button").click()
        wait_for(lambda: row_of(name).find_element("css selector", "td.result").text, 10.0, f"{name} answered")
        return row_of(name).find_element("css selector", "td.result")

    refused = set_param("HOME_TIMEOUT_S", "0.5")  # below the controller's minimum of 1 s
    assert "error" in refused.get_attribute("class") and "not taken" in refused.text, refused.text
    assert link.controllers[0].params.get("HOME_TIMEOUT_S").value == pytest.approx(60.0)
    kept = set_param("HOME_TIMEOUT_S", "1")
    assert "kept" in kept.text
    assert link.controllers[0].params.get("HOME_TIMEOUT_S").value == pytest.approx(1.0)

    browser.driver.find_element("css selector", "[data-op=home][data-method=end-stop]").click()
    first = link.controllers[0]
    wait_for(lambda: link.fault_flags(first) & protocol.TDCR_FAULT_HOMING_FAILED, 15.0, "HOMING_FAILED on the sim")
    assert link.state(first) == STATE["FAULT"]
    remedy = protocol.fault_help(protocol.TDCR_FAULT_HOMING_FAILED).split("Remedy:")[1].strip()
    shown = wait_for(lambda: browser.driver.find_elements("css selector", "#faults .fault[data-fault=HOMING_FAILED]"),
                     5.0, "HOMING_FAILED on the page")[0]
    assert first.name in shown.text and remedy in " ".join(shown.text.split())
    assert not browser.errors(), browser.errors()


def test_api_status_is_what_tdcr_status_json_prints(dashboard):
    server, link = dashboard
    with urllib.request.urlopen(server.url + "api/status", timeout=10) as response:
        page_report = json.load(response)
    cli = subprocess.run([sys.executable, "-m", "tdcr", "status", "--json"], capture_output=True, text=True,
                         timeout=60, env=dict(os.environ))
    assert cli.returncode == 0, cli.stderr
    cli_report = json.loads(cli.stdout)
    assert page_report.keys() == cli_report.keys()
    assert page_report["robot"] == cli_report["robot"] == ROBOT
    assert page_report["tip"] == pytest.approx(cli_report["tip"], abs=1e-4)
    for ours, theirs in zip(page_report["controllers"], cli_report["controllers"], strict=True):
        assert ours.keys() == theirs.keys()
        for key in ("name", "component", "connection", "board", "firmware", "state", "faults"):
            assert ours[key] == theirs[key], key
        assert ours["loop"].keys() == theirs["loop"].keys()
        assert ours["segments"].keys() == theirs["segments"].keys()
        for segment, cable in ours["segments"].items():
            assert cable["length"] == pytest.approx(theirs["segments"][segment]["length"], abs=1e-5)
    assert isinstance(page_report["log"], list)
