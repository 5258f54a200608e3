"""The Starlette app of ``wmrtrack serve`` (paths below the ``/<token>/`` prefix,
which :class:`~wmrtrack.serve.security.Guard` checks and strips).

=====================  ============================================================
``GET /``              the page (``static/index.html``, ``app.js``, ``style.css``)
``GET /api/state``     the editable tables, law pairs, references, sliders, progress
``GET /api/progress``  kernels compiled or loaded so far
``POST /api/run``      one run: binary payload (:mod:`wmrtrack.serve.simulate`)
``POST /api/band``     the Monte Carlo band of the same request
``POST /api/toml``     the request's scenario as TOML (``wmrtrack check`` accepts it)
=====================  ============================================================

A POST body is ``{"id": n, "tab": "...", "reference": name, "tables": {...}}``.
The latest request of a tab wins: a request that waited for the engine while a newer
one of the same tab and kind arrived is answered 204 (no content, header
``X-Superseded``) without being run, so nothing queues up behind a stale one.
Answers carry ``X-Run-Id`` and ``X-Tab`` so the page drops any that is not its
latest.  A bad value is a 400 whose JSON ``error`` is the one line ``wmrtrack
check`` prints for it.
"""

from __future__ import annotations

import asyncio
import json
from collections.abc import Awaitable, Callable
from importlib import resources
from typing import TYPE_CHECKING, Any

from starlette.applications import Starlette
from starlette.concurrency import run_in_threadpool
from starlette.requests import Request
from starlette.responses import JSONResponse, Response
from starlette.routing import Route

from wmrtrack.errors import ScenarioError
from wmrtrack.serve.security import Guard
from wmrtrack.serve.simulate import MAX_BODY, Session

if TYPE_CHECKING:
    from wmrtrack.scenario.scenario import Scenario

STATIC = {
    "/": ("index.html", "text/html; charset=utf-8"),
    "/app.js": ("app.js", "text/javascript; charset=utf-8"),
    "/style.css": ("style.css", "text/css; charset=utf-8"),
}
"""The only files the server reads (besides the scenario it was started with)."""

HEADERS = {
    "Cache-Control": "no-store",
    "X-Content-Type-Options": "nosniff",
    "Referrer-Policy": "no-referrer",
    "Content-Security-Policy": (
        "default-src 'self'; img-src 'self' data: blob:; "
        "frame-ancestors 'none'; base-uri 'none'; form-action 'none'"
    ),
}


class Latest:
    """The newest request id of each (tab, kind), and one engine lock per kind."""

    def __init__(self):
        self.ids: dict[tuple[str, str], int] = {}
        self.locks: dict[str, asyncio.Lock] = {"run": asyncio.Lock(), "band": asyncio.Lock()}

    def note(self, tab: str, kind: str, rid: int) -> None:
        key = (tab, kind)
        self.ids[key] = max(rid, self.ids.get(key, rid))

    def stale(self, tab: str, kind: str, rid: int) -> bool:
        return self.ids.get((tab, kind), rid) != rid


def _error(status: int, text: str, rid: int | None = None, tab: str | None = None) -> JSONResponse:
    return JSONResponse({"error": text, "id": rid, "tab": tab}, status_code=status, headers=HEADERS)


async def _request_body(request: Request) -> tuple[int, str, dict[str, Any]] | JSONResponse:
    """(id, tab, body) of a POST, or a 400 JSONResponse."""
    try:
        body = json.loads(await request.body())
    except (ValueError, UnicodeDecodeError) as err:
        return _error(400, f"the request is not JSON: {err}")
    if not isinstance(body, dict):
        return _error(400, "the request must be a JSON object")
    rid, tab = body.get("id", 0), body.get("tab", "")
    if not isinstance(rid, int) or isinstance(rid, bool) or rid < 0:
        return _error(400, f"id = {rid!r}: must be a whole number >= 0")
    if not isinstance(tab, str) or len(tab) > 64:
        return _error(400, "tab: must be a string of at most 64 characters")
    return rid, tab, body


def make_app(session: Session, token: str) -> Guard:
    """The ASGI app serving ``session`` behind the token ``token``."""
    latest = Latest()
    files = resources.files("wmrtrack.serve") / "static"

    async def static(request: Request) -> Response:
        name, kind = STATIC[request.url.path]
        return Response((files / name).read_bytes(), media_type=kind, headers=HEADERS)

    async def state(request: Request) -> Response:
        return JSONResponse({**session.state(), "progress": session.progress()}, headers=HEADERS)

    async def progress(request: Request) -> Response:
        return JSONResponse(session.progress(), headers=HEADERS)

    def engine(
        kind: str, work: Callable[[Scenario], bytes] | None
    ) -> Callable[[Request], Awaitable[Response]]:
        async def endpoint(request: Request) -> Response:
            parsed = await _request_body(request)
            if isinstance(parsed, Response):
                return parsed
            rid, tab, body = parsed
            latest.note(tab, kind, rid)
            try:
                sc = session.scenario_of(body)
            except ScenarioError as err:
                return _error(400, err.problems[0] if err.problems else "bad request", rid, tab)
            if kind == "toml":
                return Response(
                    sc.to_toml(),
                    media_type="application/toml",
                    headers={**HEADERS, "Content-Disposition": 'attachment; filename="scenario.toml"'},
                )
            async with latest.locks[kind]:
                if latest.stale(tab, kind, rid):
                    return Response(
                        status_code=204,
                        headers={**HEADERS, "X-Superseded": "1", "X-Run-Id": str(rid), "X-Tab": tab},
                    )
                assert work is not None  # only "toml" has none, answered above
                try:
                    payload = await run_in_threadpool(work, sc)
                except ScenarioError as err:
                    return _error(400, err.problems[0], rid, tab)
            return Response(
                payload,
                media_type="application/octet-stream",
                headers={**HEADERS, "X-Run-Id": str(rid), "X-Tab": tab},
            )

        return endpoint

    routes = [Route(path, static, methods=["GET"]) for path in STATIC] + [
        Route("/api/state", state, methods=["GET"]),
        Route("/api/progress", progress, methods=["GET"]),
        Route("/api/run", engine("run", session.run), methods=["POST"]),
        Route("/api/band", engine("band", session.band), methods=["POST"]),
        Route("/api/toml", engine("toml", None), methods=["POST"]),
    ]
    return Guard(Starlette(routes=routes), token, MAX_BODY)
