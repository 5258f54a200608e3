"""Following a planner's ``nav_msgs/Path`` (``--path-topic``): the path as a path
reference, refused paths, and runs over real DDS in a loopback-only namespace.

* a grid planner's staircase becomes a smooth reference near the curve it steps along;
* each path that cannot be followed is refused naming why (and keeps the reference);
* lockstep runs with the stand-in planner (a path at the start, a second at
  20 s) and Kanayama steering, effort and velocity modes: cross-track RMS
  <= 10 mm from 10 s after each path arrives (measured against the received
  path, read back from the run's bag: 0.18-0.30 mm);
* at the update that adopts a path the reference is at its t = 0 and the
  velocity law's integrals are zero;
* RPP on the same two paths, each received path the vertices it follows;
* a path in ``map`` moved into odom by ``--map-to-odom``;
* under ``ailon`` the second path (through 90 deg) is refused over DDS, the first kept.
"""

import math
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from tests.test_ros2 import _wmrtrack, ros2_ns, ros2_ok  # noqa: F401  (ros2_ns, ros2_ok: fixtures)

KANAYAMA = """\
[robot]
mass = 9.0
inertia = 5.0
wheel_radius = 1.0
half_axle = 0.5

[reference]
type = "waypoints"
points = [[0.0, 0.0], [1.0, 0.0]]
speed = 0.5

[initial]
x = 0.0
y = 0.0
theta = 0.0
v = 0.0
omega = 0.0

[steering]
type = "kanayama"

[velocity]
type = "ismc"
c1 = 0.5
c2 = 1.0
k1 = 2.0
k2 = 2.0
eps1 = 0.01
eps2 = 0.05
switching = "sat"

[simulation]
t_final = {t_final}
dt = 0.001
control_period = 0.01
"""


def _curve(n=2400):
    x = np.linspace(0.0, 12.0, n)
    return np.column_stack([x, 1.5 * np.sin(x / 3.0)])


def test_a_grid_staircase_becomes_a_smooth_reference_near_its_curve():
    from wmrtrack.reference.curves import WaypointReference
    from wmrtrack.ros2.path import PathSettings, cross_track, path_reference
    from wmrtrack.ros2.planner_node import grid_path

    cell = 0.05
    curve = _curve()
    stairs = grid_path(curve, cell)
    steps = np.abs(np.diff(stairs, axis=0))
    assert np.allclose(steps.sum(axis=1), cell) and np.all(steps.min(axis=1) == 0)  # 4-connected cells
    ref = path_reference(stairs, "odom", 0.0, 0.0, PathSettings(speed=0.5, steering="kanayama"))
    assert 20 <= len(ref.times) - 1 <= 30  # a knot about every 0.5 m of the 13 m
    r = ref.evaluate(np.linspace(0.0, ref.duration, 4000))
    off = cross_track(curve, r[:, 0], r[:, 1])
    print(
        f"staircase of {len(stairs)} cells of {cell} m -> {len(ref.times) - 1} knot intervals; distance to the "
        f"curve: RMS {np.sqrt(np.mean(off**2)) * 1e3:.2f} mm, max {off.max() * 1e3:.2f} mm; "
        f"max |omega_d| {np.abs(r[:, 4]).max():.3f} rad/s"
    )
    assert off.max() <= cell / 2 and np.sqrt(np.mean(off**2)) <= cell / 5
    ends = ref.evaluate([0.0, ref.duration])[:, :2]  # held to the first and last pose
    assert np.allclose(ends[0], stairs[0], atol=1e-12) and np.allclose(ends[1], stairs[-1], atol=1e-12)
    assert np.abs(r[:, 4]).max() < 0.5 and np.abs(r[:, 3] - 0.5).max() < 0.01
    # the same staircase through every cell: the turn rate of a staircase
    naive = WaypointReference(stairs, 0.5)
    rn = naive.evaluate(np.linspace(0.0, naive.duration, 20000))
    assert np.abs(rn[:, 4]).max() > 20 * np.abs(r[:, 4]).max()


def _settings(**kw):
    from wmrtrack.ros2.path import PathSettings

    return PathSettings(**{"speed": 0.5, "steering": "kanayama", **kw})


@pytest.mark.parametrize(
    "case, expected",
    [
        ("one pose", "1 pose"),
        ("nan", "not finite"),
        ("inf", "not finite"),
        ("repeated", "poses 3 and 4 are the same point"),
        ("future", "ahead of this node's clock"),
        ("frame", "frame 'base_link'"),
        ("ailon", "Eq 7"),
    ],
)
def test_a_path_that_cannot_be_followed_is_refused_naming_why(case, expected):
    from wmrtrack.ros2.path import PathError, path_reference
    from wmrtrack.ros2.planner_node import second_path

    P = _curve(50)
    frame, stamp, settings = "odom", 100.0, _settings()
    if case == "one pose":
        P = P[:1]
    elif case == "nan":
        P[7, 1] = math.nan
    elif case == "inf":
        P[7, 0] = math.inf
    elif case == "repeated":
        P[4] = P[3]
    elif case == "future":
        stamp = 102.0
    elif case == "frame":
        frame = "base_link"
    else:  # a quarter circle: the heading goes through +90 deg
        P = second_path((0.0, 0.0, 0.0), 8.0, 0.05)
        assert path_reference(P, frame, stamp, 100.0, settings).duration > 0  # fine under kanayama
        settings = _settings(steering="ailon")
    with pytest.raises(PathError, match=expected) as err:
        path_reference(P, frame, stamp, 100.0, settings)
    assert err.value.kind == ("frame" if case == "frame" else "path")
    if case == "future":  # within the tolerance: taken
        path_reference(P, frame, 100.9, 100.0, settings)


def test_a_map_path_is_moved_into_odom_by_the_static_transform():
    from wmrtrack.ros2.path import path_reference, to_odom

    X, Y, YAW = 2.0, -1.0, 0.7
    odom = _curve(200)
    c, s = math.cos(YAW), math.sin(YAW)
    in_map = np.column_stack([X + c * odom[:, 0] - s * odom[:, 1], Y + s * odom[:, 0] + c * odom[:, 1]])
    np.testing.assert_allclose(to_odom(in_map, (X, Y, YAW)), odom, atol=1e-12)
    a = path_reference(in_map, "map", 0.0, 0.0, _settings(path_frame="map", map_to_odom=(X, Y, YAW)))
    b = path_reference(odom, "odom", 0.0, 0.0, _settings())
    np.testing.assert_allclose(a.points, b.points, atol=1e-9)
    assert not np.allclose(in_map[:5], odom[:5])


def _paths_and_tracking(bag, m2o=None):
    from rosbags.highlevel import AnyReader

    from wmrtrack.ros2.path import to_odom

    paths, trk, odom = [], [], {}
    with AnyReader([bag]) as reader:
        for conn, _, raw in reader.messages():
            m = reader.deserialize(raw, conn.msgtype)
            if conn.topic == "/plan":
                P = np.array([(p.pose.position.x, p.pose.position.y) for p in m.poses])
                paths.append(
                    (
                        (m.header.stamp.sec, m.header.stamp.nanosec),
                        m.header.frame_id,
                        to_odom(P, m2o) if m2o else P,
                    )
                )
            elif conn.topic == "/wmrtrack_controller/tracking":
                trk.append(np.asarray(m.data, dtype=np.float64))
            elif conn.topic == "/odom":
                ns = m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
                odom[ns] = (m.pose.pose.position.x, m.pose.pose.position.y)
    return paths, np.array(trk), odom


def _check_paths(out, bag, n_paths, m2o=None):
    """Cross-track RMS [m] from 10 s after each path's adoption; checks the adoption rows."""
    from wmrtrack.ros2.interface import TRACKING
    from wmrtrack.ros2.path import cross_track

    df = __import__("pandas").read_parquet(out / "timeseries.parquet")
    paths, trk, odom = _paths_and_tracking(bag, m2o)
    assert len(paths) == n_paths
    stamp = trk[:, TRACKING["path_sec"]] * 1e9 + trk[:, TRACKING["path_nanosec"]]
    rms = []
    for i, ((sec, nsec), _frame, P) in enumerate(paths):
        rows = np.flatnonzero(stamp == sec * 1e9 + nsec)
        assert rows.size and np.all(np.diff(rows) == 1), "each path followed from its adoption on"
        k = rows[0]
        t0, t1 = trk[k, 0], trk[rows[-1], 0]
        # the adopting update: the reference at its t = 0 (the path's first pose), integrals zero
        x, y = odom[round(t0 * 100) * 10_000_000]
        assert trk[k, TRACKING["e1"]] == pytest.approx(x - P[0, 0], abs=1e-12)
        assert trk[k, TRACKING["e2"]] == pytest.approx(y - P[0, 1], abs=1e-12)
        assert trk[k, TRACKING["z1"]] == 0.0 and trk[k, TRACKING["z2"]] == 0.0
        if k > 0 and t0 > 1.0:
            assert trk[k - 1, TRACKING["z1"]] != 0.0  # the integrals had run before
        sel = (df["t"] >= t0 + 10.0) & (df["t"] <= t1)
        assert sel.sum() > 3000  # at least 3 s
        d = cross_track(P, df["x"][sel].to_numpy(), df["y"][sel].to_numpy())
        rms.append(float(np.sqrt(np.mean(d**2))))
        print(
            f"path {i + 1} ({len(P)} poses) adopted at t = {t0:.2f} s: cross-track from {t0 + 10:.2f} "
            f"to {t1:.2f} s RMS {rms[-1] * 1e3:.3f} mm, max {d.max() * 1e3:.3f} mm"
        )
    return rms


@pytest.mark.parametrize("mode", ["effort", "velocity"])
@pytest.mark.usefixtures("ros2_ok")
def test_kanayama_follows_the_planners_two_paths_within_10_mm(tmp_path, mode):
    path = tmp_path / "k.toml"
    path.write_text(KANAYAMA.format(t_final=40.0))
    out, bag = tmp_path / "out", tmp_path / "bag"
    proc = _wmrtrack(
        "ros2",
        "run",
        path,
        "--out",
        out,
        "--lockstep",
        "--isolated",
        "--no-figures",
        "--mode",
        mode,
        "--bag",
        bag,
        "--path-topic",
        "/plan",
        "--path-speed",
        "0.5",
        "--stand-in-planner",
        "--second-path-at",
        "20",
        timeout=400,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    rms = _check_paths(out, bag, 2)
    assert max(rms) <= 0.010


RPP = (
    KANAYAMA.replace('type = "waypoints"', 'type = "path"')
    .replace('type = "kanayama"', 'type = "rpp"')
)


@pytest.mark.usefixtures("ros2_ok")
def test_rpp_follows_each_received_path_as_nav2_follows_plan(tmp_path):
    """A path follower on ``--path-topic``: each received path is also the vertices
    RPP follows (a fresh prune index and goal latch), as Nav2's controller server
    follows /plan; cross-track RMS from 10 s after each adoption, to the received path."""
    path = tmp_path / "rpp.toml"
    path.write_text(RPP.format(t_final=40.0))
    out, bag = tmp_path / "out", tmp_path / "bag"
    proc = _wmrtrack(
        "ros2", "run", path, "--out", out, "--lockstep", "--isolated", "--no-figures",
        "--bag", bag, "--path-topic", "/plan", "--path-speed", "0.5", "--stand-in-planner",
        "--second-path-at", "20", timeout=400,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    rms = _check_paths(out, bag, 2)
    assert max(rms) <= 0.030


@pytest.mark.usefixtures("ros2_ok")
def test_a_path_in_map_is_followed_through_map_to_odom(tmp_path):
    path = tmp_path / "k.toml"
    path.write_text(KANAYAMA.format(t_final=20.0))
    out, bag = tmp_path / "out", tmp_path / "bag"
    m2o = ("3.0", "-2.0", "0.5")
    proc = _wmrtrack(
        "ros2",
        "run",
        path,
        "--out",
        out,
        "--lockstep",
        "--isolated",
        "--no-figures",
        "--bag",
        bag,
        "--path-topic",
        "/plan",
        "--path-frame",
        "map",
        "--map-to-odom",
        *m2o,
        "--stand-in-planner",
        "--second-path-at",
        "-1",
        timeout=400,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    paths, _, _ = _paths_and_tracking(bag)
    assert paths[0][1] == "map" and np.hypot(*paths[0][2][0]) > 1.0  # published in map, not odom
    rms = _check_paths(out, bag, 1, m2o=[float(v) for v in m2o])
    assert rms[0] <= 0.010


_BAD_PLANNER = textwrap.dedent("""
    import sys, time, rclpy
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Path
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from wmrtrack.ros2.isolation import require_isolation
    require_isolation()
    rclpy.init()
    node = rclpy.create_node("bad_planner")
    pub = node.create_publisher(Path, "/plan", QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
    while pub.get_subscription_count() < 1:
        rclpy.spin_once(node, timeout_sec=0.05)
    time.sleep(0.5)
    def path(points, frame="odom", ahead=0.0):
        msg = Path()
        msg.header.frame_id = frame
        now = node.get_clock().now().nanoseconds + int(ahead * 1e9)
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(now, 10**9)
        poses = []
        for x, y in points:
            ps = PoseStamped()
            ps.pose.position.x, ps.pose.position.y = float(x), float(y)
            poses.append(ps)
        msg.poses = poses
        return msg
    good = [(0.1 * i, 0.0) for i in range(30)]
    for msg in (path(good[:1]), path([(0, 0), (1, float("nan")), (2, 0)]), path([(0, 0), (1, 0), (1, 0)]),
                path(good, ahead=30.0), path(good, frame="base_link"), path(good, frame="base_link"),
                path(good)):
        pub.publish(msg)
        time.sleep(0.2)
    time.sleep(1.0)
    print("sent", flush=True)
""")


def test_each_refused_path_gets_one_warning_and_other_frames_one_in_all(request, tmp_path):
    ns = request.getfixturevalue("ros2_ns")
    path = tmp_path / "k.toml"
    path.write_text(KANAYAMA.format(t_final=10.0))
    cli = [sys.executable, "-m", "wmrtrack.cli", "ros2", "controller", path, "--path-topic", "/plan"]
    ctl = ns.popen(cli, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        pub = ns.run([sys.executable, "-c", _BAD_PLANNER], capture_output=True, text=True, timeout=120)
        assert pub.returncode == 0 and "sent" in pub.stdout, pub.stderr[-2000:]
    finally:
        ctl.send_signal(2)
        _, err = ctl.communicate(timeout=60)
    warnings = [line for line in err.splitlines() if "not followed" in line]
    print("\n".join(warnings))
    assert len(warnings) == 5, err[-3000:]
    for line, why in zip(
        warnings,
        ["1 pose", "not finite", "the same point", "ahead of this node's clock", "frame 'base_link'"],
    ):
        assert why in line and "keeping the current reference" in line
    assert sum("followed from the next control period" in line for line in err.splitlines()) == 1


@pytest.mark.parametrize(
    "args, expected",
    [
        (["controller", "{s}", "--map-to-odom", "1", "2", "0.5"], "--map-to-odom needs --path-frame"),
        (["controller", "{s}", "--path-frame", "map"], "--path-frame needs --path-topic"),
        (["run", "{s}", "--out", "{o}", "--stand-in-planner"], "--stand-in-planner needs --path-topic"),
    ],
)
def test_path_options_that_do_not_fit_are_one_line_before_any_node(tmp_path, args, expected):
    path = tmp_path / "k.toml"
    path.write_text(KANAYAMA.format(t_final=10.0))
    argv = [a.format(s=path, o=tmp_path / "out") for a in args]
    proc = _wmrtrack("ros2", *argv, timeout=120)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and expected in lines[0], lines
    assert not (tmp_path / "out").exists()


@pytest.mark.usefixtures("ros2_ok")
def test_under_ailon_the_path_through_90_degrees_is_refused_and_the_first_kept(tmp_path):
    from wmrtrack.ros2.interface import TRACKING

    path = tmp_path / "a.toml"
    path.write_text(
        KANAYAMA.format(t_final=12.0).replace(
            'type = "kanayama"', 'type = "ailon"\ngamma = 1.0\na = 2.0\nb = 6.0'
        )
    )
    out, bag = tmp_path / "out", tmp_path / "bag"
    proc = _wmrtrack(
        "ros2", "run", path, "--out", out, "--lockstep", "--isolated", "--no-figures", "--bag", bag,
        "--path-topic", "/plan", "--stand-in-planner", "--second-path-at", "6", timeout=400,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    refused = [line for line in proc.stderr.splitlines() if "not followed" in line]
    assert len(refused) == 1 and "Eq 7" in refused[0] and "kanayama" in refused[0], proc.stderr[-3000:]
    paths, trk, _ = _paths_and_tracking(bag)
    assert len(paths) == 2  # both went over /plan
    (sec, nsec), _, _ = paths[0]
    followed = trk[:, TRACKING["path_sec"]] * 1e9 + trk[:, TRACKING["path_nanosec"]]
    assert followed[-1] == sec * 1e9 + nsec  # the first path to the end
