"""The memory a study needs, estimated before it allocates anything, and a
refusal (one line, exit code 2) when the machine does not have it.

The estimates are deliberately a little high: they count what a study holds
at its peak (arrays by their sizes, Python objects by a measured size per
sample), not the interpreter and libraries already loaded.  This module
imports no study but the sizes a Monte Carlo keeps (``montecarlo.keep``).
"""

from __future__ import annotations

import math
import os
from collections.abc import Sized
from typing import TYPE_CHECKING, Any

from wmrtrack.engine.channels import CHANNELS as _CHANNELS
from wmrtrack.engine.channels import METRICS as _METRICS
from wmrtrack.errors import Problem, ScenarioError
from wmrtrack.studies.montecarlo.keep import BAND_BYTES, BAND_POINTS, TRACE_POINTS, TRACED

if TYPE_CHECKING:
    from wmrtrack.scenario.scenario import Scenario

CHANNELS = len(_CHANNELS)
"""Channels of a recorded time series."""

METRICS = len(_METRICS)
"""Per-sample result columns (final errors and metrics), float64 each; a bound."""

SAMPLE_OBJECT_BYTES = 12_000
"""Python objects per sample at the peak: its scenario (new [plant] and
[initial] tables), its batch rows, status and message, list entries.
Measured with tracemalloc on scenarios/montecarlo.toml (7 keys): the peak
grew by 13.9 kB a sample from 2000 to 8000 samples, 3.6 kB of which the
bands and 0.2 kB the drawn values and results; rounded up."""

FIXED_BYTES = 64 * 2**20
"""Per run, whatever the number of samples: one engine block's outputs,
compiled kernel, figures (measured: 10 MB besides the reference table)."""


def _montecarlo_table(scenario: Scenario) -> Any:
    return getattr(scenario, "extras", {}).get("montecarlo")


def _vary_keys(scenario: Scenario) -> int:
    """Number of keys [montecarlo.vary] draws (its raw table or a parsed spec)."""
    table = _montecarlo_table(scenario)
    vary = table.get("vary") if isinstance(table, dict) else getattr(table, "vary", None)
    return len(vary) if isinstance(vary, Sized) else 0


def _table_samples(scenario: Scenario) -> int | None:
    """[montecarlo] samples (its raw table or a parsed spec), or None."""
    table = _montecarlo_table(scenario)
    n = table.get("samples") if isinstance(table, dict) else getattr(table, "samples", None)
    return n if isinstance(n, int) and not isinstance(n, bool) and n >= 1 else None


def montecarlo_bytes(scenario: Scenario, samples: int) -> int:
    """Bytes a Monte Carlo of ``samples`` samples of ``scenario`` needs at its peak.

    The reference on the RK4 stage grid ((2 n + 1) x 7 float64, n steps), the
    traced samples' time series, the drawn values (samples x keys float64,
    twice: the draw and its result), the per-sample results, the bands
    (float32, samples x time points x 3, the time points cut to keep them
    near ``BAND_BYTES``) and ``SAMPLE_OBJECT_BYTES`` of Python objects a sample.
    """
    samples = int(samples)
    sim = scenario.simulation
    n_steps = int(sim.n_steps)
    keys = _vary_keys(scenario)
    reference = (2 * n_steps + 1) * 7 * 8
    trace_every = max(int(sim.record_every), math.ceil(n_steps / TRACE_POINTS))
    traces = min(TRACED, samples) * (math.ceil(n_steps / trace_every) + 1) * CHANNELS * 8
    band_points = int(max(2, min(BAND_POINTS, BAND_BYTES / (12.0 * max(1, samples)))))
    band_every = max(1, math.ceil(n_steps / band_points))
    n_band = math.ceil(n_steps / band_every) + 1
    per_sample = 2 * keys * 8 + METRICS * 8 + n_band * 3 * 4 + SAMPLE_OBJECT_BYTES
    return FIXED_BYTES + reference + traces + samples * per_sample


def available_bytes() -> int | None:
    """Memory this process may still take: MemAvailable of /proc/meminfo,
    else the free physical pages, else all of them; None if unknown."""
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    for pages in ("SC_AVPHYS_PAGES", "SC_PHYS_PAGES"):
        try:
            n, size = os.sysconf(pages), os.sysconf("SC_PAGE_SIZE")
        except (AttributeError, ValueError, OSError):
            continue
        if n > 0 and size > 0:
            return n * size
    return None


def size_text(n: float) -> str:
    """``n`` bytes as e.g. ``52.2 GiB``."""
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if abs(n) < 1024 or unit == "PiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    return f"{n:.1f} PiB"  # pragma: no cover


def check_fits(
    bytes_needed: int,
    what: str,
    hint: str = "make it smaller or split the work into several runs",
    available: int | None = None,
    loc: tuple[str | int, ...] = (),
) -> None:
    """Raise :class:`ScenarioError` (one line) when ``what`` needs more memory
    than the machine has available: how much it needs, how much there is and
    ``hint``, what to do instead; ``loc`` is the (table, key) the problem is
    at, if any.  Unknown available memory passes."""
    if available is None:
        available = available_bytes()
    if available is None or bytes_needed <= available:
        return
    raise ScenarioError(
        [
            Problem(
                loc,
                f"{what} needs about {size_text(bytes_needed)} of memory, but "
                f"{size_text(available)} is available; {hint}",
            )
        ]
    )


def max_montecarlo_samples(scenario: Scenario, available: int) -> int:
    """Most samples of ``scenario`` whose Monte Carlo fits in ``available`` bytes (0 if none)."""
    lo, hi = 0, 1
    while montecarlo_bytes(scenario, hi) <= available and hi < 2**62:
        lo, hi = hi, hi * 2
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if montecarlo_bytes(scenario, mid) <= available:
            lo = mid
        else:
            hi = mid
    return lo


def check_montecarlo_fits(scenario: Scenario, samples: int | None = None, source: str | None = None) -> None:
    """:func:`check_fits` for a Monte Carlo of ``samples`` samples (None: its
    [montecarlo] samples), saying how many samples would fit; ``source``
    (the scenario file) starts the line."""
    given = samples is not None
    samples = samples if given else _table_samples(scenario)
    available = available_bytes()
    if samples is None or available is None:
        return
    need = montecarlo_bytes(scenario, samples)
    if need <= available:
        return
    most = max_montecarlo_samples(scenario, available)
    hint = (
        f"run at most {most} samples at a time (several runs with different --seed values "
        "give more samples) or use a machine with more memory"
        if most
        else "use a machine with more memory"
    )
    what = f"--samples {samples}" if given else f"[montecarlo] samples = {samples}"
    check_fits(
        need,
        f"{source + ': ' if source else ''}{what}: the run",
        hint,
        available,
        () if given else ("montecarlo", "samples"),
    )
