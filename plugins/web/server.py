"""The web app (FastAPI) and its server (uvicorn in a thread), for flying and for replay.

`create_app(hub, roots)`: the fly pages and API when a hub is given (the `human` planner's),
the replay pages and API over the run dirs under `roots`. Every refusal is a 4xx JSON
`{"error": "<one line>"}` and changes nothing.
"""
from __future__ import annotations

import json
import socket
import sys
import threading
import time
from pathlib import Path
from typing import Any, Optional

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, JSONResponse, RedirectResponse, Response
from fastapi.staticfiles import StaticFiles

from avos_plugins.web.human import LOCAL_HOSTS, RequestError
from avos_plugins.web.replay import Replay

STATIC = Path(__file__).resolve().parent / "static"
COOKIE = "avos_fly"


def create_app(hub: Any = None, roots: Optional[list[Path]] = None) -> FastAPI:
    app = FastAPI(title="avos web", docs_url=None, redoc_url=None, openapi_url=None)
    replay = Replay(roots or [])
    app.state.replay = replay

    @app.exception_handler(RequestError)
    async def _refused(request: Request, exc: RequestError) -> JSONResponse:
        return JSONResponse({"error": str(exc)}, status_code=exc.status)

    @app.exception_handler(RequestValidationError)
    async def _invalid(request: Request, exc: RequestValidationError) -> JSONResponse:
        first = exc.errors()[0] if exc.errors() else {}
        where = ".".join(str(x) for x in first.get("loc", ()) if x != "query")
        return JSONResponse({"error": f"bad request: {where}: {first.get('msg', 'invalid')}"}, status_code=400)

    app.mount("/static", StaticFiles(directory=STATIC), name="static")

    @app.get("/")
    def index() -> RedirectResponse:
        return RedirectResponse("/fly" if hub is not None else "/replay")

    @app.get("/replay")
    def replay_page() -> FileResponse:
        return FileResponse(STATIC / "replay.html")

    @app.get("/api/runs")
    def runs() -> dict[str, Any]:
        return replay.listing()

    @app.get("/api/run")
    def run(path: str, root: int = 0) -> dict[str, Any]:
        return replay.run(root, path)

    @app.get("/api/sweep")
    def sweep(path: str, root: int = 0) -> dict[str, Any]:
        return replay.sweep(root, path)

    @app.get("/api/episode")
    def episode(path: str, task: str, root: int = 0) -> dict[str, Any]:
        return replay.episode(root, path, task)

    @app.get("/api/frame")
    def frame(path: str, task: str, t: int, root: int = 0) -> Response:
        return Response(replay.frame(root, path, task, t), media_type="image/jpeg")

    @app.get("/api/target_image")
    def target_image(path: str, task: str, root: int = 0) -> Response:
        return Response(replay.target_image(root, path, task), media_type="image/png")

    if hub is None:
        return app

    def session(request: Request, create: bool) -> Any:
        return hub.session(request.cookies.get(COOKIE), create)

    def answer(sess: Any, body: dict[str, Any]) -> JSONResponse:
        resp = JSONResponse(body)
        resp.set_cookie(COOKIE, sess.sid, httponly=True, samesite="strict")
        return resp

    async def json_body(request: Request) -> dict[str, Any]:
        try:
            body = json.loads(await request.body() or b"null")
        except (json.JSONDecodeError, UnicodeDecodeError):
            body = None
        if not isinstance(body, dict):
            raise RequestError(400, "malformed request: the body must be a JSON object {episode, step, action}")
        return body

    @app.get("/fly")
    def fly_page() -> FileResponse:
        return FileResponse(STATIC / "fly.html")

    @app.get("/api/fly/state")
    def state(request: Request) -> JSONResponse:
        sess = session(request, True)
        return answer(sess, hub.state(sess))

    @app.post("/api/fly/act")
    async def act(request: Request) -> JSONResponse:
        body = await json_body(request)
        sess = session(request, False)
        unknown = sorted(set(body) - {"episode", "step", "action"})
        if unknown:
            raise RequestError(400, f"malformed request: unknown field(s) {', '.join(unknown)}; valid: episode, step, action")
        import anyio

        # the answer waits for the runner's step: off the event loop, so other pages are served meanwhile
        out = await anyio.to_thread.run_sync(hub.act, sess, body.get("episode"), body.get("step"), body.get("action"))
        return answer(sess, out)

    @app.post("/api/fly/next")
    def next_task(request: Request) -> JSONResponse:
        sess = session(request, False)
        return answer(sess, hub.next_task(sess))

    @app.get("/api/fly/view")
    def view(request: Request, episode: int) -> Response:
        return Response(hub.frame(session(request, False), episode, "view"), media_type="image/jpeg",
                        headers={"Cache-Control": "no-store"})

    @app.get("/api/fly/target")
    def target(request: Request, episode: int) -> Response:
        return Response(hub.frame(session(request, False), episode, "target"), media_type="image/png")

    return app


class Server:
    """uvicorn serving `app` from a daemon thread on a socket bound here (port 0: any free port)."""

    def __init__(self, app: FastAPI, host: str, port: int):
        import uvicorn

        if host not in LOCAL_HOSTS:
            print(f"avos web: warning: serving on {host}, reachable from other machines; the page has no login",
                  file=sys.stderr)
        family = socket.AF_INET6 if ":" in host else socket.AF_INET
        self.sock = socket.socket(family, socket.SOCK_STREAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            self.sock.bind((host, port))
        except OSError as exc:
            self.sock.close()
            from avos_core.errors import AvosError

            raise AvosError(f"avos web: cannot listen on {host}:{port}: {exc.strerror or exc} "
                            "(another avos web running? pick another port)") from None
        self.port = self.sock.getsockname()[1]
        self.server = uvicorn.Server(uvicorn.Config(app, log_level="warning", access_log=False, lifespan="off"))
        self.thread = threading.Thread(target=self.server.run, kwargs={"sockets": [self.sock]}, daemon=True,
                                       name="avos-web")
        self.thread.start()
        deadline = time.monotonic() + 10
        while not self.server.started and self.thread.is_alive() and time.monotonic() < deadline:
            time.sleep(0.02)

    def stop(self) -> None:
        self.server.should_exit = True
        self.thread.join(5)
        self.sock.close()
