"""The ``wmrtrack_sim`` node: the scenario's plant as a robot over ROS 2.

Each control period T (``[simulation] control_period``, else dt) it
publishes ``/clock`` (t_k), ``nav_msgs/Odometry`` on ``/odom`` (header
``odom``, child ``base_link``; the pose, heading as a quaternion, the body
twist; diagonal covariances ``pose_variance``, ``twist_variance``) and
``sensor_msgs/JointState`` on ``/joint_states`` (wheel angles [rad] and
speeds [rad/s]), then advances the plant (the stepper of the scenario's
plant backend, :class:`~wmrtrack.plants.stepper.Stepper`) over the period
with the command it takes: wheel torques (``std_msgs/Float64MultiArray``
on ``/effort_controller/commands``, in the order of ``joints``) or body
velocities (``TwistStamped`` on ``/diff_drive_controller/cmd_vel``, or
``Twist`` on ``.../cmd_vel_unstamped``) through its wheel-speed loop
(:class:`~wmrtrack.plants.wheels.WheelLoop`).

* ``lockstep``: period k advances only once its command has come (the k-th
  command received answers the k-th odometry message: a command message has
  no stamp, so they pair by order).  A lost message shows as a period whose
  command does not come within ``command_timeout`` [s] and ends the run as
  failed; a command beyond one per odometry message ends it too.  The
  controller's ``~/tracking`` of the period, paired by its time, gives the
  rows' controller channels (commands, sliding variables, integrals).
* otherwise: paced by the wall clock, each plant step with the latest
  command held (as a motor driver holds it).  Periods are counted as missed
  when no command arrives before the next odometry message, and the
  odometry-to-command latency of each period is kept (``result.extra["ros2"]``;
  the answer to a period is the controller's ``~/tracking`` of its t, sent
  right after the command, so a dropped message does not shift the pairing).
  The period [t_k, t_k+1] is integrated at its end, each dt step with the
  command that had arrived by that step's time (one wake-up per period, and
  one compiled call per run of steps with the same command).

The node reads its subscriptions in its own thread (a
:class:`~wmrtrack.ros2.support.Inbox`: no executor, no thread hand-off): it
waits for commands until the period's end, stamping each message as it is
taken.

At t_final the run's :class:`~wmrtrack.report.result.Result` is complete.
"""

from __future__ import annotations

import collections
import math
import time
from collections.abc import Callable, Iterable
from typing import TYPE_CHECKING, Any, Protocol, cast

import numpy as np

from wmrtrack.ros2.interface import (
    CLOCK_TOPIC,
    JOINT_STATES_TOPIC,
    JOINTS,
    ODOM_TOPIC,
    SIM_NODE,
    TRACKING,
    TRACKING_TOPIC,
    command_topic,
    quaternion_of,
)

if TYPE_CHECKING:
    from rclpy.node import Node

    from wmrtrack.plants.stepper import Stepper
    from wmrtrack.report.result import Result
    from wmrtrack.scenario.scenario import Scenario

__all__ = ["PARAMETERS", "SimError", "run_sim"]

PARAMETERS: dict[str, tuple[Any, str]] = {
    "mode": ("effort", "effort: wheel torques in; velocity: cmd_vel through the wheel loop"),
    "unstamped": (False, "velocity mode: geometry_msgs/Twist instead of TwistStamped"),
    "lockstep": (False, "advance each period only once its command has come"),
    "odom_topic": (ODOM_TOPIC, "odometry out"),
    "joint_states_topic": (JOINT_STATES_TOPIC, "wheel joint states out"),
    "command_topic": ("", "commands in; empty: the mode's default topic"),
    "tracking_topic": (TRACKING_TOPIC, "the controller's ~/tracking (empty: not read)"),
    "joints": (list(JOINTS), "joint names: the order of effort commands and of /joint_states"),
    "left_joint": (JOINTS[0], "which of joints is the left wheel"),
    "right_joint": (JOINTS[1], "which of joints is the right wheel"),
    "odom_frame": ("odom", "header.frame_id of /odom"),
    "base_frame": ("base_link", "child_frame_id of /odom"),
    "pose_variance": (1e-6, "diagonal of the pose covariance [m^2, rad^2]"),
    "twist_variance": (1e-6, "diagonal of the twist covariance"),
    "wheel_bandwidth": (50.0, "velocity mode: bandwidth of the wheel-speed PI loops [rad/s]"),
    "command_timeout": (10.0, "lockstep: a period's command not here after this [s] -> failed"),
    "wait_for_controller": (60.0, "wait this long [s] for a controller to connect"),
    "wait_for_bag": (False, "wait also for a bag recorder (wmrtrack_bag) to be ready"),
    "joint_states_every": (1, "publish /joint_states every this many periods"),
    "clock_every": (
        1,
        "publish /clock every this many periods (1 where a node runs on sim time, use_sim_time)",
    ),
}
"""ROS parameters of the node: name -> (default, meaning)."""


class SimError(RuntimeError):
    """The run could not go on (no controller, a lost message)."""


def _percentiles(lat: np.ndarray) -> dict[str, float]:
    if lat.size == 0:
        return {}
    ms = lat * 1e3
    return {
        "p50": float(np.percentile(ms, 50)),
        "p99": float(np.percentile(ms, 99)),
        "p99.9": float(np.percentile(ms, 99.9)),
        "max": float(ms.max()),
        "mean": float(ms.mean()),
    }


def _commands_by_order(sent: np.ndarray, cmd_log: np.ndarray, trk_times: np.ndarray, period: float):
    """Arrival of the command of each period, or None where the pairing does not
    hold.  ``cmd_log``: (tracking messages received before it, steady time of
    arrival) per command; ``trk_times``: (t, steady time of arrival) per
    ``~/tracking`` message, both in the order taken.  The controller sends
    the command of period k, then its ``~/tracking``, so the k-th command must
    come after k tracking messages (or k - 1: DDS keeps no order between two
    topics, and the tracking message of period k - 1 may come after the
    command of period k) and the k-th tracking message must be of t_k: a
    lost command or tracking message, an extra answer (a stale zero command)
    or a command before its odometry went out breaks this."""
    m, j = len(cmd_log), len(trk_times)
    if m == 0 or j == 0 or m - j not in (0, 1):
        return None
    if not np.array_equal(np.rint(trk_times[:, 0] / period).astype(np.int64), np.arange(j)):
        return None
    before = cmd_log[:, 0].astype(np.int64) - np.arange(m)
    if np.any(before > 0) or np.any(before < -1):  # -1: its tracking message overtaken
        return None
    m = min(m, sent.size)
    if np.any(cmd_log[:m, 1] < sent[:m]):
        return None
    got = np.full(sent.size, np.inf)
    got[:m] = cmd_log[:m, 1]
    return got


def _missed_and_latency(sent: np.ndarray, got: np.ndarray) -> tuple[int, int, dict[str, float]]:
    """(missed, unanswered, latency percentiles [ms]) for answers at ``got`` (inf: none)."""
    nxt = np.append(sent[1:], np.inf)
    answered = np.isfinite(got)
    return int(np.sum(~answered | (got > nxt))), int(np.sum(~answered)), _percentiles((got - sent)[answered])


def _timing(
    sent: np.ndarray, cmd_log: np.ndarray, trk_times: np.ndarray, period: float, late: int
) -> dict[str, Any]:
    """Latency and missed periods of a real-time run.  ``sent``: steady times the
    odometry of period k went out; ``cmd_log`` and ``trk_times`` as
    :func:`_commands_by_order` takes them.  The answer to period k is its
    command: the k-th command, where ``~/tracking`` confirms the pairing; else
    the ``~/tracking`` message of its t (published right after the command,
    so a little later).  A period is missed when its answer came after the
    next odometry message, or never.  The ``~/tracking`` figures are kept
    beside the command's."""
    n = sent.size
    trk = np.full(n, np.inf)
    if trk_times.size:
        k = np.rint(trk_times[:, 0] / period).astype(np.int64)
        ok = (k >= 0) & (k < n)
        np.minimum.at(trk, k[ok], trk_times[ok, 1])
    by_order = _commands_by_order(sent, cmd_log, trk_times, period)
    if by_order is not None:
        got, paired = by_order, "order, checked against ~/tracking"
    elif trk_times.size:
        got, paired = trk, "tracking"
    else:
        m = min(n, len(cmd_log))
        got = np.full(n, np.inf)
        got[:m] = cmd_log[:m, 1]
        paired = "order"
    missed, unanswered, lat = _missed_and_latency(sent, got)
    out = {
        "periods": int(n),
        "missed": missed,
        "missed_share": missed / max(n, 1),
        "unanswered": unanswered,
        "latency_ms": lat,
        "late_periods": late,
        "commands": len(cmd_log),
        "paired_by": paired,
    }
    if trk_times.size:
        t_missed, _, t_lat = _missed_and_latency(sent, trk)
        out.update(tracking_missed=t_missed, tracking_latency_ms=t_lat)
    return out


def _first_step(at: float, start: float, dt: float, k: int, k_end: int) -> int:
    """The first step j in (k, k_end] whose time ``start + j dt`` is at or after ``at``
    (k_end if none): where a message that arrived at ``at`` takes effect."""
    j = min(max(math.ceil((at - start) / dt), k + 1), k_end)
    while j > k + 1 and start + (j - 1) * dt >= at:
        j -= 1
    while j < k_end and start + j * dt < at:
        j += 1
    return j


def make_node(plant: Stepper, **defaults: Any) -> Node:
    """The node (rclpy initialised) around ``plant`` (its plant backend's stepper,
    :class:`~wmrtrack.plants.stepper.Stepper`)."""
    from nav_msgs.msg import Odometry
    from rclpy.node import Node
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    class SimNode(Node):
        def __init__(self):
            super().__init__(SIM_NODE, start_parameter_services=False)  # no executor serves them
            for name, (value, _meaning) in PARAMETERS.items():
                self.declare_parameter(name, defaults.get(name, value))
            p = {name: self.get_parameter(name).value for name in PARAMETERS}
            if p["mode"] not in ("effort", "velocity"):
                raise ValueError(f"parameter mode = {p['mode']!r}: effort or velocity")
            joints = list(p["joints"])
            for key in ("left_joint", "right_joint"):
                if p[key] not in joints:
                    raise ValueError(f"parameter {key} = {p[key]!r} is not one of joints {joints}")
            self.p = p
            self.plant = plant
            plant.wheels.bandwidth = float(p["wheel_bandwidth"])
            plant.wheels.__post_init__()
            self.effort = p["mode"] == "effort"
            self.joints = joints
            self.left = joints.index(p["left_joint"])
            self.right = joints.index(p["right_joint"])
            reliable = QoSProfile(
                depth=10, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE
            )
            self.odom_pub = self.create_publisher(Odometry, p["odom_topic"], reliable)
            self.joint_pub = self.create_publisher(JointState, p["joint_states_topic"], reliable)
            self.clock_pub = self.create_publisher(Clock, CLOCK_TOPIC, reliable)
            # (steady time of arrival, "cmd" | "trk", data), in arrival order
            self.pending: collections.deque = collections.deque()
            from wmrtrack.ros2 import cdr

            # commands and ~/tracking read from their bytes (wmrtrack.ros2.cdr)
            topic = p["command_topic"] or command_topic(p["mode"], p["unstamped"])
            if self.effort:
                self._read_cmd = cdr.Reader(Float64MultiArray, cdr.float64_array)
            else:
                from geometry_msgs.msg import Twist, TwistStamped

                self._read_cmd = (
                    cdr.Reader(Twist, cdr.twist)
                    if p["unstamped"]
                    else cdr.Reader(TwistStamped, cdr.twist_stamped)
                )
            self.cmd_sub = self.create_subscription(
                self._read_cmd.msg_type,
                topic,
                self.on_effort if self.effort else self.on_twist,
                reliable,
                raw=True,
            )
            self._read_trk = cdr.Reader(Float64MultiArray, cdr.float64_array)
            self.trk_sub = None
            if p["tracking_topic"]:
                self.trk_sub = self.create_subscription(
                    self._read_trk.msg_type, p["tracking_topic"], self.on_tracking, reliable, raw=True
                )
            from wmrtrack.ros2.support import Inbox

            self.inbox = Inbox(self, [self.cmd_sub] + ([self.trk_sub] if self.trk_sub else []))
            for key in ("joint_states_every", "clock_every"):
                if p[key] < 1:
                    raise ValueError(f"parameter {key} = {p[key]}: a whole number >= 1")
            # the messages, serialized once, their changing fields written in place each period
            self._clock = cdr.Outgoing(self.clock_pub, Clock(), cdr.CLOCK_FIELDS)
            joints = JointState()
            joints.name = self.joints
            n = len(self.joints)
            joints.position = [0.0] * n
            joints.velocity = [0.0] * n
            self._joints = cdr.Outgoing(self.joint_pub, joints, cdr.joint_state_fields(n))
            self._joint_values = [0, 0] + [0.0] * (2 * n)
            odom = Odometry()
            odom.header.frame_id = p["odom_frame"]
            odom.child_frame_id = p["base_frame"]
            pv, tv = float(p["pose_variance"]), float(p["twist_variance"])
            odom.pose.covariance = [pv if i % 7 == 0 else 0.0 for i in range(36)]
            odom.twist.covariance = [tv if i % 7 == 0 else 0.0 for i in range(36)]
            self._odom = cdr.Outgoing(self.odom_pub, odom, cdr.ODOMETRY_FIELDS)
            self.periods = 0  # publish_state calls
            self.trk_times = []  # (t of the update, steady time of arrival)
            self.cmd_log = []  # (tracking messages received before it, steady time of arrival)
            self.get_logger().info(
                f"{p['mode']} mode: {topic} -> /odom; period {plant.period:g} s"
                f"{', lockstep' if p['lockstep'] else ', real time'}"
            )

        # --- in (from self.inbox, in the run's thread) -------------------------------------------

        def on_effort(self, raw: bytes) -> None:
            d = self._read_cmd(raw)
            if len(d) != len(self.joints):
                self.get_logger().error(
                    f"effort command of {len(d)} entries, expected {len(self.joints)} (joints); ignored"
                )
                return
            at = time.monotonic()
            self.cmd_log.append((len(self.trk_times), at))
            self.pending.append((at, "cmd", (float(d[self.left]), float(d[self.right]))))

        def on_twist(self, raw: bytes) -> None:
            at = time.monotonic()
            self.cmd_log.append((len(self.trk_times), at))
            self.pending.append((at, "cmd", self._read_cmd(raw)))

        def on_tracking(self, raw: bytes) -> None:
            at = time.monotonic()
            data = self._read_trk(raw)
            self.trk_times.append((data[TRACKING["t"]], at))
            self.pending.append((at, "trk", data))

        # --- out ----------------------------------------------------------------------------

        def publish_state(self) -> float:
            """/clock, /odom and /joint_states at the plant's t_k (/clock and
            /joint_states every ``clock_every`` and ``joint_states_every`` periods);
            returns the steady time the odometry went out [s]."""
            t, x, y, th, v, w = self.plant.measure()
            k = self.periods
            self.periods += 1
            sec, nsec = divmod(round(t * 1e9), 1_000_000_000)
            if k % self.p["clock_every"] == 0:
                self._clock.publish(sec, nsec)
            if k % self.p["joint_states_every"] == 0:
                values = self._joint_values
                values[0], values[1] = sec, nsec
                pl, pr, wl, wr = self.plant.wheel_angles()
                n = len(self.joints)
                values[2 + self.left], values[2 + self.right] = pl, pr
                values[2 + n + self.left], values[2 + n + self.right] = wl, wr
                self._joints.publish(*values)
            sent = time.monotonic()
            self._odom.publish(sec, nsec, x, y, *quaternion_of(float(th)), v, w)
            return sent

        # --- the run ------------------------------------------------------------------------

        def wait_for_controller(self) -> None:
            deadline = time.monotonic() + float(self.p["wait_for_controller"])
            while True:
                ready = (
                    self.odom_pub.get_subscription_count() > 0
                    and self.cmd_sub.get_publisher_count() > 0
                    and (
                        self.trk_sub is None
                        or self.trk_sub.get_publisher_count() > 0
                        or not self.p["lockstep"]
                    )
                    and (not self.p["wait_for_bag"] or self._bag_ready())
                )
                if ready:
                    break
                if time.monotonic() > deadline:
                    raise SimError(
                        f"no controller connected within {self.p['wait_for_controller']:g} s "
                        f"(odometry subscribers {self.odom_pub.get_subscription_count()}, "
                        f"command publishers {self.cmd_sub.get_publisher_count()})"
                    )
                time.sleep(0.02)
            time.sleep(0.5)  # the other side's matching of our endpoints

        def _bag_ready(self) -> bool:
            """The recorder has met every publisher and this node's publishers have met it."""
            from wmrtrack.ros2.bag import READY_TOPIC

            return (
                self.count_publishers(READY_TOPIC) > 0
                and self.odom_pub.get_subscription_count() >= 2
                and self.joint_pub.get_subscription_count() >= 1
                and self.clock_pub.get_subscription_count() >= 1
            )

        def apply(self, cmd, steps=None) -> None:
            if self.effort:
                if steps is None:
                    self.plant.advance(*cmd)
                else:
                    self.plant.tau = cmd
                    self.plant.advance_held(steps)
            else:
                self.plant.advance_velocity(*cmd, steps=steps)

        def run_lockstep(self) -> dict:
            plant, timeout = self.plant, float(self.p["command_timeout"])
            use_trk = self.trk_sub is not None
            pending = self.pending
            lat = []
            while True:
                sent = self.publish_state()
                cmd = trk = None
                deadline = sent + timeout
                while cmd is None or (use_trk and trk is None):
                    if not pending:
                        left = deadline - time.monotonic()
                        if left <= 0:
                            what = "command" if cmd is None else "~/tracking message"
                            raise SimError(
                                f"lockstep: no {what} for the period at t = {plant.t:.4f} s "
                                f"within {timeout:g} s (a lost message or no controller)"
                            )
                        self.inbox.wait(left)
                        continue
                    at, kind, data = pending.popleft()
                    if kind == "cmd":
                        if cmd is not None:
                            raise SimError(
                                f"lockstep: two commands for the period at t = "
                                f"{plant.t:.4f} s (commands pair with odometry by order)"
                            )
                        cmd = data
                        lat.append(at - sent)
                    else:
                        if abs(data[TRACKING["t"]] - plant.t) > 1e-6:
                            raise SimError(
                                f"lockstep: ~/tracking of t = {data[TRACKING['t']]:.6f} s "
                                f"for the period at t = {plant.t:.6f} s (a lost message)"
                            )
                        trk = data
                if trk is not None:
                    plant.set_tracking(trk)
                if plant.done:
                    plant.finish(self.effort)
                    break
                self.apply(cmd)
                if plant.status:
                    break
            lat = np.asarray(lat)
            return {"periods": int(lat.size), "missed": 0, "latency_ms": _percentiles(lat)}

        def run_real_time(self) -> dict:
            plant = self.plant
            dt, per = plant.dt, plant.per_control
            cmd = (0.0, 0.0)
            sent_times = []
            pending = self.pending
            late = 0
            start = time.monotonic()
            sent_times.append(self.publish_state())
            while not plant.done:
                # the period [t_k, t_k+1] is integrated at its end, each dt step with the
                # command that had arrived by that step's time: one wake-up per period
                m = min(per, plant.n - plant.k)
                end = start + (plant.k + m) * dt
                now = time.monotonic()
                if end > now:
                    self.inbox.wait_until(end)
                else:
                    self.inbox.wait(0.0)
                    if now - end > plant.period:
                        late += 1
                k_end = plant.k + m
                while plant.k < k_end and not plant.status:
                    while pending and pending[0][0] <= start + plant.k * dt:
                        _, kind, data = pending.popleft()
                        if kind == "cmd":
                            cmd = data
                        else:
                            plant.set_tracking(data)
                    nxt = k_end if not pending else _first_step(pending[0][0], start, dt, plant.k, k_end)
                    self.apply(cmd, steps=nxt - plant.k)
                if plant.status:
                    break
                sent_times.append(self.publish_state())
            for _, kind, data in pending:  # the rows at t_final: the last update's outputs
                if kind == "trk":
                    plant.set_tracking(data)
            if not plant.status:
                plant.finish(self.effort)
            trk = np.asarray(self.trk_times, dtype=np.float64).reshape(-1, 2)  # before the commands:
            cmds = np.asarray(self.cmd_log, dtype=np.float64).reshape(-1, 2)  # one may come between
            return _timing(np.asarray(sent_times[:-1]), cmds, trk, plant.period, late)  # t_final: no period

    return SimNode()


class _Running(Protocol):
    """What :func:`run_sim` calls on the node of :func:`make_node` besides rclpy's Node."""

    p: dict[str, Any]

    def wait_for_controller(self) -> None: ...

    def run_lockstep(self) -> dict[str, Any]: ...

    def run_real_time(self) -> dict[str, Any]: ...


def run_sim(
    scenario: Scenario,
    ros_args: Iterable[str] = (),
    save: Callable[[Result], object] | None = None,
    on_done: Callable[[], object] | None = None,
    **defaults: Any,
) -> Result:
    """Build the plant (compiled or loaded first), start the node, wait for a
    controller, run to t_final; ``save(result)`` is called with the run's
    :class:`~wmrtrack.report.result.Result` (status ok or not), ``on_done()``
    as soon as the last period is done (before the result is built).  Returns
    the run's Result."""
    from wmrtrack.plants.registry import backend_of
    from wmrtrack.ros2.support import import_rclpy, node_context

    import_rclpy()
    bandwidth = float(defaults.get("wheel_bandwidth", 50.0))
    plant = backend_of(scenario).stepper(scenario, wheel_bandwidth=bandwidth)
    with node_context(list(ros_args)):
        node = make_node(plant, **defaults)
        run = cast("_Running", node)  # make_node's node class
        try:
            run.wait_for_controller()
            t0 = time.monotonic()
            stats = run.run_lockstep() if run.p["lockstep"] else run.run_real_time()
            stats.update(
                mode=run.p["mode"],
                lockstep=bool(run.p["lockstep"]),
                wall_s=time.monotonic() - t0,
                period=plant.period,
                joint_states_every=int(run.p["joint_states_every"]),
                clock_every=int(run.p["clock_every"]),
            )
        finally:
            node.destroy_node()
    if on_done is not None:
        on_done()
    result = plant.result({"ros2": stats})
    if save is not None:
        save(result)
    return result
