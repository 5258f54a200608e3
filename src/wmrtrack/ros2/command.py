"""``wmrtrack ros2 controller | sim | run`` (rclpy imported only when a node starts)."""

from __future__ import annotations

from pathlib import Path

import click

from wmrtrack.commandline import guarded
from wmrtrack.errors import ScenarioError, SimulationError

_NODE = {"ignore_unknown_options": True, "allow_extra_args": False}


def _mode_options(fn):
    opts = [
        click.option(
            "--mode",
            type=click.Choice(["effort", "velocity"]),
            default="effort",
            show_default=True,
            help="effort: wheel torques (JointGroupEffortController); "
            "velocity: cmd_vel (diff_drive_controller).",
        ),
        click.option(
            "--unstamped",
            is_flag=True,
            help="Velocity mode: geometry_msgs/Twist on "
            "/diff_drive_controller/cmd_vel_unstamped (Humble, Iron) instead of "
            "TwistStamped on /diff_drive_controller/cmd_vel.",
        ),
        click.option(
            "--lockstep",
            is_flag=True,
            help="Each control period advances only once "
            "its command has come: deterministic, as fast as the nodes go.",
        ),
    ]
    for opt in reversed(opts):
        fn = opt(fn)
    return fn


def _path_options(fn):
    opts = [
        click.option(
            "--path-topic",
            default="",
            help="Follow the nav_msgs/Path on this topic (e.g. /plan): each new path "
            "replaces the reference at the next control period.",
        ),
        click.option(
            "--path-speed",
            type=click.FloatRange(min=0.0, min_open=True),
            default=0.5,
            show_default=True,
            help="Speed along a path [m/s].",
        ),
        click.option(
            "--path-frame",
            default="",
            help="A path frame besides odom (e.g. map), moved into odom by --map-to-odom.",
        ),
        click.option(
            "--map-to-odom",
            type=(float, float, float),
            default=None,
            metavar="X Y YAW",
            help="Static transform path frame -> odom (tf's map -> odom): X, Y [m], YAW [rad].",
        ),
    ]
    for opt in reversed(opts):
        fn = opt(fn)
    return fn


def _path_defaults(path_topic, path_speed, path_frame, map_to_odom) -> dict:
    if map_to_odom is not None and not path_frame:
        raise ScenarioError(["--map-to-odom needs --path-frame (the frame it moves into odom)"])
    if path_frame and not path_topic:
        raise ScenarioError(["--path-frame needs --path-topic"])
    out = {"path_topic": path_topic, "path_speed": path_speed, "path_frame": path_frame}
    if map_to_odom is not None:
        out["map_to_odom"] = [float(v) for v in map_to_odom]
    return out


def _path_argv(path_topic, path_speed, path_frame, map_to_odom) -> list[str]:
    """The controller's command-line options for the same path settings."""
    if not path_topic:
        return []
    out = ["--path-topic", path_topic, "--path-speed", repr(path_speed)]
    if path_frame:
        out += ["--path-frame", path_frame]
    if map_to_odom is not None:
        out += ["--map-to-odom", *(repr(float(v)) for v in map_to_odom)]
    return out


def _ros_args(args) -> list[str]:
    args = list(args)
    if args and args[0] != "--ros-args":
        raise ScenarioError([f"unexpected argument {args[0]!r} (ROS arguments go after --ros-args)"])
    return args


@click.group()
def ros2():
    """ROS 2 nodes over real DDS: the scenario's controller, its simulated robot, both.

    Needs rclpy (pip install 'wmrtrack[ros2]', or a ROS 2 installation).
    Topics, parameters and QoS: docs/ros2.md.
    """


@ros2.command(context_settings=_NODE)
@click.argument("scenario", type=click.Path(dir_okay=False, path_type=Path))
@_mode_options
@click.option(
    "--timer-period",
    type=click.FloatRange(min=0.0),
    default=0.0,
    show_default=True,
    help="0: one update per odometry message; > 0: on a timer of this period [s].",
)
@click.option(
    "--stale-after",
    type=click.FloatRange(min=0.0, min_open=True),
    default=0.5,
    show_default=True,
    help="Odometry older than this [s]: zero commands.",
)
@_path_options
@click.argument("ros_args", nargs=-1, type=click.UNPROCESSED)
@guarded
def controller(
    scenario,
    mode,
    unstamped,
    lockstep,
    timer_period,
    stale_after,
    path_topic,
    path_speed,
    path_frame,
    map_to_odom,
    ros_args,
):
    """Run the controller node wmrtrack_controller for SCENARIO.toml.

    In: nav_msgs/Odometry on /odom (and with --path-topic a planner's
    nav_msgs/Path).  Out: wheel efforts on /effort_controller/commands
    (--mode effort) or cmd_vel (--mode velocity), and ~/tracking.  ROS
    arguments (remapping, -p name:=value) after --ros-args.
    """
    from wmrtrack.ros2.controller_node import run_controller
    from wmrtrack.ros2.run import load_for_ros2

    sc = load_for_ros2(scenario)
    args = _ros_args(ros_args)
    paths = _path_defaults(path_topic, path_speed, path_frame, map_to_odom)
    try:
        run_controller(
            sc,
            args,
            scenario_path=str(scenario),
            mode=mode,
            unstamped=unstamped,
            lockstep=lockstep,
            timer_period=timer_period,
            stale_after=stale_after,
            **paths,
        )
    except ValueError as err:
        raise ScenarioError([str(err)]) from None


@ros2.command(context_settings=_NODE)
@click.argument("scenario", type=click.Path(dir_okay=False, path_type=Path))
@_mode_options
@click.option(
    "--wheel-bandwidth",
    type=click.FloatRange(min=0.0, min_open=True),
    default=50.0,
    show_default=True,
    help="Velocity mode: bandwidth of the wheel-speed loops [rad/s].",
)
@click.option(
    "--out",
    "out",
    type=click.Path(file_okay=False, path_type=Path),
    default=None,
    help="Folder to write the run into (as wmrtrack run does).",
)
@click.option("--into", "into", type=click.Path(file_okay=False, path_type=Path), default=None, hidden=True)
@click.option(
    "--format",
    "fmt",
    type=click.Choice(["parquet", "csv"]),
    default="parquet",
    show_default=True,
    help="File format of the time series.",
)
@click.option("--force", is_flag=True, help="Replace a non-empty output folder.")
@click.option("--no-figures", is_flag=True, help="Skip the PNG figures.")
@click.argument("ros_args", nargs=-1, type=click.UNPROCESSED)
@guarded
def sim(scenario, mode, unstamped, lockstep, wheel_bandwidth, out, into, fmt, force, no_figures, ros_args):
    """Run the simulated robot wmrtrack_sim: SCENARIO.toml's plant (Eq 3 with its effects).

    Publishes /odom, /joint_states and /clock each control period; takes
    wheel efforts or cmd_vel (through a PI wheel-speed loop); stops at
    t_final and, with --out, writes the run's folder.
    """
    from wmrtrack.report.outputs import check_target, output_dir
    from wmrtrack.ros2.run import load_for_ros2
    from wmrtrack.ros2.sim_node import SimError, run_sim

    sc = load_for_ros2(scenario, stepped=True)
    args = _ros_args(ros_args)
    if out is not None:
        check_target(out, force, protect=[scenario])
    try:
        from wmrtrack.ros2.run import FINISHED

        done = (lambda: click.echo(FINISHED)) if into is not None else None  # for the runner
        result = run_sim(
            sc,
            args,
            on_done=done,
            mode=mode,
            unstamped=unstamped,
            lockstep=lockstep,
            wheel_bandwidth=wheel_bandwidth,
        )
    except ValueError as err:
        raise ScenarioError([str(err)]) from None
    except SimError as err:
        raise SimulationError(f"{scenario}: {err}") from None
    if not result.ok:
        raise SimulationError(f"{scenario}: {result.message}")

    def write(folder):
        result.save(folder, figures=False, format=fmt)
        if not no_figures:
            result.plot(folder)

    if into is not None:
        write(into)
    elif out is not None:
        with output_dir(out, force, protect=[scenario]) as tmp:
            write(tmp)
    if into is None:
        click.echo(_summary(scenario, result.summary(), out))


def _summary(scenario, summary, out) -> str:
    f, ros = summary["final"], summary.get("extra", {}).get("ros2", {})
    lat = ros.get("latency_ms", {})
    timing = (
        f"; latency p50 {lat['p50']:.3g} ms, p99 {lat['p99']:.3g} ms, "
        f"{ros.get('missed', 0)} of {ros.get('periods', 0)} periods missed"
        if lat
        else ""
    )
    where = f"; wrote {out}" if out else ""
    return (
        f"{scenario}: {summary['status']}; e = ({f['e1']:.3g}, {f['e2']:.3g}, {f['e3']:.3g}){timing}{where}"
    )


@ros2.command()
@click.argument("scenario", type=click.Path(dir_okay=False, path_type=Path))
@click.option(
    "--out",
    "out",
    type=click.Path(file_okay=False, path_type=Path),
    required=True,
    help="Folder to write timeseries, metrics.json, scenario.toml and figures into.",
)
@_mode_options
@click.option(
    "--isolated",
    is_flag=True,
    help="Run both nodes in a network namespace that has "
    "only loopback (no DDS traffic leaves this machine's lo).",
)
@click.option(
    "--format",
    "fmt",
    type=click.Choice(["parquet", "csv"]),
    default="parquet",
    show_default=True,
    help="File format of the time series.",
)
@click.option("--force", is_flag=True, help="Replace a non-empty output folder.")
@click.option("--no-figures", is_flag=True, help="Skip the PNG figures.")
@click.option(
    "--bag",
    type=click.Path(file_okay=False, path_type=Path),
    default=None,
    help="Record every topic of the run into this new rosbag2 folder (MCAP storage).",
)
@_path_options
@click.option(
    "--stand-in-planner",
    is_flag=True,
    help="Start wmrtrack ros2 planner too: a path at the start, a second at --second-path-at.",
)
@click.option(
    "--second-path-at",
    type=float,
    default=None,
    help="With --stand-in-planner: the time of the second path [s] (default t_final / 2; < 0: none).",
)
@click.option(
    "--stand-in-grid",
    type=click.FloatRange(min=0.0),
    default=0.0,
    help="With --stand-in-planner: its paths as a staircase on grid cells of this size [m].",
)
@click.option(
    "--diagnostics-every",
    type=click.IntRange(min=1),
    default=1,
    show_default=True,
    help="Publish /joint_states, and in real time /clock, every this many periods "
    "(/odom and the commands every period; lockstep needs /clock each period).",
)
@click.option("-q", "--quiet", is_flag=True, help="No summary; errors only.")
@guarded
def run(
    scenario,
    out,
    mode,
    unstamped,
    lockstep,
    isolated,
    fmt,
    force,
    no_figures,
    bag,
    path_topic,
    path_speed,
    path_frame,
    map_to_odom,
    stand_in_planner,
    second_path_at,
    stand_in_grid,
    diagnostics_every,
    quiet,
):
    """Run SCENARIO.toml's controller and simulated robot as two ROS 2 processes.

    The sim side writes the run's folder (as wmrtrack run does) at t_final;
    with --bag a third node records the run's topics as a rosbag2.  Ctrl-C
    stops the nodes and leaves nothing half-written (exit 130).
    """
    from wmrtrack.ros2.run import load_for_ros2, planner_argv, run_nodes

    _path_defaults(path_topic, path_speed, path_frame, map_to_odom)
    planner = None
    if stand_in_planner:
        if not path_topic:
            raise ScenarioError(["--stand-in-planner needs --path-topic"])
        sc = load_for_ros2(scenario)
        t_final = sc.simulation.t_final
        planner = planner_argv(
            path_topic=path_topic,
            frame=path_frame or "odom",
            map_to_odom=list(map_to_odom) if map_to_odom else [0.0, 0.0, 0.0],
            second_at=0.5 * t_final if second_path_at is None else second_path_at,
            path_speed=path_speed,
            t_final=t_final,
            lockstep=lockstep,
            grid=stand_in_grid,
            subscribers=1 + (bag is not None),  # the controller, and the bag recorder
        )
    summary = run_nodes(
        scenario,
        out,
        mode=mode,
        unstamped=unstamped,
        lockstep=lockstep,
        isolated=isolated,
        force=force,
        figures=not no_figures,
        fmt=fmt,
        bag=bag,
        path_topic=path_topic,
        planner=planner,
        controller_options=_path_argv(path_topic, path_speed, path_frame, map_to_odom),
        sim_params=[f"joint_states_every:={diagnostics_every}"]
        + ([] if lockstep else [f"clock_every:={diagnostics_every}"]),
    )
    if not quiet:
        click.echo(_summary(scenario, summary, out))


@ros2.command(context_settings=_NODE, hidden=True)
@click.argument("scenario", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--into", type=click.Path(file_okay=False, path_type=Path), required=True)
@click.option("--topic", "topics", multiple=True, help="TOPIC=TYPE (rosbag2 type name).")
@click.argument("ros_args", nargs=-1, type=click.UNPROCESSED)
@guarded
def record(scenario, into, topics, ros_args):
    """The bag recorder of ``wmrtrack ros2 run --bag`` (wmrtrack.ros2.bag), until SIGINT."""
    from wmrtrack.ros2.bag import record as record_bag

    pairs = []
    for item in topics:
        topic, sep, msgtype = item.partition("=")
        if not sep or msgtype.count("/") != 2:
            raise ScenarioError([f"--topic {item!r}: TOPIC=package/msg/Type"])
        pairs.append((topic, msgtype))
    text = Path(scenario).read_text(encoding="utf-8")
    record_bag(into, pairs, _ros_args(ros_args), scenario_text=text)


@ros2.command(context_settings=_NODE)
@click.option("--path-topic", default="/plan", show_default=True, help="nav_msgs/Path out.")
@click.option("--frame", default="odom", show_default=True, help="frame_id of the paths.")
@click.option(
    "--map-to-odom",
    type=(float, float, float),
    default=(0.0, 0.0, 0.0),
    metavar="X Y YAW",
    help="tf's frame -> odom transform, when --frame is not odom.",
)
@click.option(
    "--second-at", type=float, default=-1.0, help="Odometry time of the second path [s] (< 0: none)."
)
@click.option("--path-speed", type=float, default=0.5, show_default=True, help="[m/s], for the lengths.")
@click.option("--t-final", type=float, default=60.0, show_default=True, help="The run's end [s].")
@click.option("--grid", type=float, default=0.0, help="> 0: a staircase on grid cells of this size [m].")
@click.option(
    "--subscribers",
    type=click.IntRange(min=0),
    default=0,
    help="Hold each path until this many subscriptions have matched the path topic.",
)
@click.argument("ros_args", nargs=-1, type=click.UNPROCESSED)
@guarded
def planner(path_topic, frame, map_to_odom, second_at, path_speed, t_final, grid, subscribers, ros_args):
    """A stand-in planner wmrtrack_planner: publishes a path from the robot's
    first odometry pose, and a second one at --second-at (docs/ros2.md)."""
    from wmrtrack.ros2.planner_node import run_planner

    run_planner(
        _ros_args(ros_args),
        path_topic=path_topic,
        frame=frame,
        map_to_odom=[float(v) for v in map_to_odom],
        second_at=float(second_at),
        path_speed=float(path_speed),
        t_final=float(t_final),
        grid=float(grid),
        subscribers=int(subscribers),
    )
