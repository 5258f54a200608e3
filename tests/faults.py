"""Tasks for executor tests that must be importable by worker processes."""

import os
from pathlib import Path


def square_or_die_once(x, marker, *, threads):
    """x * x, but the first call with ``x == 3`` kills its worker process (the
    file ``marker`` remembers that it happened)."""
    marker = Path(marker)
    if x == 3 and not marker.exists():
        marker.write_text("died")
        os._exit(9)
    return x * x, threads
