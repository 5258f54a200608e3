"""``wmrtrack ros2 run``: the controller node and the simulated robot as two processes.

The scenario is loaded and checked here first (a bad file is one line,
exit 2, before any node starts), rclpy's presence too.  Then the two nodes
start as child processes (``python -m wmrtrack.cli ros2 controller | sim``),
in a loopback-only network namespace with ``isolated``
(:class:`~wmrtrack.ros2.isolation.LoopbackNamespace`); the sim writes the
run's files into the temporary folder of :func:`wmrtrack.report.outputs.output_dir`,
which becomes ``--out`` once the sim has finished and both processes are
gone.  An error, Ctrl-C or SIGTERM stops both (SIGINT, then SIGKILL after
``grace`` seconds) before the temporary folder is removed, so nothing
half-written is left.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterable, Sequence
from os import PathLike
from pathlib import Path
from typing import TYPE_CHECKING, Any

from wmrtrack.errors import ScenarioError, SimulationError

if TYPE_CHECKING:
    from wmrtrack.ros2.isolation import LoopbackNamespace
    from wmrtrack.scenario.scenario import Scenario

__all__ = ["FINISHED", "load_for_ros2", "node_argv", "planner_argv", "run_nodes"]

FINISHED = "wmrtrack-ros2-sim: the last period is done"
"""What the sim prints (with ``--into``) when its run is over, so that the runner
stops the controller before it sees the odometry go stale."""


def load_for_ros2(path: str | PathLike[str], stepped: bool = False) -> Scenario:
    """The scenario of ``path``, checked as ``wmrtrack run`` checks it (an Eq 3
    plant, or a MuJoCo one with the extra ``mujoco``); with ``stepped``, also
    that the simulated robot can step its plant (one line naming why not)."""
    from wmrtrack.errors import ScenarioError
    from wmrtrack.plants.registry import backend_for
    from wmrtrack.scenario.scenario import load_scenario

    scenario = load_scenario(path)
    why = backend_for(scenario.plant).not_stepped if stepped else ""
    if why:
        raise ScenarioError([f"{path}: {why}"])
    return scenario


def node_argv(kind: str, scenario: str | PathLike[str], *options: object) -> list[str]:
    """The command line of one node process (this Python, this package)."""
    return [sys.executable, "-m", "wmrtrack.cli", "ros2", kind, str(scenario), *map(str, options)]


def planner_argv(
    *,
    path_topic: str,
    frame: str,
    map_to_odom: Sequence[float],
    second_at: float,
    path_speed: float,
    t_final: float,
    lockstep: bool,
    grid: float = 0.0,
    subscribers: int = 1,
) -> list[str]:
    """The command line of the stand-in planner (``wmrtrack ros2 planner``),
    holding each path until ``subscribers`` subscriptions have matched it."""
    argv = [sys.executable, "-m", "wmrtrack.cli", "ros2", "planner", "--path-topic", path_topic]
    argv += ["--frame", frame, "--map-to-odom", *(repr(float(v)) for v in map_to_odom)]
    argv += ["--second-at", repr(second_at), "--path-speed", repr(path_speed), "--t-final", repr(t_final)]
    argv += ["--grid", repr(grid), "--subscribers", str(subscribers), "--ros-args", "--log-level", "warn"]
    if lockstep:
        argv += ["-p", "use_sim_time:=true"]
    return argv


def _stop(procs: Iterable[subprocess.Popen[Any]], grace: float) -> None:
    for p in procs:
        if p.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                p.send_signal(signal.SIGINT)
    deadline = time.monotonic() + grace
    for p in procs:
        left = max(0.0, deadline - time.monotonic())
        try:
            p.wait(left)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def run_nodes(
    scenario_path: str | PathLike[str],
    out: Path,
    *,
    mode: str = "effort",
    unstamped: bool = False,
    lockstep: bool = False,
    isolated: bool = False,
    force: bool = False,
    figures: bool = True,
    fmt: str = "parquet",
    grace: float = 5.0,
    controller_options: Sequence[str] = (),
    sim_options: Sequence[str] = (),
    bag: Path | None = None,
    path_topic: str = "",
    planner: Sequence[str] | None = None,
    sim_params: Sequence[str] = (),
) -> dict[str, Any]:
    """Run both nodes to t_final and write ``out`` (and the rosbag2 ``bag``);
    returns the sim's summary (its ``metrics.json``).  ``planner``: the argv
    of a node started first beside them (a path publisher); ``sim_params``:
    the sim node's ROS parameters, ``name:=value``.  See the module's
    docstring."""
    from wmrtrack.report.outputs import check_target, output_dir
    from wmrtrack.ros2.isolation import LoopbackNamespace, NamespaceError
    from wmrtrack.ros2.support import import_rclpy

    load_for_ros2(scenario_path, stepped=True)
    check_target(out, force, protect=[scenario_path])
    if bag is not None:
        from wmrtrack.ros2.bag import check_bag_target

        check_bag_target(bag)
        if Path(bag).absolute() == Path(out).absolute():
            raise ScenarioError([f"--bag {bag}: the same folder as --out"])
        import rosbags.rosbag2  # noqa: F401  (a missing package named before any node starts)
    import_rclpy()  # only the import: no context, no node, no network here
    common = ["--mode", mode] + (["--unstamped"] if unstamped else []) + (["--lockstep"] if lockstep else [])
    ns = None
    if isolated:
        ns = LoopbackNamespace()
        try:
            ns.open()
        except NamespaceError as err:
            raise ScenarioError([f"--isolated: {err}; no node was started"]) from None
    procs: list[subprocess.Popen[Any]] = []
    try:
        with contextlib.ExitStack() as stack:
            tmp = stack.enter_context(output_dir(out, force, protect=[scenario_path]))
            bag_tmp = None if bag is None else stack.enter_context(output_dir(bag))
            try:
                summary = _run_in(
                    tmp,
                    procs,
                    ns,
                    scenario_path,
                    common,
                    lockstep,
                    fmt,
                    figures,
                    grace,
                    controller_options,
                    sim_options,
                    None if bag_tmp is None else bag_tmp / Path(bag or "").name,
                    _bag_topics(mode, unstamped, path_topic),
                    planner,
                    sim_params,
                )
            finally:
                _stop(procs, grace)  # all gone before the folders are renamed or removed
        return summary
    finally:
        if ns is not None:
            ns.close()


def _run_in(
    tmp: Path,
    procs: list[subprocess.Popen[Any]],
    ns: LoopbackNamespace | None,
    scenario_path: str | PathLike[str],
    common: list[str],
    lockstep: bool,
    fmt: str,
    figures: bool,
    grace: float,
    controller_options: Sequence[str],
    sim_options: Sequence[str],
    bag_dir: Path | None = None,
    bag_topics: Sequence[tuple[str, str]] = (),
    planner: Sequence[str] | None = None,
    sim_params: Sequence[str] = (),
) -> dict[str, Any]:
    import json

    env = dict(os.environ)

    def start(argv: list[str], **more: Any) -> subprocess.Popen[Any]:
        kw: dict[str, Any] = {"stdin": subprocess.DEVNULL, "start_new_session": True, **more}
        p = ns.popen(argv, env=env, **kw) if ns else subprocess.Popen(argv, env=env, **kw)
        procs.append(p)
        return p

    quiet = ["--ros-args", "--log-level", "warn"]
    recorder = None
    if bag_dir is not None:  # first: the sim waits for it (wait_for_bag)
        topics = [f"--topic={t}={m}" for t, m in bag_topics]
        recorder = start(
            node_argv("record", scenario_path, "--into", bag_dir, *topics, *quiet),
            stdout=subprocess.DEVNULL,
        )
    if planner is not None:
        start(list(planner), stdout=subprocess.DEVNULL)
    ctl_args = [*common, *controller_options, *quiet]
    if lockstep:
        ctl_args += ["-p", "use_sim_time:=true"]
    controller = start(node_argv("controller", scenario_path, *ctl_args))
    sim = start(
        node_argv(
            "sim",
            scenario_path,
            *common,
            "--into",
            tmp,
            "--format",
            fmt,
            *([] if figures else ["--no-figures"]),
            *sim_options,
            *quiet,
            *([] if recorder is None else ["-p", "wait_for_bag:=true"]),
            *(arg for param in sim_params for arg in ("-p", param)),
        ),
        stdout=subprocess.PIPE,
        text=True,
    )
    finished = threading.Event()

    def watch() -> None:
        assert sim.stdout is not None  # stdout=PIPE
        for line in sim.stdout:
            if line.strip() == FINISHED:
                finished.set()
            else:
                sys.stdout.write(line)

    threading.Thread(target=watch, name="wmrtrack-ros2-sim-out", daemon=True).start()
    while True:
        code = sim.poll()
        if code is not None:
            break
        if finished.is_set():
            _stop([controller], grace)
            continue
        if controller.poll() is not None:
            raise SimulationError(
                f"the controller node ended (exit {controller.returncode}) before the run did"
            )
        if recorder is not None and recorder.poll() is not None:
            raise SimulationError(f"the bag recorder ended (exit {recorder.returncode}) before the run did")
        time.sleep(0.05)
    if code == 2:
        raise ScenarioError(["the sim node refused to run (its message is above)"])
    if code != 0:
        raise SimulationError(f"the sim node failed (exit {code}; its message is above)")
    if recorder is not None and bag_dir is not None:  # the bag takes what is still coming, then closes
        _stop([p for p in procs if p is not recorder], grace)
        _stop([recorder], max(grace, 60.0))
        if recorder.returncode != 0 or not (bag_dir / "metadata.yaml").is_file():
            raise SimulationError(
                f"the bag recorder failed (exit {recorder.returncode}; its message is above)"
            )
        for f in bag_dir.iterdir():  # DIR/DIR.mcap and DIR/metadata.yaml, as named for DIR
            os.replace(f, bag_dir.parent / f.name)
        bag_dir.rmdir()
    return json.loads((Path(tmp) / "metrics.json").read_text())


def _bag_topics(mode: str, unstamped: bool, path_topic: str) -> list[tuple[str, str]]:
    from wmrtrack.ros2.bag import run_topics

    return run_topics(mode, unstamped, path_topic)
