"""Closed-loop engine: fixed-step RK4 of robot + controller, batch-first.

One compiled kernel per combination of components (steering law, velocity
law, plant, actuator, sensor; see ``plants``), built by :func:`kernel_for` and cached in-process.
A single run is a batch of one.

Batch layout (all float64, C order):

* robot state ``X[i] = (x, y, theta, v, omega, z1, z2)``; ``z`` is the
  velocity law's own state (the integrals of Eq 11 for ISMC);
* parameter tables ``SP`` (steering), ``VP`` (velocity law), ``PP`` (plant),
  ``AP`` (actuator) and ``NP`` (sensor) hold one row per robot;
* the reference is evaluated once, before the run, on the grid of RK4 stage
  times ``t = k dt / 2`` (``grid[2k]`` at t_k, ``grid[2k+1]`` at the
  midpoint), and shared by all robots.

Robots are processed in chunks; inside a chunk the innermost loop is over
robots, so the reference row of a stage is read once for the whole chunk.
Large batches are cut into slices run on threads (the compiled kernel
releases the GIL).  Each robot's arithmetic is the same whatever the chunk
size, slicing or thread count, so results are bit-identical across them.

By default the controller is evaluated at every RK4 stage (the continuous
closed loop, as a fixed-step ode4 runs it).  With ``hold = m > 0`` the
controller is sampled every ``m`` steps and its outputs (u1, u2 and the
rates of its own states) are held in between (zero-order hold).

A robot whose state becomes non-finite or leaves ``|value| <= LIMIT``, or
whose steering law is singular, stops with a status; the others go on.
"""

from __future__ import annotations

import hashlib
import importlib.util
import inspect
import math
import os
import re
import sys
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = [
    "STATE", "CHANNELS", "METRICS", "OK", "DIVERGED", "SINGULAR",
    "kernel_for", "run_batch", "BatchOutput", "LIMIT",
]

STATE = ("x", "y", "theta", "v", "omega", "z1", "z2")
NX = len(STATE)
CHANNELS = (
    "t", "x", "y", "theta", "v", "omega",
    "x_d", "y_d", "theta_d", "v_d", "omega_d",
    "e1", "e2", "e3", "v_c", "omega_c", "v_c_dot", "omega_c_dot",
    "v_e", "omega_e", "s1", "s2", "z1", "z2", "u1", "u2", "tau_l", "tau_r",
)
NCH = len(CHANNELS)
METRICS = (
    "ise",          # integral of |p|^2 dt, p = (e1, e2) [m^2 s]
    "iae",          # integral of |p| dt [m s]
    "itae",         # integral of t |p| dt [m s^2]
    "sq_after",     # integral of |p|^2 dt for t >= t_settle [m^2 s]
    "max_after",    # max |p| for t >= t_settle [m]
    "peak_tau_l",   # max |tau_L| [N m]
    "peak_tau_r",   # max |tau_R| [N m]
    "effort",       # integral of tau_L^2 + tau_R^2 dt [N^2 m^2 s]
    "tv_tau",       # total variation of tau_L plus that of tau_R [N m]
    "settling_time",  # last sample time with |p| > settle_tol [s]
    "n_after",      # number of samples with t >= t_settle
)
NM = len(METRICS)
BAND = ("pos_err", "v_e", "omega_e")

OK, DIVERGED, SINGULAR = 0, 1, 2
LIMIT = 1e8
"""A state whose magnitude exceeds this is reported as diverged."""

A_COEF = (0.0, 0.5, 0.5, 1.0)
"""RK4 stage offsets, as fractions of dt."""
LANES = 64
"""Most robots a kernel advances together (a chunk), the width of its workspace."""
WORK_ROWS = 3 * NX + 6 + NM + 2 + 3
"""Rows of a chunk's workspace: state, previous stage rates, RK4 sum, held
controls, metric accumulators, previous torques, status / failure time /
failed quantity (the layout is the kernel's)."""
REF_OFFSET = (0, 1, 1, 2)
"""Row of the stage grid, relative to 2k, that each RK4 stage reads."""

_KERNELS: dict = {}
_TEMPLATE = Path(__file__).with_name("_kernel.py")
_BLOCK = re.compile(r"# --- components ---\n.*?# --- end components ---\n", re.S)


def _import_line(fn, name: str) -> str | None:
    py = getattr(fn, "py_func", fn)
    module, qual = py.__module__, py.__qualname__
    if module == "__main__" or "." in qual or "<" in qual:
        return None
    return f"from {module} import {qual} as {name}"


def _source_digest(fn) -> str:
    py = getattr(fn, "py_func", fn)
    try:
        return hashlib.sha256(Path(inspect.getsourcefile(py)).read_bytes()).hexdigest()
    except (TypeError, OSError):
        return "nosource"


def kernel_cache_dir() -> Path:
    """Where generated kernels live: ``$WMRTRACK_CACHE_DIR`` or ~/.cache/wmrtrack."""
    root = os.environ.get("WMRTRACK_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME", os.path.expanduser("~/.cache")), "wmrtrack")
    return Path(root) / "kernels"


def kernel_for(steer, vel, plant=None, actuator=None, sensor=None):
    """The compiled kernel for one combination of components.

    The template ``_kernel.py`` is copied with the five component imports
    replaced, into a module named by a digest of the template and of the
    components' source files, so numba's on-disk cache is reused between
    processes and never outlives an edit.  Components defined where they
    cannot be imported by name (``__main__``, closures) get an uncached
    kernel.  Kernels are also cached in-process.
    """
    from .plants import exact_sensor, ideal_plant, no_actuator

    plant = ideal_plant if plant is None else plant
    actuator = no_actuator if actuator is None else actuator
    sensor = exact_sensor if sensor is None else sensor
    key = (steer, vel, plant, actuator, sensor)
    if key in _KERNELS:
        return _KERNELS[key]
    comps = {"steer": steer, "vel": vel, "plant": plant, "actuator": actuator, "sensor": sensor}
    template = _TEMPLATE.read_text()
    lines = [_import_line(fn, name) for name, fn in comps.items()]
    if all(lines):
        block = "# --- components ---\n" + "\n".join(lines) + "\n# --- end components ---\n"
        source = _BLOCK.sub(lambda m: block, template)
        salt = "\n".join(_source_digest(fn) for fn in comps.values())
        kernel = load_generated("kernel", source, salt).kernel
    else:
        kernel = _uncached(template, comps)
    _KERNELS[key] = kernel
    return kernel


def load_generated(stem: str, source: str, salt: str = ""):
    """Import generated Python ``source`` as the module file
    ``<stem>_<digest>.py`` in :func:`kernel_cache_dir`, the digest covering
    ``source`` and ``salt`` (e.g. digests of the files it imports), so that
    numba's disk cache of its functions is reused between processes and never
    outlives an edit.  Where the cache folder is not writable, a private
    temporary folder is used (compiled afresh).  Imported once per process.
    """
    digest = hashlib.sha256(f"{source}\n{salt}".encode()).hexdigest()[:16]
    name = f"wmrtrack_{stem}_{digest}"
    if name in sys.modules:
        return sys.modules[name]
    try:
        folder = kernel_cache_dir()
        folder.mkdir(parents=True, exist_ok=True)
        path = folder / f"{stem}_{digest}.py"
        if not path.exists():
            tmp = path.with_suffix(f".{os.getpid()}.tmp")
            tmp.write_text(source)
            os.replace(tmp, path)
    except OSError:
        import tempfile

        path = Path(tempfile.mkdtemp(prefix="wmrtrack-")) / f"{stem}_{digest}.py"
        path.write_text(source)
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # numba's cache re-imports it by name
    spec.loader.exec_module(module)
    return module


def kernel_is_cached(kernel) -> bool:
    """Whether numba's disk cache already holds a compiled ``kernel`` (False
    when that cannot be told)."""
    try:
        return os.path.exists(kernel._cache._cache_file._index_path)
    except AttributeError:  # uncached kernels, or numba's internals changed
        return False


def _uncached(template: str, comps: dict):
    source = _BLOCK.sub("", template).replace("cache=True", "cache=False")
    namespace = {"__name__": "wmrtrack_kernel_uncached", **comps}
    exec(compile(source, "<wmrtrack kernel>", "exec"), namespace)
    return namespace["kernel"]


@dataclass
class BatchOutput:
    """What :func:`run_batch` returns; arrays are labelled by the module's tuples.

    ``trace[s]`` is the full ``CHANNELS`` time series of robot
    ``traced[s]``; ``band[i]`` the ``BAND`` errors of robot ``i`` on the
    band grid ``t_band``; ``final[i]`` the ``CHANNELS`` at t_final (or at the
    last good state of a failed robot).
    """

    X: np.ndarray
    final: np.ndarray
    metrics: np.ndarray
    status: np.ndarray
    fail_t: np.ndarray
    fail_q: np.ndarray
    traced: np.ndarray
    trace: np.ndarray
    t_band: np.ndarray
    band: np.ndarray
    messages: list[str] = field(default_factory=list)


def describe_failure(status: int, t: float, q: int) -> str:
    """The message of a robot's status, naming the time and the quantity."""
    from .steering import COS_MIN

    if status == OK:
        return "completed"
    if status == SINGULAR:
        return f"steering law singular (|cos theta| < {COS_MIN:g}) at t = {t:.4f} s"
    return f"state {STATE[q]} became non-finite or exceeded {LIMIT:g} at t = {t:.4f} s"


def stage_grid(n_steps: int, dt: float) -> np.ndarray:
    """Times of the RK4 stages, t = k dt / 2 for k = 0 .. 2 n_steps."""
    return np.arange(2 * n_steps + 1) * (0.5 * dt)


def _split(N: int, pieces: int) -> list[tuple[int, int]]:
    bounds = np.linspace(0, N, pieces + 1).round().astype(int)
    return [(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:]) if b > a]


def run_batch(kernel, ref_table, dt, n_steps, X0, SP, VP, PP, AP=None, NP=None, *, hold=0,
              traced=(0,), trace_every=1, band_every=0, t_settle=0.0, settle_tol=0.01,
              chunk=64, threads=None, pieces=None, progress=None) -> BatchOutput:
    """Run ``kernel`` on a batch of N robots.

    ``ref_table`` is the reference on :func:`stage_grid` (``REF_COLUMNS``);
    ``X0`` is (N, 7); ``SP, VP, PP, AP, NP`` are parameter tables with one row
    per robot (or one row shared by all); ``traced`` lists the robots whose
    full ``CHANNELS`` time series is kept, every ``trace_every`` steps;
    ``band_every > 0`` keeps the ``BAND`` errors of every robot every
    ``band_every`` steps.  The batch is cut into ``pieces`` contiguous
    slices run on ``threads`` threads (the kernel releases the GIL);
    ``progress(done, N)`` is called as slices finish.  ``chunk`` robots
    are advanced together in the kernel's inner loop (at most :data:`LANES`).
    """
    ref_table = np.asarray(ref_table, dtype=np.float64)
    grid = np.empty((ref_table.shape[0], 9))
    grid[:, :7] = ref_table[:, :7]
    grid[:, 7] = np.cos(ref_table[:, 2])
    grid[:, 8] = np.sin(ref_table[:, 2])
    X0 = np.ascontiguousarray(X0, dtype=np.float64)
    N = X0.shape[0]
    AP = np.zeros((1, 1)) if AP is None else AP
    NP = np.zeros((1, 1)) if NP is None else NP
    SP, VP, PP, AP, NP = (np.ascontiguousarray(np.broadcast_to(P, (N, P.shape[-1])), dtype=np.float64)
                          for P in map(np.atleast_2d, (SP, VP, PP, AP, NP)))
    traced = np.asarray(traced, dtype=np.int64)
    slot = np.full(N, -1, dtype=np.int64)
    slot[traced] = np.arange(len(traced))
    n_trace = int(math.ceil(n_steps / trace_every)) + 1
    n_band = int(math.ceil(n_steps / band_every)) + 1 if band_every > 0 else 0
    X = np.empty_like(X0)
    final = np.zeros((N, NCH))
    trace = np.zeros((len(traced), n_trace, NCH))
    band = np.zeros((N, n_band, len(BAND)))
    metrics = np.zeros((N, NM))
    status = np.zeros(N, dtype=np.int64)
    fail_t = np.full(N, np.nan)
    fail_q = np.full(N, -1, dtype=np.int64)
    threads = max(1, min(threads or os.cpu_count() or 1, N))
    pieces = max(threads, pieces or threads)

    columns = sum(P.shape[1] for P in (SP, VP, PP, AP, NP))

    def run(bounds):
        a, b = bounds
        work = np.zeros(WORK_ROWS * LANES)  # the kernel's scratch, one per slice
        block = np.zeros(max(1, columns) * LANES)
        kernel(grid, float(dt), int(n_steps), int(hold), X0[a:b], SP[a:b], VP[a:b], PP[a:b], AP[a:b], NP[a:b],
               int(chunk), slot[a:b], int(trace_every), int(max(band_every, 1)), float(t_settle),
               float(settle_tol), X[a:b], final[a:b], trace, band[a:b], metrics[a:b],
               status[a:b], fail_t[a:b], fail_q[a:b], work, block)
        return b - a

    parts = _split(N, pieces)
    if threads == 1:
        done = 0
        for part in parts:
            done += run(part)
            if progress:
                progress(done, N)
    else:
        with ThreadPoolExecutor(threads) as pool:
            done = 0
            for n in pool.map(run, parts):
                done += n
                if progress:
                    progress(done, N)
    t_band = (np.append(np.arange(0, n_steps, band_every), n_steps) * dt) if n_band else np.zeros(0)
    messages = [describe_failure(s, t, q) for s, t, q in zip(status, fail_t, fail_q)]
    return BatchOutput(X, final, metrics, status, fail_t, fail_q, traced, trace, t_band, band, messages)
