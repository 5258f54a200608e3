"""rclpy, imported when a node starts, and the node's start and end."""

from __future__ import annotations

import contextlib
import time
from collections.abc import Iterator, Sequence
from types import ModuleType
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.subscription import Subscription

__all__ = ["Inbox", "import_rclpy", "make_executor", "node_context"]

_PACKAGES = ("rclpy", "nav_msgs", "geometry_msgs", "std_msgs", "sensor_msgs", "rosgraph_msgs")


def import_rclpy() -> ModuleType:
    """rclpy, or ModuleNotFoundError naming ``rclpy`` (the command line then
    says ``pip install 'wmrtrack[ros2]'``), also when rclpy is installed but
    cannot load (no RMW implementation, e.g. without ``ros-rmw-fastrtps-cpp``)."""
    try:
        import rclpy

        for name in _PACKAGES[1:]:
            __import__(name + ".msg")
    except ModuleNotFoundError as err:
        name = (err.name or "rclpy").split(".")[0]
        raise ModuleNotFoundError(
            f"No module named {name!r}", name=name if name in _PACKAGES else "rclpy"
        ) from None
    except ImportError as err:  # e.g. librmw_fastrtps_cpp.so: cannot open shared object file
        raise ModuleNotFoundError(f"rclpy cannot load: {err}", name="rclpy") from None
    return rclpy


@contextlib.contextmanager
def node_context(args: Sequence[str]) -> Iterator[ModuleType]:
    """rclpy initialised with ``args`` (``--ros-args ...``) for the block, then shut
    down; only inside the isolation the environment demands
    (:func:`wmrtrack.ros2.isolation.require_isolation`)."""
    from wmrtrack.errors import ScenarioError
    from wmrtrack.ros2.isolation import NamespaceError, require_isolation

    try:
        require_isolation()
    except NamespaceError as err:
        raise ScenarioError([str(err)]) from None
    rclpy = import_rclpy()
    from rclpy.signals import SignalHandlerOptions

    rclpy.init(args=["wmrtrack", *args], signal_handler_options=SignalHandlerOptions.NO)
    try:
        yield rclpy
    finally:
        with contextlib.suppress(Exception):
            rclpy.try_shutdown()


def make_executor() -> SingleThreadedExecutor:
    """The executor the nodes spin in: rclpy's ``SingleThreadedExecutor`` (the
    experimental ``EventsExecutor`` of Kilted's wheels hung in lockstep here)."""
    from rclpy.executors import SingleThreadedExecutor

    return SingleThreadedExecutor()


class Inbox:
    """A node's subscriptions read in the calling thread, without an executor:
    one rcl wait set, and each message taken from a ready subscription handed
    to that subscription's callback, all of them in the order the middleware
    received them (``received_timestamp``).  No thread, no queue and no task per
    message: the simulated robot's period loop waits here for its commands.
    Nothing else of the node (timers, services, parameter services) is served."""

    def __init__(self, node: Node, subscriptions: Sequence[Subscription[Any]]):
        from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

        self._subs = list(subscriptions)
        self._callbacks: list[Any] = [sub.callback for sub in self._subs]  # each takes the message
        handle = node.context.handle
        if handle is None:
            raise RuntimeError("rclpy is shut down: no wait set")
        self._wait_set = _rclpy.WaitSet(len(self._subs), 0, 0, 0, 0, 0, handle)

    def wait(self, timeout_s: float) -> int:
        """Wait up to ``timeout_s`` [s] for a message, then take every one that
        is there; returns how many were handed on."""
        ws = self._wait_set
        ws.clear_entities()
        for sub in self._subs:
            ws.add_subscription(sub.handle)
        ws.wait(max(0, round(timeout_s * 1e9)))
        taken = []  # (received [ns], order taken, callback, message)
        for i, (sub, callback) in enumerate(zip(self._subs, self._callbacks)):
            if not ws.is_ready("subscription", i):
                continue
            with sub.handle:
                while (got := sub.handle.take_message(sub.msg_type, sub.raw)) is not None:
                    taken.append((got[1].get("received_timestamp", 0), len(taken), callback, got[0]))
        if len(taken) > 1:
            taken.sort(key=lambda m: m[:2])
        for _, _, callback, msg in taken:
            callback(msg)
        return len(taken)

    def wait_until(self, deadline: float) -> None:
        """Hand on messages as they come until the steady clock (``time.monotonic``) reaches ``deadline``."""
        while (left := deadline - time.monotonic()) > 0:
            self.wait(left)
