"""The one way nodes are started here: inside a network namespace that has only loopback.

DDS discovers peers by multicast on every interface, so on a shared machine a
test's nodes would talk to (and be seen by) the whole network.
:class:`LoopbackNamespace` makes a network namespace holding nothing but
``lo`` (as root ``unshare --net``, otherwise ``unshare -rn``, a user
namespace too), brings ``lo`` up with multicast, checks that ``lo`` is its
only interface, and starts processes in it with ``nsenter`` and with
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` (Iron and later) and
``ROS_LOCALHOST_ONLY=1`` (Humble) set.  Every process started through one
namespace object shares it, so they discover each other and nothing else.
Where a namespace cannot be made, :func:`unavailable` says why; callers skip
or refuse, they never fall back to the host network.

The nodes check, when ``WMRTRACK_ROS2_REQUIRE_ISOLATION=1`` (which
:meth:`LoopbackNamespace.env` sets), that they run where only ``lo``
exists, and refuse to start otherwise (:func:`require_isolation`).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import time
from collections.abc import Iterable, Mapping
from os import PathLike
from pathlib import Path
from typing import Any

__all__ = [
    "ISOLATION_ENV",
    "LoopbackNamespace",
    "NamespaceError",
    "interfaces",
    "require_isolation",
    "unavailable",
]

ISOLATION_ENV = {
    "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
    "ROS_LOCALHOST_ONLY": "1",
    "WMRTRACK_ROS2_REQUIRE_ISOLATION": "1",
}
"""Set in every process started in the namespace."""


class NamespaceError(RuntimeError):
    """A loopback-only namespace could not be made (the message says why)."""


def interfaces(pid: int | str = "self") -> list[str]:
    """The network interfaces of process ``pid``'s network namespace."""
    lines = Path(f"/proc/{pid}/net/dev").read_text().splitlines()[2:]
    return sorted(line.split(":", 1)[0].strip() for line in lines if ":" in line)


def require_isolation() -> None:
    """Refuse (:class:`NamespaceError`) to go on where nodes must be isolated
    (``WMRTRACK_ROS2_REQUIRE_ISOLATION=1``) but interfaces other than ``lo`` exist."""
    if os.environ.get("WMRTRACK_ROS2_REQUIRE_ISOLATION") != "1":
        return
    found = interfaces()
    if found != ["lo"]:
        raise NamespaceError(
            f"isolation required but this process sees the interfaces "
            f"{', '.join(found)}; refusing to start a ROS 2 node"
        )


def _root() -> bool:
    return hasattr(os, "geteuid") and os.geteuid() == 0


def unavailable() -> str | None:
    """Why a loopback-only namespace cannot be made here, or None if it can."""
    for tool in ("unshare", "nsenter", "ip"):
        if shutil.which(tool) is None:
            return f"{tool} (util-linux / iproute2) is not installed"
    try:
        with LoopbackNamespace():
            pass
    except NamespaceError as err:
        return str(err)
    return None


class LoopbackNamespace:
    """A network namespace with only ``lo`` (up, multicast on), held open by a
    ``sleep`` process until :meth:`close` (or the ``with`` block's end).

    :meth:`command` wraps an argv to run inside; :meth:`popen` starts it.
    """

    def __init__(self):
        self.pid: int | None = None
        self._holder = None
        self._user = not _root()

    def __enter__(self) -> LoopbackNamespace:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def open(self) -> None:
        flags = ["--net"] if not self._user else ["--net", "--user", "--map-root-user"]
        try:
            self._holder = subprocess.Popen(
                ["unshare", *flags, "sleep", "infinity"],
                stdin=subprocess.DEVNULL,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.PIPE,
                start_new_session=True,
            )
        except OSError as err:
            raise NamespaceError(f"cannot run unshare: {err}") from None
        self.pid = self._holder.pid
        deadline = time.monotonic() + 5.0
        me = os.readlink("/proc/self/ns/net")
        while True:  # unshare has switched namespace once the holder's differs from ours
            if self._holder.poll() is not None:
                assert self._holder.stderr is not None  # stderr=PIPE
                err = self._holder.stderr.read().decode(errors="replace").strip()
                self._holder = None
                raise NamespaceError(f"cannot make a network namespace (unshare: {err or 'failed'})")
            try:
                if os.readlink(f"/proc/{self.pid}/ns/net") != me and Path(
                    f"/proc/{self.pid}/cmdline"
                ).read_bytes().startswith(b"sleep"):
                    break
            except OSError:
                pass
            if time.monotonic() > deadline:
                self.close()
                raise NamespaceError("unshare did not make a network namespace within 5 s")
            time.sleep(0.01)
        for step in (["ip", "link", "set", "lo", "up"], ["ip", "link", "set", "lo", "multicast", "on"]):
            done = subprocess.run(self.command(step), capture_output=True, text=True, check=False)
            if done.returncode != 0:
                self.close()
                raise NamespaceError(
                    f"cannot bring up lo in the namespace: {' '.join(step)}: {done.stderr.strip()}"
                )
        found = interfaces(self.pid)
        if found != ["lo"]:
            self.close()
            raise NamespaceError(f"the namespace has interfaces besides lo: {', '.join(found)}")

    def command(self, argv: Iterable[str | PathLike[str]]) -> list[str]:
        """``argv`` to run inside the namespace."""
        if self.pid is None:
            raise NamespaceError("the namespace is not open")
        user = ["--user", "--preserve-credentials"] if self._user else []
        return ["nsenter", f"--target={self.pid}", "--net", *user, "--", *map(str, argv)]

    def env(self, base: Mapping[str, str] | None = None) -> dict[str, str]:
        """``base`` (default: this process's environment) with :data:`ISOLATION_ENV`."""
        env = dict(os.environ if base is None else base)
        env.update(ISOLATION_ENV)
        return env

    def popen(
        self, argv: Iterable[str | PathLike[str]], env: Mapping[str, str] | None = None, **kwargs: Any
    ) -> subprocess.Popen[Any]:
        """Start ``argv`` in the namespace (with :meth:`env`); ``kwargs`` go to Popen."""
        return subprocess.Popen(self.command(argv), env=self.env(env), **kwargs)

    def run(
        self, argv: Iterable[str | PathLike[str]], env: Mapping[str, str] | None = None, **kwargs: Any
    ) -> subprocess.CompletedProcess[Any]:
        """Run ``argv`` in the namespace to its end."""
        check = kwargs.pop("check", False)
        return subprocess.run(self.command(argv), env=self.env(env), check=check, **kwargs)

    def close(self) -> None:
        """End the holder; the namespace goes when its last process does."""
        holder, self._holder = self._holder, None
        if holder is not None and holder.poll() is None:
            holder.kill()
            holder.wait()
        if holder is not None and holder.stderr:
            holder.stderr.close()
        self.pid = None
