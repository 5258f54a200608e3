"""The C engine's kernel: a combination's generated kernel module translated to
C99 and built by the system compiler (:mod:`wmrtrack.compile.native`), with the
stage table's columns riding in the same library.

The kernel template (:mod:`wmrtrack.engine.kernel`) is written in the subset
that :mod:`wmrtrack.compile.translate` reads, so the C is the same computation,
operation for operation, as the machine code numba makes of it: with
``-ffp-contract=off`` and no fast-math flag the results are the same bits
(tests/test_native.py).  numba stays the fallback (``$WMRTRACK_ENGINE``,
:func:`~wmrtrack.compile.native.engine_choice`).  A kernel library is cached as
``ckernel_<digest>.so``.
"""

from __future__ import annotations

from typing import Any

from wmrtrack.compile.native import CFunction, c_source, native_function

__all__ = ["KERNEL_ENTRY", "CKernel", "kernel_c_source", "kernel_riders", "kernel_types", "native_kernel"]

KERNEL_ENTRY = "wmrtrack_kernel"


# the kernel's arguments (engine/kernel.py), in order: the translator's types
def kernel_types() -> list:
    """The translator's types of the kernel template's arguments, in order."""
    from wmrtrack.compile.translate import F, I, arr

    A1, A2, A3, N1, N2 = arr(1), arr(2), arr(3), arr(1, I), arr(2, I)  # spans: (N, 4) int64
    grid, scalars, tables = [A2], [F, I, I], [A2] * 6  # X0 and the five parameter tables
    steer = [A2, A1, N2, A1]  # steer_state, paths, spans, scratch
    rest = [N1, I, I, F, F, A2, A2, A3, A3, A2, N1, A1, N1]  # trace_slot ... fail_q
    return [*grid, *scalars, *tables, *steer, *rest]


def kernel_riders() -> tuple:
    """The package functions every kernel library also exports, ``(fn, types,
    entry)`` each: the stage table's columns
    (:func:`wmrtrack.reference.columns.cos_sin_columns`), which a run needs
    right after its kernel, so that a first run builds one library, not two.
    Their code is the package's, which the kernel module's name covers."""
    from wmrtrack.compile.translate import arr
    from wmrtrack.reference.columns import cos_sin_columns

    return ((cos_sin_columns, [arr(2), arr(2)], "wmrtrack_cos_sin_columns"),)


def kernel_c_source(kernel: Any) -> str:
    """The C99 of a generated module's ``kernel`` (:func:`c_source`, entry
    ``wmrtrack_kernel``, with :func:`kernel_riders`)."""
    return c_source(kernel, kernel_types(), KERNEL_ENTRY, kernel_riders())


class CKernel(CFunction):
    """The C kernel of one combination (:func:`native_kernel`); ``numba_kernel``
    is the numba kernel it was translated from."""

    STEM = "ckernel"
    FLAGS = None  # compiler_flags: -O3 for GCC

    @property
    def numba_kernel(self) -> Any:
        """The numba kernel this one was translated from (the same bits)."""
        return self.numba_function

    def __reduce__(self) -> tuple[Any, tuple[Any, ...]]:
        return (native_kernel, (self.numba_function,))


def native_kernel(numba_kernel: Any) -> Any:
    """The kernel to run for a generated module's numba ``kernel``, by
    ``$WMRTRACK_ENGINE``: a :class:`CKernel` (built, or loaded from the cache),
    or ``numba_kernel`` itself where C cannot be had (with one notice saying why,
    under ``auto``; a :class:`~wmrtrack.errors.ScenarioError` under ``c``)."""
    return native_function(numba_kernel, kernel_types(), KERNEL_ENTRY, kind=CKernel, riders=kernel_riders())
