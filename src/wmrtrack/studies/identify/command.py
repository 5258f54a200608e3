"""``wmrtrack identify LOG --out DIR`` and ``wmrtrack identify --design SCENARIO --out DIR``."""

from __future__ import annotations

from pathlib import Path

import click

from wmrtrack.commandline import force_option, guarded, located_in, out_option, quiet_option
from wmrtrack.errors import ScenarioError


def _friction_terms(text: str | None) -> tuple[str, ...] | None:
    from wmrtrack.studies.identify.spec import FRICTION_TERMS

    if text is None:
        return None
    terms = tuple(t.strip() for t in text.split(",") if t.strip())
    bad = [t for t in terms if t not in FRICTION_TERMS and t != "none"]
    if bad:
        raise ScenarioError(
            [
                f"--friction {text}: unknown term {bad[0]!r}; "
                f"a comma-separated list of {', '.join(FRICTION_TERMS)}"
            ]
        )
    return tuple(t for t in terms if t != "none")


@click.command()
@click.argument("log", required=False, type=click.Path(path_type=Path))
@out_option(
    "Folder to write identified.toml, report.md, fit.png and summary.json into "
    "(with --design: design.toml and README.md)."
)
@click.option(
    "--design",
    "design",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Write an excitation scenario built on this SCENARIO.toml instead of identifying.",
)
@click.option(
    "--scenario",
    "scenario",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Scenario giving r, L, the [identify] table and the tables identified.toml keeps "
    "(default: the run's own scenario.toml).",
)
@click.option(
    "--friction",
    default=None,
    metavar="TERMS",
    help="Friction terms to fit besides M and I: a comma-separated list of constant, coulomb, "
    "viscous (default: [identify] friction, else none).",
)
@click.option("--window", type=float, default=None, help="Integration window [s] (default 0.2).")
@click.option(
    "--holdout", type=float, default=None, help="Share of the log held out at its end (default 0.25)."
)
@click.option(
    "--hold",
    type=click.Choice(["auto", "zoh", "linear"]),
    default=None,
    help="Torque between its samples: held (zoh) or linear (default auto).",
)
@click.option(
    "--velocities",
    type=click.Choice(["auto", "measured", "positions"]),
    default=None,
    help="v and omega as measured, or derived from x, y, theta (default auto).",
)
@click.option(
    "--wheel-radius", "wheel_radius", type=float, default=None, help="r [m] (default: the scenario's)."
)
@click.option("--half-axle", "half_axle", type=float, default=None, help="L [m] (default: the scenario's).")
@click.option("--odom-topic", "odometry_topic", default=None, help="Odometry topic of a bag (default /odom).")
@click.option(
    "--joint-states-topic",
    "joint_states_topic",
    default=None,
    help="JointState topic of a bag (default /joint_states).",
)
@click.option(
    "--tracking-topic",
    "tracking_topic",
    default=None,
    help="~/tracking topic of a bag (default /wmrtrack_controller/tracking).",
)
@force_option()
@quiet_option("No summary; errors only.")
@guarded
def identify(
    log,
    out,
    design,
    scenario,
    friction,
    window,
    holdout,
    hold,
    velocities,
    wheel_radius,
    half_axle,
    odometry_topic,
    joint_states_topic,
    tracking_topic,
    force,
    quiet,
):
    """Fit the plant of Eq 3 (M, I, friction) to a recorded LOG: a run's folder,
    a timeseries .parquet/.csv, or a rosbag2 (folder, .mcap, .db3).

    Writes identified.toml (a scenario with the estimates and a
    [montecarlo.vary] box of the intervals, for montecarlo and tune),
    report.md, fit.png and summary.json, whole or not at all.  A log that
    does not excite a parameter is refused (exit 2) with what motion is missing.
    With --design SCENARIO, writes an excitation scenario instead.
    """
    from wmrtrack.report.outputs import check_target, output_dir
    from wmrtrack.scenario.check import located
    from wmrtrack.scenario.scenario import load_scenario

    terms = _friction_terms(friction)
    if design is not None:
        if log is not None:
            raise ScenarioError([f"--design takes no LOG ({log}); identify the log the design's run writes"])
        from wmrtrack.studies.identify.design import design_scenario, write_design

        base = load_scenario(design)
        with located_in(design):
            sc = design_scenario(base, friction=terms)
        with output_dir(out, force, protect=[design]) as tmp:
            write_design(sc, tmp, design)
        if not quiet:
            click.echo(
                f"identify --design: wrote {out / 'design.toml'}; run it "
                f"(wmrtrack run {out / 'design.toml'} --out RUN), then wmrtrack identify RUN --out DIR"
            )
        return
    if log is None:
        raise ScenarioError(
            ["missing LOG: a run's folder, a timeseries file or a rosbag2 (or --design SCENARIO)"]
        )
    from wmrtrack.studies.identify.outputs import write_outputs
    from wmrtrack.studies.identify.run import identify as run_identify

    sc = load_scenario(scenario) if scenario is not None else None
    protect = [p for p in (log, scenario) if p is not None]
    check_target(out, force, protect=protect)
    topics = {
        k: v
        for k, v in (
            ("odometry_topic", odometry_topic),
            ("joint_states_topic", joint_states_topic),
            ("tracking_topic", tracking_topic),
        )
        if v is not None
    }
    try:
        ident = run_identify(
            log,
            friction=terms,
            window=window,
            holdout=holdout,
            hold=hold,
            velocities=velocities,
            wheel_radius=wheel_radius,
            half_axle=half_axle,
            scenario=sc,
            **topics,
        )
    except ScenarioError as err:
        raise (
            located(err, scenario) if scenario is not None and err.issues and err.issues[0].loc else err
        ) from None
    with output_dir(out, force, protect=protect) as tmp:
        write_outputs(ident, tmp)
    if not quiet:
        parts = []
        for name in ident.names:
            lo, hi = ident.intervals[name]
            parts.append(f"{name} = {ident.value(name):.5g} [{lo:.5g}, {hi:.5g}]")
        click.echo(f"identify: {'; '.join(parts)}; wrote {out}")
