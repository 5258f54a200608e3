"""Re-export of :mod:`wmrtrack.model.layout` (named parameter columns), where
plugins written before the layouts moved to the model layer import them from."""

from wmrtrack.model.layout import PARAM_SLOTS, Layout, layout, names, row

__all__ = ["PARAM_SLOTS", "Layout", "layout", "names", "row"]
