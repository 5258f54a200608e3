"""rclpy, imported when a node starts, and the node's start and end."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Sequence
from types import ModuleType
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from rclpy.executors import SingleThreadedExecutor

__all__ = ["import_rclpy", "make_executor", "node_context"]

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
