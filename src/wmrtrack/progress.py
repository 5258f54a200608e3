"""A small progress bar on stderr, with the time left.

Shown only when stderr is a terminal and the work has taken longer than
``delay`` seconds; :func:`progress_bar` returns a callback ``(done, total)``.
"""

from __future__ import annotations

import sys
import time

__all__ = ["progress_bar", "ProgressBar"]


class ProgressBar:
    """Callable ``bar(done, total)``; call :meth:`close` when the work ends."""

    def __init__(self, label: str = "", enabled: bool | None = None, delay: float = 2.0,
                 stream=None, width: int = 30):
        self.stream = stream or sys.stderr
        self.enabled = (self.stream.isatty() if enabled is None else enabled)
        self.label = label
        self.delay = delay
        self.width = width
        self.start = time.monotonic()
        self.shown = False

    def __call__(self, done: int, total: int) -> None:
        if not self.enabled or total <= 0:
            return
        elapsed = time.monotonic() - self.start
        if elapsed < self.delay and done < total:
            return
        frac = min(1.0, done / total)
        filled = int(round(frac * self.width))
        left = elapsed * (1 - frac) / frac if frac > 0 else float("nan")
        eta = f"{left:5.1f} s left" if frac < 1 else f"{elapsed:5.1f} s"
        bar = "#" * filled + "-" * (self.width - filled)
        self.stream.write(f"\r{self.label} [{bar}] {done}/{total} {eta}")
        self.stream.flush()
        self.shown = True

    def close(self) -> None:
        if self.shown:
            self.stream.write("\n")
            self.stream.flush()
            self.shown = False


def progress_bar(label: str = "", quiet: bool = False, **kwargs) -> ProgressBar:
    """A :class:`ProgressBar`, disabled when ``quiet``."""
    return ProgressBar(label, enabled=False if quiet else None, **kwargs)
