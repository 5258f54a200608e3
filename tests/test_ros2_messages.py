"""The controller node's messages, made once and filled in place each period:
the command and ``~/tracking`` carry what the Controller computed, and
``tracking_every`` decimates ``~/tracking`` (faults always published).  One
process in a loopback-only namespace: the node and a subscriber in one
executor, the node's update called directly."""

from __future__ import annotations

import json
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]

_SCRIPT = textwrap.dedent(
    """
    import json, math, sys
    from wmrtrack.ros2.isolation import require_isolation
    from wmrtrack.ros2.support import import_rclpy, node_context
    from wmrtrack.ros2.controller_node import make_node
    from wmrtrack.ros2.interface import TRACKING_FIELDS
    from wmrtrack.runtime.controller import Controller
    from wmrtrack.scenario.scenario import load_scenario

    require_isolation()
    mode, every = sys.argv[2], int(sys.argv[3])
    sc = load_scenario(sys.argv[1])
    import_rclpy()
    with node_context([]) as rclpy:
        from rclpy.executors import SingleThreadedExecutor
        from std_msgs.msg import Float64MultiArray
        from geometry_msgs.msg import TwistStamped

        node = make_node(Controller.from_scenario(sc), mode=mode, tracking_every=every)
        probe = rclpy.create_node("probe")
        got = {"tracking": [], "command": []}
        probe.create_subscription(Float64MultiArray, "/wmrtrack_controller/tracking",
                                  lambda m: got["tracking"].append(list(m.data)), 100)
        if mode == "effort":
            probe.create_subscription(Float64MultiArray, "/effort_controller/commands",
                                      lambda m: got["command"].append(list(m.data)), 100)
        else:
            probe.create_subscription(TwistStamped, "/diff_drive_controller/cmd_vel",
                                      lambda m: got["command"].append([m.twist.linear.x, m.twist.angular.z]), 100)
        ex = SingleThreadedExecutor()
        ex.add_node(node); ex.add_node(probe)
        for _ in range(200):  # discovery
            ex.spin_once(timeout_sec=0.02)
            if node.command_pub.get_subscription_count() and (node.tracking_pub.get_subscription_count()):
                break
        ref = Controller.from_scenario(sc)  # the same updates, computed here
        want = []
        states = [(0.01 * k, 3.0 + 0.001 * k, 2.0, 0.02 * k, 0.1, -1.0) for k in range(12)]
        for k, s in enumerate(states):
            node.update(*s)
            tl, tr = ref.step(*s)
            o = ref.outputs
            values = {**o, "t": s[0], "status": 0.0, "z1": ref.z[0], "z2": ref.z[1],
                      "z1_dot": float(ref._Z[3]), "z2_dot": float(ref._Z[4]),
                      "v_e": s[4] - o["v_c"], "omega_e": s[5] - o["omega_c"],
                      "path_sec": 0.0, "path_nanosec": 0.0, "t_goal": math.nan}
            want.append({"tracking": [values[n] for n in TRACKING_FIELDS],
                         "command": [tl, tr] if mode == "effort" else [o["v_c"], o["omega_c"]],
                         "published": (k + 1) % every == 0})
            for _ in range(50):
                ex.spin_once(timeout_sec=0.01)
                if len(got["command"]) == k + 1:
                    break
        for _ in range(50):
            ex.spin_once(timeout_sec=0.01)
        print(json.dumps({"got": got, "want": want}))
    """
)


@pytest.mark.parametrize("mode, every", [("effort", 1), ("velocity", 1), ("effort", 4)])
def test_the_messages_carry_the_controllers_values_and_tracking_is_decimated(mode, every):
    from test_ros2 import _rclpy_missing

    missing = _rclpy_missing()
    if missing:
        pytest.skip(missing)
    from wmrtrack.ros2.isolation import LoopbackNamespace, unavailable

    why = unavailable()
    if why:
        pytest.skip(f"no loopback-only network namespace can be made here: {why}")
    with LoopbackNamespace() as ns:
        r = ns.run([sys.executable, "-c", _SCRIPT, str(ROOT / "scenarios" / "paper_nominal.toml"), mode,
                    str(every)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    out = json.loads(r.stdout.strip().splitlines()[-1])
    got, want = out["got"], out["want"]
    assert got["command"] == [w["command"] for w in want]  # every period, in order, the same floats
    expected = [w["tracking"] for w in want if w["published"]]
    assert len(expected) == 12 // every
    np.testing.assert_array_equal(got["tracking"], expected)  # NaN where off a path (t_goal)


_SIM_SCRIPT = textwrap.dedent(
    """
    import json, sys
    from wmrtrack.ros2.isolation import require_isolation
    from wmrtrack.ros2.support import import_rclpy, node_context
    from wmrtrack.ros2.sim_node import make_node
    from wmrtrack.plants.model_stepper import SimPlant
    from wmrtrack.scenario.scenario import load_scenario

    require_isolation()
    sc = load_scenario(sys.argv[1])
    import_rclpy()
    with node_context([]) as rclpy:
        from rclpy.executors import SingleThreadedExecutor
        from nav_msgs.msg import Odometry
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import JointState

        plant = SimPlant(sc)
        node = make_node(plant, joint_states_every=3, clock_every=2)
        probe = rclpy.create_node("probe")
        got = {"odom": [], "joints": [], "clock": []}
        probe.create_subscription(Odometry, "/odom", lambda m: got["odom"].append(
            [m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec, m.pose.pose.position.x,
             m.pose.pose.position.y, m.twist.twist.linear.x, m.twist.twist.angular.z,
             m.pose.covariance[0], m.pose.covariance[1]]), 100)
        probe.create_subscription(JointState, "/joint_states", lambda m: got["joints"].append(
            [m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec, *m.position, *m.velocity]), 100)
        probe.create_subscription(Clock, "/clock", lambda m: got["clock"].append(
            m.clock.sec + 1e-9 * m.clock.nanosec), 100)
        ex = SingleThreadedExecutor()
        ex.add_node(node); ex.add_node(probe)
        for _ in range(200):
            ex.spin_once(timeout_sec=0.02)
            if all(p.get_subscription_count() for p in (node.odom_pub, node.joint_pub, node.clock_pub)):
                break
        want = []
        for k in range(6):
            t, x, y, th, v, w = plant.measure()
            angles = plant.wheel_angles()
            node.publish_state()
            want.append({"odom": [t, x, y, v, w, 1e-6, 0.0], "joints": [t, *angles], "clock": t})
            for _ in range(30):
                ex.spin_once(timeout_sec=0.01)
            plant.advance(2.0 + k, 1.0 - k)
        for _ in range(50):
            ex.spin_once(timeout_sec=0.01)
        print(json.dumps({"got": got, "want": want}))
    """
)


def test_the_sim_publishes_its_state_in_reused_messages_and_decimates_joints_and_clock():
    from test_ros2 import _rclpy_missing

    missing = _rclpy_missing()
    if missing:
        pytest.skip(missing)
    from wmrtrack.ros2.isolation import LoopbackNamespace, unavailable

    why = unavailable()
    if why:
        pytest.skip(f"no loopback-only network namespace can be made here: {why}")
    with LoopbackNamespace() as ns:
        r = ns.run([sys.executable, "-c", _SIM_SCRIPT, str(ROOT / "scenarios" / "paper_nominal.toml")],
                   capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    out = json.loads(r.stdout.strip().splitlines()[-1])
    got, want = out["got"], out["want"]
    assert len({w["odom"][1] for w in want}) > 1  # the robot moved between periods
    import numpy as np

    def same(a, b):  # stamps in whole nanoseconds
        assert np.shape(a) == np.shape(b), (a, b)
        np.testing.assert_allclose(np.array(a, dtype=float), np.array(b, dtype=float), rtol=0, atol=1e-9)

    same(got["odom"], [w["odom"] for w in want])  # every period
    same(got["joints"], [w["joints"] for k, w in enumerate(want) if k % 3 == 0])
    same(got["clock"], [w["clock"] for k, w in enumerate(want) if k % 2 == 0])
