"""A sweep's output folder: its lock, its marks, and files written whole or not at all.

Layout of ``DIR``::

    INCOMPLETE      present until the last output is written
    .lock           held (flock) by the process running the sweep
    sweep.json      the plan: scenario digest, keys, shards
    scenario.toml   the resolved scenario
    shards/         one Parquet file per finished shard
    points.csv  summary.json  sweep.png

Only the process holding the lock writes, and every file is written to a
temporary name in the same folder and renamed into place, so a file that is
there is whole.  Workers never write: they return their shard to the client.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable
from pathlib import Path
from typing import IO, Any, Self

from wmrtrack.errors import ScenarioError

LOCK = ".lock"
INCOMPLETE = "INCOMPLETE"
PLAN = "sweep.json"
SHARDS = "shards"
PARTIAL = ".partial-"


def write_atomic(path: Path, data: bytes | str) -> Path:
    """Write ``data`` to ``path`` through a temporary file renamed into place."""
    path = Path(path)
    tmp = path.with_name(f"{PARTIAL}{os.getpid()}-{path.name}")
    try:
        with open(tmp, "wb") as fh:
            fh.write(data.encode() if isinstance(data, str) else data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


class Folder:
    """The output folder of one sweep, locked while open (a context manager)."""

    def __init__(self, path: str | Path) -> None:
        self.path: Path = Path(path)
        self._lock: IO[str] | None = None

    # --- lock -------------------------------------------------------------
    def __enter__(self) -> Self:
        import fcntl

        self.path.mkdir(parents=True, exist_ok=True)
        fh = open(self.path / LOCK, "a+")
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.seek(0)
            pid = fh.read().strip() or "?"
            fh.close()
            raise ScenarioError(
                [f"{self.path}: another sweep (pid {pid}) is running in this folder"]
            ) from None
        fh.seek(0)
        fh.truncate()
        fh.write(str(os.getpid()))
        fh.flush()
        self._lock = fh
        return self

    def __exit__(self, *exc: object) -> None:
        if self._lock is not None:
            self._lock.close()  # releases the flock
            self._lock = None

    # --- state --------------------------------------------------------------
    def plan(self) -> dict[str, Any] | None:
        """The plan of the sweep this folder holds (None: it holds none)."""
        try:
            return json.loads((self.path / PLAN).read_text())
        except FileNotFoundError:
            return None

    @property
    def incomplete(self) -> bool:
        return (self.path / INCOMPLETE).exists()

    def foreign(self) -> list[str]:
        """Entries that are not a sweep's."""
        ours = {LOCK, INCOMPLETE, PLAN, SHARDS, "scenario.toml", "points.csv", "summary.json", "sweep.png"}
        return sorted(
            p.name for p in self.path.iterdir() if p.name not in ours and not p.name.startswith(PARTIAL)
        )

    def begin(self, plan: dict[str, Any], scenario_toml: str) -> None:
        """Mark the folder unfinished and write the plan and the scenario."""
        write_atomic(
            self.path / INCOMPLETE,
            "a sweep is writing into this folder; if it was "
            "interrupted, run the same command again with --resume\n",
        )
        from wmrtrack.provenance import one_line

        (self.path / SHARDS).mkdir(exist_ok=True)
        write_atomic(
            self.path / "scenario.toml",
            f"# the resolved scenario of this sweep; {one_line()}\n" + scenario_toml,
        )
        write_atomic(self.path / PLAN, json.dumps(plan, indent=1) + "\n")

    def clear(self) -> None:
        """Remove a sweep's files (``--force``), leaving the lock."""
        for name in ("points.csv", "summary.json", "sweep.png", "scenario.toml", PLAN):
            (self.path / name).unlink(missing_ok=True)
        shards = self.path / SHARDS
        if shards.is_dir():
            for p in shards.iterdir():
                p.unlink()
        self.drop_partials()

    def drop_partials(self) -> int:
        """Remove temporary files a killed sweep left; returns how many."""
        n = 0
        for folder in (self.path, self.path / SHARDS):
            if folder.is_dir():
                for p in folder.iterdir():
                    if p.name.startswith(PARTIAL):
                        p.unlink(missing_ok=True)
                        n += 1
        return n

    def shard_path(self, name: str) -> Path:
        return self.path / SHARDS / name

    def finished_shards(self, names: Iterable[str]) -> set[str]:
        """Those of ``names`` whose file is there and readable."""
        import pyarrow.parquet as pq

        done = set()
        for name in names:
            path = self.shard_path(name)
            if not path.exists():
                continue
            try:
                pq.read_metadata(path)
            except Exception:  # a damaged file is redone
                path.unlink()
                continue
            done.add(name)
        return done

    def finish(self) -> None:
        (self.path / INCOMPLETE).unlink(missing_ok=True)
