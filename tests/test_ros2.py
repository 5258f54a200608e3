"""The ROS 2 nodes over real rclpy and real DDS, as separate processes.

Every node (and every observer of their topics) runs in a network namespace
that has only loopback, through the one helper
(:class:`wmrtrack.ros2.isolation.LoopbackNamespace`: the ``ros2_ns`` fixture
here, ``wmrtrack ros2 run --isolated`` in the command); where none can be
made, or rclpy is missing, those tests skip and say why.  Nothing here
falls back to the host network.

* lockstep, effort mode, the paper's case at control_period = 10 dt: the
  trajectory over DDS equals in-process ``simulate`` with that
  control_period to 1e-9 m (measured: a few 1e-15 m);
* the same on the MuJoCo plant against the in-process MuJoCo run (3 s);
* lockstep, velocity mode (cmd_vel through the sim's wheel loop), the paper's
  path: RMS position error after 15 s <= 10 mm (measured: 0.67 mm);
* the sim killed mid-run: the controller publishes zeros within
  stale_after + one period, seen by an observer on the topic;
* lockstep RPP (a sampled law, on a path) equals in-process ``simulate`` to
  1e-9 m, with its t_goal and path metrics; MPPI drives cmd_vel at 20 Hz to
  its goal;
* Ctrl-C stops both nodes, exit 130, no folder;
* a bad scenario and a missing extra: one line, exit 2, no node started.
"""

import json
import math
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "scenarios" / "paper_nominal.toml"


def _rclpy_missing():
    try:
        from wmrtrack.ros2.support import import_rclpy

        import_rclpy()
    except ModuleNotFoundError as err:
        return f"rclpy cannot be imported ({err}); pip install 'wmrtrack[ros2]'"
    return None


@pytest.fixture(scope="module")
def ros2_ok():
    """Skip (with the reason) where rclpy or a loopback-only namespace is missing."""
    missing = _rclpy_missing()
    if missing:
        pytest.skip(missing)
    from wmrtrack.ros2.isolation import unavailable

    why = unavailable()
    if why:
        pytest.skip(f"no loopback-only network namespace can be made here: {why}")


@pytest.fixture
def ros2_ns(ros2_ok):
    """A loopback-only network namespace; everything a test starts goes through it."""
    from wmrtrack.ros2.isolation import LoopbackNamespace

    with LoopbackNamespace() as ns:
        assert ns.run(["ip", "-o", "link"], capture_output=True, text=True).stdout.count(": ") >= 1
        from wmrtrack.ros2.isolation import interfaces

        assert interfaces(ns.pid) == ["lo"]
        yield ns


def _scenario(tmp_path, name, **simulation):
    """The paper's nominal case with [simulation] keys replaced or added."""
    lines = PAPER.read_text().splitlines()
    out, table = [], None
    for line in lines:
        s = line.strip()
        if s.startswith("["):
            table = s
        key = s.split("=")[0].strip() if "=" in s else None
        if table == "[simulation]" and key in simulation:
            continue
        out.append(line)
    out += [f"{k} = {v!r}" for k, v in simulation.items()]
    path = tmp_path / f"{name}.toml"
    path.write_text("\n".join(out) + "\n")
    return path


def _wmrtrack(*args, timeout=240, **kw):
    return subprocess.run([sys.executable, "-m", "wmrtrack.cli", *map(str, args)],
                          capture_output=True, text=True, check=False, timeout=timeout, **kw)


def test_lockstep_effort_equals_the_in_process_run(ros2_ok, tmp_path):
    from wmrtrack import load_result
    from wmrtrack.scenario.scenario import load_scenario
    from wmrtrack.studies.single import simulate

    path = _scenario(tmp_path, "effort", t_final=5.0, control_period=0.01)  # 10 dt
    out = tmp_path / "out"
    proc = _wmrtrack("ros2", "run", path, "--out", out, "--lockstep", "--isolated")
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "ok" in proc.stdout and not proc.stderr.strip(), proc.stderr
    # the folder wmrtrack run writes
    assert {p.name for p in out.iterdir()} == {"timeseries.parquet", "metrics.json", "scenario.toml",
                                               "path.png", "states.png", "errors.png",
                                               "controls.png"}
    dds = load_result(out)
    ref = simulate(load_scenario(path))
    assert len(dds["t"]) == len(ref["t"]) == 5001  # a row every dt
    np.testing.assert_array_equal(dds["t"], ref["t"])
    pos = np.hypot(dds["x"] - ref["x"], dds["y"] - ref["y"]).max()
    heading = np.abs(dds["theta"] - ref["theta"]).max()
    print(f"lockstep effort over DDS vs simulate: max position difference {pos:.3g} m, "
          f"heading {heading:.3g} rad")
    assert pos <= 1e-9 and heading <= 1e-9
    np.testing.assert_allclose(dds["tau_l"], ref["tau_l"], rtol=0, atol=1e-6)
    np.testing.assert_allclose(dds["z1"], ref["z1"], rtol=0, atol=1e-9)
    summary = json.loads((out / "metrics.json").read_text())
    assert summary["extra"]["ros2"]["periods"] == 501 and summary["extra"]["ros2"]["lockstep"]
    assert abs(summary["metrics"]["ise"] - ref.metrics["ise"]) <= 1e-9


def test_lockstep_effort_on_mujoco_equals_the_in_process_mujoco_run(ros2_ok, tmp_path):
    pytest.importorskip("mujoco")
    from wmrtrack import load_result
    from wmrtrack.scenario.scenario import load_scenario
    from wmrtrack.studies.single import simulate

    text = (ROOT / "scenarios" / "mujoco_paper.toml").read_text()
    assert "t_final = 30.0" in text
    path = tmp_path / "mujoco.toml"
    path.write_text(text.replace("t_final = 30.0", "t_final = 3.0\ncontrol_period = 0.01"))
    out = tmp_path / "mj"
    proc = _wmrtrack("ros2", "run", path, "--out", out, "--lockstep", "--isolated", "--no-figures")
    assert proc.returncode == 0, proc.stderr[-3000:]
    dds = load_result(out)
    ref = simulate(load_scenario(path))
    assert len(dds["t"]) == len(ref["t"]) == 3001
    pos = np.hypot(dds["x"] - ref["x"], dds["y"] - ref["y"]).max()
    print(f"lockstep effort on MuJoCo over DDS vs the in-process MuJoCo run: max position "
          f"difference {pos:.3g} m")
    assert pos <= 1e-9
    np.testing.assert_allclose(dds["slip_l"], ref["slip_l"], rtol=0, atol=1e-9)


def test_lockstep_velocity_mode_tracks_the_paper_path(ros2_ok, tmp_path):
    path = _scenario(tmp_path, "velocity", t_final=20.0, control_period=0.01, t_settle=15.0)
    out = tmp_path / "vel"
    proc = _wmrtrack("ros2", "run", path, "--out", out, "--lockstep", "--isolated", "--mode",
                     "velocity", "--no-figures")
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary = json.loads((out / "metrics.json").read_text())
    rms = summary["metrics"]["rms_pos_after"]
    print(f"velocity mode, lockstep: RMS position error after 15 s = {rms * 1e3:.3g} mm")
    assert rms <= 0.010
    assert summary["extra"]["ros2"]["mode"] == "velocity"


def _path_scenario(tmp_path, steering, **simulation):
    """RPP's and MPPI's case: the sine path of tests/nav2_rpp.py, started on it, Eq 3."""
    sys.path.insert(0, str(ROOT / "tests"))
    from nav2_rpp import sine_points

    from wmrtrack.scenario import parse_scenario

    sc = parse_scenario({
        "reference": {"type": "path", "points": sine_points().tolist(), "speed": 0.5},
        "initial": {"on_path": True},
        "steering": {"type": steering},
        "simulation": {"dt": 0.01, **simulation},
    })
    path = tmp_path / f"{steering}.toml"
    path.write_text(sc.to_toml())
    return path


def test_lockstep_rpp_equals_the_in_process_run_to_its_goal(ros2_ok, tmp_path):
    """A sampled law over DDS: RPP sampled at 20 Hz by the controller node, ISMC every
    dt; the trajectory, t_goal and the path metrics are simulate's."""
    from wmrtrack import load_result
    from wmrtrack.scenario.scenario import load_scenario
    from wmrtrack.studies.single import simulate

    path = _path_scenario(tmp_path, "rpp", t_final=40.0, control_period=0.01)
    out = tmp_path / "rpp"
    proc = _wmrtrack("ros2", "run", path, "--out", out, "--lockstep", "--isolated", "--no-figures")
    assert proc.returncode == 0, proc.stderr[-3000:]
    dds = load_result(out)  # its scenario.toml loads again (the rule's gains at rest are 0)
    ref = simulate(load_scenario(path))
    pos = np.hypot(dds["x"] - ref["x"], dds["y"] - ref["y"]).max()
    print(f"rpp over DDS vs simulate: max position difference {pos:.3g} m, t_goal "
          f"{dds.metrics['t_goal']} s, cross-track RMS {dds.metrics['cross_track_rms'] * 1e3:.3g} mm")
    assert pos <= 1e-9
    assert 30.0 < ref.metrics["t_goal"] < 40.0 and dds.metrics["t_goal"] == ref.metrics["t_goal"]
    assert dds.metrics["cross_track_rms"] == pytest.approx(ref.metrics["cross_track_rms"], rel=1e-6)


def test_mppi_drives_cmd_vel_at_20_hz_to_its_goal(ros2_ok, tmp_path):
    """MPPI in velocity mode at its model_dt (control_period 0.05 s), the sim's wheel
    loop tracking cmd_vel: it reaches the goal as the kinematic robot does (39.8-40.0 s,
    5-6 mm in the restatement)."""
    path = _path_scenario(tmp_path, "mppi", t_final=48.0, control_period=0.05)
    out = tmp_path / "mppi"
    proc = _wmrtrack("ros2", "run", path, "--out", out, "--lockstep", "--isolated", "--no-figures",
                     "--mode", "velocity")
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary = json.loads((out / "metrics.json").read_text())
    m = summary["metrics"]
    print(f"mppi over DDS, cmd_vel at 20 Hz: t_goal {m['t_goal']} s, cross-track RMS "
          f"{m['cross_track_rms'] * 1e3:.3g} mm; {proc.stdout.strip()}")
    assert summary["extra"]["ros2"]["periods"] == 961
    assert 37.0 < m["t_goal"] < 43.0 and m["cross_track_rms"] < 0.012


_OBSERVER = textwrap.dedent("""
    import json, sys, time, rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64MultiArray
    from wmrtrack.ros2.isolation import require_isolation
    require_isolation()  # in the test's namespace, or not at all
    rclpy.init()
    node = rclpy.create_node("observer")
    seen = []
    def on(msg):
        if not seen:
            print("first", flush=True)
        seen.append((time.monotonic(), list(msg.data)))
    node.create_subscription(Float64MultiArray, "/effort_controller/commands", on,
                             QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    end = time.monotonic() + float(sys.argv[1])
    zeros = 0
    while time.monotonic() < end and zeros < 30:  # until 30 zero commands in a row
        rclpy.spin_once(node, timeout_sec=0.05)
        zeros = 0
        for _, d in reversed(seen):
            if d != [0.0, 0.0]:
                break
            zeros += 1
    print(json.dumps(seen), flush=True)
    node.destroy_node()
    rclpy.shutdown()
""")


def test_the_controller_sends_zeros_when_the_sim_is_killed(ros2_ns, tmp_path):
    path = _scenario(tmp_path, "kill", t_final=30.0, control_period=0.01)
    stale, period = 0.2, 0.01
    cli = [sys.executable, "-m", "wmrtrack.cli", "ros2"]
    pipe = {"stdout": subprocess.PIPE, "stderr": subprocess.PIPE, "text": True}
    procs = []
    try:
        ctl = ros2_ns.popen([*cli, "controller", path, "--stale-after", stale], **pipe)
        procs.append(ctl)
        obs = ros2_ns.popen([sys.executable, "-c", _OBSERVER, "60"], **pipe)
        procs.append(obs)
        sim = ros2_ns.popen([*cli, "sim", path], **pipe)
        procs.append(sim)
        assert obs.stdout.readline().strip() == "first", obs.stderr.read()[-2000:]
        time.sleep(1.0)
        assert sim.poll() is None
        sim.kill()
        killed = time.monotonic()
        sim.wait()
        out, err = obs.communicate(timeout=60)
    finally:
        for p in procs:
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        for p in procs:
            try:
                p.communicate(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.communicate()
    assert obs.returncode == 0, err[-2000:]
    seen = json.loads(out.strip().splitlines()[-1])
    before = [s for s in seen if s[0] < killed]
    after = [s for s in seen if s[0] >= killed]
    assert len(before) > 50 and any(abs(v) > 0 for _, d in before for v in d)
    zeros = [s for s in after if s[1] == [0.0, 0.0]]
    assert zeros, "no zero command after the sim was killed"
    # the odometry stopped with the last one the sim sent: the last non-zero command (maybe
    # just after the kill) answered it, so that command's arrival is at most that odometry's age
    last = max(t for t, d in seen if t < zeros[0][0] and d != [0.0, 0.0])
    first = zeros[0][0] - last
    print(f"sim killed: first zero command {first * 1e3:.1f} ms after the last command "
          f"({(zeros[0][0] - killed) * 1e3:.1f} ms after the kill); stale_after + one period = "
          f"{(stale + period) * 1e3:.0f} ms")
    assert stale - period <= first <= stale + period  # the command came a little after its odometry
    assert all(d == [0.0, 0.0] for t, d in after if t >= zeros[0][0])
    assert len(zeros) >= 10  # zeros every period while odometry stays away


def test_ctrl_c_stops_both_nodes_and_writes_nothing(ros2_ok, tmp_path):
    path = _scenario(tmp_path, "long", t_final=60.0, control_period=0.01)
    out = tmp_path / "never"
    proc = subprocess.Popen([sys.executable, "-m", "wmrtrack.cli", "ros2", "run", path, "--out",
                             out, "--isolated"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    me = proc.pid
    deadline = time.monotonic() + 120
    children = []
    while time.monotonic() < deadline and not any(tmp_path.glob(".never.partial-*/")):
        time.sleep(0.1)
    while time.monotonic() < deadline and len(children) < 2:
        children = [int(p) for p in Path(f"/proc/{me}/task/{me}/children").read_text().split()]
        time.sleep(0.1)
    time.sleep(5.0)  # both nodes up and running
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr[-2000:]
    assert "interrupted" in stderr.strip().splitlines()[-1]
    assert not out.exists() and not list(tmp_path.glob(".never*"))
    for pid in children:
        assert not Path(f"/proc/{pid}").exists() or \
            Path(f"/proc/{pid}/stat").read_text().split()[2] == "Z"


_SHIM = textwrap.dedent("""
    import subprocess, sys
    class Block:
        def find_spec(self, name, path=None, target=None):
            if name.split(".")[0] in {blocked!r}:
                raise ModuleNotFoundError(f"No module named {{name!r}}", name=name)
    sys.meta_path.insert(0, Block())
    def refuse(*a, **k):
        raise AssertionError("a process was started")
    subprocess.Popen = refuse
    from wmrtrack.cli import main
    sys.exit(main(sys.argv[1:]))
""")


def _shimmed(args, blocked=("rclpy",)):
    return subprocess.run([sys.executable, "-c", _SHIM.format(blocked=set(blocked)), *map(str, args)],
                          capture_output=True, text=True, check=False, timeout=120)


@pytest.mark.parametrize("command", ["run", "controller", "sim"])
def test_a_missing_extra_is_one_line_and_exit_2(tmp_path, command):
    args = ["ros2", command, PAPER] + (["--out", tmp_path / "o"] if command == "run" else [])
    proc = _shimmed(args)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert lines == ["error: this needs the rclpy package: pip install 'wmrtrack[ros2]'"]
    assert not (tmp_path / "o").exists()


def test_a_bad_scenario_is_one_line_and_exit_2_before_any_node(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(PAPER.read_text().replace("mass = 9.0", "mass = -9.0"))
    for args in (["run", bad, "--out", tmp_path / "o", "--isolated"], ["controller", bad],
                 ["sim", bad]):
        proc = _shimmed(["ros2", *args], blocked=())
        assert proc.returncode == 2, proc.stderr
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1 and "mass" in lines[0] and str(bad) in lines[0], lines
    assert not (tmp_path / "o").exists()
    proc = _shimmed(["ros2", "run", tmp_path / "absent.toml", "--out", tmp_path / "o"], blocked=())
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1


def test_a_kinematic_scenario_is_refused_in_effort_mode_before_any_node(tmp_path):
    """The controller of a kinematic plant commands (v_c, omega_c): effort mode (which
    would send them as torques) is one line, exit 2; velocity mode goes on (here to
    the missing rclpy, so that no node starts either way).  The simulated robot
    (``run``, ``sim``) refuses it in one line."""
    from wmrtrack.scenario import parse_scenario

    kin = tmp_path / "kin.toml"
    kin.write_text(parse_scenario({
        "plant": {"type": "kinematic"},
        "reference": {"type": "path", "points": [[0.0, 0.0], [1.0, 0.0], [2.0, 0.5]], "speed": 0.5},
        "initial": {"on_path": True},
        "steering": {"type": "rpp"},
    }).to_toml())
    proc = _shimmed(["ros2", "controller", kin])
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1 and "--mode velocity" in lines[0], proc.stderr
    proc = _shimmed(["ros2", "controller", kin, "--mode", "velocity"])
    assert proc.returncode == 2 and "needs the rclpy package" in proc.stderr, proc.stderr
    # the simulated robot cannot step it yet: one line, before any node
    for args in (["run", kin, "--out", tmp_path / "o", "--isolated"], ["sim", kin]):
        proc = _shimmed(["ros2", *args])
        lines = proc.stderr.strip().splitlines()
        assert proc.returncode == 2 and len(lines) == 1 and "simulated robot" in lines[0], proc.stderr
    assert not (tmp_path / "o").exists()


def test_the_namespace_has_only_loopback_and_nodes_refuse_without_it(ros2_ns):
    proc = ros2_ns.run(["ip", "-o", "link"], capture_output=True, text=True)
    names = [line.split(":")[1].strip() for line in proc.stdout.splitlines()]
    assert names == ["lo"]
    inside = ros2_ns.run([sys.executable, "-c", "from wmrtrack.ros2.isolation import *; "
                          "require_isolation(); print(interfaces())"], capture_output=True, text=True)
    assert inside.returncode == 0 and inside.stdout.strip() == "['lo']", inside.stderr
    # here, with isolation required, the check every node makes before rclpy.init refuses
    from wmrtrack.ros2.isolation import NamespaceError, interfaces, require_isolation

    if interfaces() != ["lo"]:
        os.environ["WMRTRACK_ROS2_REQUIRE_ISOLATION"] = "1"
        try:
            with pytest.raises(NamespaceError, match="refusing to start a ROS 2 node"):
                require_isolation()
        finally:
            del os.environ["WMRTRACK_ROS2_REQUIRE_ISOLATION"]


def test_the_wheel_loop_is_critically_damped_at_its_bandwidth():
    from wmrtrack.ros2.interface import WheelLoop

    loop = WheelLoop(mass=9.0, inertia=5.0, wheel_radius=1.0, half_axle=0.5, bandwidth=40.0)
    assert math.isclose(loop.J, 1.0 / (1.0 / 9.0 + 0.25 / 5.0))
    assert math.isclose(loop.kp, 2 * 40.0 * loop.J) and math.isclose(loop.ki, 1600.0 * loop.J)
    tl, tr = loop.torques(1.0, 0.0, 0.0, 0.0, 0.001)
    assert tl == tr > 0  # a forward step: both wheels push alike


def test_the_example_is_the_controller_command(tmp_path):
    example = ROOT / "examples" / "ros2_node.py"
    proc = subprocess.run([sys.executable, example, "--help"], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0 and "wmrtrack_controller" in proc.stdout
    proc = subprocess.run([sys.executable, example, tmp_path / "absent.toml"], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1


def test_help_and_check_do_not_import_rclpy():
    code = ("import sys\nfrom wmrtrack.cli import main\n"
            "for argv in (['--help'], ['ros2', '--help'], ['ros2', 'run', '--help']):\n"
            "    try:\n        main(argv)\n    except SystemExit:\n        pass\n"
            "print('rclpy' in sys.modules, 'numba' in sys.modules)\n"
            f"try:\n    main(['check', {str(PAPER)!r}])\nexcept SystemExit:\n    pass\n"
            "print('rclpy' in sys.modules)")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False, timeout=120)
    lines = proc.stdout.strip().splitlines()
    assert "False False" in lines and lines[-1] == "False", proc.stderr


def _run_log(n=200, period=0.01, cmd_after=0.001, trk_after=0.0015):
    """A real-time run's arrival log as the simulated robot keeps it: odometry
    sent at k periods, the command of period k cmd_after later, its ~/tracking
    trk_after later (cmd_log rows: tracking messages seen before, arrival)."""
    sent = np.arange(n) * period + 5.0
    cmd = np.column_stack([np.arange(n), sent + cmd_after])
    trk = np.column_stack([np.arange(n) * period, sent + trk_after])
    return sent, cmd, trk


def test_real_time_latency_is_the_command_paired_by_order_and_checked_by_tracking():
    from wmrtrack.ros2.sim_node import _timing

    sent, cmd, trk = _run_log()
    cmd[7, 1] = sent[8] + 0.0002  # period 7's command after period 8's odometry: missed
    trk[7, 1] = sent[8] + 0.0004
    r = _timing(sent, cmd, trk, 0.01, 0)
    assert r["paired_by"] == "order, checked against ~/tracking"
    assert r["missed"] == 1 and r["unanswered"] == 0 and r["commands"] == 200
    assert r["latency_ms"]["p50"] == pytest.approx(1.0)
    assert r["tracking_latency_ms"]["p50"] == pytest.approx(1.5) and r["tracking_missed"] == 1
    # the last period's command came, its tracking not yet: still paired
    r = _timing(sent, cmd, trk[:-1], 0.01, 0)
    assert r["paired_by"].startswith("order") and r["unanswered"] == 0
    # period 40's tracking overtaken by period 41's command (no order between two topics): still paired
    cmd[41, 0] = 40
    r = _timing(sent, cmd, trk, 0.01, 0)
    assert r["paired_by"].startswith("order") and r["missed"] == 1
    cmd[41, 0] = 39  # two tracking messages short: not this pairing
    assert _timing(sent, cmd, trk, 0.01, 0)["paired_by"] == "tracking"


@pytest.mark.parametrize("fault", ["lost command", "lost tracking", "stale zero", "before odometry"])
def test_real_time_latency_falls_back_to_tracking_where_the_pairing_breaks(fault):
    from wmrtrack.ros2.sim_node import _timing

    sent, cmd, trk = _run_log()
    if fault == "lost command":  # period 50's command never came
        cmd = np.delete(cmd, 50, axis=0)
    elif fault == "lost tracking":  # period 50's tracking never came: later commands saw one fewer
        trk = np.delete(trk, 50, axis=0)
        cmd[51:, 0] -= 1
    elif fault == "stale zero":  # a zero command with no odometry, between periods 50 and 51
        cmd = np.insert(cmd, 51, [51, sent[50] + 0.005], axis=0)
        trk = np.insert(trk, 51, [0.50, sent[50] + 0.0055], axis=0)  # its tracking, of t_last
        cmd[52:, 0] = np.arange(52, 201)  # later commands came after one more tracking
    else:  # a command logged before its odometry went out: not the answer to it
        cmd[30, 1] = sent[30] - 1e-4
    r = _timing(sent, cmd, trk, 0.01, 0)
    assert r["paired_by"] == "tracking"
    assert r["latency_ms"] == r["tracking_latency_ms"]
    assert r["latency_ms"]["p50"] == pytest.approx(1.5)
