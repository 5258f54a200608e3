"""How much of each sample a Monte Carlo keeps: traces, band points, engine blocks."""

from __future__ import annotations

TRACED = 3
"""Samples (the first valid ones) whose full time series is kept."""

TRACE_POINTS = 3000
"""About this many points in a kept time series."""

BAND_POINTS = 300
"""Most points of the percentile-band time grid."""

BAND_BYTES = 128e6
"""Memory for the band values of all samples (float32) [bytes]; fewer points beyond."""

BLOCK = 4096
"""Samples per engine call."""
