"""`wmrtrack ros2 run --bag DIR`: the run's topics as a rosbag2 (MCAP), over real DDS.

The nodes run in a loopback-only network namespace (``--isolated``, as in
tests/test_ros2.py).  The bag is read back with ``rosbags`` and, on its own,
with the ``mcap`` package's reader (the messages decoded there by rclpy's
own deserializer), and compared with the run's folder.
"""

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from tests.test_ros2 import _scenario, _wmrtrack, ros2_ok  # noqa: F401  (ros2_ok: a fixture)

pytest.importorskip("rosbags")


def _read_rosbags(bag):
    from rosbags.highlevel import AnyReader

    with AnyReader([bag]) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        msgs = {t: [] for t in types}
        for conn, stamp, raw in reader.messages():
            msgs[conn.topic].append((stamp, raw, reader.deserialize(raw, conn.msgtype)))
    return types, msgs


def _read_mcap(bag):
    from mcap.reader import make_reader

    (file,) = bag.glob("*.mcap")
    out = {}
    with file.open("rb") as fh:
        reader = make_reader(fh)
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            out.setdefault(channel.topic, (schema.name, channel.message_encoding, []))[2].append(
                (message.log_time, bytes(message.data))
            )
    return out


@pytest.mark.usefixtures("ros2_ok")
def test_lockstep_with_a_bag_equals_simulate_and_the_bag_holds_every_topic(tmp_path):
    from rclpy.serialization import deserialize_message

    from wmrtrack import load_result
    from wmrtrack.ros2.bag import run_topics
    from wmrtrack.scenario.scenario import load_scenario
    from wmrtrack.studies.single import simulate

    path = _scenario(tmp_path, "effort", t_final=5.0, control_period=0.01)
    out, bag = tmp_path / "out", tmp_path / "bag"
    bag.mkdir()  # an empty folder is taken
    before = time.time_ns()
    proc = _wmrtrack(
        "ros2", "run", path, "--out", out, "--lockstep", "--isolated", "--no-figures", "--bag", bag
    )
    after = time.time_ns()
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert not proc.stderr.strip(), proc.stderr
    assert sorted(p.name for p in bag.iterdir()) == ["bag.mcap", "metadata.yaml"]
    assert not list(tmp_path.glob(".bag*"))
    # the run itself: still simulate's, with the recorder on the topics
    dds = load_result(out)
    ref = simulate(load_scenario(path))
    pos = np.hypot(dds["x"] - ref["x"], dds["y"] - ref["y"]).max()
    print(f"lockstep effort with --bag vs simulate: max position difference {pos:.3g} m")
    assert pos <= 1e-9
    periods = json.loads((out / "metrics.json").read_text())["extra"]["ros2"]["periods"]
    assert periods == 501

    types, msgs = _read_rosbags(bag)
    assert types == dict(run_topics("effort"))
    counts = {t: len(m) for t, m in msgs.items()}
    print(f"bag: {counts}")
    for topic in (
        "/odom",
        "/joint_states",
        "/clock",
        "/effort_controller/commands",
        "/wmrtrack_controller/tracking",
    ):
        assert counts[topic] == periods, topic
    assert counts["/wmrtrack_controller/scenario"] == 1
    assert msgs["/wmrtrack_controller/scenario"][0][2].data == path.read_text()
    from wmrtrack.ros2.bag import read_scenario

    assert read_scenario(bag) == path.read_text()
    k = np.arange(periods)
    # stamps: the sim's t_k in the headers and on /clock; arrival times within the run, in order
    for topic in ("/odom", "/joint_states"):
        ns = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for _, _, m in msgs[topic]]
        np.testing.assert_array_equal(ns, np.round(k * 0.01 * 1e9).astype(np.int64))
    ns = [m.clock.sec * 10**9 + m.clock.nanosec for _, _, m in msgs["/clock"]]
    np.testing.assert_array_equal(ns, np.round(k * 0.01 * 1e9).astype(np.int64))
    trk = np.array([m.data for _, _, m in msgs["/wmrtrack_controller/tracking"]])
    np.testing.assert_allclose(trk[:, 0], k * 0.01, rtol=0, atol=1e-9)
    for topic, rows in msgs.items():
        stamps = np.array([s for s, _, _ in rows])
        assert np.all(np.diff(stamps) >= 0) and before <= stamps[0] and stamps[-1] <= after, topic
    # the bag's samples are the run's: odometry at the period rows, the commands applied
    rows = np.round(k * 10).astype(int)
    odom = np.array([(m.pose.pose.position.x, m.pose.pose.position.y) for _, _, m in msgs["/odom"]])
    np.testing.assert_array_equal(odom[:, 0], dds["x"][rows])
    np.testing.assert_array_equal(odom[:, 1], dds["y"][rows])
    cmd = np.array([m.data for _, _, m in msgs["/effort_controller/commands"]])
    np.testing.assert_array_equal(cmd[:, 0], trk[:, 6])
    np.testing.assert_allclose(cmd[:-1, 0], dds["tau_l"][rows[:-1] + 1], rtol=0, atol=1e-9)

    # on its own: the mcap package's reader, the messages decoded by rclpy
    independent = _read_mcap(bag)
    assert {t: v[0] for t, v in independent.items()} == types
    assert {v[1] for v in independent.values()} == {"cdr"}
    for topic, rows_ in msgs.items():
        got = independent[topic][2]
        assert [s for s, _ in got] == [s for s, _, _ in rows_], topic
        assert [d for _, d in got] == [bytes(r) for _, r, _ in rows_], topic
    from nav_msgs.msg import Odometry

    first = deserialize_message(independent["/odom"][2][-1][1], Odometry)
    assert first.pose.pose.position.x == dds["x"][rows[-1]]
    assert first.header.stamp.sec == 5 and first.header.stamp.nanosec == 0


def test_an_existing_non_empty_bag_folder_is_refused_before_any_node(tmp_path):
    path = _scenario(tmp_path, "refuse", t_final=1.0)
    bag = tmp_path / "bag"
    bag.mkdir()
    (bag / "keep.txt").write_text("mine")
    proc = _wmrtrack("ros2", "run", path, "--out", tmp_path / "out", "--isolated", "--bag", bag, timeout=120)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "--bag" in lines[0] and "not empty" in lines[0], lines
    assert (bag / "keep.txt").read_text() == "mine" and sorted(p.name for p in bag.iterdir()) == ["keep.txt"]
    assert not (tmp_path / "out").exists()


def _small_bag(path, topics=("/odom", "/joint_states")):
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_KILTED)
    T = ts.types
    kinds = {
        "/odom": "nav_msgs/msg/Odometry",
        "/joint_states": "sensor_msgs/msg/JointState",
        "/clock": "rosgraph_msgs/msg/Clock",
    }
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conns = {t: w.add_connection(t, kinds[t], typestore=ts) for t in topics}
        for i in range(200):
            stamp = T["builtin_interfaces/msg/Time"](sec=i // 100, nanosec=(i % 100) * 10_000_000)
            header = T["std_msgs/msg/Header"](stamp=stamp, frame_id="odom")
            for t, conn in conns.items():
                if t == "/clock":
                    msg = T["rosgraph_msgs/msg/Clock"](clock=stamp)
                elif t == "/odom":
                    msg = T["nav_msgs/msg/Odometry"](
                        header=header,
                        child_frame_id="base_link",
                        pose=T["geometry_msgs/msg/PoseWithCovariance"](
                            pose=T["geometry_msgs/msg/Pose"](
                                position=T["geometry_msgs/msg/Point"](x=0.01 * i, y=0.0, z=0.0),
                                orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
                            ),
                            covariance=np.zeros(36),
                        ),
                        twist=T["geometry_msgs/msg/TwistWithCovariance"](
                            twist=T["geometry_msgs/msg/Twist"](
                                linear=T["geometry_msgs/msg/Vector3"](x=1.0, y=0.0, z=0.0),
                                angular=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
                            ),
                            covariance=np.zeros(36),
                        ),
                    )
                else:
                    msg = T["sensor_msgs/msg/JointState"](
                        header=header,
                        name=["left_wheel_joint", "right_wheel_joint"],
                        position=np.zeros(2),
                        velocity=np.zeros(2),
                        effort=np.array([0.1, 0.2]),
                    )
                w.write(conn, i * 10_000_000, ts.serialize_cdr(msg, kinds[t]))
    return path


@pytest.mark.parametrize("damage", ["truncated", "no odometry"])
def test_a_damaged_bag_is_one_line_where_bags_are_read(tmp_path, damage):
    bag = _small_bag(
        tmp_path / "bag",
        topics=("/odom", "/joint_states") if damage == "truncated" else ("/clock", "/joint_states"),
    )
    if damage == "truncated":  # as a recorder killed before it closed the file leaves it
        (file,) = bag.glob("*.mcap")
        data = file.read_bytes()
        file.write_bytes(data[: len(data) // 2])
    proc = _wmrtrack("identify", bag, "--out", tmp_path / "id", timeout=120)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, lines
    assert str(bag) in lines[0]
    want = ("truncated",) if damage == "truncated" else ("/odom", "missing")
    assert all(w in lines[0] for w in want), lines
    assert not (tmp_path / "id").exists()


@pytest.mark.usefixtures("ros2_ok")
def test_ctrl_c_with_a_bag_leaves_neither_folder(tmp_path):
    path = _scenario(tmp_path, "long", t_final=60.0, control_period=0.01)
    out, bag = tmp_path / "never", tmp_path / "nobag"
    proc = subprocess.Popen(
        [sys.executable, "-m", "wmrtrack.cli", "ros2", "run", path, "--out", out, "--isolated", "--bag", bag],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    me = proc.pid
    deadline = time.monotonic() + 120
    children = []
    while (
        time.monotonic() < deadline and len(children) < 4
    ):  # the namespace holder, recorder, controller, sim
        children = [int(p) for p in Path(f"/proc/{me}/task/{me}/children").read_text().split()]
        time.sleep(0.1)
    assert len(children) == 4 and any(tmp_path.glob(".nobag.partial-*/"))
    time.sleep(5.0)  # all three up, the bag being written
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr[-2000:]
    assert not out.exists() and not bag.exists()
    assert not list(tmp_path.glob(".never*")) and not list(tmp_path.glob(".nobag*"))


@pytest.mark.usefixtures("ros2_ok")
def test_diagnostics_every_decimates_the_joint_states_and_in_lockstep_keeps_the_clock(tmp_path):
    path = _scenario(tmp_path, "effort", t_final=2.0, control_period=0.01)
    out, bag = tmp_path / "out", tmp_path / "bag"
    proc = _wmrtrack(
        "ros2", "run", path, "--out", out, "--lockstep", "--isolated", "--no-figures", "--bag", bag,
        "--diagnostics-every", "4",
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    ros = json.loads((out / "metrics.json").read_text())["extra"]["ros2"]
    assert (ros["periods"], ros["joint_states_every"], ros["clock_every"]) == (201, 4, 1)
    _, msgs = _read_rosbags(bag)
    counts = {t: len(m) for t, m in msgs.items()}
    assert counts["/odom"] == counts["/clock"] == counts["/effort_controller/commands"] == 201, counts
    assert counts["/joint_states"] == 51, counts  # periods 0, 4, ..., 200
    ns = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for _, _, m in msgs["/joint_states"]]
    np.testing.assert_array_equal(ns, np.round(np.arange(0, 201, 4) * 0.01 * 1e9).astype(np.int64))


def test_diagnostics_every_reaches_the_sims_parameters_and_the_clock_only_in_real_time(tmp_path, monkeypatch):
    from cli_utils import invoke

    from wmrtrack.ros2 import run as ros2_run

    seen = []

    def fake_run_nodes(*args, **kw):
        seen.append((kw["lockstep"], list(kw["sim_params"])))
        raise SystemExit(0)

    monkeypatch.setattr(ros2_run, "run_nodes", fake_run_nodes)
    path = _scenario(tmp_path, "effort", t_final=2.0, control_period=0.01)
    for extra in ([], ["--lockstep"]):
        invoke("ros2", "run", str(path), "--out", str(tmp_path / "o"), "--diagnostics-every", "3", *extra)
    assert seen == [
        (False, ["joint_states_every:=3", "clock_every:=3"]),
        (True, ["joint_states_every:=3"]),
    ]
    bad = invoke("ros2", "run", str(path), "--out", str(tmp_path / "o"), "--diagnostics-every", "0")
    assert bad.code == 2 and "--diagnostics-every" in bad.err and not seen[2:]
