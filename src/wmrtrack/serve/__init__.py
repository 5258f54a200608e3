"""``wmrtrack serve``: a local page whose sliders re-simulate as they move.

``wmrtrack.serve(scenario)`` (:func:`wmrtrack.serve.api.serve`) starts it in the
background and returns its URL.  Importing this package loads neither Starlette
nor the engine.

``wmrtrack.serve`` names the function once looked up through ``wmrtrack``; where
this package was imported first (``import wmrtrack.serve.app``), the attribute
``wmrtrack.serve`` is this package, which is callable the same way: either way
``wmrtrack.serve(scenario)`` starts the server.
"""

from __future__ import annotations

import sys
import types


class _CallableModule(types.ModuleType):
    """This package: calling it calls :func:`wmrtrack.serve.api.serve`."""

    def __call__(self, *args, **kwargs):
        from wmrtrack.serve.api import serve

        return serve(*args, **kwargs)


sys.modules[__name__].__class__ = _CallableModule
