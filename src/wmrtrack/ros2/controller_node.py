"""The ``wmrtrack_controller`` node: the scenario's :class:`~wmrtrack.runtime.Controller` on ``/odom``.

Event-driven: each ``nav_msgs/Odometry`` message is answered by one control
update and one command, so no period of latency is added (``timer_period``
> 0 steps on a timer instead, with the latest odometry).  The pose is read in
the odom frame, the twist in the body frame: v = ``twist.linear.x``, omega =
``twist.angular.z`` (REP 103/105); the heading is the quaternion's yaw, kept
continuous.  Time t [s] is the odometry's ``header.stamp`` since the first
message (``time_source = "stamp"``, the default: the time the measurement
was taken, and deterministic in lockstep), or the node clock's time since
then (``"clock"``; ``use_sim_time`` follows ``/clock``).

Commands: ``effort`` mode, ``std_msgs/Float64MultiArray`` of the wheel
torques [N m] in the order of ``joints`` (reliable QoS, as
``JointGroupEffortController`` subscribes); ``velocity`` mode, the steering
law's (v_c, omega_c) as ``geometry_msgs/TwistStamped`` (or ``Twist`` with
``unstamped``).  After every update ``~/tracking`` (layout:
:mod:`wmrtrack.ros2.interface`).  Once at the start, ``~/scenario``: the
scenario file's text (``std_msgs/String``, transient local: latched).

Paths (``path_topic``): each ``nav_msgs/Path`` is checked and made a
waypoint reference (:mod:`wmrtrack.ros2.path`), at once in lockstep, else on
a worker thread, and replaces the reference at the next update after: the
reference's t = 0 there, the velocity law's integrals zero (as at a start),
``~/tracking``'s t going on; a path that cannot be followed keeps the
current reference with one warning.

Safety: odometry older than ``stale_after`` [s] (steady clock, so it is seen
even when ``/clock`` stops) -> zero commands every period and one warning,
until odometry comes back; a singular steering law, non-finite torques or a
position error beyond ``max_error`` [m] -> zero commands and an error until
``~/reset`` (``std_msgs/Empty`` topic, and a ``std_srvs/Trigger`` service
where ``std_srvs`` is installed), which also restarts t = 0 at the next
odometry.  In ``lockstep`` the node answers every odometry message exactly
once (zeros in a fault) and sends nothing else, so that the simulated robot
can pair commands with periods by order; stale detection is then off (the
robot waits for the node, not the other way round).
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol, cast

import numpy as np

from wmrtrack.ros2.interface import (
    CONTROLLER_NODE,
    JOINTS,
    ODOM_TOPIC,
    STATUS,
    TRACKING,
    TRACKING_FIELDS,
    command_topic,
    unwrap,
    yaw_of,
)
from wmrtrack.runtime.compiled import OUT_FIELDS

_VC, _WC = OUT_FIELDS.index("v_c"), OUT_FIELDS.index("omega_c")

if TYPE_CHECKING:
    from rclpy.node import Node

    from wmrtrack.runtime.controller import Controller
    from wmrtrack.scenario.scenario import Scenario

__all__ = ["PARAMETERS", "make_node", "run_controller"]

PARAMETERS: dict[str, tuple[Any, str]] = {
    "scenario": ("", "the scenario file (read when the node starts)"),
    "mode": ("effort", "effort: wheel torques; velocity: (v_c, omega_c) to a diff_drive_controller"),
    "unstamped": (False, "velocity mode: geometry_msgs/Twist instead of TwistStamped"),
    "odom_topic": (ODOM_TOPIC, "odometry in (nav_msgs/Odometry)"),
    "odom_reliable": (
        True,
        ("reliable odometry subscription (false: best effort, which also takes best-effort publishers)"),
    ),
    "command_topic": (
        "",
        (
            "commands out; empty: /effort_controller/commands, "
            "/diff_drive_controller/cmd_vel or .../cmd_vel_unstamped"
        ),
    ),
    "joints": (list(JOINTS), "effort mode: joint order of the command array"),
    "left_joint": (JOINTS[0], "which of joints is the left wheel"),
    "right_joint": (JOINTS[1], "which of joints is the right wheel"),
    "base_frame": ("base_link", "frame_id of TwistStamped commands"),
    "stale_after": (0.5, "odometry older than this [s] -> zero commands"),
    "max_error": (10.0, "position error beyond this [m] -> diverged, zeros until ~/reset"),
    "time_source": ("stamp", "stamp: t from the odometry's header.stamp; clock: from the node clock"),
    "timer_period": (0.0, "0: one update per odometry message; > 0: on a timer of this period [s]"),
    "lockstep": (False, "answer every odometry message exactly once, no stale detection"),
    "tracking": (True, "publish ~/tracking"),
    "tracking_every": (1, "publish ~/tracking every this many updates (and whenever the status is not ok)"),
    "path_topic": ("", "nav_msgs/Path to follow (empty: the scenario's [reference] only)"),
    "path_speed": (0.5, "speed along a path [m/s]"),
    "path_spacing": (0.5, "knot spacing of a path's spline [m]: detail shorter than it is smoothed out"),
    "odom_frame": ("odom", "the odometry frame: paths in it are used as they are"),
    "path_frame": ("", "a second path frame (e.g. map), moved into odom by map_to_odom"),
    "map_to_odom": ([0.0, 0.0, 0.0], "static transform path_frame -> odom: X [m], Y [m], YAW [rad]"),
    "path_future_tolerance": (1.0, "a path stamped further ahead of the node's clock [s] is refused"),
}
"""ROS parameters of the node: name -> (default, meaning)."""


SERVE_EVERY = 0.05
"""[s] between the executor's turns for the node's services while odometry drives the updates."""


def make_node(controller: Controller, **defaults: Any) -> Node:
    """The node (rclpy initialised) around ``controller`` (a :class:`~wmrtrack.runtime.Controller`);
    ``defaults`` replace :data:`PARAMETERS`' defaults (``--ros-args -p`` still overrides)."""
    from nav_msgs.msg import Odometry
    from rclpy.node import Node
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Empty, Float64MultiArray, MultiArrayDimension

    class ControllerNode(Node):
        def __init__(self):
            super().__init__(CONTROLLER_NODE)
            for name, (value, _meaning) in PARAMETERS.items():
                self.declare_parameter(name, defaults.get(name, value))
            p = {name: self.get_parameter(name).value for name in PARAMETERS}
            if p["mode"] not in ("effort", "velocity"):
                raise ValueError(f"parameter mode = {p['mode']!r}: effort or velocity")
            if p["time_source"] not in ("stamp", "clock"):
                raise ValueError(f"parameter time_source = {p['time_source']!r}: stamp or clock")
            joints = list(p["joints"])
            for key in ("left_joint", "right_joint"):
                if p[key] not in joints:
                    raise ValueError(f"parameter {key} = {p[key]!r} is not one of joints {joints}")
            self.p = p
            self.ctl = controller
            self.order = [(0 if j == p["left_joint"] else 1 if j == p["right_joint"] else -1) for j in joints]
            self.effort = p["mode"] == "effort"
            reliable = QoSProfile(
                depth=10, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE
            )
            odom_qos = (
                reliable
                if p["odom_reliable"]
                else QoSProfile(
                    depth=10, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.BEST_EFFORT
                )
            )
            topic = p["command_topic"] or command_topic(p["mode"], p["unstamped"])
            # the command's message class, as the parameters choose: Float64MultiArray, Twist or TwistStamped
            self.msg_type: type[Any]
            if self.effort:
                self.msg_type = Float64MultiArray
            else:
                from geometry_msgs.msg import Twist, TwistStamped

                self.msg_type = Twist if p["unstamped"] else TwistStamped
            self.command_pub = self.create_publisher(self.msg_type, topic, reliable)
            self.tracking_pub = (
                self.create_publisher(Float64MultiArray, "~/tracking", reliable) if p["tracking"] else None
            )
            if p["tracking_every"] < 1:
                raise ValueError(f"parameter tracking_every = {p['tracking_every']}: a whole number >= 1")
            # the messages, serialized once, their changing fields written in place each period
            from wmrtrack.ros2 import cdr

            command = self.msg_type()
            if self.effort:
                command.data = [0.0] * len(self.order)
                fields = cdr.array_fields(len(self.order))
            elif p["unstamped"]:
                fields = cdr.TWIST_FIELDS
            else:
                command.header.frame_id = p["base_frame"]
                fields = cdr.TWIST_STAMPED_FIELDS
            self._command = cdr.Outgoing(self.command_pub, command, fields)
            self._command_values = [0.0] * len(fields)
            tracking = Float64MultiArray()
            tracking.layout.dim = [
                MultiArrayDimension(label="fields", size=len(TRACKING_FIELDS), stride=len(TRACKING_FIELDS))
            ]
            tracking.data = [0.0] * len(TRACKING_FIELDS)
            self._tracking = (
                None
                if self.tracking_pub is None
                else cdr.Outgoing(self.tracking_pub, tracking, cdr.array_fields(len(TRACKING_FIELDS)))
            )
            self._tracking_data = [0.0] * len(TRACKING_FIELDS)
            self._odometry = cdr.Reader(Odometry, cdr.odometry)
            self._from_out = [(TRACKING[n], OUT_FIELDS.index(n)) for n in OUT_FIELDS if n in TRACKING]
            self.scenario_pub = None
            if p["scenario"]:  # its text, latched: what a bag of the run keeps as its scenario
                from rclpy.qos import DurabilityPolicy
                from std_msgs.msg import String

                latched = QoSProfile(
                    depth=1,
                    history=HistoryPolicy.KEEP_LAST,
                    reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.TRANSIENT_LOCAL,
                )
                self.scenario_pub = self.create_publisher(String, "~/scenario", latched)
                try:
                    text = Path(p["scenario"]).read_text(encoding="utf-8")
                except (OSError, UnicodeDecodeError) as err:
                    text = f"# {p['scenario']}: not readable ({err})"
                self.scenario_pub.publish(String(data=text))
            self.create_subscription(Empty, "~/reset", lambda msg: self.reset(), reliable)
            try:
                from std_srvs.srv import Trigger  # pyright: ignore[reportMissingImports]  (optional, caught)

                self.create_service(Trigger, "~/reset", self._reset_service)
            except ImportError:  # no std_srvs among the PyPI wheels: the topic serves
                pass
            self.t0 = None  # ns of t = 0
            self.t_last = -math.inf
            self.yaw = None
            self.state = None
            self.last_rx = None  # steady time of the last odometry [s]
            self.last_zero = -math.inf  # steady time of the last stale zero command [s]
            self.stale = False
            self.fault = None  # "singular" | "diverged" until reset
            self.updates = 0
            self.base = controller  # the scenario's reference; a path gets its own Controller
            self.pending = None  # (Controller, stamp sec, nanosec) adopted at the next update
            self.path_stamp = (0, 0)
            self.origin = 0.0  # controller time [s] of the followed reference's t = 0
            self.origin_due = False  # set origin at the next update
            self.warned_frames = set()
            self.path_settings = None
            self.builds = None  # the worker's queue of paths to build (real time)
            import threading

            self.path_lock = threading.Lock()
            if p["path_topic"]:
                from wmrtrack.ros2.path import PathSettings

                m2o = [float(v) for v in p["map_to_odom"]]
                if len(m2o) != 3 or not all(math.isfinite(v) for v in m2o):
                    raise ValueError(f"parameter map_to_odom = {m2o}: three finite numbers X Y YAW")
                if not p["path_speed"] > 0:
                    raise ValueError(f"parameter path_speed = {p['path_speed']}: must be > 0")
                steering = getattr(getattr(controller.scenario, "steering", None), "type", "")
                self.path_settings = PathSettings(
                    speed=float(p["path_speed"]),
                    spacing=float(p["path_spacing"]),
                    odom_frame=p["odom_frame"],
                    path_frame=p["path_frame"],
                    map_to_odom=(m2o[0], m2o[1], m2o[2]),
                    future_tolerance=float(p["path_future_tolerance"]),
                    steering=str(steering),
                )
                from nav_msgs.msg import Path as PathMsg

                # volatile: matches any publisher (Nav2's planner publishes its path volatile)
                self.create_subscription(PathMsg, p["path_topic"], self.on_path, reliable)
                if not p["lockstep"]:
                    import queue
                    import threading

                    self.builds = queue.Queue()
                    threading.Thread(target=self.build_paths, name="wmrtrack-paths", daemon=True).start()
            self.create_subscription(
                self._odometry.msg_type, p["odom_topic"], self.on_odometry, odom_qos, raw=True
            )
            # stale odometry is looked for between callbacks (run_controller's loop), the
            # wait for a message ending when it turns stale: no timer wakes the node
            # while odometry flows
            self.watch_period = min(controller.period, p["stale_after"])
            if p["timer_period"] > 0:
                self.create_timer(p["timer_period"], self.on_timer)
            self.get_logger().info(
                f"{p['mode']} mode: /odom -> {topic}; control period {controller.period:g} s"
                f"{', lockstep' if p['lockstep'] else ''}"
            )

        # --- input ----------------------------------------------------------------------------

        def now_ns(self) -> int:
            return self.get_clock().now().nanoseconds

        def on_odometry(self, raw: bytes) -> None:
            self.last_rx = time.monotonic()
            if self.stale:
                self.stale = False
                self.get_logger().info("odometry is back")
            sec, nsec, x, y, qx, qy, qz, qw, v, w = self._odometry(raw)
            self.yaw = unwrap(yaw_of(qx, qy, qz, qw), self.yaw)
            ns = int(sec) * 1_000_000_000 + int(nsec) if self.p["time_source"] == "stamp" else self.now_ns()
            if self.t0 is None:
                self.t0 = ns
                self.t_last = -math.inf
                self.ctl.reset()
                self.origin_due = True
            t = (ns - self.t0) * 1e-9
            if t < self.t_last:
                self.get_logger().warning(
                    f"odometry time went back ({t:.6f} s < {self.t_last:.6f} s); starting over at t = 0"
                )
                self.t0, t = ns, 0.0
                self.ctl.reset()
                self.origin_due = True
            self.state = (t, x, y, self.yaw, v, w)
            if self.p["timer_period"] <= 0:
                self.update(*self.state)

        def on_timer(self) -> None:
            if self.state is None or self.stale or self.t0 is None:
                return
            t = (self.now_ns() - self.t0) * 1e-9 if self.p["time_source"] == "clock" else self.state[0]
            if t >= self.t_last:
                self.update(t, *self.state[1:])

        def on_path(self, msg) -> None:
            """Take a path's poses; :meth:`build` checks it and makes its Controller, at
            once in lockstep, else on a worker thread (a path of 50 m takes some 60 ms)."""
            pts = np.asarray(
                [(ps.pose.position.x, ps.pose.position.y) for ps in msg.poses], dtype=np.float64
            ).reshape(-1, 2)
            job = (
                pts,
                msg.header.frame_id,
                (int(msg.header.stamp.sec), int(msg.header.stamp.nanosec)),
                self.now_ns() * 1e-9,
            )
            if self.builds is None:
                self.build(*job)
            else:
                self.builds.put(job)

        def build_paths(self) -> None:
            """The worker: paths in their order of arrival, only the newest of those waiting."""
            assert self.builds is not None
            while True:
                job = self.builds.get()
                if job is None:
                    return
                while not self.builds.empty():
                    newer = self.builds.get()
                    if newer is None:
                        return
                    job = newer
                self.build(*job)

        def build(self, pts, frame, stamp, now_s) -> None:
            """Check a path and make its Controller, adopted at the next update; a path that
            cannot be followed keeps the current reference, with one warning."""
            from wmrtrack.ros2.path import PathError, path_reference

            settings = self.path_settings
            assert settings is not None  # subscribed only with path_topic
            try:
                ref = path_reference(pts, frame, stamp[0] + 1e-9 * stamp[1], now_s, settings)
            except PathError as err:
                if err.kind == "frame":
                    if frame in self.warned_frames:
                        return  # one warning per frame
                    self.warned_frames.add(frame)
                self.get_logger().warning(
                    f"path of {len(pts)} poses stamped {stamp[0]}.{stamp[1]:09d} not followed: {err}; "
                    f"keeping the current reference"
                )
                return
            ctl = self._controller_for(ref)
            with self.path_lock:
                self.pending = (ctl, *stamp)
            self.get_logger().info(
                f"path of {len(pts)} poses ({frame}), {ref.duration:.3g} s at {settings.speed:g} m/s: "
                f"followed from the next control period"
            )

        def _controller_for(self, ref):
            from wmrtrack.runtime.controller import Controller

            return Controller(self.base.robot.with_reference(ref))

        def until_check(self) -> float:
            """Seconds to wait for a message before :meth:`check_stale` is due: to the
            instant the odometry turns stale, then to each next zero command."""
            if self.p["lockstep"] or self.last_rx is None:
                return self.watch_period
            now = time.monotonic()
            due = self.last_zero + self.watch_period if self.stale else self.last_rx + self.p["stale_after"]
            return min(max(due - now, 0.0) + 1e-4, self.watch_period)

        def check_stale(self) -> None:
            """Zero commands (one warning) while odometry is older than stale_after
            (steady clock, so that it is seen when /clock stops too); not in lockstep."""
            if self.p["lockstep"] or self.last_rx is None:
                return
            now = time.monotonic()
            if now - self.last_rx <= self.p["stale_after"]:
                return
            if self.stale and now - self.last_zero < self.watch_period:
                return
            self.last_zero = now
            if not self.stale:
                self.stale = True
                self.get_logger().warning(
                    f"odometry older than stale_after = {self.p['stale_after']:g} s: sending zero commands"
                )
            self.send(0.0, 0.0)
            self.track(self.t_last, None, STATUS["stale"])

        # --- the update -----------------------------------------------------------------------

        def update(self, t, x, y, th, v, w) -> None:
            self.t_last = t
            self.updates += 1
            if self.pending is not None:  # a new path: its reference from this period on
                with self.path_lock:
                    pending, self.pending = self.pending, None
                self.ctl, sec, nsec = pending
                self.path_stamp = (sec, nsec)
                self.origin_due = True
            if self.origin_due:  # the reference's t = 0, the velocity law's integrals zero
                self.origin = t
                self.origin_due = False
                self.ctl.reset()
            if self.fault is not None:
                self.send(0.0, 0.0)
                self.track(t, None, STATUS[self.fault])
                return
            tl, tr = self.ctl.step(t - self.origin, x, y, th, v, w)
            out = self.ctl._out
            fault = None
            if self.ctl.singular:
                fault = "singular"
            elif not (math.isfinite(tl) and math.isfinite(tr)) or not (
                math.hypot(out[10], out[11]) <= self.p["max_error"]
            ):
                fault = "diverged"
            if fault is not None:
                self.fault = fault
                self.get_logger().error(
                    f"t = {t:.4f} s: {'steering law singular' if fault == 'singular' else 'diverged'}"
                    f" (position error {math.hypot(out[10], out[11]):.4g} m); sending zero commands "
                    f"until ~/reset"
                )
                self.send(0.0, 0.0)
                self.track(t, (v, w), STATUS[fault])
                return
            if self.effort:
                self.send(tl, tr)
            else:
                self.send(out[6], out[7])
            self.track(t, (v, w), STATUS["ok"])

        def send(self, a: float, b: float) -> None:
            """Effort: (tau_L, tau_R) in the joints' order; velocity: (v, omega)."""
            values = self._command_values
            if self.effort:
                for k, i in enumerate(self.order):
                    values[k] = float(a) if i == 0 else float(b) if i == 1 else 0.0
            else:
                if not self.p["unstamped"]:
                    values[0], values[1] = divmod(self.get_clock().now().nanoseconds, 1_000_000_000)
                values[-2], values[-1] = float(a), float(b)
            self._command.publish(*values)

        def track(self, t, vw, status) -> None:
            """``~/tracking`` (:data:`TRACKING_FIELDS`), every ``tracking_every``-th
            update and whenever the status is not ok."""
            ok = status == STATUS["ok"]
            if self._tracking is None or (ok and self.updates % self.p["tracking_every"] != 0):
                return
            out, Z = self.ctl._out, self.ctl._Z
            data = self._tracking_data
            for i, q in self._from_out:
                data[i] = out[q]
            g = TRACKING
            data[g["t"]] = t
            data[g["status"]] = status
            data[g["z1"]], data[g["z2"]] = Z[0], Z[1]
            data[g["z1_dot"]], data[g["z2_dot"]] = Z[3], Z[4]
            data[g["path_sec"]], data[g["path_nanosec"]] = self.path_stamp
            t_goal = self.ctl.t_goal
            data[g["t_goal"]] = math.nan if t_goal is None else t_goal + self.origin
            if vw is not None:
                data[g["v_e"]] = vw[0] - out[_VC]
                data[g["omega_e"]] = vw[1] - out[_WC]
            else:
                data[g["v_e"]] = data[g["omega_e"]] = math.nan
            if not ok:
                data[g["tau_l"]] = data[g["tau_r"]] = 0.0
            self._tracking.publish(*data)

        # --- reset ----------------------------------------------------------------------------

        def reset(self) -> None:
            self.ctl.reset()
            self.origin_due = True
            self.fault = None
            self.t0 = None
            self.yaw = None
            self.state = None
            self.t_last = -math.inf
            self.get_logger().info("reset: t = 0 at the next odometry")

        def _reset_service(self, request, response):
            self.reset()
            response.success = True
            response.message = "reset: t = 0 at the next odometry"
            return response

    return ControllerNode()


class _Watched(Protocol):
    """What :func:`run_controller` calls on the node of :func:`make_node` besides rclpy's Node."""

    def until_check(self) -> float: ...

    def check_stale(self) -> None: ...


def run_controller(
    scenario: Scenario, ros_args: Iterable[str] = (), scenario_path: str = "", **defaults: Any
) -> int:
    """Build the scenario's controller (compiled or loaded before any node
    exists), start the node and spin until Ctrl-C (a normal end: returns 0),
    SIGTERM or shutdown."""
    from wmrtrack.engine.rows import moves_at_commands
    from wmrtrack.ros2.support import import_rclpy, node_context
    from wmrtrack.runtime.controller import Controller

    if moves_at_commands(scenario) and defaults.get("mode", "effort") == "effort":
        raise ValueError(
            '[plant] type = "kinematic": the controller commands (v_c, omega_c), not wheel '
            "torques; run it with --mode velocity"
        )
    import_rclpy()
    controller = Controller.from_scenario(scenario)
    s = scenario.initial
    controller.step(0.0, s.x, s.y, s.theta, s.v, s.omega)  # load the compiled update now
    controller.reset()
    if defaults.get("path_topic"):  # and the update on a path's reference, before any path comes
        from wmrtrack.reference.path import PathReference

        line = PathReference([[0.0, 0.0], [1.0, 0.0]], 1.0)
        Controller(controller.robot.with_reference(line)).step(0.0, 0, 0, 0, 0, 0)
    with node_context(list(ros_args)) as rclpy:
        from rclpy.executors import ExternalShutdownException

        from wmrtrack.ros2.support import Inbox, make_executor

        node = make_node(controller, scenario=scenario_path, **defaults)
        watch = cast("_Watched", node)  # make_node's node class
        executor = make_executor()
        executor.add_node(node)
        # one update per odometry message: the subscriptions read by an Inbox (a wait
        # set, no executor per message); the executor serves the rest (services) now and then
        inbox = (
            Inbox(node, list(node.subscriptions)) if node.get_parameter("timer_period").value <= 0 else None
        )
        served = time.monotonic()
        try:
            while rclpy.ok():
                if inbox is None:
                    executor.spin_once(timeout_sec=watch.until_check())
                else:
                    inbox.wait(watch.until_check())
                    if time.monotonic() - served >= SERVE_EVERY:
                        executor.spin_once(timeout_sec=0.0)
                        served = time.monotonic()
                watch.check_stale()
        except (ExternalShutdownException, KeyboardInterrupt):  # Ctrl-C: a node's normal end
            pass
        finally:
            executor.shutdown(timeout_sec=1.0)
            node.destroy_node()
    return 0
