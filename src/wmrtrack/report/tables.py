"""CSV tables read back: the rows of samples.csv, compare.csv, points.csv or
history.csv, whichever version wrote them.

Since 0.3 every CSV wmrtrack writes begins with its header (RFC 4180), so any
reader opens it as it is.  wmrtrack 0.2.0 put a ``# wmrtrack ...``
environment line before the header; :func:`csv_rows` skips that line.
"""

from __future__ import annotations

import csv
from os import PathLike
from pathlib import Path

OLD_FIRST_LINE = "# wmrtrack "
"""How the environment line of a 0.2.0 CSV begins."""


def csv_rows(path: str | PathLike[str]) -> tuple[list[dict[str, str]], str | None]:
    """(rows as dicts of strings, the 0.2.0 environment line or None) of the CSV at ``path``."""
    with Path(path).open(newline="", encoding="utf-8") as fh:
        first = fh.readline()
        env = None
        if first.startswith(OLD_FIRST_LINE):
            env = first[2:].strip()
        else:
            fh.seek(0)
        return list(csv.DictReader(fh)), env
