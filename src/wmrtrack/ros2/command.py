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
@click.argument("ros_args", nargs=-1, type=click.UNPROCESSED)
@guarded
def controller(scenario, mode, unstamped, lockstep, timer_period, stale_after, ros_args):
    """Run the controller node wmrtrack_controller for SCENARIO.toml.

    In: nav_msgs/Odometry on /odom.  Out: wheel efforts on
    /effort_controller/commands (--mode effort) or cmd_vel (--mode velocity),
    and ~/tracking.  ROS arguments (remapping, -p name:=value) after --ros-args.
    """
    from wmrtrack.ros2.controller_node import run_controller
    from wmrtrack.ros2.run import load_for_ros2

    sc = load_for_ros2(scenario)
    args = _ros_args(ros_args)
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

    sc = load_for_ros2(scenario)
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
@click.option("-q", "--quiet", is_flag=True, help="No summary; errors only.")
@guarded
def run(scenario, out, mode, unstamped, lockstep, isolated, fmt, force, no_figures, bag, quiet):
    """Run SCENARIO.toml's controller and simulated robot as two ROS 2 processes.

    The sim side writes the run's folder (as wmrtrack run does) at t_final;
    with --bag a third node records the run's topics as a rosbag2.  Ctrl-C
    stops the nodes and leaves nothing half-written (exit 130).
    """
    from wmrtrack.ros2.run import run_nodes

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
