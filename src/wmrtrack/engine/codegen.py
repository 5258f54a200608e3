"""The kernel generator: one module per combination of components, cached on disk."""

from __future__ import annotations

import hashlib
import importlib.util
import inspect
import os
import re
import sys
from pathlib import Path

_KERNELS: dict = {}


_TEMPLATE = Path(__file__).with_name("kernel.py")


_BLOCK = re.compile(r"# --- components ---\n.*?# --- end components ---\n", re.S)


def _import_line(fn, name: str) -> str | None:
    py = getattr(fn, "py_func", fn)
    module, qual = py.__module__, py.__qualname__
    if module == "__main__" or "." in qual or "<" in qual:
        return None
    return f"from {module} import {qual} as {name}"


def _source_digest(fn) -> str:
    py = getattr(fn, "py_func", fn)
    try:
        return hashlib.sha256(Path(inspect.getsourcefile(py)).read_bytes()).hexdigest()
    except (TypeError, OSError):
        return "nosource"


def kernel_cache_dir() -> Path:
    """Where generated kernels live: ``$WMRTRACK_CACHE_DIR`` or ~/.cache/wmrtrack."""
    root = os.environ.get("WMRTRACK_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME", os.path.expanduser("~/.cache")), "wmrtrack")
    return Path(root) / "kernels"


def kernel_for(steer, vel, plant=None, actuator=None, sensor=None):
    """The compiled kernel for one combination of components.

    The template ``_kernel.py`` is copied with the five component imports
    replaced, into a module named by a digest of the template and of the
    components' source files, so numba's on-disk cache is reused between
    processes and never outlives an edit.  Components defined where they
    cannot be imported by name (``__main__``, closures) get an uncached
    kernel.  Kernels are also cached in-process.
    """
    from wmrtrack.model.actuators import no_actuator
    from wmrtrack.model.plants import ideal_plant
    from wmrtrack.model.sensors import exact_sensor

    plant = ideal_plant if plant is None else plant
    actuator = no_actuator if actuator is None else actuator
    sensor = exact_sensor if sensor is None else sensor
    key = (steer, vel, plant, actuator, sensor)
    if key in _KERNELS:
        return _KERNELS[key]
    comps = {"steer": steer, "vel": vel, "plant": plant, "actuator": actuator, "sensor": sensor}
    template = _TEMPLATE.read_text()
    lines = [_import_line(fn, name) for name, fn in comps.items()]
    if all(lines):
        block = "# --- components ---\n" + "\n".join(lines) + "\n# --- end components ---\n"
        source = _BLOCK.sub(lambda m: block, template)
        salt = "\n".join(_source_digest(fn) for fn in comps.values())
        kernel = load_generated("kernel", source, salt).kernel
    else:
        kernel = _uncached(template, comps)
    _KERNELS[key] = kernel
    return kernel


def load_generated(stem: str, source: str, salt: str = ""):
    """Import generated Python ``source`` as the module file
    ``<stem>_<digest>.py`` in :func:`kernel_cache_dir`, the digest covering
    ``source`` and ``salt`` (e.g. digests of the files it imports), so that
    numba's disk cache of its functions is reused between processes and never
    outlives an edit.  Where the cache folder is not writable, a private
    temporary folder is used (compiled afresh).  Imported once per process.
    """
    digest = hashlib.sha256(f"{source}\n{salt}".encode()).hexdigest()[:16]
    name = f"wmrtrack_{stem}_{digest}"
    if name in sys.modules:
        return sys.modules[name]
    try:
        folder = kernel_cache_dir()
        folder.mkdir(parents=True, exist_ok=True)
        path = folder / f"{stem}_{digest}.py"
        if not path.exists():
            tmp = path.with_suffix(f".{os.getpid()}.tmp")
            tmp.write_text(source)
            os.replace(tmp, path)
    except OSError:
        import tempfile

        path = Path(tempfile.mkdtemp(prefix="wmrtrack-")) / f"{stem}_{digest}.py"
        path.write_text(source)
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # numba's cache re-imports it by name
    spec.loader.exec_module(module)
    return module


def kernel_is_cached(kernel) -> bool:
    """Whether numba's disk cache already holds a compiled ``kernel`` (False
    when that cannot be told)."""
    try:
        return os.path.exists(kernel._cache._cache_file._index_path)
    except AttributeError:  # uncached kernels, or numba's internals changed
        return False


def _uncached(template: str, comps: dict):
    source = _BLOCK.sub("", template).replace("cache=True", "cache=False")
    namespace = {"__name__": "wmrtrack_kernel_uncached", **comps}
    exec(compile(source, "<wmrtrack kernel>", "exec"), namespace)
    return namespace["kernel"]
