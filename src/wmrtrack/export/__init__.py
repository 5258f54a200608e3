"""Exports of a scenario's controller to other languages: ``export_c`` (C99,
generated from the components' own source, :mod:`wmrtrack.export.c`)."""

from __future__ import annotations

from os import PathLike
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from wmrtrack.compile.translate import ExportError
    from wmrtrack.scenario.scenario import Scenario

__all__ = ["ExportError", "export_c"]


def export_c(scenario: Scenario | str | Path, out: str | PathLike[str], **options: Any) -> Path:
    """Write the C99 folder of ``scenario``'s controller (:func:`wmrtrack.export.c.export_c`)."""
    from wmrtrack.export.c import export_c as _export_c

    return _export_c(scenario, out, **options)


def __getattr__(name: str) -> Any:
    """``ExportError``, its module imported when it is asked for (``wmrtrack
    --help`` lists ``export`` without loading the translator)."""
    if name == "ExportError":
        from wmrtrack.compile.translate import ExportError

        return ExportError
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
