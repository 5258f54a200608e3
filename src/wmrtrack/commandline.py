"""What every command shares: exit codes, errors as one line, signals, the
options, the background runner and the run-to-folder pipeline.

The commands live in their own modules (``studies/<study>/command.py``, ...;
:data:`wmrtrack.cli.COMMANDS` names them) and import these from here, so that
the command line and its commands do not import each other.
"""

from __future__ import annotations

import functools
import signal
import sys
import traceback
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import contextmanager, nullcontext
from pathlib import Path
from typing import TYPE_CHECKING, Any, NoReturn, TypeVar

import click

from wmrtrack.errors import ScenarioError, SimulationError

if TYPE_CHECKING:
    from wmrtrack.execute import Executor
    from wmrtrack.progress import ProgressBar

R = TypeVar("R")

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2
EXIT_SIGINT, EXIT_SIGTERM = 130, 143


EXTRAS = {
    "dask": "dask",
    "distributed": "dask",
    "cma": "tune",
    "mujoco": "mujoco",
    "control": "control",
    "starlette": "serve",
    "uvicorn": "serve",
    "pandas": "pandas",
    "rclpy": "ros2",
    "nav_msgs": "ros2",
    "geometry_msgs": "ros2",
    "std_msgs": "ros2",
    "sensor_msgs": "ros2",
    "rosgraph_msgs": "ros2",
    "rosbags": "bag",
}
"""Optional packages -> the pyproject extra that installs them."""


class _Terminated(BaseException):
    """SIGTERM, raised so that partial outputs are cleaned up."""


def _on_sigterm(signum, frame):
    raise _Terminated()


def _fail(lines: Iterable[str], code: int) -> NoReturn:
    for line in lines:
        click.echo(f"error: {line}", err=True)
    sys.exit(code)


def load_plugins(given: Sequence[str] = ()) -> None:
    """Import the plugins of ``$WMRTRACK_PLUGINS`` and of ``--plugin`` (:mod:`wmrtrack.plugins`);
    those of ``--plugin`` are added to ``$WMRTRACK_PLUGINS`` of this process, so that
    the commands it starts (the nodes of ``wmrtrack ros2 run``) load them too."""
    import os

    from wmrtrack.plugins import ENV, load_from_environment, load_plugin

    if os.environ.get(ENV):
        load_from_environment()
    if not given:
        return
    listed = [p for p in os.environ.get(ENV, "").split(os.pathsep) if p.strip()]
    for p in given:
        plugin = load_plugin(p)
        shown = plugin.path or plugin.module
        if shown not in listed:
            listed.append(shown)
    os.environ[ENV] = os.pathsep.join(listed)


def guarded(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Run a command, turning known errors into one line and an exit code; every
    guarded command takes ``--plugin PATH_OR_MODULE`` (repeatable)."""

    @functools.wraps(fn)
    def wrapper(*args, plugins=(), **kwargs):
        ctx = click.get_current_context()
        debug = ctx.find_root().params.get("debug", False)
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
        try:
            load_plugins(plugins)
            return fn(*args, **kwargs)
        except ScenarioError as err:
            if debug:
                traceback.print_exc()
            _fail(err.problems, EXIT_BAD_INPUT)
        except SimulationError as err:
            if debug:
                traceback.print_exc()
            _fail([str(err)], EXIT_FAILED)
        except KeyboardInterrupt:
            _fail(["interrupted (Ctrl-C); no new output was written"], EXIT_SIGINT)
        except _Terminated:
            _fail(["terminated (SIGTERM); no new output was written"], EXIT_SIGTERM)
        except ModuleNotFoundError as err:  # an optional dependency not installed
            extra = EXTRAS.get((err.name or "").split(".")[0])
            if extra is None:
                if debug:
                    traceback.print_exc()
                _fail(
                    [f"internal error: ModuleNotFoundError: {err} (run with --debug for the traceback)"],
                    EXIT_FAILED,
                )
            _fail(
                [f"this needs the {(err.name or '').split('.')[0]} package: pip install 'wmrtrack[{extra}]'"],
                EXIT_BAD_INPUT,
            )
        except OSError as err:  # a file that cannot be read or written
            if debug:
                traceback.print_exc()
            where = f"{err.filename}: " if getattr(err, "filename", None) else ""
            _fail([f"{where}{err.strerror or err}"], EXIT_BAD_INPUT)
        except Exception as err:  # a bug: say so in one line; --debug shows where
            if debug:
                traceback.print_exc()
            _fail(
                [f"internal error: {type(err).__name__}: {err} (run with --debug for the traceback)"],
                EXIT_FAILED,
            )
        finally:
            signal.signal(signal.SIGTERM, previous)

    return click.option(
        "--plugin",
        "plugins",
        multiple=True,
        metavar="PATH_OR_MODULE",
        help="Import this plugin first: a .py file or a module that registers laws "
        "or references (repeatable; also $WMRTRACK_PLUGINS).",
    )(wrapper)


def executor_options(fn: Callable[..., Any]) -> Callable[..., Any]:
    """The executor options of every study command: --threads, --workers,
    --dask-local, --scheduler (at most one; see :mod:`wmrtrack.execute`)."""
    opts = [
        click.option(
            "--threads",
            type=click.IntRange(min=1),
            default=None,
            help="Run in this process on N engine threads (the default: every core).",
        ),
        click.option(
            "--workers", type=click.IntRange(min=1), default=None, help="Run on N local worker processes."
        ),
        click.option(
            "--dask-local",
            "dask_local",
            type=click.IntRange(min=1),
            default=None,
            help="Start a Dask LocalCluster of N worker processes and run on it.",
        ),
        click.option(
            "--scheduler",
            default=None,
            metavar="ADDRESS",
            help="Run on the Dask cluster whose scheduler is at ADDRESS (tcp://host:8786).",
        ),
    ]
    for opt in reversed(opts):
        fn = opt(fn)
    return fn


def run_in_background(
    work: Callable[[], Any],
    bar: Any,
    on_interrupt: Callable[[], None] | None = None,
    name: str = "wmrtrack-run",
) -> Any:
    """Run ``work()`` on a daemon thread (the compiled engine releases the GIL)
    while this thread keeps the progress line ``bar`` alive and stays
    responsive to Ctrl-C and SIGTERM; returns its result or raises its exception.

    Ctrl-C raises KeyboardInterrupt here at once, unless ``on_interrupt`` is
    given: it is called instead, and returns to go on waiting (``work`` then
    ends early by itself) or raises.  SIGTERM raises what its handler raises
    (:func:`guarded`'s: nothing is written).  The wait is on an event, not
    ``Thread.join``: a join cut short by Ctrl-C may report the thread ended."""
    import threading

    import numpy as np

    box = {}
    finished = threading.Event()

    def target():
        try:
            with np.errstate(all="ignore"):  # non-finite values are reported, not warned about
                box["value"] = work()
        except BaseException as err:  # handed to the main thread
            box["error"] = err
        finally:
            finished.set()

    threading.Thread(target=target, name=name, daemon=True).start()
    while not finished.is_set():
        try:
            finished.wait(0.1)
            bar.tick()
        except KeyboardInterrupt:
            if on_interrupt is None:
                raise
            on_interrupt()
    if "error" in box:
        raise box["error"]
    return box["value"]


FORCE_HELP = "Replace a non-empty output folder (only once the new result is complete)."
QUIET_HELP = "No progress line and no summary; errors only."


def scenario_argument(fn: Callable[..., Any]) -> Callable[..., Any]:
    """The ``SCENARIO`` argument: a scenario file's path."""
    return click.argument("scenario", type=click.Path(dir_okay=False, path_type=Path))(fn)


def out_option(help: str | None = None, default: Path | None = None) -> Callable[..., Any]:
    """``--out FOLDER``: required, or ``default`` (shown in the help)."""
    kwargs: dict[str, Any] = (
        {"required": True} if default is None else {"default": default, "show_default": True}
    )
    return click.option("--out", "out", type=click.Path(file_okay=False, path_type=Path), help=help, **kwargs)


def force_option(help: str = FORCE_HELP) -> Callable[..., Any]:
    """``--force``: replace what ``--out`` holds."""
    return click.option("--force", is_flag=True, help=help)


def quiet_option(help: str = QUIET_HELP) -> Callable[..., Any]:
    """``-q``/``--quiet``: errors only."""
    return click.option("-q", "--quiet", is_flag=True, help=help)


@contextmanager
def located_in(source: str | Path | None) -> Iterator[None]:
    """A :class:`ScenarioError` raised in the block, its lines prefixed with
    ``source`` and the line of the key they are about
    (:func:`wmrtrack.scenario.check.located`); as it is without ``source``."""
    try:
        yield
    except ScenarioError as err:
        if not source:
            raise
        from wmrtrack.scenario.check import located

        raise located(err, source) from None


def _in_process(ex: Executor) -> bool:
    from wmrtrack.execute import InProcess

    return isinstance(ex, InProcess)


def run_to_folder(
    out: Path,
    force: bool,
    work: Callable[[ProgressBar, Executor | None], R],
    write: Callable[[R, Path, ProgressBar], None],
    *,
    stage: str | Callable[[Executor], str],
    protect: Sequence[Path] = (),
    source: Path | None = None,
    quiet: bool = False,
    executor: Callable[[], Executor] | None = None,
    summary: Callable[[R], str] | None = None,
    on_interrupt: Callable[[ProgressBar], None] | None = None,
    name: str = "wmrtrack-run",
) -> R:
    """A command's run, from its checked inputs to its folder: refuse an ``out``
    that cannot be written (before any work), make the executor, show the
    progress line, run ``work(bar, executor)`` in the background
    (:func:`run_in_background`; the executor is None when in-process or not
    asked for), write the folder with ``write(result, folder, bar)`` whole or
    not at all, then print ``summary(result)`` unless ``quiet``.  Returns the result.

    ``stage`` is the progress line's first label (a function of the executor
    when there is one).  ``protect``: paths the folder must not hold (the
    scenario file).  A :class:`ScenarioError` of the work names ``source``
    and its line.  ``on_interrupt(bar)``: the command's own first Ctrl-C (see
    :func:`run_in_background`); ``name``: the work's thread."""
    from wmrtrack.progress import progress_bar
    from wmrtrack.report.outputs import check_target, output_dir

    check_target(out, force, protect=protect)
    ex = executor() if executor is not None else None
    if not isinstance(stage, str):
        if ex is None:
            raise TypeError("a stage label of the executor needs an executor")
        stage = stage(ex)
    bar = progress_bar(quiet=quiet)
    try:
        bar.stage(stage)
        interrupt = None if on_interrupt is None else functools.partial(on_interrupt, bar)
        with located_in(source), ex if ex is not None else nullcontext():
            away = None if ex is None or _in_process(ex) else ex
            result = run_in_background(lambda: work(bar, away), bar, interrupt, name)
        with output_dir(out, force, protect=protect) as tmp:
            write(result, tmp, bar)
    finally:
        bar.close()
    if summary is not None and not quiet:
        click.echo(summary(result))
    return result
