"""A run's time series on disk: ``timeseries.parquet`` (the default) or ``timeseries.csv``.

Both are written in chunks (:data:`CHUNK_ROWS`, :data:`CSV_CHUNK_ROWS` rows),
so memory grows by a few chunks while writing, not by the whole file, and
both read back bit for bit (CSV: any NaN reads back as NaN, without its
sign bit):

* Parquet: one float64 column per channel, zstd-compressed with the
  byte-stream-split encoding, one row group per chunk; the key
  ``wmrtrack.provenance`` of the schema metadata holds
  :func:`wmrtrack.provenance.environment` as JSON.
* CSV (RFC 4180): the header row first, then one row per sample with each
  float in its shortest round-trip form (Arrow's CSV writer; two chunks are
  formatted at once on two threads, which Arrow runs without the GIL).  Any
  reader opens it as it is: ``pandas.read_csv(path)``, ``csv.DictReader``,
  ``numpy.loadtxt(path, delimiter=",", skiprows=1)``.  The environment is in
  the folder's metrics.json.  Files of wmrtrack 0.2.0, which put a ``# ``
  environment line before the header, are still read.

pyarrow is imported here only.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from concurrent.futures import ThreadPoolExecutor
from os import PathLike
from pathlib import Path
from typing import Any

import numpy as np

FORMATS = ("parquet", "csv")
"""File formats of a run's time series; the first is the default."""

FILE_NAMES = {"parquet": "timeseries.parquet", "csv": "timeseries.csv"}
"""The file each format is written to in a run's folder."""

CHUNK_ROWS = 1 << 17
"""Rows converted and written to Parquet at a time (131,072 rows of 28 channels: 29 MB)."""

CSV_CHUNK_ROWS = 1 << 14
"""Rows formatted as CSV text at a time (16,384 rows of 28 channels: about 9 MB of text)."""

READ_GROUPS = 2
"""Parquet row groups read at a time."""

PROVENANCE_KEY = b"wmrtrack.provenance"
"""Parquet schema metadata key holding the environment that wrote the file (JSON)."""


def column_block(data: Mapping[str, np.ndarray]) -> np.ndarray | None:
    """The 2-D (samples, channels) view whose columns are ``data``'s arrays in
    order (each a column of one row-major block, as the engine records them), or None."""
    cols = list(data.values())
    if not cols or not all(isinstance(c, np.ndarray) and c.ndim == 1 for c in cols):
        return None
    first = cols[0]
    step = first.itemsize
    addr = first.__array_interface__["data"][0]
    for q, c in enumerate(cols):
        if (
            c.dtype != first.dtype
            or c.shape != first.shape
            or c.strides != first.strides
            or c.__array_interface__["data"][0] != addr + q * step
        ):
            return None
    if first.strides[0] < len(cols) * step:  # columns would overlap: not a block
        return None
    return np.lib.stride_tricks.as_strided(
        first, shape=(len(first), len(cols)), strides=(first.strides[0], step), writeable=False
    )


def _chunk(columns: Mapping[str, np.ndarray], lo: int, hi: int):
    import pyarrow as pa

    return pa.table(
        {name: np.ascontiguousarray(col[lo:hi], dtype=np.float64) for name, col in columns.items()}
    )


def _length(columns: Mapping[str, np.ndarray]) -> int:
    lengths = {len(c) for c in columns.values()}
    if len(lengths) != 1:
        raise ValueError(f"time series columns differ in length: {sorted(lengths)}")
    return lengths.pop()


def write_parquet(
    path: str | PathLike[str], columns: Mapping[str, np.ndarray], environment: dict[str, Any] | None = None
) -> Path:
    """Write ``columns`` (name -> 1-D float array, all one length) to ``path``."""
    import pyarrow.parquet as pq

    path = Path(path)
    n = _length(columns)
    schema = _chunk(columns, 0, 0).schema
    if environment is not None:
        schema = schema.with_metadata({PROVENANCE_KEY: json.dumps(environment).encode()})
    with pq.ParquetWriter(
        path,
        schema,
        compression="zstd",
        use_dictionary=False,
        use_byte_stream_split=True,
        write_statistics=False,
    ) as out:
        for lo in range(0, max(n, 1), CHUNK_ROWS):
            out.write_table(
                _chunk(columns, lo, min(lo + CHUNK_ROWS, n)).replace_schema_metadata(schema.metadata),
                row_group_size=CHUNK_ROWS,
            )
    return path


def _csv_text(columns, lo, hi):
    """Rows lo:hi as CSV text (a pyarrow Buffer: written without a copy)."""
    import pyarrow as pa
    import pyarrow.csv as pcsv

    sink = pa.BufferOutputStream()
    pcsv.write_csv(
        _chunk(columns, lo, hi), sink, pcsv.WriteOptions(include_header=False, quoting_style="none")
    )
    return sink.getvalue()


def write_csv(path: str | PathLike[str], columns: Mapping[str, np.ndarray]) -> Path:
    """Write ``columns`` to ``path`` as CSV, the header row first."""
    path = Path(path)
    n = _length(columns)
    rows = CSV_CHUNK_ROWS
    starts = range(0, n, rows)
    with path.open("wb") as fh:
        fh.write((",".join(columns) + "\n").encode())
        with ThreadPoolExecutor(max_workers=2) as pool:
            pending = []
            for lo in starts:  # at most two chunks formatted ahead of the one written
                pending.append(pool.submit(_csv_text, columns, lo, min(lo + rows, n)))
                if len(pending) > 2:
                    fh.write(pending.pop(0).result())
            for fut in pending:
                fh.write(fut.result())
    return path


class TimeseriesError(ValueError):
    """A time-series file that is missing, unreadable or not a run's."""


def read_timeseries(path: str | PathLike[str]) -> tuple[dict[str, np.ndarray], dict[str, Any] | str | None]:
    """(columns, environment) of a file written by :func:`write_parquet` or
    :func:`write_csv` (the format from its suffix); ``environment`` is the
    recorded environment (a dict from Parquet; from CSV the ``# `` line of a
    0.2.0 file, as a string), or None when the file records none (a CSV of
    later versions: its environment is in metrics.json).  Raises :class:`TimeseriesError`."""
    import pyarrow as pa

    path = Path(path)
    try:
        return _read_parquet(path) if path.suffix == ".parquet" else _read_csv(path)
    except TimeseriesError:
        raise
    except (OSError, pa.ArrowException, ValueError, UnicodeDecodeError) as err:
        if isinstance(err, FileNotFoundError):
            raise TimeseriesError(f"{path}: missing") from None
        raise TimeseriesError(f"{path}: not a readable time series ({' '.join(str(err).split())})") from None


def _read_csv(path: Path) -> tuple[dict[str, np.ndarray], str | None]:
    """Every column as float64 (so that "-0" stays -0.0); a 0.2.0 file's ``# ``
    first line is skipped and returned."""
    import pyarrow as pa
    import pyarrow.csv as pcsv

    with path.open("rb") as fh:
        first = fh.readline()
        header = fh.readline() if first.startswith(b"#") else first
    env = first[1:].decode("utf-8", "replace").strip() if first.startswith(b"#") else None
    names = header.decode("utf-8").strip().split(",")
    table = pcsv.read_csv(
        path,
        pcsv.ReadOptions(skip_rows=1 if env is not None else 0),
        convert_options=pcsv.ConvertOptions(column_types={n: pa.float64() for n in names}),
    )
    return {name: col.to_numpy() for name, col in zip(table.column_names, table.columns)}, env


def _read_parquet(path: Path) -> tuple[dict[str, np.ndarray], dict[str, Any] | None]:
    """A few row groups at a time (decoded on Arrow's threads) into arrays of the
    whole length: memory is the result plus those row groups."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    pf = pq.ParquetFile(path)
    schema = pf.schema_arrow
    bad = [
        f"{f.name!r} ({f.type})"
        for f in schema
        if not pa.types.is_floating(f.type) and not pa.types.is_integer(f.type)
    ]
    if bad:
        raise TimeseriesError(f"{path}: column {bad[0]} is not numeric")
    meta = (schema.metadata or {}).get(PROVENANCE_KEY)
    out = {name: np.empty(pf.metadata.num_rows) for name in schema.names}
    at = 0
    for i in range(0, pf.num_row_groups, READ_GROUPS):
        part = pf.read_row_groups(range(i, min(i + READ_GROUPS, pf.num_row_groups)))
        for name in schema.names:
            out[name][at : at + part.num_rows] = part.column(name).to_numpy()
        at += part.num_rows
    return out, json.loads(meta) if meta else None


def file_in(folder: str | PathLike[str]) -> Path | None:
    """The time-series file of a run's folder (Parquet first), or None."""
    for fmt in FORMATS:
        p = Path(folder) / FILE_NAMES[fmt]
        if p.is_file():
            return p
    return None
