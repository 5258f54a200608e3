"""Exports of a scenario's controller to other languages: ``export_c`` (C99,
generated from the components' own source, :mod:`wmrtrack.export.c`)."""

from __future__ import annotations

from os import PathLike
from pathlib import Path
from typing import TYPE_CHECKING, Any

from wmrtrack.export.translate import ExportError

if TYPE_CHECKING:
    from wmrtrack.scenario.scenario import Scenario

__all__ = ["ExportError", "export_c"]


def export_c(scenario: Scenario | str | Path, out: str | PathLike[str], **options: Any) -> Path:
    """Write the C99 folder of ``scenario``'s controller (:func:`wmrtrack.export.c.export_c`)."""
    from wmrtrack.export.c import export_c as _export_c

    return _export_c(scenario, out, **options)
