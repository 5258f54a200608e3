"""`wmrtrack identify` on rosbag2 files (MCAP, sqlite3), written here with rosbags from a run's samples."""

import numpy as np
import pytest

pytest.importorskip("rosbags")

from tests.cli_utils import invoke

import wmrtrack
from wmrtrack.errors import ScenarioError
from wmrtrack.scenario.scenario import parse_scenario
from wmrtrack.studies.identify import identify
from wmrtrack.studies.identify.design import design_scenario

JOINTS = ("left_wheel_joint", "right_wheel_joint")


@pytest.fixture(scope="module")
def run():
    base = parse_scenario(
        {
            "robot": {"mass": 9.0, "inertia": 5.0},
            "plant": {"mass_scale": 1.1, "inertia_scale": 1.2},
            "friction": {"coulomb_torque": 0.3, "viscous_force": 0.5},
            "simulation": {"control_period": 0.001},
        }
    )
    sc = design_scenario(base, friction=("coulomb", "viscous"))
    sc = sc.replace(simulation=sc.simulation.model_copy(update={"t_final": 20.0, "t_settle": 10.0}))
    return wmrtrack.simulate(sc)


@pytest.fixture(scope="module")
def folder(run, tmp_path_factory):
    path = tmp_path_factory.mktemp("bags") / "run"
    run.save(path, figures=False)
    return path


def _time(ts, seconds):
    ns = round(seconds * 1e9)
    return ts.types["builtin_interfaces/msg/Time"](sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def write_bag(path, run, storage="mcap", torques="joint_states", shift=0.0, extra_topics=()):
    """A rosbag2 of ``run``: /odom (Odometry) and the torques as JointState efforts
    (``joint_states``), as ~/tracking (``tracking``) or not at all (None)."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    d = run.data
    with Writer(path, version=9, storage_plugin=plugin) as w:
        odom = w.add_connection("/odom", "nav_msgs/msg/Odometry", typestore=ts)
        joints = w.add_connection("/joint_states", "sensor_msgs/msg/JointState", typestore=ts)
        track = (
            w.add_connection("/wmrtrack_controller/tracking", "std_msgs/msg/Float64MultiArray", typestore=ts)
            if torques == "tracking"
            else None
        )
        cmd = {
            name: w.add_connection(name, "geometry_msgs/msg/TwistStamped", typestore=ts)
            for name in extra_topics
        }
        zero3 = T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)
        cov36 = np.zeros(36)
        for k in range(len(d["t"])):
            t = float(d["t"][k])
            ns = round(t * 1e9)
            header = T["std_msgs/msg/Header"](stamp=_time(ts, t), frame_id="odom")
            th = float(d["theta"][k])
            pose = T["geometry_msgs/msg/Pose"](
                position=T["geometry_msgs/msg/Point"](x=float(d["x"][k]), y=float(d["y"][k]), z=0.0),
                orientation=T["geometry_msgs/msg/Quaternion"](
                    x=0.0, y=0.0, z=np.sin(th / 2), w=np.cos(th / 2)
                ),
            )
            twist = T["geometry_msgs/msg/Twist"](
                linear=T["geometry_msgs/msg/Vector3"](x=float(d["v"][k]), y=0.0, z=0.0),
                angular=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=float(d["omega"][k])),
            )
            msg = T["nav_msgs/msg/Odometry"](
                header=header,
                child_frame_id="base_link",
                pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=cov36),
                twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=cov36),
            )
            w.write(odom, ns, ts.serialize_cdr(msg, "nav_msgs/msg/Odometry"))
            effort = [float(d["tau_l"][k]), float(d["tau_r"][k])] if torques == "joint_states" else []
            js = T["sensor_msgs/msg/JointState"](
                header=T["std_msgs/msg/Header"](stamp=_time(ts, t + shift), frame_id=""),
                name=list(JOINTS),
                position=np.zeros(2),
                velocity=np.zeros(2),
                effort=np.array(effort, dtype=np.float64),
            )
            w.write(joints, ns, ts.serialize_cdr(js, "sensor_msgs/msg/JointState"))
            if track is not None:
                data = np.zeros(21)
                data[0] = t - float(d["t"][0])
                data[6], data[7] = d["tau_l"][k], d["tau_r"][k]
                layout = T["std_msgs/msg/MultiArrayLayout"](dim=[], data_offset=0)
                m = T["std_msgs/msg/Float64MultiArray"](layout=layout, data=data)
                w.write(track, ns, ts.serialize_cdr(m, "std_msgs/msg/Float64MultiArray"))
            for conn in cmd.values():
                tw = T["geometry_msgs/msg/TwistStamped"](
                    header=header, twist=T["geometry_msgs/msg/Twist"](linear=zero3, angular=zero3)
                )
                w.write(conn, ns, ts.serialize_cdr(tw, "geometry_msgs/msg/TwistStamped"))
    return path


@pytest.fixture(scope="module")
def mcap_bag(run, tmp_path_factory):
    return write_bag(tmp_path_factory.mktemp("bags") / "bag", run)


def _same(a, b, rel):
    assert a.names == b.names
    for name in a.names:
        assert a.value(name) == pytest.approx(b.value(name), rel=rel), name
        for x, y in zip(a.intervals[name], b.intervals[name]):
            assert x == pytest.approx(y, rel=rel), name


def test_mcap_bag_gives_the_folders_estimates_to_1e_9(mcap_bag, folder, run):
    assert (mcap_bag / "metadata.yaml").is_file() and list(mcap_bag.glob("*.mcap"))
    from_folder = identify(folder, friction=("coulomb", "viscous"))
    from_bag = identify(mcap_bag, friction=("coulomb", "viscous"), scenario=run.scenario)
    _same(from_bag, from_folder, 1e-9)
    assert from_bag.value("mass") == pytest.approx(9.9, rel=1e-4)
    (file,) = mcap_bag.glob("*.mcap")  # the .mcap file alone, without metadata.yaml beside it
    _same(identify(file, friction=("coulomb", "viscous"), scenario=run.scenario), from_folder, 1e-9)


def test_the_mcap_file_reads_the_same_with_the_independent_mcap_reader(mcap_bag, run):
    """The bag holds the run's samples (checked with the `mcap` package, not rosbags)."""
    mcap_reader = pytest.importorskip("mcap.reader")
    (file,) = mcap_bag.glob("*.mcap")
    with file.open("rb") as fh:
        reader = mcap_reader.make_reader(fh)
        counts = {}
        for _, channel, message in reader.iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == "/odom" and counts[channel.topic] == 1:
                assert message.log_time == round(float(run["t"][0]) * 1e9)
    assert counts == {"/odom": len(run), "/joint_states": len(run)}


def test_sqlite3_bag_and_tracking_topic(run, folder, tmp_path):
    from_folder = identify(folder)
    bag = write_bag(tmp_path / "sqlite", run, storage="sqlite3")
    _same(identify(bag, scenario=run.scenario), from_folder, 1e-9)
    tracked = write_bag(tmp_path / "tracked", run, torques="tracking")
    _same(identify(tracked, scenario=run.scenario), from_folder, 1e-9)


def test_cli_on_a_bag_with_renamed_topics_refuses_then_reads(mcap_bag, run, tmp_path):
    res = invoke("identify", mcap_bag, "--out", tmp_path / "a", "--odom-topic", "/wheel_odom")
    assert res.code == 2 and len(res.error_lines) == 1
    assert "/wheel_odom" in res.err and "is missing" in res.err
    assert not (tmp_path / "a").exists()
    scenario = tmp_path / "sc.toml"
    scenario.write_text(run.scenario.to_toml())
    res = invoke(
        "identify", mcap_bag, "--out", tmp_path / "b", "--scenario", scenario, "--odom-topic", "/odom"
    )
    assert res.code == 0, res.err
    assert (tmp_path / "b" / "identified.toml").is_file()


def test_velocity_mode_bag_is_refused(run, tmp_path):
    bag = write_bag(tmp_path / "vel", run, torques=None, extra_topics=("/diff_drive_controller/cmd_vel",))
    with pytest.raises(ScenarioError, match="velocity-mode log"):
        identify(bag)
    res = invoke("identify", bag, "--out", tmp_path / "out")
    assert res.code == 2 and len(res.error_lines) == 1 and "Traceback" not in res.err


def test_torques_on_another_clock_without_overlap(run, tmp_path):
    bag = write_bag(tmp_path / "shifted", run, shift=1000.0)
    res = invoke("identify", bag, "--out", tmp_path / "out")
    assert res.code == 2 and len(res.error_lines) == 1
    assert "do not overlap in time" in res.err
    assert not (tmp_path / "out").exists()
