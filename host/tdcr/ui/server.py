"""`tdcr ui`'s web server (aiohttp): the page, WebSocket telemetry and commands, GET /api/status.

Why aiohttp: one well-kept package is the HTTP server, the WebSocket server and the static file
server, running on the asyncio loop it creates itself (no ASGI server beside it), and its client
lets scripts and the benchmark talk to the dashboard too.

One process holds the one link to the robot (the host's one-commander rule: the firmware takes
commands from one host, and this server is that host). Any number of browsers watch; one at a
time drives, the first to take control; the others see who drives and can take over only once
it lets go or leaves. The e-stop is obeyed from anyone, always (design.md section 7.6).

Access: bound to the loopback address by default, where requests must name a loopback Host (no
DNS rebinding) and WebSockets must come from the page's own origin (no other site's script can
drive the robot through a visitor's browser). Bound to any other address, every request needs
the token printed with the address (a cookie keeps it after the first page load).
"""

from __future__ import annotations

import asyncio
import contextlib
import hmac
import ipaddress
import itertools
import json
import pathlib
import re
import secrets
import signal
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

from aiohttp import WSMsgType, web

from tdcr.errors import TdcrError, UsageError
from tdcr.ui import DEFAULT_PORT
from tdcr.ui.backend import RobotBackend

HERE = pathlib.Path(__file__).resolve().parent
STATIC = HERE / "static"
THREE = HERE / "web" / "node_modules" / "three"
TOKEN_COOKIE = "tdcr_token"
MIN_RATE_HZ, MAX_RATE_HZ = 1.0, 60.0
WS_HEARTBEAT_S = 30.0
IDLE_FRAME_S = 0.5  # a frame at least this often, so the page sees a silent robot go silent
# Commands only the driving browser may send; the rest (reading) anyone may.
READ_ONLY = {"params_list", "recording"}
# Commands that can take seconds (parameter exchanges, a plot): beside the robot commands, so a
# jog is never queued behind them. Robot commands run one at a time, in the order they came.
SLOW = {"params_list", "param_set", "params_save", "recording"}


class UiError(TdcrError):
    """The dashboard cannot start (port in use, three.js missing, a bad --host)."""


@dataclass(eq=False)
class Client:
    ws: web.WebSocketResponse
    number: int
    label: str
    wake: asyncio.Event = field(default_factory=asyncio.Event)
    frame: str | None = None
    outbox: list[str] = field(default_factory=list)
    log_seq: int = 0


def _browser_name(user_agent: str) -> str:
    for name in ("Edg", "Firefox", "Chrome", "Safari"):
        match = re.search(rf"{name}/(\d+)", user_agent)
        if match:
            return f"{'Edge' if name == 'Edg' else name} {match.group(1)}"
    return user_agent.split(" ")[0][:30] or "unknown client"


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


class Dashboard:
    """The aiohttp application around one RobotBackend."""

    def __init__(self, backend: RobotBackend, host: str = "127.0.0.1", rate_hz: float = 30.0,
                 token: str | None = None):
        if not MIN_RATE_HZ <= rate_hz <= MAX_RATE_HZ:
            raise UsageError(f"--rate {rate_hz:g}: between {MIN_RATE_HZ:g} and {MAX_RATE_HZ:g} Hz")
        self.backend = backend
        self.host = host
        self.loopback = is_loopback(host)
        self.token = token if token is not None else (None if self.loopback else secrets.token_urlsafe(18))
        self.rate_hz = rate_hz
        self.port = 0
        self.clients: set[Client] = set()
        self.driver: Client | None = None
        self._numbers = itertools.count(1)
        self._commands = ThreadPoolExecutor(max_workers=1, thread_name_prefix="ui-command")
        self._slow = ThreadPoolExecutor(max_workers=2, thread_name_prefix="ui-slow")
        self._stops = ThreadPoolExecutor(max_workers=2, thread_name_prefix="ui-estop")
        self._loop: asyncio.AbstractEventLoop | None = None
        self._telemetry = asyncio.Event()
        self._pending = False
        self._tasks: list[asyncio.Task] = []
        self._workspace: list | None = None
        self._plot: tuple[str, float, bytes] | None = None
        self.frames_sent = 0
        self.app = self._make_app()

    # -- application ------------------------------------------------------------------------------
    def _make_app(self) -> web.Application:
        if not (THREE / "build" / "three.module.js").is_file():
            raise UiError(f"three.js is not installed in {THREE.parent}: run `make ui-deps` "
                          f"(npm ci in host/tdcr/ui/web; the page is served offline, never from a CDN)")
        app = web.Application(middlewares=[self._guard])
        app.router.add_get("/", self._index)
        app.router.add_get("/ws", self._websocket)
        app.router.add_get("/api/status", self._api_status)
        app.router.add_get("/api/snapshot", self._api_snapshot)
        app.router.add_get("/api/description", self._api_description)
        app.router.add_post("/api/estop", self._api_estop)
        app.router.add_get("/api/workspace", self._api_workspace)
        app.router.add_get("/api/recording", self._api_recording)
        app.router.add_get("/api/recording/plot.png", self._api_recording_plot)
        app.router.add_static("/static", STATIC)
        app.router.add_static("/vendor/three/build", THREE / "build")
        app.router.add_static("/vendor/three/examples/jsm", THREE / "examples" / "jsm")
        app.on_startup.append(self._start_tasks)
        app.on_shutdown.append(self._close_clients)
        app.on_cleanup.append(self._stop_tasks)
        return app

    @web.middleware
    async def _guard(self, request: web.Request, handler):
        if self.loopback:
            name = request.host.rsplit(":", 1)[0].strip("[]") if request.host else ""
            if not is_loopback(name):
                raise web.HTTPForbidden(text=f"this dashboard answers only to a loopback address, not "
                                             f"{request.host!r}: open http://127.0.0.1:{self.port}/")
        if self.token is not None:
            given = request.query.get("token") or request.cookies.get(TOKEN_COOKIE) or ""
            if not hmac.compare_digest(given.encode(), self.token.encode()):
                raise web.HTTPForbidden(text="a token is needed: open the address `tdcr ui` printed "
                                             "(it ends in ?token=...)")
        response = await handler(request)
        if self.token is not None and request.query.get("token") and isinstance(response, web.StreamResponse):
            response.set_cookie(TOKEN_COOKIE, self.token, httponly=True, samesite="Strict")
        if request.path.startswith(("/static", "/api")) or request.path == "/":
            response.headers["Cache-Control"] = "no-cache"
        return response

    async def _index(self, request: web.Request) -> web.StreamResponse:
        return web.FileResponse(STATIC / "index.html")

    # -- the robot's state, pushed ------------------------------------------------------------------
    async def _start_tasks(self, app) -> None:
        self._loop = asyncio.get_running_loop()
        self.backend.listeners.append(self._on_telemetry)
        self._tasks.append(asyncio.create_task(self._broadcast(), name="ui-broadcast"))

    async def _stop_tasks(self, app) -> None:
        with contextlib.suppress(ValueError):
            self.backend.listeners.remove(self._on_telemetry)
        for task in self._tasks:
            task.cancel()
        # Bounded: a task that lost its cancellation must not hold the shutdown forever.
        if self._tasks:
            await asyncio.wait(self._tasks, timeout=2.0)
        for pool in (self._commands, self._slow, self._stops):
            pool.shutdown(wait=False)

    async def _close_clients(self, app) -> None:
        """Close every page's socket at once; a page too busy to answer is not waited for."""
        closing = [asyncio.create_task(client.ws.close()) for client in list(self.clients)]
        if closing:
            await asyncio.wait(closing, timeout=2.0)

    def _on_telemetry(self) -> None:
        """A cable state arrived (a link receive thread): wake the broadcaster once."""
        if not self._pending and self._loop is not None:
            self._pending = True
            self._loop.call_soon_threadsafe(self._telemetry.set)

    async def _broadcast(self) -> None:
        """A frame to every client on new telemetry, at most rate_hz of them per second."""
        period = 1.0 / self.rate_hz
        due = 0.0  # frames keep to a grid of `period`, so rate_hz of them come per second
        while True:
            # asyncio.timeout, not wait_for: Python 3.11's wait_for returns normally when it is
            # cancelled just as its timeout expires, and this loop then never ended (the
            # dashboard's shutdown waited for it forever; seen in the host tests under load).
            with contextlib.suppress(TimeoutError):
                async with asyncio.timeout(IDLE_FRAME_S):
                    await self._telemetry.wait()
            wait = due - time.monotonic()
            if wait > 0:
                await asyncio.sleep(wait)
            self._telemetry.clear()
            self._pending = False
            if not self.clients:
                continue
            now = time.monotonic()
            due = max(due + period, now - period / 2)
            frame = self.backend.snapshot()
            frame["type"] = "telemetry"
            frame["sent"] = time.time()
            text = json.dumps(frame, separators=(",", ":"))
            self.frames_sent += 1
            for client in self.clients:
                client.frame = text  # a slow client skips frames, it never queues them
                client.wake.set()

    async def _sender(self, client: Client) -> None:
        while not client.ws.closed:
            await client.wake.wait()
            client.wake.clear()
            messages, client.outbox = client.outbox, []
            log = self.backend.log_since(client.log_seq)
            if log:
                client.log_seq = log[-1]["seq"]
                messages.append(json.dumps({"type": "log", "entries": log}))
            if client.frame is not None:
                messages.append(client.frame)
                client.frame = None
            for text in messages:
                await client.ws.send_str(text)

    def _send(self, client: Client, message: dict) -> None:
        client.outbox.append(json.dumps(message))
        client.wake.set()

    def _control_message(self, client: Client) -> dict:
        driver = self.driver
        return {"type": "control", "you": client.number, "driver": None if driver is None else
                {"number": driver.number, "label": driver.label}, "driving": driver is client,
                "watchers": len(self.clients)}

    def _announce_control(self) -> None:
        for client in self.clients:
            self._send(client, self._control_message(client))

    # -- WebSocket ------------------------------------------------------------------------------------
    async def _websocket(self, request: web.Request) -> web.WebSocketResponse:
        origin = request.headers.get("Origin")
        if origin is not None and origin not in (f"http://{request.host}", f"https://{request.host}"):
            raise web.HTTPForbidden(text=f"WebSocket from another site ({origin}) refused")
        # The ping only finds pages whose connection died without closing (a network cut: a closed
        # tab closes its socket at once). A loaded machine can delay a pong by seconds, and a
        # driver's page taken for dead is disarmed: so a long one.
        ws = web.WebSocketResponse(heartbeat=WS_HEARTBEAT_S, max_msg_size=64 * 1024)
        await ws.prepare(request)
        number = next(self._numbers)
        client = Client(ws, number, f"browser {number} ({request.remote}, "
                                    f"{_browser_name(request.headers.get('User-Agent', ''))})")
        client.log_seq = max(0, self.backend.log_since(0)[-1]["seq"] - 50) if self.backend.log_since(0) else 0
        self.clients.add(client)
        sender = asyncio.create_task(self._sender(client))
        self._send(client, {"type": "hello", "you": number, "description": self.backend.description(),
                            "rate_hz": self.rate_hz})
        self._announce_control()
        try:
            async for msg in ws:
                if msg.type != WSMsgType.TEXT:
                    continue
                try:
                    request_message = json.loads(msg.data)
                    if not isinstance(request_message, dict):
                        raise ValueError("not an object")
                except ValueError:
                    self._send(client, {"type": "result", "id": None, "ok": False,
                                        "message": "malformed message (expected a JSON object)"})
                    continue
                await self._handle(client, request_message)
        finally:
            self.clients.discard(client)
            sender.cancel()
            if self.driver is client:
                self.driver = None
                await self._release_robot(f"{client.label} left while driving")
            self._announce_control()
        return ws

    async def _release_robot(self, why: str) -> None:
        """Nobody drives any more: an armed robot is disarmed (nobody would be there to stop a jog)."""
        session = self.backend.session
        if session is not None and session.active:
            self.backend.say(f"{why}: disarming")
            # Shielded: aiohttp may cancel the handler of a page that went away, and the disarm
            # must happen all the same.
            done = self._loop.run_in_executor(self._commands, self.backend.disarm)
            try:
                await asyncio.shield(done)
            except Exception as exc:  # reported, never raised into the connection's teardown
                self.backend.say(f"disarming failed: {exc}")

    async def _handle(self, client: Client, message: dict) -> None:
        """One message from a page. E-stops and commands run as tasks of their own, so that this
        client's next message (an e-stop after a slow command) is read at once."""
        kind = message.get("type")
        if kind == "estop":
            self._spawn(self._estop_reply(client, message.get("id"), time.monotonic()))
        elif kind == "take":
            if self.driver is None:
                self.driver = client
                self.backend.say(f"{client.label} drives")
            self._announce_control()
        elif kind == "release":
            if self.driver is client:
                self.driver = None
                self.backend.say(f"{client.label} let go of control")
                await self._release_robot(f"{client.label} let go")
            self._announce_control()
        elif kind == "command":
            self._spawn(self._command(client, message))
        else:
            self._send(client, {"type": "result", "id": message.get("id"), "ok": False,
                                "message": f"unknown message type {kind!r}"})

    def _spawn(self, coroutine) -> None:
        task = asyncio.create_task(coroutine)
        self._tasks.append(task)
        task.add_done_callback(lambda t: t in self._tasks and self._tasks.remove(t))

    async def _estop_reply(self, client: Client, ident, received: float) -> None:
        problems = await self.estop(client.label, received)
        self._send(client, {"type": "result", "id": ident, "op": "estop", "ok": not problems,
                            "message": "e-stopped" if not problems else "; ".join(problems)})

    async def estop(self, who: str, received: float | None = None) -> list[str]:
        received = time.monotonic() if received is None else received
        sent = []

        def stop() -> list[str]:
            sent.append(time.monotonic())
            return self.backend.estop()
        problems = await self._loop.run_in_executor(self._stops, stop)
        self.backend.say(f"E-STOP from {who}: sent {(sent[0] - received) * 1000:.0f} ms after the request "
                         f"arrived, confirmed {(time.monotonic() - sent[0]) * 1000:.0f} ms later"
                         + (f"; {'; '.join(problems)}" if problems else ""))
        return problems

    def _operation(self, op: str, args: dict):
        """The backend call for one page command (a callable for the executor)."""
        b = self.backend

        def number(name, scale=1.0):
            value = args.get(name)
            if value is None:
                return None
            try:
                return float(value) * scale
            except (TypeError, ValueError):
                raise UsageError(f"{name}: {value!r} is not a number") from None

        table = {
            "home": lambda: b.home(str(args.get("method", "end-stop")), straight=args.get("straight") is True),
            "arm": b.arm,
            "disarm": b.disarm,
            "clear": b.clear_faults,
            "jog_settings": lambda: b.jog_settings(
                mode=args.get("mode"), step=number("step"), speed=number("speed"),
                actuator=None if args.get("actuator") is None else int(args["actuator"])),
            "jog": lambda: b.jog_step(str(args.get("axis"))),
            "straight": b.straight,
            "move": lambda: b.move_to(args.get("position")),
            "params_list": lambda: b.params_list(int(args.get("controller", 0))),
            "param_set": lambda: b.param_set(int(args.get("controller", 0)), str(args.get("name")),
                                             str(args.get("value"))),
            "params_save": lambda: b.params_save(int(args.get("controller", 0))),
            "record_start": b.record_start,
            "record_stop": b.record_stop,
            "recording": b.recording_result,
        }
        if op not in table:
            raise UsageError(f"unknown command {op!r}")
        return table[op]

    async def _command(self, client: Client, message: dict) -> None:
        op, ident = str(message.get("op")), message.get("id")
        args = message.get("args") or {}
        reply = {"type": "result", "id": ident, "op": op}
        if op not in READ_ONLY and self.driver is not client:
            who = "nobody drives: take control first" if self.driver is None else \
                f"{self.driver.label} drives; you can take control when it lets go"
            self._send(client, {**reply, "ok": False, "message": f"refused: {who}"})
            return
        try:
            if not isinstance(args, dict):
                raise UsageError("args must be an object")
            call = self._operation(op, args)
            data = await self._loop.run_in_executor(self._slow if op in SLOW else self._commands, call)
            self._send(client, {**reply, "ok": True, "message": data if isinstance(data, str) else "",
                                "data": None if isinstance(data, str) else data})
        except (TdcrError, ValueError, TypeError) as exc:
            self._send(client, {**reply, "ok": False, "message": str(exc)})

    # -- HTTP API --------------------------------------------------------------------------------------
    async def _api_status(self, request: web.Request) -> web.Response:
        """What `tdcr status --json` prints."""
        report = await self._loop.run_in_executor(self._slow, self.backend.status_report)
        return web.json_response(report, dumps=lambda r: json.dumps(r, indent=2))

    async def _api_snapshot(self, request: web.Request) -> web.Response:
        return web.json_response(self.backend.snapshot())

    async def _api_description(self, request: web.Request) -> web.Response:
        return web.json_response(self.backend.description())

    async def _api_estop(self, request: web.Request) -> web.Response:
        problems = await self.estop(f"{request.remote} (POST /api/estop)")
        return web.json_response({"ok": not problems, "problems": problems},
                                 status=200 if not problems else 502)

    async def _api_workspace(self, request: web.Request) -> web.Response:
        if self._workspace is None:
            self._workspace = await self._loop.run_in_executor(self._slow, self.backend.workspace)
        return web.json_response({"points": self._workspace})

    async def _api_recording(self, request: web.Request) -> web.Response:
        try:
            result = await self._loop.run_in_executor(self._slow, self.backend.recording_result)
        except TdcrError as exc:
            return web.json_response({"error": str(exc)}, status=404)
        return web.json_response(result)

    async def _api_recording_plot(self, request: web.Request) -> web.Response:
        """The plot `tdcr validate --plot` draws for the last recording (cached per file version)."""
        path = self.backend.last_recording
        if path is None:
            raise web.HTTPNotFound(text="no recording yet")
        stamp = path.stat().st_mtime
        if self._plot is None or self._plot[:2] != (str(path), stamp):
            with tempfile.TemporaryDirectory() as folder:
                png = pathlib.Path(folder) / "plot.png"
                try:
                    await self._loop.run_in_executor(self._slow, self.backend.recording_result, png)
                except TdcrError as exc:
                    raise web.HTTPNotFound(text=str(exc)) from None
                self._plot = (str(path), stamp, png.read_bytes())
        return web.Response(body=self._plot[2], content_type="image/png")

    # -- running ---------------------------------------------------------------------------------------
    def address(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        url = f"http://{host}:{self.port}/"
        return url + (f"?token={self.token}" if self.token else "")


async def _serve(dashboard: Dashboard, port: int, open_browser: bool, ready=None) -> None:
    runner = web.AppRunner(dashboard.app, access_log=None, handle_signals=False, shutdown_timeout=3.0)
    await runner.setup()
    site = web.TCPSite(runner, dashboard.host, port)
    try:
        await site.start()
    except OSError as exc:
        await runner.cleanup()
        raise UiError(f"cannot listen on {dashboard.host}:{port}: {exc.strerror or exc} "
                      f"(another `tdcr ui` running? pick another --port)") from None
    dashboard.port = site._server.sockets[0].getsockname()[1]
    url = dashboard.address()
    print(f"tdcr ui: serving {url}  (Ctrl-C stops it and disarms the robot)", flush=True)
    if not dashboard.loopback:
        print("tdcr ui: bound to a non-loopback address: anyone with the token can drive the robot",
              flush=True)
    if open_browser:
        import webbrowser
        with contextlib.suppress(Exception):
            webbrowser.open(url)
    if ready is not None:
        ready(dashboard)
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        with contextlib.suppress(NotImplementedError, RuntimeError, ValueError):
            loop.add_signal_handler(sig, stop.set)
    try:
        await stop.wait()
        print("tdcr ui: stopping", flush=True)
    finally:
        for sig in (signal.SIGINT, signal.SIGTERM):
            with contextlib.suppress(NotImplementedError, RuntimeError, ValueError):
                loop.remove_signal_handler(sig)
        await runner.cleanup()


def serve(robot: str | None = None, connect: list[str] | None = None, timeout: float = 5.0,
          host: str = "127.0.0.1", port: int = DEFAULT_PORT, token: str | None = None,
          open_browser: bool = True, rate_hz: float = 30.0, record_dir: str = ".",
          telemetry_hz: float | None = 30.0, ready=None) -> int:
    """Connect to the robot, serve the dashboard until SIGINT/SIGTERM, then disarm and close."""
    if not is_loopback(host) and token is not None and len(token) < 12:
        raise UsageError("--token must be at least 12 characters")
    backend = RobotBackend.open(robot, connect, timeout=timeout, record_dir=record_dir,
                                telemetry_hz=telemetry_hz)
    try:
        dashboard = Dashboard(backend, host=host, rate_hz=rate_hz, token=token)
        asyncio.run(_serve(dashboard, port, open_browser, ready))
    finally:
        backend.close()
    print("tdcr ui: stopped (the controllers are disarmed)", flush=True)
    return 0
