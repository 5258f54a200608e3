"""The server's gate: every request is checked here before the app sees it.

* Host: a loopback name only (``127.0.0.1``, ``localhost``, ``[::1]``, any port), so a
  page of another site whose name was re-pointed at 127.0.0.1 (DNS rebinding) is refused.
* Token: every path starts with ``/<token>/``, the random token of the printed URL
  (compared in constant time).
* Origin: a request that names an Origin must name this server's own
  (``http://<its Host>``); a request that changes anything (not GET or HEAD) must name
  it; ``Sec-Fetch-Site``, where the browser sends it, must be ``same-origin`` or
  ``none`` (typed in the address bar).
* Size: a body longer than :data:`~wmrtrack.serve.simulate.MAX_BODY` bytes is refused
  (by its Content-Length, or as it arrives).

A refusal is a plain-text one-line answer (403, 413, 400) that never reaches the app.
"""

from __future__ import annotations

import hmac
import secrets
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from starlette.types import ASGIApp, Message, Receive, Scope, Send

LOOPBACK = {"127.0.0.1", "localhost", "::1"}
"""Host names accepted in the Host header (the server binds 127.0.0.1 only)."""


def new_token() -> str:
    """A random URL-safe token (192 bits)."""
    return secrets.token_urlsafe(24)


def host_name(host: str) -> str:
    """The name part of a Host header value: ``"[::1]:8000"`` -> ``"::1"``."""
    host = host.strip().lower()
    if host.startswith("["):
        return host[1:].split("]", 1)[0]
    return host.rsplit(":", 1)[0] if host.count(":") == 1 else host


class Guard:
    """ASGI middleware: Host, token, Origin and size checks around ``app``.

    The app sees the path with the ``/<token>`` prefix removed.
    """

    def __init__(self, app: ASGIApp, token: str, max_body: int):
        self.app: ASGIApp = app
        self.token: str = token
        self.max_body: int = max_body

    async def _refuse(self, send: Send, status: int, text: str) -> None:
        await send(
            {
                "type": "http.response.start",
                "status": status,
                "headers": [(b"content-type", b"text/plain; charset=utf-8"), (b"cache-control", b"no-store")],
            }
        )
        await send({"type": "http.response.body", "body": (text + "\n").encode()})

    def problem(self, scope: Scope) -> tuple[int, str] | None:
        """(status, message) refusing the request of ``scope``, or None to let it through."""
        headers = {k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope["headers"]}
        host = headers.get("host", "")
        if host_name(host) not in LOOPBACK:
            return 403, f"host {host!r} refused: this server answers loopback names only"
        path = scope.get("path", "")
        head, _, _ = path.lstrip("/").partition("/")
        if not hmac.compare_digest(head.encode(), self.token.encode()) or not path.startswith(f"/{head}/"):
            return 403, "missing or wrong token: open the URL the server printed"
        origin = headers.get("origin")
        if origin is not None and origin != f"http://{host}":
            return 403, f"origin {origin!r} refused: requests must come from this server's page"
        if scope.get("method") not in ("GET", "HEAD") and origin is None:
            return 403, "a request without Origin refused: requests must come from this server's page"
        site = headers.get("sec-fetch-site")
        if site is not None and site not in ("same-origin", "none"):
            return 403, f"a {site} request refused: requests must come from this server's page"
        length = headers.get("content-length")
        if length is not None and (not length.isdigit() or int(length) > self.max_body):
            return 413, f"request body over {self.max_body} bytes refused"
        return None

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":  # lifespan; no websockets are served
            if scope["type"] == "websocket":
                await send({"type": "websocket.close", "code": 1008})
                return
            await self.app(scope, receive, send)
            return
        refused = self.problem(scope)
        if refused:
            await self._refuse(send, *refused)
            return
        body, more = b"", True
        while more:  # the whole body, at most max_body bytes, before the app sees it
            message = await receive()
            if message["type"] != "http.request":
                return  # the client went away
            body += message.get("body", b"")
            more = message.get("more_body", False)
            if len(body) > self.max_body:
                await self._refuse(send, 413, f"request body over {self.max_body} bytes refused")
                return
        given = False

        async def replay() -> Message:
            nonlocal given
            if not given:
                given = True
                return {"type": "http.request", "body": body, "more_body": False}
            return await receive()

        inner = dict(scope, path=scope["path"][len(self.token) + 1 :])
        inner.pop("raw_path", None)
        await self.app(inner, replay, send)
