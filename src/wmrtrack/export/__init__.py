"""Exports of a scenario's controller to other languages: ``export_c`` (C99,
generated from the components' own source, :mod:`wmrtrack.export.c`)."""

from wmrtrack.export.translate import ExportError

__all__ = ["ExportError", "export_c"]


def export_c(scenario, out, **options):
    """Write the C99 folder of ``scenario``'s controller (:func:`wmrtrack.export.c.export_c`)."""
    from wmrtrack.export.c import export_c as _export_c

    return _export_c(scenario, out, **options)
