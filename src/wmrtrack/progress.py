"""A small progress line on stderr, with the time left.

Shown only when stderr is a terminal and the work has taken longer than
``delay`` seconds (2 s by default), so quick runs print nothing.
:func:`progress_bar` returns a callback ``bar(done, total)``; work made of
several stages names each with :meth:`ProgressBar.stage`, and work whose
length is not known (one compiled simulation) calls :meth:`ProgressBar.tick`
now and then to show the elapsed time.
"""

from __future__ import annotations

import sys
import time
from typing import Any, TextIO

__all__ = ["ProgressBar", "progress_bar"]


class ProgressBar:
    """Callable ``bar(done, total)``; call :meth:`close` when the work ends."""

    def __init__(
        self,
        label: str = "",
        enabled: bool | None = None,
        delay: float = 2.0,
        stream: TextIO | None = None,
        width: int = 30,
    ):
        self.stream: TextIO = stream or sys.stderr
        if enabled is None:
            isatty = getattr(self.stream, "isatty", None)
            enabled = bool(isatty and isatty())
        self.enabled: bool = enabled
        self.label: str = label
        self.delay: float = delay
        self.width: int = width
        self.start: float = time.monotonic()
        self.stage_start: float = self.start
        self.shown: bool = False
        self._counted = False  # this stage shows done/total: tick() leaves it be
        self._last = ""

    def _write(self, text: str) -> None:
        pad = " " * max(0, len(self._last) - len(text))
        self.stream.write(f"\r{text}{pad}")
        self.stream.flush()
        self._last = text
        self.shown = True

    def _due(self) -> bool:
        return self.enabled and time.monotonic() - self.start >= self.delay

    def stage(self, label: str) -> None:
        """Start a new stage of the work, shown as ``label``."""
        self.label = label
        self.stage_start = time.monotonic()
        self._counted = False
        if self.shown:
            self.tick()

    def tick(self) -> None:
        """Refresh a stage of unknown length: its label and elapsed time (a stage
        that has shown done/total keeps its bar)."""
        if self._counted or not self._due():
            return
        self._write(f"{self.label} ... {time.monotonic() - self.stage_start:5.1f} s")

    def __call__(self, done: int, total: int) -> None:
        if total <= 0:
            return
        self._counted = True
        if not self._due():
            return
        elapsed = time.monotonic() - self.stage_start
        frac = min(1.0, done / total)
        filled = round(frac * self.width)
        left = elapsed * (1 - frac) / frac if frac > 0 else float("nan")
        eta = f"{left:5.1f} s left" if frac < 1 else f"{elapsed:5.1f} s"
        bar = "#" * filled + "-" * (self.width - filled)
        self._write(f"{self.label} [{bar}] {done}/{total} {eta}")

    def close(self) -> None:
        """End the line (if anything was shown)."""
        if self.shown:
            self.stream.write("\n")
            self.stream.flush()
            self.shown = False
            self._last = ""


def progress_bar(label: str = "", quiet: bool = False, **kwargs: Any) -> ProgressBar:
    """A :class:`ProgressBar`, disabled when ``quiet``, else on when stderr is a terminal."""
    return ProgressBar(label, enabled=False if quiet else None, **kwargs)
