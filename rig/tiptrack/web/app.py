"""The station interface's Starlette application: server-side rendered pages (Jinja2, every value escaped), a
little vanilla JavaScript (static/station.js), server-sent events for the live run, and the state-changing
requests, each checked for its user's role and CSRF token.

| route | what | role |
|---|---|---|
| ``GET /`` | start: scan or type the serial | any |
| ``GET /run`` | the live run: phases, measurements, log tail, prompt, abort, verdict | any |
| ``GET /history`` | recent runs, today's yield | any |
| ``GET /station`` | re-home; the phases and limits of the next runs | any (acting: see below) |
| ``GET /events`` | server-sent events of the live run | any |
| ``GET /api/state`` | the live run as JSON | any |
| ``GET /runs/{serial}/report`` | a run's report.html | any |
| ``POST /api/start``, ``/api/answer``, ``/api/abort`` | start, answer the prompt, abort | operator |
| ``POST /api/rehome`` | re-home the station | technician |
| ``POST /api/sequence`` | change the phases / limits file | engineer |
"""

from __future__ import annotations

import asyncio
import json
import logging
from collections.abc import AsyncIterator, Awaitable, Callable
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Any

from jinja2 import Environment, FileSystemLoader, select_autoescape
from starlette.applications import Starlette
from starlette.requests import Request
from starlette.responses import FileResponse, HTMLResponse, JSONResponse, Response, StreamingResponse
from starlette.routing import Mount, Route
from starlette.staticfiles import StaticFiles

from tiptrack.errors import TipTrackError
from tiptrack.run.runner import TOOL_SERIAL_PATTERN
from tiptrack.web.auth import Authenticator, User
from tiptrack.web.history import dashboard
from tiptrack.web.service import StationService

logger = logging.getLogger(__name__)
HERE = Path(__file__).parent
EVENT_POLL_S = 0.2
HEARTBEAT_S = 10.0
SECURITY_HEADERS = {
    "Content-Security-Policy": "default-src 'self'; img-src 'self' data:; frame-ancestors 'none'",
    "X-Frame-Options": "DENY", "X-Content-Type-Options": "nosniff", "Referrer-Policy": "same-origin",
    "Cache-Control": "no-store",
}
REPORT_POLICY = "default-src 'none'; style-src 'unsafe-inline'; img-src data:; frame-ancestors 'none'"
Handler = Callable[[Request], Awaitable[Response]]


def _environment() -> Environment:
    env = Environment(loader=FileSystemLoader(HERE / "templates"), autoescape=select_autoescape(default=True),
                      trim_blocks=True, lstrip_blocks=True)
    env.filters["num"] = _number
    return env


def _number(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def _with_headers(response: Response) -> Response:
    for key, value in SECURITY_HEADERS.items():
        response.headers.setdefault(key, value)
    return response


class StationApp:
    def __init__(self, service: StationService, auth: Authenticator, station_name: str) -> None:
        self.service = service
        self.auth = auth
        self.station_name = station_name
        self.env = _environment()

    # ------------------------------------------------------------------------------------- access
    def _user(self, request: Request) -> User | None:
        return self.auth.user(request.headers.get("authorization"))

    def guarded(self, handler: Callable[[Request, User], Awaitable[Response]], role: str | None = None
                ) -> Handler:
        """Every route: credentials (unless loopback without users); a state-changing one (``role`` given) also
        its role and the user's CSRF token."""

        async def endpoint(request: Request) -> Response:
            user = self._user(request)
            if user is None:
                return _with_headers(Response("authentication required", status_code=401,
                                              headers={"WWW-Authenticate": 'Basic realm="TipTrack station"'}))
            if role is not None:
                if not self.auth.csrf_ok(user, request.headers.get("x-csrf-token")):
                    return _with_headers(JSONResponse({"ok": False, "error": "missing or wrong CSRF token"},
                                                      status_code=403))
                if not user.may(role):
                    return _with_headers(JSONResponse(
                        {"ok": False, "error": f"{user.name} is a {user.role}; this needs a {role}"},
                        status_code=403))
            return _with_headers(await handler(request, user))

        return endpoint

    def page(self, template: str, request: Request, user: User, **values: Any) -> HTMLResponse:
        service = self.service
        context: dict[str, Any] = {"user": user, "auth_required": self.auth.required,
                                   "csrf": self.auth.csrf_token(user), "station": self.station_name,
                                   "busy": service.busy, "live": service.live, "path": request.url.path}
        html = self.env.get_template(template).render({**context, **values})
        return HTMLResponse(html)

    # --------------------------------------------------------------------------------------- pages
    async def start_page(self, request: Request, user: User) -> Response:
        return self.page("start.html", request, user, phases=self.service.phase_names())

    async def run_page(self, request: Request, user: User) -> Response:
        return self.page("run.html", request, user, **self._fragments_values())

    async def history_page(self, request: Request, user: User) -> Response:
        board = await asyncio.to_thread(dashboard, self.service.out)
        return self.page("history.html", request, user, board=board)

    async def station_page(self, request: Request, user: User) -> Response:
        return self.page("station.html", request, user, sequence=self.service.sequence,
                         phases=self.service.phase_names(), all_phases=[p.name for p in self.service.registry])

    async def report(self, request: Request, user: User) -> Response:
        serial = request.path_params["serial"]
        path = self.service.out / serial / "report.html"
        if not TOOL_SERIAL_PATTERN.match(serial) or not path.is_file():
            return HTMLResponse(self.env.get_template("missing.html").render(serial=serial), status_code=404)
        # a report is one self-contained page: its own inline styles and embedded PNGs, and no script at all
        return FileResponse(path, media_type="text/html", headers={"Content-Security-Policy": REPORT_POLICY})

    async def not_found(self, request: Request, user: User) -> Response:
        return HTMLResponse(self.env.get_template("missing.html").render(serial=None, path=request.url.path),
                            status_code=404)

    async def favicon(self, request: Request, user: User) -> Response:
        return FileResponse(HERE / "static" / "icon.svg", media_type="image/svg+xml")

    # ------------------------------------------------------------------------------------ live state
    def _fragments_values(self) -> dict[str, Any]:
        service = self.service
        operator = service.operator
        return {"live": service.live, "prompt": operator.current if operator is not None else None,
                "prompts": operator.history if operator is not None else [], "web_answers": service.web_answers}

    def fragments(self, user: User) -> dict[str, Any]:
        values = {**self._fragments_values(), "user": user, "csrf": self.auth.csrf_token(user)}
        prompt = values["prompt"]
        live = values["live"]
        return {
            "serial": live.serial if live is not None else None,
            "version": live.version if live is not None else 0,
            "finished": live is not None and live.verdict is not None,
            "outcome": live.verdict.outcome if live is not None and live.verdict is not None else None,
            "prompt_id": prompt.id if prompt is not None else None,
            "live": self.env.get_template("_live.html").render(**values),
            "verdict": self.env.get_template("_verdict.html").render(**values),
            "prompt": self.env.get_template("_prompt.html").render(**values),
        }

    def state_json(self) -> dict[str, Any]:
        live = self.service.live
        operator = self.service.operator
        if live is None:
            return {"run": None, "busy": self.service.busy}
        return {"busy": self.service.busy, "run": {
            "serial": live.serial, "started_by": live.started_by, "version": live.version,
            "phases": [vars(p) for p in live.phases], "measurements": live.measurements, "log": live.log_lines(),
            "prompt": operator.current.to_json() if operator is not None and operator.current is not None else None,
            "prompts": [p.to_json() for p in operator.history] if operator is not None else [],
            "verdict": vars(live.verdict) if live.verdict is not None else None, "aborting": live.aborting}}

    async def state(self, request: Request, user: User) -> Response:
        return JSONResponse(self.state_json())

    async def events(self, request: Request, user: User) -> Response:
        async def stream() -> AsyncIterator[str]:
            seen: tuple[Any, ...] | None = None
            quiet = 0.0
            while not await request.is_disconnected():
                live, operator = self.service.live, self.service.operator
                key = (id(live), live.version if live is not None else 0,
                       operator.current.id if operator is not None and operator.current is not None else None)
                if key != seen:
                    seen, quiet = key, 0.0
                    yield "data: " + json.dumps(self.fragments(user)) + "\n\n"
                elif quiet >= HEARTBEAT_S:
                    quiet = 0.0
                    yield ": heartbeat\n\n"
                await asyncio.sleep(EVENT_POLL_S)
                quiet += EVENT_POLL_S

        return StreamingResponse(stream(), media_type="text/event-stream", headers={"X-Accel-Buffering": "no"})

    # ------------------------------------------------------------------------------------- actions
    @staticmethod
    async def _body(request: Request) -> dict[str, str]:
        try:
            body = await request.json()
        except ValueError:
            raise TipTrackError("the request body is not JSON") from None
        if not isinstance(body, dict) or not all(isinstance(v, (str, int)) for v in body.values()):
            raise TipTrackError("the request body is an object of strings")
        return {str(k): str(v) for k, v in body.items()}

    async def _act(self, request: Request, action: Callable[[dict[str, str]], Any]) -> Response:
        try:
            body = await self._body(request)
            result = await asyncio.to_thread(action, body)
        except TipTrackError as error:
            return JSONResponse({"ok": False, "error": str(error)}, status_code=400)
        return JSONResponse({"ok": True, **(result or {})})

    async def start(self, request: Request, user: User) -> Response:
        def act(body: dict[str, str]) -> dict[str, str]:
            resume = body.get("resume", "false")
            if resume not in ("true", "false"):
                raise TipTrackError(f"resume: true or false, not {resume!r}")
            return {"serial": self.service.start(body.get("serial", ""), user.name, resume == "true").serial}

        return await self._act(request, act)

    async def answer(self, request: Request, user: User) -> Response:
        def act(body: dict[str, str]) -> None:
            operator = self.service.operator
            if operator is None:
                raise TipTrackError("no run is in progress")
            try:
                prompt_id = int(body.get("id", ""))
            except ValueError:
                raise TipTrackError(f"prompt id: not a number: {body.get('id')!r}") from None
            operator.answer(prompt_id, body.get("value", ""), user.name)

        return await self._act(request, act)

    async def abort(self, request: Request, user: User) -> Response:
        return await self._act(request, lambda b: self.service.abort(user.name))

    async def rehome(self, request: Request, user: User) -> Response:
        return await self._act(request, lambda b: {"lines": self.service.rehome(user.name)})

    async def sequence(self, request: Request, user: User) -> Response:
        return await self._act(request, lambda b: self.service.change_sequence(b.get("phases", ""),
                                                                               b.get("limits", ""), user.name))


def create_app(service: StationService, auth: Authenticator, station_name: str,
               shutdown_timeout_s: float = 90.0) -> Starlette:
    app = StationApp(service, auth, station_name)
    g = app.guarded
    static = StaticFiles(directory=HERE / "static")

    async def guarded_static(scope: Any, receive: Any, send: Any) -> None:
        request = Request(scope, receive)
        if app._user(request) is None:  # noqa: SLF001 - the same check as every route
            response = Response("authentication required", status_code=401,
                                headers={"WWW-Authenticate": 'Basic realm="TipTrack station"'})
            await response(scope, receive, send)
            return
        await static(scope, receive, send)

    @asynccontextmanager
    async def lifespan(_app: Starlette) -> AsyncIterator[None]:
        yield
        if service.busy and service.runner is not None:  # the server stops: the run ends ABORTED, safe
            logger.warning("the station interface stops: aborting the run in progress")
            try:
                service.abort("server", source="the station interface stopping")
            except TipTrackError:
                pass
            await asyncio.to_thread(service.wait_idle, shutdown_timeout_s)

    routes = [
        Route("/", g(app.start_page)), Route("/run", g(app.run_page)), Route("/history", g(app.history_page)),
        Route("/station", g(app.station_page)), Route("/events", g(app.events)), Route("/api/state", g(app.state)),
        Route("/runs/{serial}/report", g(app.report)), Route("/favicon.ico", g(app.favicon)),
        Route("/api/start", g(app.start, "operator"), methods=["POST"]),
        Route("/api/answer", g(app.answer, "operator"), methods=["POST"]),
        Route("/api/abort", g(app.abort, "operator"), methods=["POST"]),
        Route("/api/rehome", g(app.rehome, "technician"), methods=["POST"]),
        Route("/api/sequence", g(app.sequence, "engineer"), methods=["POST"]),
        Mount("/static", app=guarded_static),
        Route("/{path:path}", g(app.not_found), methods=["GET", "POST", "PUT", "DELETE", "PATCH"]),  # after auth
    ]
    return Starlette(routes=routes, lifespan=lifespan)
