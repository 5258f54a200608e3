"""Reading a rosbag2 (sqlite3 or MCAP) as a :class:`~wmrtrack.studies.identify.log.Log`, with ``rosbags``.

The bag contract (topic names set by ``[identify]`` or the options):

* ``/odom``, ``nav_msgs/msg/Odometry``: time = ``header.stamp``;
  v = ``twist.twist.linear.x`` [m/s], omega = ``twist.twist.angular.z``
  [rad/s] (REP 103/105: the twist in the body frame); x, y and the yaw of
  ``pose.pose`` as the pose.
* the applied wheel torques, one of:

  - ``/joint_states``, ``sensor_msgs/msg/JointState`` with ``effort`` [N m]:
    time = ``header.stamp``, tau_L and tau_R the efforts of the two
    ``joints`` (by name);
  - ``/wmrtrack_controller/tracking`` (``std_msgs/msg/Float64MultiArray``,
    ``ros2.interface.TRACKING_FIELDS``): tau_L, tau_R of entries 6, 7 at the
    controller time t of entry 0, which counts from the first odometry
    message the controller received, so t + the first odometry stamp is put
    on the odometry clock.

  Each torque is taken as held until the next (``zoh``).

A bag of a velocity-mode run (a ``geometry_msgs`` Twist or TwistStamped
command topic and no efforts) is refused: its wheel torques are the robot's
own loop's, not logged.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from wmrtrack.errors import ScenarioError
from wmrtrack.studies.identify.log import Log
from wmrtrack.studies.identify.spec import IdentifySpec

ODOMETRY = "nav_msgs/msg/Odometry"
JOINT_STATE = "sensor_msgs/msg/JointState"
MULTI_ARRAY = "std_msgs/msg/Float64MultiArray"
TWISTS = ("geometry_msgs/msg/Twist", "geometry_msgs/msg/TwistStamped")


def _stamp(header) -> float:
    return float(header.stamp.sec) + 1e-9 * float(header.stamp.nanosec)


def _yaw(q) -> float:
    from wmrtrack.model.angles import yaw_of

    return yaw_of(q.x, q.y, q.z, q.w)


def read_bag(path: Path, spec: IdentifySpec) -> Log:
    """The :class:`Log` of the bag at ``path`` (module docstring); a
    ScenarioError of one line for a bag that breaks the contract."""
    from rosbags.highlevel import AnyReader

    source = str(path)
    try:
        reader = AnyReader([path])
        reader.open()
    except Exception as err:  # rosbags raises its own error types for unreadable bags
        why = " ".join(str(err).split())
        if "magic" in why.lower():  # an MCAP file without its end: its writer never closed it
            why = f"truncated: the MCAP file ends before its footer, as a killed recorder leaves it; {why}"
        raise ScenarioError([f"{source}: not a readable rosbag2 ({why})"], source) from None
    try:
        topics = {c.topic: c.msgtype for c in reader.connections}
        odom = spec.odometry_topic
        if topics.get(odom) != ODOMETRY:
            what = f"is {topics[odom]}" if odom in topics else "is missing"
            raise ScenarioError(
                [
                    f"{source}: odometry topic {odom} ({ODOMETRY}) {what}; "
                    f"topics: {', '.join(sorted(topics)) or 'none'}"
                ],
                source,
            )
        t, v, w, x, y, th = _odometry(reader, odom)
        torques = _joint_efforts(reader, spec, topics, source)
        if torques is None:
            torques = _tracking(reader, spec, topics, source, t)
        if torques is None:
            commands = [k for k, m in topics.items() if m in TWISTS]
            if commands:
                raise ScenarioError(
                    [
                        f"{source}: a velocity-mode log (velocity commands on {commands[0]}) "
                        "records no applied torques; M and I need the torques"
                    ],
                    source,
                )
            raise ScenarioError(
                [
                    f"{source}: no torques: neither {spec.joint_states_topic} ({JOINT_STATE} with effort) "
                    f"nor {spec.tracking_topic} ({MULTI_ARRAY}) is in the bag"
                ],
                source,
            )
    finally:
        reader.close()
    tt, tl, tr = torques
    return Log.checked(
        t=t,
        t_torque=tt,
        tau_l=tl,
        tau_r=tr,
        v=v,
        omega=w,
        x=x,
        y=y,
        theta=np.unwrap(th),
        hold="zoh",
        source=source,
    )


def _odometry(reader, topic: str):
    rows = []
    conns = [c for c in reader.connections if c.topic == topic]
    for conn, _, raw in reader.messages(connections=conns):
        m = reader.deserialize(raw, conn.msgtype)
        p = m.pose.pose
        rows.append(
            (
                _stamp(m.header),
                m.twist.twist.linear.x,
                m.twist.twist.angular.z,
                p.position.x,
                p.position.y,
                _yaw(p.orientation),
            )
        )
    a = np.array(rows, dtype=np.float64).reshape(-1, 6)
    return a[:, 0], a[:, 1], a[:, 2], a[:, 3], a[:, 4], a[:, 5]


def _joint_efforts(reader, spec: IdentifySpec, topics: dict, source: str):
    topic = spec.joint_states_topic
    if topics.get(topic) != JOINT_STATE:
        return None
    left, right = spec.joints
    rows = []
    conns = [c for c in reader.connections if c.topic == topic]
    for conn, _, raw in reader.messages(connections=conns):
        m = reader.deserialize(raw, conn.msgtype)
        names = list(m.name)
        effort = np.asarray(m.effort, dtype=np.float64)
        if left not in names or right not in names:
            raise ScenarioError(
                [
                    f"{source}: {topic} has no joint {left if left not in names else right} "
                    f"(joints: {', '.join(names)})"
                ],
                source,
            )
        if len(effort) != len(names):
            return None  # no efforts recorded (a JointState of positions and velocities only)
        rows.append((_stamp(m.header), effort[names.index(left)], effort[names.index(right)]))
    if not rows:
        return None
    a = np.array(rows, dtype=np.float64)
    return a[:, 0], a[:, 1], a[:, 2]


def _tracking(reader, spec: IdentifySpec, topics: dict, source: str, t_odom: np.ndarray):
    from wmrtrack.plants.tracking import TRACKING

    topic = spec.tracking_topic
    if topics.get(topic) != MULTI_ARRAY or len(t_odom) == 0:
        return None
    rows = []
    conns = [c for c in reader.connections if c.topic == topic]
    for conn, _, raw in reader.messages(connections=conns):
        d = np.asarray(reader.deserialize(raw, conn.msgtype).data, dtype=np.float64)
        if len(d) <= TRACKING["tau_r"]:
            raise ScenarioError(
                [f"{source}: {topic} messages have {len(d)} entries, not wmrtrack's ~/tracking"], source
            )
        rows.append((d[TRACKING["t"]], d[TRACKING["tau_l"]], d[TRACKING["tau_r"]]))
    if not rows:
        return None
    a = np.array(rows, dtype=np.float64)
    return a[:, 0] + t_odom[0], a[:, 1], a[:, 2]
