"""The numba intrinsics of the kernel template (:mod:`wmrtrack.engine.kernel`).

They are numba's own code generation, so this module imports numba; the
template names them through :func:`wmrtrack.jit.intrinsic`, which imports
this module only when numba compiles a kernel (the C engine translates
their C forms instead: ``c_form``, :mod:`wmrtrack.compile.translate`).
One intrinsic per argument, whichever kernel module asks.  Called from
compiled code only: their Python signature is the typer's.
"""

import functools

from numba import types
from numba.core import cgutils
from numba.extending import intrinsic
from numba.np.arrayobj import populate_array

__all__ = ["stack", "view"]


@functools.cache
def view(layout):
    """The intrinsic ``view(arr, off, rows, cols)`` of ``layout`` ("C" or "F")."""

    @intrinsic
    def view(typingctx, arr, off, rows, cols):
        """A (rows, cols) array on the data of 1-D ``arr`` from element ``off``,
        without a reference to its owner (strides from the shape, so constant
        shapes give constant strides)."""
        retty = types.Array(arr.dtype, 2, layout)

        def codegen(context, builder, sig, args):
            src = context.make_array(sig.args[0])(context, builder, args[0])
            _, start, n_rows, n_cols = args
            out = context.make_array(retty)(context, builder)
            size = context.get_abi_sizeof(context.get_data_type(arr.dtype))
            itemsize = context.get_constant(types.intp, size)
            if layout == "F":
                strides = [itemsize, builder.mul(itemsize, n_rows)]
            else:
                strides = [builder.mul(itemsize, n_cols), itemsize]
            populate_array(
                out,
                data=builder.gep(src.data, [start]),
                shape=cgutils.pack_array(builder, [n_rows, n_cols]),
                strides=cgutils.pack_array(builder, strides),
                itemsize=itemsize,
                meminfo=None,
            )
            return out._getvalue()

        return retty(arr, off, rows, cols), codegen

    return view


@functools.cache
def stack(size):
    """The intrinsic ``stack()``: ``size`` float64 on the stack."""

    @intrinsic
    def stack(typingctx):
        """A 1-D float64 array of ``size`` elements on the kernel's stack
        (allocated once, in the entry block of the function it is inlined in).
        Its address never escapes, so the compiler knows that no store to
        the caller's arrays changes it: loads from it, and the reciprocals
        computed from them, are hoisted out of loops."""
        retty = types.Array(types.float64, 1, "C")

        def codegen(context, builder, sig, args):
            fty = context.get_data_type(types.float64)
            data = cgutils.alloca_once(builder, fty, size=size)
            out = context.make_array(retty)(context, builder)
            itemsize = context.get_constant(types.intp, context.get_abi_sizeof(fty))
            populate_array(
                out,
                data=data,
                shape=cgutils.pack_array(builder, [context.get_constant(types.intp, size)]),
                strides=cgutils.pack_array(builder, [itemsize]),
                itemsize=itemsize,
                meminfo=None,
            )
            return out._getvalue()

        return retty(), codegen

    return stack
