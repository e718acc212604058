"""The studio's web server: FastAPI routes, a WebSocket for the live view, and ``serve``.

Safe by default: :func:`serve` binds to 127.0.0.1 (another ``host`` draws a
warning), every request must carry the random token printed in the URL (as the
``token`` query parameter or the ``X-Studio-Token`` header; without it HTTP
answers 401 and the WebSocket handshake is refused), and the client names
datasets, runs and episodes, never paths (:mod:`dgac.studio.workspace`). Errors
come back as ``{"error": "one line"}`` with 400 (bad input), 404 (unknown name),
409 (not now: a second teach or teacher batch, recording while playing) or 422 (malformed body).

The live WebSocket (``/api/live``) sends each new frame as a binary JPEG message
followed by a JSON ``status`` message; the page sends ``{"type": "keys", "held":
[moves]}`` and ``{"type": "pointer", "u": x, "v": y}``, and gets ``{"type":
"error", "message": ...}`` back for a malformed one.
"""

from __future__ import annotations

import asyncio
import hmac
import ipaddress
import json
import secrets
import socket
import sys
import warnings
from importlib import resources
from pathlib import Path
from typing import Any

from fastapi import FastAPI, Request, WebSocket, WebSocketDisconnect
from fastapi.exceptions import RequestValidationError
from fastapi.responses import HTMLResponse, JSONResponse, Response
from pydantic import BaseModel, ConfigDict
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.types import ASGIApp, Receive, Scope, Send

from dgac.errors import DgacError, DgacWarning
from dgac.robot.teacher import ACTION_NOISE
from dgac.studio.batch import TeacherBatch
from dgac.studio.jobs import Jobs, TeachRequest
from dgac.studio.session import LiveSession, policy_from_model
from dgac.studio.workspace import Conflict, NotFound, Workspace, check_task, save_dataset

TOKEN_HEADER = "x-studio-token"


class Studio:
    """The studio's state: workspace, live session, teacher batches, teach runs and the access token.

    Args:
        workspace: The workspace directory (created if missing).
        token: The access token; a fresh random one by default.
        pace: Env steps per second of the live view while an episode runs.
        action_noise: Std of the DART noise the person's recordings execute (see :class:`LiveSession`).
    """

    def __init__(
        self, workspace: str | Path, *, token: str | None = None, pace: float = 30.0, action_noise: float = ACTION_NOISE
    ) -> None:
        import filelock

        self.token = token if token is not None else secrets.token_urlsafe(24)
        if len(self.token) < 16:
            raise DgacError("the studio token must be at least 16 characters")
        self.workspace = Workspace(workspace)
        # One studio per workspace: a second would number episodes and resume runs beside the first.
        # An OS lock, so the kernel drops it when the studio dies, however it dies.
        self._lock = filelock.FileLock(self.workspace.root / ".studio.lock", timeout=0)
        try:
            self._lock.acquire()
        except filelock.Timeout:
            raise DgacError(
                f"another dgac studio is using the workspace {self.workspace.root}; stop it, or pass another --workspace"
            ) from None
        try:
            self.jobs = Jobs(self.workspace)
            self.session = LiveSession(self.workspace, pace=pace, action_noise=action_noise)
            self.batch = TeacherBatch(self.workspace, self.session)
        except BaseException:
            if hasattr(self, "session"):
                self.session.close()
            self._lock.release()
            raise

    def close(self) -> None:
        """Stop a teacher batch (its finished episodes stay), interrupt a running teach (it resumes later), stop the live session."""
        try:
            try:
                self.batch.close()
            finally:
                self.jobs.close()
        finally:
            self.session.close()
            self._lock.release()


class _TokenGuard:
    """Refuse every request that lacks the token: 401 for HTTP, a refused handshake for WebSockets."""

    def __init__(self, app: ASGIApp, token: str) -> None:
        self.app = app
        self.token = token.encode()

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] in ("http", "websocket") and not self._allowed(scope):
            if scope["type"] == "websocket":
                await send({"type": "websocket.close", "code": 4401, "reason": "missing or wrong studio token"})
                return
            response = JSONResponse(
                {"error": "missing or wrong studio token; open the URL that 'dgac studio' printed"}, status_code=401
            )
            await response(scope, receive, send)
            return
        await self.app(scope, receive, send)

    def _allowed(self, scope: Scope) -> bool:
        from urllib.parse import parse_qs

        offered = [value for name, value in scope.get("headers", []) if name == TOKEN_HEADER.encode()]
        query = parse_qs(scope.get("query_string", b"").decode("latin-1"))
        offered += [value.encode() for value in query.get("token", [])]
        return any(hmac.compare_digest(value, self.token) for value in offered)


class _Body(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)


class ResetBody(_Body):
    task: str
    seed: int


class DatasetBody(_Body):
    name: str
    task: str
    episodes: list[int]


class PlayBody(_Body):
    run: str
    policy: str = "taught"


class EvaluateBody(_Body):
    seeds: int


class BatchBody(_Body):
    episodes: int


def page_html() -> str:
    """The single-file page (HTML, CSS and JavaScript) shipped in the package."""
    return resources.files("dgac.studio").joinpath("static/index.html").read_text(encoding="utf-8")


def create_app(studio: Studio) -> FastAPI:
    """The ASGI app serving ``studio`` (wrapped in the token guard)."""
    app = FastAPI(title="dgac studio", docs_url=None, redoc_url=None, openapi_url=None)

    @app.exception_handler(DgacError)
    async def dgac_error(_: Request, exc: DgacError) -> JSONResponse:
        status = 404 if isinstance(exc, NotFound) else 409 if isinstance(exc, Conflict) else 400
        return JSONResponse({"error": str(exc)}, status_code=status)

    @app.exception_handler(StarletteHTTPException)
    async def http_error(_: Request, exc: StarletteHTTPException) -> JSONResponse:
        message = "no such page or API route" if exc.status_code == 404 else str(exc.detail)
        return JSONResponse({"error": message}, status_code=exc.status_code)

    @app.exception_handler(RequestValidationError)
    async def bad_body(_: Request, exc: RequestValidationError) -> JSONResponse:
        first = exc.errors()[0] if exc.errors() else {}
        where = ".".join(str(part) for part in first.get("loc", ()) if part != "body") or "body"
        return JSONResponse({"error": f"malformed request: {where}: {first.get('msg', 'invalid')}"}, status_code=422)

    @app.get("/", response_class=HTMLResponse)
    def index() -> HTMLResponse:
        return HTMLResponse(page_html(), headers={"Cache-Control": "no-store", "Referrer-Policy": "no-referrer"})

    @app.get("/favicon.ico")
    def favicon() -> Response:
        return Response(status_code=204)

    @app.get("/api/state")
    def state() -> dict[str, Any]:
        return {"live": studio.session.status(), "active_run": studio.jobs.active, "batch": studio.batch.status()}

    @app.post("/api/reset")
    def reset(body: ResetBody) -> dict[str, Any]:
        return studio.session.reset(body.task, body.seed)

    @app.post("/api/record")
    def record() -> dict[str, Any]:
        return studio.session.record()

    @app.post("/api/teacher")
    def teacher() -> dict[str, Any]:
        return studio.session.teacher()

    @app.get("/api/teacher/batch")
    def batch() -> dict[str, Any]:
        return studio.batch.status()

    @app.post("/api/teacher/batch")
    def new_batch(body: BatchBody) -> dict[str, Any]:
        return studio.batch.start(body.episodes)

    @app.post("/api/teacher/batch/cancel")
    def cancel_batch() -> dict[str, Any]:
        return studio.batch.cancel()

    @app.post("/api/stop")
    def stop() -> dict[str, Any]:
        return studio.session.stop()

    @app.post("/api/discard")
    def discard() -> dict[str, Any]:
        return studio.session.discard()

    @app.get("/api/episodes/{task}")
    def episodes(task: str) -> dict[str, Any]:
        env_id = check_task(task)
        return {"task": task, "env_id": env_id, "episodes": [e.as_dict() for e in studio.workspace.episodes(task)]}

    @app.delete("/api/episodes/{task}/{number}")
    def delete_episode(task: str, number: int) -> dict[str, Any]:
        studio.workspace.delete_episode(task, number)
        return {"task": task, "deleted": number}

    @app.get("/api/datasets")
    def datasets() -> dict[str, Any]:
        return {"datasets": [_dataset_summary(m) for m in studio.workspace.datasets()]}

    @app.post("/api/datasets")
    def new_dataset(body: DatasetBody) -> dict[str, Any]:
        return _dataset_summary(save_dataset(studio.workspace, name=body.name, task=body.task, numbers=body.episodes))

    @app.get("/api/runs")
    def runs() -> dict[str, Any]:
        return {"runs": studio.jobs.runs(), "active": studio.jobs.active}

    @app.post("/api/runs")
    async def new_run(request: Request) -> dict[str, Any]:
        try:
            data = await request.json()
        except ValueError:
            raise DgacError("the teach request must be a JSON object") from None
        teach = TeachRequest.from_json(data)
        return await asyncio.to_thread(studio.jobs.start, teach)

    @app.get("/api/runs/{name}")
    def run(name: str) -> dict[str, Any]:
        return studio.jobs.run_status(name)

    @app.post("/api/runs/{name}/cancel")
    def cancel(name: str) -> dict[str, Any]:
        return studio.jobs.cancel(name)

    @app.post("/api/runs/{name}/resume")
    def resume(name: str) -> dict[str, Any]:
        return studio.jobs.resume(name)

    @app.post("/api/runs/{name}/evaluate")
    def evaluate(name: str, body: EvaluateBody) -> dict[str, Any]:
        return studio.jobs.evaluate(name, body.seeds)

    @app.post("/api/play")
    def play(body: PlayBody) -> dict[str, Any]:
        path = studio.jobs.policy_path(body.run, body.policy)
        record = studio.jobs.run_status(body.run)
        if record.get("task") != studio.session.task:
            raise Conflict(
                f"run {body.run!r} was taught on the {record.get('task')} task; switch the task to it and reset first"
            )
        # On the env the run was taught on: a run taught on a -v0 dataset observes no fingertip.
        return studio.session.play(policy_from_model(path), f"{body.run}: {body.policy}", env_id=record.get("env_id"))

    @app.websocket("/api/live")
    async def live(websocket: WebSocket) -> None:
        await websocket.accept()
        sender = asyncio.create_task(_send_frames(websocket, studio.session))
        try:
            while True:
                text = await websocket.receive_text()
                error = _handle_message(studio.session, text)
                if error is not None:
                    await websocket.send_text(json.dumps({"type": "error", "message": error}))
        except (WebSocketDisconnect, RuntimeError):
            pass
        finally:
            sender.cancel()
            # Keys held when the page went away must not keep moving the hand.
            studio.session.set_keys([])

    return _TokenGuard(app, studio.token)  # type: ignore[return-value]


def _dataset_summary(manifest: dict[str, Any]) -> dict[str, Any]:
    keys = ("name", "dataset_id", "task", "env_id", "recorded_episodes", "recorded_steps", "successes",
            "expert_mean_return", "sources", "created")
    return {key: manifest.get(key) for key in keys}


def _handle_message(session: LiveSession, text: str) -> str | None:
    """Apply one message from the page; the error to send back, or None."""
    try:
        message = json.loads(text)
    except ValueError:
        return "malformed message: not JSON"
    if not isinstance(message, dict):
        return "malformed message: expected a JSON object with a 'type'"
    try:
        if message.get("type") == "keys" and set(message) == {"type", "held"}:
            session.set_keys(message["held"])
        elif message.get("type") == "pointer" and set(message) == {"type", "u", "v"}:
            session.set_pointer(message["u"], message["v"])
        else:
            return (
                "malformed message: expected {\"type\": \"keys\", \"held\": [...]} or "
                "{\"type\": \"pointer\", \"u\": x, \"v\": y}"
            )
    except DgacError as exc:
        return f"malformed message: {exc}"
    return None


async def _send_frames(websocket: WebSocket, session: LiveSession) -> None:
    """Push each new frame (binary JPEG) and each changed status (JSON) to the page."""
    last_seq, last_status = -1, None
    try:
        while True:
            seq, frame = session.frame()
            status = session.status()
            if seq != last_seq and frame:
                await websocket.send_bytes(frame)
                last_seq = seq
            if status != last_status:
                await websocket.send_text(json.dumps({"type": "status", **status}))
                last_status = status
            await asyncio.sleep(0.01)
    except (WebSocketDisconnect, RuntimeError, asyncio.CancelledError):
        return


def is_loopback(host: str) -> bool:
    """Whether ``host`` names this machine only."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def bind(host: str, port: int) -> socket.socket:
    """A listening socket on ``host:port`` (port 0: a free one), or a one-line DgacError."""
    if not isinstance(port, int) or not 0 <= port <= 65535:
        raise DgacError(f"port must be from 0 to 65535, got {port!r}")
    try:
        family = socket.AF_INET6 if ":" in host else socket.AF_INET
        sock = socket.socket(family, socket.SOCK_STREAM)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.bind((host, port))
        sock.listen(128)
    except OSError as exc:
        raise DgacError(f"cannot listen on {host}:{port} ({exc.strerror or exc}); choose another --port or --host") from None
    sock.set_inheritable(False)
    return sock


def serve(
    *,
    host: str = "127.0.0.1",
    port: int = 0,
    workspace: str | Path = "studio",
    pace: float = 30.0,
    action_noise: float = ACTION_NOISE,
) -> None:
    """Run the studio until interrupted, printing its URL (with the token) first.

    Args:
        host: Interface to listen on; anything but a loopback address draws a warning.
        port: Port; 0 picks a free one.
        workspace: The workspace directory.
        pace: Env steps per second of the live view while an episode runs.
        action_noise: Std of the DART noise the person's recordings execute (share of half the action range; 0: none).
    """
    import uvicorn

    from dgac.robot.teacher import check_action_noise

    check_action_noise(action_noise)  # before the port is bound, so a bad value is one line and nothing else
    if not is_loopback(host):
        warnings.warn(
            f"the studio listens on {host}, so other machines can reach it; anyone with the printed URL (its token) "
            "can drive the robot and write in the workspace: use 127.0.0.1 unless you need this",
            DgacWarning,
            stacklevel=2,
        )
    sock = bind(host, port)
    studio = Studio(workspace, pace=pace, action_noise=action_noise)
    try:
        bound = sock.getsockname()[1]
        shown = f"[{host}]" if ":" in host else host
        print(f"dgac studio: http://{shown}:{bound}/?token={studio.token}", flush=True)
        print(f"workspace: {studio.workspace.root}; Ctrl-C stops (a teach run resumes with its Resume button)",
              file=sys.stderr, flush=True)
        config = uvicorn.Config(create_app(studio), log_level="warning", ws="auto", lifespan="off")
        uvicorn.Server(config).run(sockets=[sock])
    finally:
        studio.close()
        sock.close()
