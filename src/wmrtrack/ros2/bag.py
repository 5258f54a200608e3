"""Recording a run as a rosbag2 (MCAP storage) with ``rosbags``, without the ROS 2 CLI.

``wmrtrack ros2 run --bag DIR`` starts a third node, ``wmrtrack_bag``, in the
run's namespace beside the controller and the simulated robot.  It subscribes
to every topic of the run (:func:`run_topics`) with raw subscriptions, so the
bytes written are the CDR the publishers sent, as ``ros2 bag record`` stores
them, and each message's timestamp is its arrival on the system clock [ns]
(rosbag2's default).  A subscriber in its own process rather than the nodes'
own publishes: the nodes' periods carry no writing, the bag holds what went
over DDS (a message lost on the wire is missing from it too), and the same
recorder records a stack where no wmrtrack node publishes (a real robot's
odometry).

Topics (types as rosbag2 names them): ``/odom`` (``nav_msgs/msg/Odometry``),
``/joint_states`` (``sensor_msgs/msg/JointState``), ``/clock``
(``rosgraph_msgs/msg/Clock``), the command (``std_msgs/msg/Float64MultiArray``,
or ``geometry_msgs/msg/TwistStamped`` / ``Twist`` in velocity mode),
``/wmrtrack_controller/tracking``, the run's scenario as the controller
publishes it (``/wmrtrack_controller/scenario``, ``std_msgs/msg/String``,
transient local: latched) and the path topic when the run follows one
(``nav_msgs/msg/Path``).  The scenario's text is also in the
bag's ``metadata.yaml`` (``custom_data: wmrtrack.scenario``).

The recorder announces itself on :data:`READY_TOPIC` (a publisher of
``std_msgs/Empty`` that publishes nothing) once each of its subscriptions
has met its publisher; the simulated robot, told to (``wait_for_bag``),
sends its first odometry only after that, so the bag starts with period 0.
On SIGINT or SIGTERM it takes what is still arriving (until nothing came for
``drain`` seconds) and closes the bag: the MCAP summary and metadata.yaml are
written only then, so a bag of a recorder that was killed has neither.
"""

from __future__ import annotations

import importlib
import signal
import time
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from wmrtrack.ros2.interface import (
    CLOCK_TOPIC,
    JOINT_STATES_TOPIC,
    ODOM_TOPIC,
    TRACKING_TOPIC,
    command_topic,
)

__all__ = ["BAG_NODE", "READY_TOPIC", "SCENARIO_TOPIC", "check_bag_target", "record", "run_topics"]

BAG_NODE = "wmrtrack_bag"
READY_TOPIC = "/wmrtrack_bag/ready"
"""The recorder has met every publisher it waits for (a publisher on it, no message)."""
SCENARIO_TOPIC = "/wmrtrack_controller/scenario"
"""The controller's ``~/scenario``: the scenario file's text, latched."""
SCENARIO_KEY = "wmrtrack.scenario"
"""``custom_data`` key of the scenario's text in the bag's metadata.yaml."""

LATCHED = (SCENARIO_TOPIC,)


def run_topics(mode: str, unstamped: bool = False, path_topic: str = "") -> list[tuple[str, str]]:
    """(topic, rosbag2 type) of every topic a run publishes (module docstring)."""
    if mode == "effort":
        cmd = "std_msgs/msg/Float64MultiArray"
    else:
        cmd = "geometry_msgs/msg/Twist" if unstamped else "geometry_msgs/msg/TwistStamped"
    topics = [
        (ODOM_TOPIC, "nav_msgs/msg/Odometry"),
        (JOINT_STATES_TOPIC, "sensor_msgs/msg/JointState"),
        (CLOCK_TOPIC, "rosgraph_msgs/msg/Clock"),
        (command_topic(mode, unstamped), cmd),
        (TRACKING_TOPIC, "std_msgs/msg/Float64MultiArray"),
        (SCENARIO_TOPIC, "std_msgs/msg/String"),
    ]
    if path_topic:
        topics.append((path_topic, "nav_msgs/msg/Path"))
    return topics


def check_bag_target(bag: Path) -> None:
    """Refuse (one line) a ``--bag`` that is a file or a folder with anything in it."""
    from wmrtrack.errors import ScenarioError

    if bag.exists() and not bag.is_dir():
        raise ScenarioError([f"--bag {bag}: exists and is not a folder"])
    if bag.is_dir() and any(bag.iterdir()):
        raise ScenarioError([f"--bag {bag}: folder exists and is not empty (a bag is never overwritten)"])


def _message_class(msgtype: str) -> type[Any]:
    pkg, _, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


def _qos_rows(latched: bool) -> list[Any]:
    """The offered QoS written into the bag's metadata (reliable; transient local when latched)."""
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

    never = QosTime(sec=0x7FFFFFFF, nsec=0xFFFFFFFF)
    return [
        Qos(
            history=QosHistory.KEEP_LAST,
            depth=1 if latched else 10,
            reliability=QosReliability.RELIABLE,
            durability=QosDurability.TRANSIENT_LOCAL if latched else QosDurability.VOLATILE,
            deadline=never,
            lifespan=never,
            liveliness=QosLiveliness.AUTOMATIC,
            liveliness_lease_duration=never,
            avoid_ros_namespace_conventions=False,
        )
    ]


def record(
    into: Path,
    topics: Sequence[tuple[str, str]],
    ros_args: Iterable[str] = (),
    scenario_text: str = "",
    latched: Sequence[str] = (),
    drain: float = 0.3,
) -> dict[str, int]:
    """Record ``topics`` ((name, rosbag2 type)) into the new rosbag2 ``into``
    (MCAP, format version 9) until SIGINT or SIGTERM; returns the count per
    topic.  ``latched`` topics (and the scenario's) are subscribed transient
    local; the others volatile, which matches any publisher (Nav2's
    planner publishes its path volatile).  ``into`` must not exist, or be an empty folder (it is replaced)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore
    from std_msgs.msg import Empty

    from wmrtrack.ros2.support import make_executor, node_context

    store = get_typestore(Stores.ROS2_KILTED)
    classes = {topic: _message_class(msgtype) for topic, msgtype in topics}
    latched_topics = {*LATCHED, *latched}
    stop = []

    def on_signal(signum, frame):
        stop.append(signum)

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    if into.is_dir() and not any(into.iterdir()):
        into.rmdir()
    writer = Writer(into, version=9, storage_plugin=StoragePlugin.MCAP)
    if scenario_text:
        writer.set_custom_data(SCENARIO_KEY, scenario_text)
    writer.open()
    counts = {topic: 0 for topic, _ in topics}
    last = [time.monotonic()]
    try:
        conns = {
            topic: writer.add_connection(
                topic, msgtype, typestore=store, offered_qos_profiles=_qos_rows(topic in latched_topics)
            )
            for topic, msgtype in topics
        }
        with node_context(list(ros_args)) as rclpy:
            from rclpy.node import Node

            node = Node(BAG_NODE)

            def writer_of(topic: str):
                conn = conns[topic]

                def on_message(data: bytes) -> None:
                    writer.write(conn, time.time_ns(), data)
                    counts[topic] += 1
                    last[0] = time.monotonic()

                return on_message

            subs = []
            for topic, _ in topics:
                qos = QoSProfile(
                    depth=1 if topic in latched_topics else 1000,
                    history=HistoryPolicy.KEEP_LAST,
                    reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.TRANSIENT_LOCAL
                    if topic in latched_topics
                    else DurabilityPolicy.VOLATILE,
                )
                subs.append(node.create_subscription(classes[topic], topic, writer_of(topic), qos, raw=True))
            executor = make_executor()
            executor.add_node(node)
            # waited for: every publisher of the run but a planner's (it may come later; latched)
            waited = [s for s, (_, msgtype) in zip(subs, topics) if msgtype != "nav_msgs/msg/Path"]
            ready = None
            try:
                while not stop and rclpy.ok():
                    executor.spin_once(timeout_sec=0.05)
                    if ready is None and all(s.get_publisher_count() > 0 for s in waited):
                        ready = node.create_publisher(Empty, READY_TOPIC, 1)
                last[0] = time.monotonic()
                while rclpy.ok() and time.monotonic() - last[0] < drain:  # what is still coming
                    executor.spin_once(timeout_sec=drain / 4)
            finally:
                executor.shutdown(timeout_sec=1.0)
                node.destroy_node()
    finally:
        writer.close()
        for s, handler in old.items():
            signal.signal(s, handler)
    return counts


def read_scenario(path: Path) -> str:
    """The scenario text of a run's bag (``custom_data`` of its metadata.yaml), '' if absent."""
    from ruamel.yaml import YAML  # rosbags' own YAML library

    meta = YAML(typ="safe").load((Path(path) / "metadata.yaml").read_text(encoding="utf-8"))
    custom = (meta or {}).get("rosbag2_bagfile_information", {}).get("custom_data") or {}
    return str(custom.get(SCENARIO_KEY, ""))
