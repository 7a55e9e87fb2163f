"""The FastAPI application of ``graspplan serve`` (:func:`create_app`).

Every answer is JSON. Errors: ``{"error": message, "field": name or null, "request_id": id}``
with 422 for bad input (the message names the field, as the command line's do), 401 for a
missing or wrong bearer token, 413 for a body over the limit, 404 / 405 for a wrong path or
method, and 500 for an internal failure (logged with the same request id, which every answer
also carries in its ``X-Request-ID`` header). A request never takes the server down.
"""

from __future__ import annotations

import asyncio
import hmac
import logging
import traceback
import uuid
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.concurrency import run_in_threadpool
from starlette.exceptions import HTTPException as StarletteHTTPException

from graspplan import __version__
from graspplan.errors import InputError
from graspplan.serve import schemas as S
from graspplan.serve.engine import (
    Engine,
    empty_scene,
    load_menu,
    scene_from_file,
    scene_from_request,
    scene_state,
)
from graspplan.serve.workers import call, make_dispatcher

__all__ = ["create_app", "MAX_BODY", "log"]

#: [bytes] the largest request body accepted (413 beyond).
MAX_BODY = 1 << 20

log = logging.getLogger("graspplan.serve")

_OPEN_PATHS = ("/health",)  # answered without the token


def _error(status: int, message: str, rid: str | None, field: str | None = None,
           headers: dict | None = None) -> JSONResponse:
    return JSONResponse({"error": message, "field": field, "request_id": rid}, status_code=status,
                        headers=headers)


class _Guard:
    """Pure ASGI middleware: request id, bearer token, body size, last-resort 500."""

    def __init__(self, app, *, token: str | None, max_body: int):
        self.app = app
        self.token = None if token is None else token.encode("utf-8")
        self.max_body = int(max_body)
        self.drain_limit = 16 * self.max_body

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        rid = uuid.uuid4().hex[:16]
        scope.setdefault("state", {})["request_id"] = rid
        started = False

        async def send_with_id(message):
            nonlocal started
            if message["type"] == "http.response.start":
                started = True
                message.setdefault("headers", [])
                message["headers"] = [*message["headers"], (b"x-request-id", rid.encode())]
            await send(message)

        async def reply(resp: JSONResponse):
            await resp(scope, receive, send_with_id)

        headers = dict(scope.get("headers") or [])
        if self.token is not None and scope.get("path") not in _OPEN_PATHS:
            auth = headers.get(b"authorization", b"")
            scheme, _, given = auth.partition(b" ")
            if scheme.lower() != b"bearer" or not hmac.compare_digest(given.strip(), self.token):
                return await reply(_error(401, "a valid bearer token is required "
                                               "(Authorization: Bearer TOKEN)", rid,
                                          headers={"WWW-Authenticate": "Bearer"}))
        length = headers.get(b"content-length")
        if length is not None:
            try:
                declared = int(length)
            except ValueError:
                return await reply(_error(400, "Content-Length is not a number", rid))
            if declared > self.drain_limit:  # not even read: the connection will be reset
                return await reply(_error(413, f"request body of {declared} bytes is over the "
                                               f"limit of {self.max_body} bytes", rid))
        # read the body here (bounded), and hand it on; an oversized one is read and dropped
        # (up to drain_limit) so that the client gets its 413 rather than a reset connection
        body, more, size = [], True, 0
        if scope.get("method") in ("POST", "PUT", "PATCH"):
            while more:
                msg = await receive()
                if msg["type"] == "http.disconnect":
                    return
                chunk = msg.get("body", b"")
                size += len(chunk)
                more = msg.get("more_body", False)
                if size > self.max_body:
                    body = []
                    if size > self.drain_limit or not more:
                        return await reply(_error(413, f"request body is over the limit of "
                                                       f"{self.max_body} bytes", rid))
                    continue
                body.append(chunk)
        data = b"".join(body)
        delivered = False

        async def replay():
            nonlocal delivered
            if not delivered:
                delivered = True
                return {"type": "http.request", "body": data, "more_body": False}
            return await receive()

        try:
            await self.app(scope, replay, send_with_id)
        except Exception:  # noqa: BLE001 - the server never dies on a request
            log.error("request %s %s %s failed:\n%s", rid, scope.get("method"),
                      scope.get("path"), traceback.format_exc())
            if not started:
                await reply(_error(500, f"internal error (request id {rid})", rid))


def _answer(out, rid: str) -> JSONResponse:
    """A JSON response for a worker's tagged tuple."""
    tag = out[0]
    if tag == "ok":
        return JSONResponse(out[1])
    if tag == "input":
        return _error(422, out[2], rid, out[1])
    if tag == "failed":
        return _error(422, f"failed: {out[2]}", rid)
    log.error("request %s failed:\n%s", rid, out[1])
    return _error(500, f"internal error (request id {rid})", rid)


def _field_of(err: dict) -> str | None:
    loc = [p for p in err.get("loc", ()) if p != "body"]
    if not loc or err.get("type") == "json_invalid":
        return None
    out = ""
    for p in loc:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else str(p))
    return out


def create_app(models, robots, *, scene_file=None, mesh_dir=None, workers: int = 2,
               token: str | None = None, max_body: int = MAX_BODY) -> FastAPI:
    """The service's FastAPI app.

    Parameters
    ----------
    models : path
        An affordance-model file or a folder of them (``models/``).
    robots : sequence of str
        Robot names or ``.toml`` paths; loaded once per worker.
    scene_file : path, optional
        A scene TOML (``docs/scene-format.md``: table, obstacles); its meshes are relative to
        its folder.
    mesh_dir : path, optional
        The only folder ``POST /scene`` may take mesh files from (by file name).
    workers : int
        Worker processes for /select and /reach; 0: threads of this process.
    token : str, optional
        Every endpoint but /health then needs ``Authorization: Bearer TOKEN``.
    max_body : int
        [bytes] request body limit.

    Raises
    ------
    InputError
        For unreadable models, robots or scene file (before anything starts).
    """
    menu = load_menu(models)
    robots = list(robots)
    front = Engine(menu, robots)  # the menu endpoints (read-only) and the robot names
    if mesh_dir is not None:
        try:
            mesh_dir = Path(mesh_dir).resolve()
        except (RuntimeError, OSError) as e:  # a symlink loop
            raise InputError(f"--mesh-dir {mesh_dir}: cannot be resolved: {e}") from None
        if not mesh_dir.is_dir():
            raise InputError(f"--mesh-dir {mesh_dir}: not a folder")
    state = {"scene": scene_from_file(scene_file) if scene_file else empty_scene()}
    dispatcher = make_dispatcher(workers, models, menu, robots)

    @asynccontextmanager
    async def lifespan(app):
        await asyncio.get_running_loop().run_in_executor(None, dispatcher.warm)
        try:
            yield
        finally:
            dispatcher.close()

    app = FastAPI(title="graspplan serve", version=__version__, lifespan=lifespan,
                  description="Grasp menu, grasp selection and simulated reach as a local "
                              "service. Units SI; poses [x y z qw qx qy qz] (wxyz quaternions). "
                              "Request and response bodies are the CLI's --json objects.")
    app.state.dispatcher = dispatcher
    app.add_middleware(_Guard, token=token, max_body=max_body)
    err: dict[int | str, dict[str, Any]] = {422: {"model": S.ErrorResponse},
                                            500: {"model": S.ErrorResponse}}

    @app.exception_handler(RequestValidationError)
    async def _invalid(request: Request, exc: RequestValidationError):
        errors = exc.errors()
        first = errors[0] if errors else {}
        name = _field_of(first)
        msg = first.get("msg", "invalid request")
        if first.get("type") == "json_invalid":
            msg = f"body: not valid JSON ({first.get('ctx', {}).get('error', msg)})"
        elif name:
            msg = f"{name}: {msg}"
        if len(errors) > 1:
            msg += f" (and {len(errors) - 1} more)"
        return _error(422, msg, request.state.request_id, name)

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException):
        return _error(exc.status_code, str(exc.detail), request.state.request_id,
                      headers=getattr(exc, "headers", None))

    async def front_call(request: Request, method: str, payload: dict):
        out = await run_in_threadpool(call, front, method, payload, None)
        return _answer(out, request.state.request_id)

    @app.get("/health", response_model=S.HealthResponse)
    async def health():
        return {"status": "ok", "version": __version__, "workers": dispatcher.n,
                "concurrency": dispatcher.kind,
                "objects": menu.objects, "robots": list(front.robots)}

    @app.get("/objects", response_model=S.ObjectsResponse, responses=err)
    async def objects(request: Request):
        return await front_call(request, "objects", {})

    @app.get("/objects/{name}/clusters", response_model=S.ClustersResponse, responses=err)
    async def clusters(request: Request, name: str):
        return await front_call(request, "clusters", {"object": name})

    @app.post("/sample", response_model=S.SampleResponse, responses=err)
    async def sample(request: Request, body: S.SampleRequest):
        return await front_call(request, "sample", body.model_dump())

    @app.post("/classify", response_model=S.ClassifyResponse, responses=err)
    async def classify(request: Request, body: S.ClassifyRequest):
        return await front_call(request, "classify", body.model_dump())

    @app.post("/select", response_model=S.SelectResponse, responses=err)
    async def select(request: Request, body: S.SelectRequest):
        out = await dispatcher.run("select", body.model_dump(), state["scene"])
        return _answer(out, request.state.request_id)

    @app.post("/reach", response_model=S.ReachResponse, responses=err)
    async def reach(request: Request, body: S.ReachRequest):
        out = await dispatcher.run("reach", body.model_dump(), state["scene"])
        return _answer(out, request.state.request_id)

    @app.get("/scene", response_model=S.SceneResponse)
    async def get_scene():
        return scene_state(state["scene"])

    @app.post("/scene", response_model=S.SceneResponse, responses=err)
    async def set_scene(request: Request, body: S.SceneRequest):
        try:
            new = scene_from_request(body.model_dump(), mesh_dir=mesh_dir,
                                     version=state["scene"]["version"] + 1)
        except InputError as e:  # a FieldError names the field
            return _error(422, str(e), request.state.request_id, getattr(e, "field", None))
        state["scene"] = new  # replaced whole: a request in flight keeps the scene it got
        return scene_state(new)

    return app

