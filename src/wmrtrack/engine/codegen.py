"""The kernel generator: one module per combination of components, cached on disk.

:func:`kernel_for` copies the template :mod:`wmrtrack.engine.kernel` with
its block of component imports replaced and imports the copy from the
kernel cache folder (:mod:`wmrtrack.compile.cache`), under a name that is a
digest of everything the compiled kernel depends on: the generated text,
every source file of the installed wmrtrack package (whatever the kernel
inlines from it), the source files of components defined outside the
package, and the numba, llvmlite, NumPy and Python versions.  numba checks
only the generated file itself, so an edit of anything else gives a new
module, never stale machine code.

A steering or velocity component may be several laws: the generated module
then contains a component that dispatches, robot by robot, on the code k
(a float) in the last column of its parameter table (:func:`dispatch_rows`).
"""

from __future__ import annotations

import hashlib
import inspect
import os
import re
from pathlib import Path
from typing import Any

import numpy as np

from wmrtrack.compile.cache import PACKAGE_DIR, kernel_cache_dir
from wmrtrack.compile.modules import load_generated
from wmrtrack.jit import LazyKernel, dispatcher_of

__all__ = [
    "TemplateError",
    "dispatch_rows",
    "kernel_cache_dir",
    "kernel_for",
    "kernel_is_cached",
    "kernel_module",
]

_KERNELS: dict = {}
_MODULES: dict = {}  # kernel_module's names, by components

_TEMPLATE = Path(__file__).with_name("kernel.py")

_BEGIN, _END = "# --- components ---", "# --- end components ---"

_BLOCK = re.compile(re.escape(_BEGIN) + r"\n.*?" + re.escape(_END) + r"\n", re.S)
ROLES = ("steer", "vel", "plant", "actuator", "sensor")
DISPATCH_ARGS = {
    "steer": "ref, x, y, th, v, w, e1, e2, e3, P, i",
    "steer_sample": "path, n, x, y, th, v, w, P, i, S, j, buf, stream",
    "vel": "ref, vc, wc, vcd, wcd, v, w, z1, z2, P, i",
}
"""The arguments of the components that may dispatch over several laws."""


class TemplateError(RuntimeError):
    """The kernel template does not have exactly one block of components."""


def substitute(template: str, block: str, where: str | Path | None = None) -> str:
    """``template`` with its components block replaced by ``block``; a
    :class:`TemplateError` naming ``where`` (default: the template file)
    unless the block is found exactly once."""
    where = _TEMPLATE if where is None else where
    source, n = _BLOCK.subn(lambda m: block, template)
    if n != 1:
        raise TemplateError(
            f"{where}: the kernel template has {n} blocks from {_BEGIN!r} to "
            f"{_END!r}; exactly one is needed to put the components in"
        )
    return source


def dispatch_rows(rows: Any, codes: np.ndarray) -> np.ndarray:
    """The table of a dispatching component: ``rows`` (an (N, m) table, or N
    rows of shapes (m_k,) or (1, m_k)) padded with zeros to one width, robot
    k's law code ``codes[k]`` appended as a float in a last column."""
    codes = np.asarray(codes, dtype=np.float64).reshape(-1)
    if isinstance(rows, np.ndarray) and rows.ndim == 2:
        out = np.zeros((rows.shape[0], rows.shape[1] + 1))
        out[:, :-1] = rows
    else:
        rows = [np.asarray(r, dtype=np.float64).reshape(-1) for r in rows]
        out = np.zeros((len(rows), max(r.shape[0] for r in rows) + 1))
        for j, r in enumerate(rows):
            out[j, : r.shape[0]] = r
    if codes.shape[0] != out.shape[0]:
        raise ValueError(f"{out.shape[0]} rows but {codes.shape[0]} codes")
    out[:, -1] = codes
    return out


def _laws(component):
    """A component as given: a function, or a tuple of several (one is itself)."""
    if isinstance(component, (tuple, list)):
        laws = tuple(component)
        if not laws:
            raise ValueError("an empty list of laws")
        return laws[0] if len(laws) == 1 else laws
    return component


def _with_samplers(comps: dict) -> dict:
    """``comps`` (by :data:`ROLES`) with ``steer_sample``: the sample function of
    each steering kernel (:func:`wmrtrack.laws.steering.sampler_of`; ``no_sample``
    for a continuous law), dispatched like them."""
    from wmrtrack.laws.steering import sampler_of

    laws = comps["steer"]
    samplers = tuple(sampler_of(fn) for fn in laws) if isinstance(laws, tuple) else sampler_of(laws)
    return {"steer": laws, "steer_sample": samplers, **{k: v for k, v in comps.items() if k != "steer"}}


def _import_line(fn, name: str) -> str | None:
    py = getattr(fn, "py_func", fn)
    module, qual = py.__module__, py.__qualname__
    if module == "__main__" or "." in qual or "<" in qual:
        return None
    return f"from {module} import {qual} as {name}"


def _dispatch_source(role: str, names: list[str]) -> str:
    """A component ``role`` calling ``names[k]`` for a robot whose parameter
    row ends with code k (the last law for any other code)."""
    args = DISPATCH_ARGS[role]
    lines = ['@njit(cache=True, inline="always")', f"def {role}({args}):", "    code = P[i, P.shape[1] - 1]"]
    for k, name in enumerate(names):
        if k < len(names) - 1:
            lines += [
                f"    {'if' if k == 0 else 'elif'} code == {float(k)!r}:",
                f"        return {name}({args})",
            ]
        else:
            lines.append(f"    return {name}({args})")
    return "\n".join(lines) + "\n"


def _names(comps: dict) -> dict:
    """Module-level name -> function of every component function."""
    out = {}
    for role, comp in comps.items():
        if isinstance(comp, tuple):
            out.update({f"{role}_law{k}": fn for k, fn in enumerate(comp)})
        else:
            out[role] = comp
    return out


def _dispatchers(comps: dict) -> str:
    return "".join(
        "\n\n" + _dispatch_source(role, [f"{role}_law{k}" for k in range(len(comp))])
        for role, comp in comps.items()
        if isinstance(comp, tuple)
    )


def _functions(comps: dict) -> list:
    return [fn for comp in comps.values() for fn in (comp if isinstance(comp, tuple) else (comp,))]


def _within_package(path: Path) -> bool:
    try:
        Path(os.path.abspath(path)).relative_to(PACKAGE_DIR)
        return True
    except ValueError:
        return False


def _source_digest(fn) -> str:
    py = getattr(fn, "py_func", fn)
    try:
        where = inspect.getsourcefile(py)
        if where is None:
            return "nosource"
        path = Path(where)
        if _within_package(path):
            return "package"  # covered by package_digest
        return hashlib.sha256(path.read_bytes()).hexdigest()
    except (TypeError, OSError):
        return "nosource"


def kernel_for(
    steer: Any,
    vel: Any,
    plant: Any = None,
    actuator: Any = None,
    sensor: Any = None,
    *,
    engine: str | None = None,
    paths: bool = False,
) -> Any:
    """The compiled kernel for one combination of components.

    ``steer`` and ``vel`` are each one law's kernel function or a tuple (or
    list) of several: the kernel then runs law k for a robot whose row of
    that component's parameter table ends with code k (a float,
    :func:`dispatch_rows`).  ``plant``, ``actuator`` and ``sensor`` default to
    the ideal ones.

    The template ``kernel.py`` is copied with its block of component imports
    replaced (a :class:`TemplateError` if the block is not there exactly
    once) into a module of the kernel cache folder named by a digest of all
    it depends on (:func:`~wmrtrack.compile.modules.load_generated`), so numba's on-disk cache is reused
    between processes and never outlives an edit.  Components defined where
    they cannot be imported by name (``__main__``, closures) get an uncached
    kernel.  Kernels are also cached in-process.

    ``paths``: compile in the sampled steering laws, the goal checker and
    the path metrics (a batch with a path, :attr:`Batch.steer`); without,
    their branches are not in the kernel.  A kinematic ``plant`` (Eq 2
    alone) compiles the kernel that moves the robot at the commands.

    The kernel is the C engine's (:mod:`wmrtrack.engine.native`) or numba's, by
    ``engine`` (``"numba"``: numba's, whose module holds the generated
    functions; default ``$WMRTRACK_ENGINE``).
    """
    comps = _components(steer, vel, plant, actuator, sensor)
    from wmrtrack.compile.native import engine_choice
    from wmrtrack.engine.native import native_kernel

    choice = engine or engine_choice()
    key = (choice, paths, *comps.values())
    if key in _KERNELS:
        return _KERNELS[key]
    kernel = _generated(comps, paths)
    if isinstance(kernel, LazyKernel) and choice != "numba":
        kernel = native_kernel(kernel)  # C, or numba's kernel where C cannot be had
    kernel = dispatcher_of(kernel)  # numba's kernel: its dispatcher, as numba's engine runs it
    _KERNELS[key] = kernel
    return kernel


def kernel_module(
    steer: Any, vel: Any, plant: Any = None, actuator: Any = None, sensor: Any = None, *, paths: bool = False
) -> str | None:
    """The name of the generated kernel module of these components
    (:func:`kernel_for`'s arguments), imported (and numba not), or None for
    components that cannot be imported by name."""
    comps = _components(steer, vel, plant, actuator, sensor)
    key = (paths, *comps.values())
    if key not in _MODULES:
        kernel = _generated(comps, paths)
        _MODULES[key] = kernel.py_func.__module__ if isinstance(kernel, LazyKernel) else None
    return _MODULES[key]


def _components(steer: Any, vel: Any, plant: Any, actuator: Any, sensor: Any) -> dict:
    """The components by role (the ideal plant, no actuator and the exact
    sensor by default; the sampled laws' samplers added)."""
    from wmrtrack.model.actuators import no_actuator
    from wmrtrack.model.plants import ideal_plant
    from wmrtrack.model.sensors import exact_sensor

    plant = ideal_plant if plant is None else plant
    actuator = no_actuator if actuator is None else actuator
    sensor = exact_sensor if sensor is None else sensor
    comps = _with_samplers(dict(zip(ROLES, (_laws(steer), _laws(vel), plant, actuator, sensor))))
    for role in ("plant", "actuator", "sensor"):
        if isinstance(comps[role], tuple):
            raise TypeError(f"{role}: one function, not several")
    return comps


def _generated(comps: dict, paths: bool) -> Any:
    """The ``kernel`` of the generated module of ``comps`` (a :class:`LazyKernel`),
    or an uncached kernel (numba's) where a component cannot be imported by name."""
    template = _TEMPLATE.read_text()
    names = _names(comps)
    found = [_import_line(fn, name) for name, fn in names.items()]
    lines = [line for line in found if line is not None]
    if len(lines) == len(found):
        block = (
            _BEGIN
            + "\n"
            + "\n".join(lines)
            + "\n"
            + _constants(paths, comps["plant"])
            + _dispatchers(comps)
            + _END
            + "\n"
        )
        source = substitute(template, block)
        salt = "\n".join(_source_digest(fn) for fn in _functions(comps))
        return load_generated("kernel", source, salt).kernel
    return _uncached(template, comps, paths).dispatcher


def kernel_is_cached(kernel: Any) -> bool:
    """Whether numba's disk cache already holds a compiled ``kernel`` (False
    when that cannot be told)."""
    library = getattr(kernel, "library", None)  # the C engine's: built when made
    if library is not None:
        return os.path.exists(library)
    try:
        return os.path.exists(kernel._cache._cache_file._index_path)
    except AttributeError:  # uncached kernels, or numba's internals changed
        return False


def _constants(paths: bool, plant: Any) -> str:
    """The template's constants.  ``PATHS``: 1 compiles in the sampled steering
    laws, the goal checker and the path metrics, 0 leaves them out (numba
    and the C compiler drop the branches, so a run without a path pays
    nothing).  ``KINEMATIC``: 1 for a plant that is Eq 2 alone (its
    ``moves_at_commands`` attribute, :func:`wmrtrack.model.plants.kinematic_plant`):
    the robot moves at the commanded (v_c, omega_c).  Read statically: a
    component not compiled yet is not made into numba's dispatcher by it."""
    kinematic = bool(inspect.getattr_static(plant, "moves_at_commands", False))
    return f"PATHS = {int(bool(paths))}\nKINEMATIC = {int(kinematic)}\n"


def _uncached(template: str, comps: dict, paths: bool = False):
    """The kernel compiled in this process only, from the components themselves."""
    comps = {role: _laws(comp) for role, comp in comps.items()}
    if "steer_sample" not in comps:
        comps = _with_samplers(comps)
    block = _BEGIN + "\n" + _constants(paths, comps["plant"]) + _dispatchers(comps) + _END + "\n"
    source = substitute(template, block).replace("cache=True", "cache=False")
    namespace = {"__name__": "wmrtrack_kernel_uncached", **_names(comps)}
    exec(compile(source, "<wmrtrack kernel>", "exec"), namespace)
    return namespace["kernel"]
