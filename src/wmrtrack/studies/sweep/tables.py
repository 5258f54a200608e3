"""Shard tables (Parquet) and the per-point table (points.csv)."""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from wmrtrack.studies.montecarlo.columns import METRIC_COLUMNS
from wmrtrack.studies.montecarlo.draw import child_seed
from wmrtrack.studies.montecarlo.result import metric_percentiles
from wmrtrack.studies.sweep.spec import STATISTICS

if TYPE_CHECKING:
    import pyarrow

    from wmrtrack.studies.montecarlo.run import SampleBlock

PROVENANCE_KEY = b"wmrtrack.environment"


def shard_table(
    block: SampleBlock,
    point: int,
    seed: int,
    keys: Sequence[str],
    point_values: Sequence[float] | np.ndarray,
    varied: Sequence[str],
    env: dict[str, Any],
) -> pyarrow.Table:
    """A :class:`pyarrow.Table` of one shard's samples: point, sample, child_seed,
    the swept keys (the point's values), the varied keys, status, message and
    :data:`METRIC_COLUMNS` (null unless ok); its schema metadata records ``env``."""
    import pyarrow as pa

    n = block.hi - block.lo
    ok = np.array([s == "ok" for s in block.status])
    cols = {
        "point": pa.array(np.full(n, point, dtype=np.int64)),
        "sample": pa.array(np.arange(block.lo, block.hi, dtype=np.int64)),
        "child_seed": pa.array([child_seed(seed, s) for s in range(block.lo, block.hi)]),
    }
    for q, k in enumerate(keys):
        cols[k] = pa.array(np.full(n, point_values[q], dtype=float))
    for q, k in enumerate(varied):
        cols[k] = pa.array(np.asarray(block.values[:, q], dtype=float))
    cols["status"] = pa.array(block.status)
    cols["message"] = pa.array(block.messages)
    for m in METRIC_COLUMNS:
        cols[m] = pa.array(np.asarray(block.results[m], dtype=float), mask=~ok)
    table = pa.table(cols)
    return table.replace_schema_metadata({PROVENANCE_KEY: json.dumps(env, sort_keys=True).encode()})


POINT_COUNTS = ("samples", "ok", "failed")


def point_columns(keys: Iterable[str]) -> list[str]:
    """points.csv's columns: point, the swept keys, counts, ``metric_pN`` for each metric."""
    return ["point", *keys, *POINT_COUNTS, *(f"{m}_{s}" for m in METRIC_COLUMNS for s in STATISTICS)]


def point_rows(samples: pyarrow.Table, keys: Sequence[str], values: np.ndarray) -> list[dict[str, Any]]:
    """One row per point from the merged samples table (sorted by point, sample)."""
    point = samples.column("point").to_numpy()
    status = np.array(samples.column("status").to_pylist())
    metrics = {m: samples.column(m).to_numpy(zero_copy_only=False) for m in METRIC_COLUMNS}
    bounds = np.searchsorted(point, np.arange(len(values) + 1))
    rows = []
    for p in range(len(values)):
        a, b = bounds[p], bounds[p + 1]
        ok = status[a:b] == "ok"
        row: dict[str, Any] = {
            "point": p,
            **{k: float(values[p, q]) for q, k in enumerate(keys)},
            "samples": int(b - a),
            "ok": int(ok.sum()),
            "failed": int((~ok).sum()),
        }
        pct = metric_percentiles({m: metrics[m][a:b] for m in METRIC_COLUMNS}, ok)
        for m in METRIC_COLUMNS:
            for s in STATISTICS:
                row[f"{m}_{s}"] = pct[m][s]
        rows.append(row)
    return rows


def points_csv(rows: Iterable[Mapping[str, Any]], keys: Iterable[str]) -> str:
    """points.csv's text: the header, then one row per point (floats as repr,
    empty where a statistic has no value); the environment is in summary.json."""
    import csv
    import io

    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=point_columns(keys), lineterminator="\n")
    w.writeheader()
    for row in rows:
        w.writerow({k: ("" if v is None else repr(v) if isinstance(v, float) else v) for k, v in row.items()})
    return buf.getvalue()
