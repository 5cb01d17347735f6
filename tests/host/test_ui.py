"""The dashboard's server and backend against a fake controller: one driver, e-stop from anyone, access
checks, cable-space jog modes, parameters, recordings, bad input; and the drawn shapes against FK."""

from __future__ import annotations

import asyncio
import contextlib
import json
import time

import aiohttp
import numpy as np
import pytest
from aiohttp.test_utils import TestServer

from fake_controller import ARMED, DISARMED, ESTOP, FakeController
from tdcr.kinematics import Arc
from tdcr.motion import KinematicModel
from tdcr.robot import load_robot
from tdcr.ui.backend import RobotBackend, ShapeLayout
from tdcr.ui.server import Dashboard

SCALE = 3.0  # the fake's clock, as in the CLI tests


@pytest.fixture
def fake():
    controller = FakeController(time_scale=SCALE).start()
    yield controller
    controller.stop()


@pytest.fixture
def backend(fake, tmp_path):
    b = RobotBackend.open("prototype", [fake.connection], timeout=2.0, record_dir=tmp_path)
    yield b
    b.close()


SCENARIO_TIMEOUT_S = 60.0


def run(scenario) -> None:
    """asyncio.run, bounded: a scenario stuck on an await fails naming the await (the chained
    CancelledError's traceback) instead of hanging the suite. Seen once under load: a scenario
    waited for minutes until a signal woke it."""
    async def bounded():
        await asyncio.wait_for(scenario(), SCENARIO_TIMEOUT_S)
    asyncio.run(bounded())


@contextlib.asynccontextmanager
async def served(backend, **options):
    dashboard = Dashboard(backend, **options)
    server = TestServer(dashboard.app, host="127.0.0.1", port=0)
    await server.start_server()
    dashboard.port = server.port
    try:
        async with aiohttp.ClientSession(cookie_jar=aiohttp.CookieJar(unsafe=True)) as session:  # IP hosts
            yield dashboard, server, session
    finally:
        await server.close()


async def receive(ws, accept, timeout: float = 10.0):
    """The next message `accept` takes (messages before it are dropped)."""
    deadline = time.monotonic() + timeout
    while True:
        msg = await asyncio.wait_for(ws.receive(), max(deadline - time.monotonic(), 0.01))
        assert msg.type == aiohttp.WSMsgType.TEXT, msg
        data = json.loads(msg.data)
        if accept(data):
            return data


async def command(ws, op, ident, timeout=10.0, **args):
    await ws.send_json({"type": "command", "id": ident, "op": op, "args": args})
    return await receive(ws, lambda m: m.get("type") == "result" and m.get("id") == ident, timeout)


def homed(backend) -> bool:
    """The dashboard's link has seen the end of homing (the fake's own flag clears earlier)."""
    return all(not backend.link.fault_flags(c) for c in backend.link.controllers)


async def wait_until(predicate, timeout: float, what: str):
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        await asyncio.sleep(0.02)


def test_one_page_drives_the_others_watch_and_anyone_stops(backend, fake):
    async def scenario():
        async with served(backend) as (_, server, session):
            a = await session.ws_connect(server.make_url("/ws"))
            b = await session.ws_connect(server.make_url("/ws"))
            hello = await receive(b, lambda m: m["type"] == "hello")
            assert hello["description"]["robot"] == "prototype"
            assert "Remedy:" in hello["description"]["faults"]["WATCHDOG_EXPIRED"]
            frame = await receive(b, lambda m: m["type"] == "telemetry")
            assert frame["controllers"][0]["faults"] == ["NOT_HOMED"] and len(frame["shape"]["tendons"]) == 3

            refused = await command(a, "home", 1)
            assert not refused["ok"] and "take control first" in refused["message"]
            await a.send_json({"type": "take"})
            control = await receive(b, lambda m: m["type"] == "control" and m["driver"] is not None)
            assert not control["driving"] and control["driver"]["label"].startswith("browser 1")
            await b.send_json({"type": "take"})  # taken already: b stays a watcher
            refused = await command(b, "home", 2)
            assert not refused["ok"] and "browser 1" in refused["message"] and "drives" in refused["message"]
            assert fake.state == DISARMED and fake.faults  # b moved nothing

            # Declaring this pose home on a real board needs the user's word (the page asks).
            unconfirmed = await command(a, "home", 30, method="current")
            assert not unconfirmed["ok"] and "straight" in unconfirmed["message"], unconfirmed
            assert (await command(a, "home", 3, method="current", straight=True))["ok"]
            await wait_until(lambda: homed(backend), 5.0, "homing")
            armed = await command(a, "arm", 4)
            assert armed["ok"], armed["message"]
            await wait_until(lambda: fake.state == ARMED, 5.0, "armed")
            # a watcher's e-stop is obeyed
            await b.send_json({"type": "estop", "id": 5})
            result = await receive(b, lambda m: m.get("type") == "result" and m.get("id") == 5)
            assert result["ok"] and fake.state == ESTOP
            await a.close()
            await b.close()
    run(scenario)


def test_a_driver_leaving_disarms_the_robot(backend, fake):
    async def scenario():
        async with served(backend) as (dashboard, server, session):
            a = await session.ws_connect(server.make_url("/ws"))
            await a.send_json({"type": "take"})
            await receive(a, lambda m: m["type"] == "control" and m["driving"])
            assert (await command(a, "home", 1, method="current", straight=True))["ok"]
            await wait_until(lambda: homed(backend), 5.0, "homing")
            assert (await command(a, "arm", 2))["ok"]
            await wait_until(lambda: fake.state == ARMED, 5.0, "armed")
            await a.close()
            try:
                await wait_until(lambda: fake.state == DISARMED, 5.0, "disarmed after the driver left")
            except AssertionError:
                raise AssertionError([e["text"] for e in backend.log_since(0)]) from None
            assert dashboard.driver is None
    run(scenario)


def test_post_estop_and_api_status(backend, fake):
    async def scenario():
        async with served(backend) as (_, server, session):
            async with session.get(server.make_url("/api/status")) as response:
                report = await response.json()
            assert report["robot"] == "prototype" and report["controllers"][0]["faults"] == ["NOT_HOMED"]
            assert set(report) >= {"robot", "controllers", "tip", "log"}
            async with session.post(server.make_url("/api/estop")) as response:
                assert response.status == 200 and (await response.json())["ok"]
            assert fake.state == ESTOP
    run(scenario)


def test_pages_from_other_sites_and_hosts_are_refused_and_a_remote_bind_needs_the_token(backend):
    async def scenario():
        async with served(backend) as (_, server, session):
            url = server.make_url("/")
            async with session.get(url, headers={"Host": f"evil.example:{server.port}"}) as response:
                assert response.status == 403 and "loopback" in await response.text()
            with pytest.raises(aiohttp.WSServerHandshakeError) as refused:
                await session.ws_connect(server.make_url("/ws"), headers={"Origin": "http://evil.example"})
            assert refused.value.status == 403
            async with session.get(url) as response:
                assert response.status == 200 and "STOP" in await response.text()
        # bound to a non-loopback address (a documentation one: only the policy is used here)
        async with served(backend, host="192.0.2.10") as (dashboard, server, session):
            assert dashboard.token and "?token=" in dashboard.address()
            async with session.get(server.make_url("/api/snapshot")) as response:
                assert response.status == 403 and "token" in await response.text()
            async with session.get(server.make_url("/").with_query(token="wrong-token-xx")) as response:
                assert response.status == 403
            async with session.get(server.make_url("/").with_query(token=dashboard.token)) as response:
                assert response.status == 200
            async with session.get(server.make_url("/api/snapshot")) as response:  # the cookie now
                assert response.status == 200
    run(scenario)


def test_actuator_jogs_move_the_cables_by_the_step_and_tilt_needs_two_segments(backend, fake):
    async def scenario():
        async with served(backend) as (_, server, session):
            a = await session.ws_connect(server.make_url("/ws"))
            await a.send_json({"type": "take"})
            await receive(a, lambda m: m["type"] == "control" and m["driving"])
            assert (await command(a, "home", 1, method="current", straight=True))["ok"]
            await wait_until(lambda: homed(backend), 5.0, "homing")
            assert (await command(a, "arm", 2))["ok"]
            await wait_until(lambda: fake.state == ARMED, 5.0, "armed")
            start = np.array(fake.segments[0].lengths)
            assert (await command(a, "jog_settings", 3, mode="actuator", step=0.002, actuator=1))["ok"]
            assert (await command(a, "jog", 4, axis="+"))["ok"]
            goal = start + [0, 0.002, 0]
            await wait_until(lambda: np.allclose(fake.segments[0].lengths, goal, atol=2e-5), 10.0,
                             "actuator 1 two mm longer")
            # Tilt holds the position: a 1-segment robot has no freedom left for it, and says so.
            refused = await command(a, "jog_settings", 5, mode="tilt", step=0.05)
            assert not refused["ok"] and "needs 2 segments" in refused["message"], refused
            # bad input: each a clear refusal, nothing moves
            for op, args, words in [("jog", {"axis": "+q"}, "jog axis"),
                                    ("jog_settings", {"step": 1.0}, "outside"),
                                    ("jog_settings", {"mode": "fly"}, "jog mode"),
                                    ("move", {"position": ["a", 0, 0]}, "expected 3 numbers"),
                                    ("move", {"position": [0, 0]}, "expected 3"),
                                    ("launch", {}, "unknown command")]:
                result = await command(a, op, 10, **args)
                assert not result["ok"] and words in result["message"], (op, result)
            await a.send_str("{not json")
            result = await receive(a, lambda m: m.get("type") == "result")
            assert not result["ok"] and "malformed" in result["message"]
            await a.close()
    run(scenario)


def test_parameters_are_written_with_the_controllers_answer_and_recordings_give_eq8(backend, fake):
    async def scenario():
        async with served(backend) as (_, server, session):
            a = await session.ws_connect(server.make_url("/ws"))
            await a.send_json({"type": "take"})
            await receive(a, lambda m: m["type"] == "control" and m["driving"])
            listed = await command(a, "params_list", 1, controller=0)
            assert listed["ok"] and "PID_KP" in {p["name"] for p in listed["data"]}
            refused = await command(a, "param_set", 2, controller=0, name="PID_KP", value="500")
            assert not refused["ok"] and "not taken" in refused["message"]  # the fake keeps at most 100
            kept = await command(a, "param_set", 3, controller=0, name="PID_KP", value="2.5")
            assert kept["ok"] and kept["data"]["value"] == pytest.approx(2.5)
            bad = await command(a, "param_set", 4, controller=0, name="PID_KP", value="fast")
            assert not bad["ok"] and "not a number" in bad["message"]

            assert (await command(a, "record_start", 5))["ok"]
            await asyncio.sleep(1.0)
            stopped = await command(a, "record_stop", 6)
            assert stopped["ok"] and "rows written" in stopped["message"]
            result = await command(a, "recording", 7)
            assert result["ok"] and result["data"]["rmse"]["n"] > 5 and result["data"]["rmse"]["total"] < 1e-3
            async with session.get(server.make_url("/api/recording/plot.png")) as response:
                assert response.status == 200 and response.content_type == "image/png"
                assert (await response.read())[:8] == b"\x89PNG\r\n\x1a\n"
            await a.close()
    run(scenario)


@pytest.mark.parametrize("name", ["prototype", "extended"])
def test_drawn_shape_is_the_fk_shape_and_each_tendon_is_as_long_as_its_cable(name):
    robot = load_robot(name)
    model = KinematicModel(robot)
    backend = RobotBackend.__new__(RobotBackend)  # only the geometry: no link
    backend.robot, backend.model, backend._shape_cache = robot, model, {}
    backend._layout = ShapeLayout(robot)
    import itertools
    backend._shape_keys = itertools.count()
    arcs = [Arc(0.22, 3.0, 0.5), Arc(0.22, 4.0, 2.0)][:len(robot.segments)]
    cables = model.cables_from_arcs(arcs)
    shape = backend.shape(cables)
    assert np.allclose(shape["tip"], model.tip_from_cables(cables), atol=2e-5)
    # The n-section model: a tendon runs straight from disk to disk, so its polyline is its length.
    for i, points in enumerate(shape["tendons"]):
        length = np.linalg.norm(np.diff(np.array(points), axis=0), axis=1).sum()
        assert length == pytest.approx(cables[i], abs=5e-5)
    for segment, seg in zip(shape["segments"], robot.segments):
        assert len(segment["disks"]) == seg.sections + 1
        normals = np.array(segment["disks"])[:, 3:]
        assert np.allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-4)
    assert backend.shape(cables) is shape  # cached: the page is told nothing changed


def test_the_broadcaster_ends_when_cancelled_just_as_telemetry_arrives(backend):
    """Cancelled in the same loop turn as a telemetry wake-up (constant while a robot streams),
    the broadcast task must still end: with asyncio.wait_for on Python 3.11 it swallowed the
    cancellation and the dashboard's shutdown waited for it forever."""
    async def scenario():
        dashboard = Dashboard(backend)
        await dashboard._start_tasks(None)
        await asyncio.sleep(0.05)  # the broadcaster is waiting for telemetry
        (task,) = dashboard._tasks
        dashboard._telemetry.set()
        task.cancel()
        done, _ = await asyncio.wait([task], timeout=2.0)
        assert task in done and task.cancelled(), "the broadcaster kept running after its cancellation"
        await dashboard._stop_tasks(None)
    run(scenario)
