"""The console's HTTP/JSON API, its page and the WebSocket push (aiohttp), run on an event loop of its own thread."""

import asyncio
import json
import pathlib
import secrets
import socket
import threading

from aiohttp import WSMsgType, web

from operator_console import runs
from operator_console.access import origin_ok, token_ok
from operator_console.manual import ApiError

STATIC = pathlib.Path(__file__).resolve().parent / "static"
CLIENT_COOKIE = "console_client"
STOP_TIMEOUT_S = 5.0         # a STOP's answer; asked again each STOP_ASK_AGAIN_S until then (a second AB is harmless)
STOP_ASK_AGAIN_S = 1.0
TOKEN_COOKIE = "console_token"


def _json(data, status=200):
    return web.json_response(data, status=status, dumps=lambda d: json.dumps(d, allow_nan=False))


def _client(request):
    return request.cookies.get(CLIENT_COOKIE) or request.headers.get("X-Console-Client") or \
        f"script@{request.remote}"


async def _body(request):
    if not request.can_read_body:
        return {}
    try:
        return await request.json()
    except (ValueError, UnicodeDecodeError):
        raise ApiError(400, "bad_request", "the body is not valid JSON") from None


class ConsoleServer:
    """Routes to a backend (the node) that does the ROS side; blocking backend calls run off the event loop.

    backend: state (ConsoleState of the shown rig), control (access.Control), output_root, api_doc (path or
    None), and stop_async(body) -> (node.StopCall, rig), stop_answer(call, rig), stop(), home(body), move(body),
    rotate(body), procedures(), validate(body), start_run(body), cancel_run(body), rig_list(), show_rig(body),
    each returning JSON data or raising ApiError.
    """

    def __init__(self, backend, bind="127.0.0.1", port=8080, token=None, push_rate_hz=20.0):
        self.backend = backend
        self.bind, self.port, self.token = bind, port, token
        self.push_period = 1.0 / push_rate_hz
        self.sockets = {}            # WebSocketResponse -> client id
        self.url = None
        self._loop = None
        self._thread = None
        self._ready = threading.Event()
        self._runner = None
        self._error = None

    # ---- middleware -------------------------------------------------------------------------------

    @web.middleware
    async def _guard(self, request, handler):
        try:
            if self.token is not None and request.path != "/login" and not token_ok(
                    self.token, request.headers.get("Authorization"), request.cookies.get(TOKEN_COOKIE)):
                raise ApiError(401, "unauthorized", "this console needs its token: Authorization: Bearer <token>, "
                                                    "or open /login?token=<token> once")
            changes = request.method in ("POST", "DELETE", "PUT", "PATCH")
            if (changes or request.path == "/ws") and not origin_ok(request.headers.get("Origin"), request.host,
                                                                     request.scheme):
                raise ApiError(403, "foreign_origin", f"requests from {request.headers.get('Origin')} are refused")
            if changes and request.content_type != "application/json":
                raise ApiError(415, "json_only", "state changes take a JSON body (Content-Type: application/json)")
            return await handler(request)
        except ApiError as exc:
            return _json(exc.body(), exc.status)
        except web.HTTPException as exc:
            if exc.status < 400:
                raise
            return _json({"error": exc.reason.lower().replace(" ", "_"), "detail": f"{request.method} {request.path}: "
                          f"{exc.reason}"}, exc.status)
        except Exception as exc:  # never a stack trace to the client; the node's log has it
            self.backend.log_error(f"{request.method} {request.path}: {exc!r}")
            return _json({"error": "internal", "detail": f"{type(exc).__name__}: {exc}".splitlines()[0]}, 500)

    # ---- routes -----------------------------------------------------------------------------------

    def _app(self):
        app = web.Application(middlewares=[self._guard], client_max_size=256 * 1024)
        r = app.router
        r.add_get("/", self.index)
        r.add_get("/login", self.login)
        r.add_get("/api", self.api_doc)
        r.add_get("/api/state", self.get_state)
        r.add_get("/api/rigs", self.get_rigs)
        r.add_post("/api/rigs/shown", self.call("show_rig"))
        r.add_post("/api/stop", self.stop)
        r.add_post("/api/table/home", self.call("home"))
        r.add_post("/api/table/move", self.call("move"))
        r.add_post("/api/table/rotate", self.call("rotate"))
        r.add_get("/api/procedures", self.procedures)
        r.add_post("/api/procedures/validate", self.validate)
        r.add_post("/api/runs", self.call("start_run"))
        r.add_delete("/api/runs/current", self.call("cancel_run"))
        r.add_get("/api/runs", self.history)
        r.add_post("/api/control", self.take_control)
        r.add_delete("/api/control", self.release_control)
        r.add_get("/runs/{name}/{file}", self.run_file)
        r.add_get("/ws", self.websocket)
        r.add_static("/static", STATIC, follow_symlinks=False)
        return app

    async def index(self, request):
        response = web.FileResponse(STATIC / "index.html", headers={"Cache-Control": "no-store"})
        if CLIENT_COOKIE not in request.cookies:
            response.set_cookie(CLIENT_COOKIE, secrets.token_hex(8), httponly=True, samesite="Strict")
        return response

    async def login(self, request):
        if self.token is None or not token_ok(self.token, None, request.query.get("token")):
            raise ApiError(401, "unauthorized", "wrong or missing token")
        response = web.HTTPFound("/")
        response.set_cookie(TOKEN_COOKIE, self.token, httponly=True, samesite="Strict")
        return response

    async def api_doc(self, request):
        doc = self.backend.api_doc
        if doc is None or not pathlib.Path(doc).is_file():
            raise ApiError(404, "not_found", "docs/console.md is not installed")
        return web.Response(text=pathlib.Path(doc).read_text(), content_type="text/markdown", charset="utf-8")

    async def get_state(self, request):
        state = self.backend.state.snapshot()
        state["control"] = self._control_info(_client(request))
        return _json(state)

    async def get_rigs(self, request):
        rigs = self.backend.rig_list()
        return _json({"rigs": rigs, "shown": next(r["name"] for r in rigs if r["shown"])})

    async def stop(self, request):
        """Anyone may STOP, control or not, the rig its body names (`rig`) or the shown one. The request is
        sent from here at once (no worker thread in between: this is the latency that matters); the
        answer arrives through the node's executor."""
        body = await _body(request)
        loop = asyncio.get_running_loop()
        call, rig = self.backend.stop_async(body)
        answered = loop.create_future()
        call.add_done_callback(lambda _: loop.call_soon_threadsafe(
            lambda: answered.done() or answered.set_result(None)))
        deadline = loop.time() + STOP_TIMEOUT_S
        while True:
            try:
                await asyncio.wait_for(asyncio.shield(answered), max(0.0, min(STOP_ASK_AGAIN_S,
                                                                              deadline - loop.time())))
                break
            except asyncio.TimeoutError:
                if loop.time() >= deadline:
                    raise ApiError(504, "no_answer", f"table/stop did not answer within {STOP_TIMEOUT_S:g} s") from None
                call.ask_again()      # its first answer may have been dropped (a rig just discovered)
        return _json(self.backend.stop_answer(call, rig))

    def call(self, name, needs_control=True):
        async def handler(request):
            body = await _body(request)
            client = _client(request)
            if needs_control and not self.backend.control.acquire(client):
                raise ApiError(409, "control", "another client holds control: this page may view and STOP only")
            method = getattr(self.backend, name)
            answer = await asyncio.get_running_loop().run_in_executor(None, method, body)
            return _json(answer)
        return handler

    async def procedures(self, request):
        return _json(await asyncio.get_running_loop().run_in_executor(None, self.backend.procedures))

    async def validate(self, request):
        body = await _body(request)
        return _json(await asyncio.get_running_loop().run_in_executor(None, self.backend.validate, body))

    async def history(self, request):
        return _json(await asyncio.get_running_loop().run_in_executor(None, self.backend.history))

    async def take_control(self, request):
        await _body(request)
        client = _client(request)
        if not self.backend.control.acquire(client):
            raise ApiError(409, "control", "another client holds control")
        return _json(self._control_info(client))

    async def release_control(self, request):
        await _body(request)
        client = _client(request)
        self.backend.control.release(client)
        return _json(self._control_info(client))

    def _control_info(self, client):
        holder = self.backend.control.current()
        return {"held": holder is not None, "mine": holder == client}

    async def run_file(self, request):
        path = runs.run_file(self.backend.output_root, request.match_info["name"], request.match_info["file"])
        return web.FileResponse(path)

    # ---- the push ---------------------------------------------------------------------------------

    async def websocket(self, request):
        ws = web.WebSocketResponse(heartbeat=10.0)
        await ws.prepare(request)
        client = _client(request)
        self.sockets[ws] = client
        self.backend.control.opened(client)
        try:
            async for msg in ws:
                if msg.type == WSMsgType.ERROR:
                    break
        finally:
            self.sockets.pop(ws, None)
            self.backend.control.closed(client)
        return ws

    async def _push(self):
        """Every push period: the state and the thinned frames since the last push, to every page."""
        loop = asyncio.get_running_loop()
        next_time = loop.time()
        while True:
            next_time += self.push_period
            await asyncio.sleep(max(0.0, next_time - loop.time()))
            if loop.time() - next_time > 1.0:      # fell far behind (a suspended process): start afresh
                next_time = loop.time()
            # One rig's state for the whole push: a switch between two reads sent one rig's samples under
            # the other's name.
            state = self.backend.state
            samples = state.drain_samples()
            if not self.sockets:
                continue
            shared = json.dumps({"state": state.snapshot(), "samples": samples,
                                 "rigs": self.backend.rig_list()}, allow_nan=False)
            holder = self.backend.control.current()
            for ws, client in list(self.sockets.items()):
                control = json.dumps({"held": holder is not None, "mine": holder == client})
                try:
                    await ws.send_str(f'{{"type":"update","control":{control},"data":{shared}}}')
                except (ConnectionError, RuntimeError):
                    self.sockets.pop(ws, None)

    # ---- the thread -------------------------------------------------------------------------------

    def start(self, timeout=10.0):
        """Starts the server's thread; returns the URL once it listens (raises what made it fail)."""
        self._thread = threading.Thread(target=self._main, name="console-http", daemon=True)
        self._thread.start()
        if not self._ready.wait(timeout):
            raise RuntimeError(f"the HTTP server did not start within {timeout} s")
        if self._error is not None:
            raise self._error
        return self.url

    def _main(self):
        self._loop = asyncio.new_event_loop()
        asyncio.set_event_loop(self._loop)
        try:
            self._loop.run_until_complete(self._serve())
        except BaseException as exc:  # noqa: BLE001 - handed to start()
            self._error = exc
            self._ready.set()
            return
        self._loop.run_forever()

    async def _serve(self):
        self._runner = web.AppRunner(self._app(), access_log=None, handle_signals=False)
        await self._runner.setup()
        site = web.TCPSite(self._runner, self.bind, self.port)
        await site.start()
        port = site._server.sockets[0].getsockname()[1]
        # Every address: name the machine, so the printed URL opens from elsewhere too.
        host = socket.gethostname() if self.bind in ("0.0.0.0", "::") else self.bind
        host = f"[{host}]" if ":" in host else host
        self.url = f"http://{host}:{port}/"
        self._push_task = asyncio.get_running_loop().create_task(self._push())
        self._ready.set()

    def stop_server(self, timeout=5.0):
        if self._loop is None or not self._loop.is_running():
            return

        async def close():
            self._push_task.cancel()
            for ws in list(self.sockets):
                await ws.close()
            await self._runner.cleanup()
        try:
            asyncio.run_coroutine_threadsafe(close(), self._loop).result(timeout)
        except Exception:  # noqa: BLE001 - shutting down anyway
            pass
        self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(timeout)
