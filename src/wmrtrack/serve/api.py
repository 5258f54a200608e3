"""Starting the server: :func:`serve` in the background (a notebook), :func:`start`
for the command line.  The server binds 127.0.0.1 only."""

from __future__ import annotations

import socket
import threading
from collections.abc import Iterable
from os import PathLike
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import uvicorn

    from wmrtrack.scenario.scenario import Scenario
    from wmrtrack.serve.simulate import Session

__all__ = ["Served", "serve"]

HOST = "127.0.0.1"


class Served(str):
    """The page's URL (a str), with :meth:`stop` and the :class:`~wmrtrack.serve.simulate.Session`."""

    server: uvicorn.Server | None = None
    thread: threading.Thread | None = None
    session: Session | None = None

    def stop(self, timeout: float = 5.0) -> None:
        """Stop the server and wait for it (at most ``timeout`` s)."""
        if self.server is not None:
            self.server.should_exit = True
        if self.thread is not None:
            self.thread.join(timeout)


def _scenario(scenario: Scenario | str | PathLike[str] | None) -> Scenario:
    from wmrtrack.scenario.scenario import Scenario, load_scenario

    if scenario is None:
        from wmrtrack.studies import paper

        return paper.cases()["nominal"]
    if isinstance(scenario, Scenario):
        return scenario
    return load_scenario(scenario)


def bind(port: int) -> socket.socket:
    """A listening TCP socket on 127.0.0.1:``port`` (0: a free port); ScenarioError
    naming the port if it cannot be had."""
    from wmrtrack.errors import ScenarioError

    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.bind((HOST, port))
        sock.listen(64)
    except OSError as err:
        sock.close()
        raise ScenarioError(
            [(f"--port {port}: cannot listen on {HOST}:{port}: {err.strerror or err}")]
        ) from None
    return sock


def start(
    scenario: Scenario | str | PathLike[str] | None = None,
    port: int = 0,
    laws: str | Iterable[tuple[str, str]] | None = None,
) -> tuple[uvicorn.Server, socket.socket, str, Session]:
    """(uvicorn server, socket, URL, session), not yet running.

    ``scenario``: a Scenario, a path to a scenario file, or None (the paper's
    nominal case); ``laws``: (steering, velocity) pairs or ``"ailon+ismc,..."``
    (default every registered pair).  Raises ScenarioError for a bad scenario,
    law list or port.
    """
    import uvicorn

    from wmrtrack.serve.app import make_app
    from wmrtrack.serve.controls import parse_laws
    from wmrtrack.serve.security import new_token
    from wmrtrack.serve.simulate import Session

    if isinstance(laws, str):
        laws = parse_laws(laws)
    sock = bind(port)  # first: a port that is taken fails before anything is loaded
    try:
        session = Session(_scenario(scenario), laws)
    except BaseException:
        sock.close()
        raise
    token = new_token()
    url = f"http://{HOST}:{sock.getsockname()[1]}/{token}/"
    config = uvicorn.Config(
        make_app(session, token),
        log_level="warning",
        access_log=False,
        lifespan="off",
        server_header=False,
        date_header=False,
        timeout_graceful_shutdown=1,
    )
    return uvicorn.Server(config), sock, url, session


def serve(
    scenario: Scenario | str | PathLike[str] | None = None,
    *,
    port: int = 0,
    laws: str | Iterable[tuple[str, str]] | None = None,
    open_browser: bool = False,
) -> Served:
    """Start ``wmrtrack serve`` in the background (daemon threads) and return its URL.

    The kernels of the law pairs offered compile or load in the background; the
    page shows their progress.  ``url.stop()`` stops the server.

    >>> url = wmrtrack.serve("scenarios/paper_nominal.toml", laws="ailon+ismc")  # doctest: +SKIP
    """
    import time

    server, sock, url, session = start(scenario, port, laws)
    thread = threading.Thread(
        target=server.run, kwargs={"sockets": [sock]}, name="wmrtrack-serve", daemon=True
    )
    thread.start()
    threading.Thread(target=session.warm, name="wmrtrack-serve-warm", daemon=True).start()
    deadline = time.monotonic() + 10
    while not server.started and thread.is_alive() and time.monotonic() < deadline:
        time.sleep(0.01)
    if not server.started:
        server.should_exit = True
        raise RuntimeError(f"wmrtrack serve: the server at {url} did not start")
    out = Served(url)
    out.server, out.thread, out.session = server, thread, session
    if open_browser:
        import webbrowser

        webbrowser.open(url)
    return out
