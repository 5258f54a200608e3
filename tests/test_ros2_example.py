"""examples/ros2_node.py against a stand-in for rclpy (rclpy is not on PyPI).

The stand-in has what the node uses: Node (parameters, publisher, subscription,
timer, clock), rclpy.init / spin / shutdown, nav_msgs Odometry and std_msgs
Float64MultiArray.  The node is fed the odometry of an engine run with the
same control period; its efforts must be the engine's torques."""

import importlib.util
import math
import sys
import types
from pathlib import Path
from types import SimpleNamespace
from typing import ClassVar

import numpy as np
import pytest

import wmrtrack as w
from wmrtrack.scenario.scenario import load_scenario

EXAMPLE = Path(__file__).parents[1] / "examples" / "ros2_node.py"


class _Node:
    overrides: ClassVar[dict] = {}

    def __init__(self, name):
        self.name = name
        self.params, self.publishers, self.subscriptions, self.timers = {}, [], [], []
        self.clock_ns = 0
        self.destroyed = False

    def declare_parameter(self, name, value):
        self.params[name] = SimpleNamespace(value=self.overrides.get(name, value))

    def get_parameter(self, name):
        return self.params[name]

    def create_publisher(self, kind, topic, qos):
        pub = SimpleNamespace(kind=kind, topic=topic, sent=[])
        pub.publish = pub.sent.append
        self.publishers.append(pub)
        return pub

    def create_subscription(self, kind, topic, callback, qos):
        self.subscriptions.append(SimpleNamespace(kind=kind, topic=topic, callback=callback))

    def create_timer(self, period, callback):
        timer = SimpleNamespace(period=period, callback=callback)
        self.timers.append(timer)
        return timer

    def get_clock(self):
        return SimpleNamespace(now=lambda: SimpleNamespace(nanoseconds=self.clock_ns))

    def destroy_node(self):
        self.destroyed = True


class _Odometry:
    def __init__(self):
        vec = lambda: SimpleNamespace(x=0.0, y=0.0, z=0.0)
        self.pose = SimpleNamespace(pose=SimpleNamespace(position=vec(), orientation=SimpleNamespace(
            x=0.0, y=0.0, z=0.0, w=1.0)))
        self.twist = SimpleNamespace(twist=SimpleNamespace(linear=vec(), angular=vec()))


class _Float64MultiArray:
    def __init__(self):
        self.data = []


@pytest.fixture
def ros2(monkeypatch):
    """The example module, imported with the stand-in rclpy, nav_msgs and std_msgs."""
    calls = []
    rclpy = types.ModuleType("rclpy")
    rclpy.init = lambda args=None: calls.append("init")
    rclpy.shutdown = lambda: calls.append("shutdown")
    rclpy.spin = lambda node: calls.append(("spin", node))
    rclpy_node = types.ModuleType("rclpy.node")
    rclpy_node.Node = _Node
    rclpy.node = rclpy_node
    nav, nav_msg = types.ModuleType("nav_msgs"), types.ModuleType("nav_msgs.msg")
    nav_msg.Odometry = _Odometry
    std, std_msg = types.ModuleType("std_msgs"), types.ModuleType("std_msgs.msg")
    std_msg.Float64MultiArray = _Float64MultiArray
    for name, mod in {"rclpy": rclpy, "rclpy.node": rclpy_node, "nav_msgs": nav, "nav_msgs.msg": nav_msg,
                      "std_msgs": std, "std_msgs.msg": std_msg}.items():
        monkeypatch.setitem(sys.modules, name, mod)
    spec = importlib.util.spec_from_file_location("ros2_node_example", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    module.calls = calls
    monkeypatch.setattr(_Node, "overrides", {})
    return module


def _odometry(x, y, theta, v, omega):
    msg = _Odometry()
    msg.pose.pose.position.x, msg.pose.pose.position.y = x, y
    q = msg.pose.pose.orientation
    q.z, q.w = math.sin(theta / 2), math.cos(theta / 2)
    msg.twist.twist.linear.x, msg.twist.twist.angular.z = v, omega
    return msg


def _sampled(period):
    sc = load_scenario("scenarios/paper_nominal.toml")
    return sc.replace(simulation=sc.simulation.model_copy(update={"t_final": 8.0, "control_period": period}))


def test_the_nodes_efforts_are_the_engines_torques_on_its_odometry(ros2):
    sc = _sampled(0.005)
    r = w.simulate(sc)
    node = ros2.TrackingNode(sc)
    (timer,), (sub,), (pub,) = node.timers, node.subscriptions, node.publishers
    assert timer.period == 0.005 and sub.topic == "odom" and pub.topic == "wheel_efforts"
    timer.callback()
    assert pub.sent == []  # no odometry yet: nothing published
    start = 1_700_000_000_000_000_000  # the node clock is not zero at the start
    errs = []
    for k in range(0, len(r.t), 5):
        node.clock_ns = start + k * 1_000_000
        sub.callback(_odometry(*(r[c][k] for c in ("x", "y", "theta", "v", "omega"))))
        timer.callback()
        tl, tr = pub.sent[-1].data
        errs.append(max(abs(tl - r["tau_l"][k]), abs(tr - r["tau_r"][k])))
    assert len(pub.sent) == len(range(0, len(r.t), 5))
    assert max(errs) < 1e-9
    assert np.ptp(r["tau_l"]) > 1.0


def test_the_heading_is_continued_across_pi(ros2):
    node = ros2.TrackingNode(_sampled(0.005))
    sub = node.subscriptions[0]
    for theta in (3.0, 3.1, 3.2, 4.5, 6.5, 8.0, 9.5, 7.0):  # steps of less than pi
        sub.callback(_odometry(0.0, 0.0, theta, 0.0, 0.0))
        assert node.state[2] == pytest.approx(theta, abs=1e-12)


def test_stale_odometry_gives_zero_efforts(ros2):
    node = ros2.TrackingNode(_sampled(0.005))
    (timer,), (sub,), (pub,) = node.timers, node.subscriptions, node.publishers
    sub.callback(_odometry(3.0, 2.0, 0.0, 0.0, -1.0))
    timer.callback()
    assert pub.sent[-1].data != [0.0, 0.0]
    node.clock_ns += 600_000_000  # 0.6 s without odometry
    timer.callback()
    assert pub.sent[-1].data == [0.0, 0.0]


def test_main_reads_the_scenario_parameter_spins_and_shuts_down(ros2, tmp_path, monkeypatch):
    path = tmp_path / "sc.toml"
    path.write_text(_sampled(0.01).to_toml())
    monkeypatch.setattr(_Node, "overrides", {"scenario": str(path)})
    ros2.main([])
    assert ros2.calls[0] == "init" and ros2.calls[-1] == "shutdown"
    node = ros2.calls[1][1]
    assert node.timers[0].period == 0.01 and node.destroyed
