"""Python -> C99: the translator of the components' restricted numba subset.

The components (laws, actuators, kinematics, the kernel's ``evaluate``, the
controller's ``update``, the reference functions, the portable math) are
written in a small subset of Python that numba compiles.  This module reads
their own source (``inspect``, ``ast``) and writes the same computation in
C99, operation for operation:

* scalars are ``double`` (float64), ``int64_t`` (int64), ``uint64_t``
  (uint64) or ``int`` (bool); a function is translated once per tuple of
  argument types, as numba specialises it, and the types of its locals are
  unified as numba unifies them (int and float -> float; a local holding a
  uint64 and a value of another type is refused);
* uint64 follows numba's typing: uint64 with uint64 is uint64, wrapping;
  with int64 or bool (an integer literal is an int64) arithmetic and bitwise
  operations are int64 on the same bits; comparisons and unification
  (returns, ``x if c else y``, min/max) with int64 are float64, with bool
  uint64; with a float, float64 (uitofp: C's conversion); a shift has the
  type of its left operand (a count outside [0, 63] taken mod 64, as x86
  does); ``np.uint64``/``np.int64``/``np.float64`` are numba's casts (float
  -> uint64 is fptoui, numba's bits for values in [0, 2^64)); np.uint64
  constants and integers above 2^63 - 1 are exact ``UINT64_C`` literals;
  ``**``, ``range()`` and ``math.floor``/``ceil``/``trunc`` of a uint64, and
  the other unsigned widths, are refused;
* the operation order and parenthesisation of the source are kept (every
  binary operation is printed in parentheses); ``/`` is a float division,
  ``//`` and ``%`` on integers are Python's floor division and modulo
  (helpers), ``x ** n`` for a constant integer n is numba's unrolled
  multiplication chain; ``%`` on floats is Python's (fmod, then the sign of
  the divisor); ``**`` otherwise, and ``//`` on floats, are
  refused;
* arrays (float64, C order) are pointers with their shape passed beside them;
  ``P[i, LAYOUT.name]`` indexes a row by the layout's column number, slices
  ``a[lo:hi]`` are pointers with a shape, ``a.shape[k]`` the k-th extent;
* tuples are separate locals, tuple-returning functions write through out
  pointers;
* ``abs``, ``min``, ``max``, ``float``, ``int``, ``round`` (half to even,
  ``nearbyint``), ``math.floor``/``sqrt``/``ldexp``/``frexp``/... map to
  C99 with numba's semantics; module constants are printed as literals;
  calls of other compiled helpers (numba dispatchers, :class:`wmrtrack.jit.LazyKernel`,
  ``njit(...)("module:name")``) are translated in turn.

A construct outside the subset raises :class:`ExportError` with one line
naming the construct, the file and the line.  libm's transcendental
functions (``math.sin``, ...) are refused unless the translator is made with
``libm=True``: their bits depend on the C library and the CPU; the portable
math (``wmrtrack.compile.pmath``) is translated instead.
"""

from __future__ import annotations

import ast
import enum
import inspect
import math
import textwrap
import types as pytypes
from collections.abc import Callable, Iterable
from typing import Any

__all__ = ["Arr", "B", "ExportError", "F", "I", "Translator", "Tup", "U", "c_float"]


class ExportError(Exception):
    """A component, reference or scenario the C export cannot take (one line)."""


F, I, B = "double", "int64_t", "int"  # noqa: E741  (the C types, one letter each)
U = "uint64_t"


class Arr(tuple):
    """An array type: ``Arr((ndim,))`` of doubles, ``Arr((ndim, I))`` of int64."""

    @property
    def ndim(self) -> int:
        """The number of dimensions."""
        return self[0]

    @property
    def elem(self) -> str:
        """The C type of an element (F or I)."""
        return self[1] if len(self) > 1 else F

    def __repr__(self) -> str:
        return f"Arr{self[0]}" + ("" if self.elem == F else f"[{self.elem}]")


class Tup(tuple):
    """A tuple type: a tuple of element types."""

    def __repr__(self) -> str:
        return "Tup" + super().__repr__()


def arr(n: int, elem: str = F) -> Arr:
    """The type of an n-dimensional array of doubles (of int64 with ``elem=I``)."""
    return Arr((n,)) if elem == F else Arr((n, elem))


def unify(a: Any, b: Any) -> Any:
    """The type both ``a`` and ``b`` convert to (None: not known yet); TypeError if none."""
    if a is None:
        return b
    if b is None or a == b:
        return a
    if isinstance(a, Tup) and isinstance(b, Tup) and len(a) == len(b):
        return Tup(unify(x, y) for x, y in zip(a, b))
    if a in (F, I, B, U) and b in (F, I, B, U):
        if F in (a, b):
            return F
        if U in (a, b):  # numpy's promotion, as numba's: uint64 and int64 -> float64
            return F if I in (a, b) else U
        return I
    raise TypeError(f"{a!r} and {b!r}")


def c_float(x: float) -> str:
    """A C99 literal of the double ``x``, exactly (round-trip repr, hex float where shorter)."""
    x = float(x)
    if math.isnan(x):
        return "NAN"
    if math.isinf(x):
        return "INFINITY" if x > 0 else "(-INFINITY)"
    r = repr(x)
    if "e" not in r and "." not in r:
        r += ".0"
    if x < 0 or r.startswith("-"):
        return f"({r})"
    return r


def c_int(n: int) -> str:
    n = int(n)
    if -(2**31) < n < 2**31:
        return str(n) if n >= 0 else f"({n})"
    return f"INT64_C({n})" if n >= 0 else f"(INT64_C({n + 1}) - 1)"


def c_uint(n: int) -> str:
    """A C99 literal of the uint64 ``n`` (0 <= n < 2^64), exactly, of type uint64_t."""
    n = int(n)
    if not 0 <= n < 2**64:
        raise ValueError(f"{n} is not a uint64")
    return f"UINT64_C({n})" if n < 2**32 else f"UINT64_C(0x{n:X})"


_C_KEYWORDS = {
    "auto",
    "break",
    "case",
    "char",
    "const",
    "continue",
    "default",
    "do",
    "double",
    "else",
    "enum",
    "extern",
    "float",
    "for",
    "goto",
    "if",
    "inline",
    "int",
    "long",
    "register",
    "restrict",
    "return",
    "short",
    "signed",
    "sizeof",
    "static",
    "struct",
    "switch",
    "typedef",
    "union",
    "unsigned",
    "void",
    "volatile",
    "while",
    "_Bool",
    "_Complex",
    "_Imaginary",
    "main",
    "errno",
    "NAN",
    "INFINITY",
}

# math functions that are correctly rounded or exact in IEEE-754 / C99 (same bits everywhere)
_EXACT_MATH = {
    "sqrt": "sqrt",
    "floor": None,
    "ceil": None,
    "fabs": "fabs",
    "trunc": None,
    "ldexp": None,
    "frexp": None,
    "copysign": "copysign",
    "isnan": None,
    "isinf": None,
    "isfinite": None,
    "fmod": "fmod",
}
_LIBM = {
    "sin",
    "cos",
    "tan",
    "asin",
    "acos",
    "atan",
    "atan2",
    "exp",
    "expm1",
    "log",
    "log1p",
    "log10",
    "log2",
    "pow",
    "sinh",
    "cosh",
    "tanh",
    "asinh",
    "acosh",
    "atanh",
    "hypot",
    "erf",
    "erfc",
    "gamma",
    "lgamma",
    "cbrt",
    "exp2",
}


class Value:
    """A translated expression: C text and type (``code`` a list for tuples)."""

    __slots__ = ("code", "pure", "shape", "type")

    def __init__(self, code: Any, type_: Any, shape: Any = None, pure: bool = True):
        self.code: Any = code  # str, or a list of str for a tuple
        self.type: Any = type_  # F, I, B, U, an Arr or a Tup
        self.shape: Any = shape  # arrays: the C expressions of the extents
        self.pure: bool = pure


class Function:
    """One specialisation of a Python function: its C name, signature and body."""

    def __init__(self, py: Callable[..., Any], argtypes: Iterable[Any], cname: str):
        self.py = py
        self.argtypes: tuple[Any, ...] = tuple(argtypes)
        self.cname = cname
        self.ret: Any = None  # the return type (None: returns nothing)
        self.written: set[str] = set()  # array parameters written to (directly or by callees)
        self.code: str | None = None
        self.deps: list[Function] = []


class _Ctx:
    def __init__(self, fn: Function, tree, filename, firstline, globs, params):
        self.fn = fn
        self.tree = tree
        self.filename = filename
        self.firstline = firstline
        self.globs = globs
        self.params = params
        self.vars = {}
        self.temps = 0
        self.tempdecls = []
        self.lines = []
        self.indent = 1
        self.loopvars = 0
        self.stored = None  # names assigned anywhere in the function
        self.alias = {}  # array local -> the parameter whose data it points into
        self.arrays = []  # declarations of arrays on the stack (intrinsics) and constant tables


class Translator:
    """Translates Python functions (and what they call) to C99 ``static`` functions.

    ``prefix``: the C name prefix; ``libm``: map ``math.sin`` etc. to C's libm
    (not portable: the bits are the C library's) instead of refusing them.
    """

    def __init__(self, prefix: str = "wmr_", libm: bool = False):
        self.prefix: str = prefix
        self.libm: bool = libm
        self.functions: dict[tuple[Any, tuple[Any, ...]], Function] = {}
        self.order: list[Function] = []  # in dependency order (callees first)
        self.names: set[str] = set()
        self.helpers: set[str] = set()
        self._busy: set[Any] = set()

    # ---- entry points ----
    def function(self, fn: Any, argtypes: Iterable[Any], cname: str | None = None) -> Function:
        """The translation of ``fn`` (a Python function, numba dispatcher or
        LazyKernel) for ``argtypes``; translated once per specialisation."""
        py = _py_func(fn)
        if py is None:
            raise ExportError(f"cannot export {fn!r}: not a Python function or a compiled one")
        key = (py, tuple(argtypes))
        if key in self.functions:
            return self.functions[key]
        if key in self._busy:
            raise self._error(py, None, "recursion")
        self._busy.add(key)
        try:
            name = cname or self._cname(py)
            f = Function(py, argtypes, name)
            self._translate(f)
            self.functions[key] = f
            self.order.append(f)
            return f
        finally:
            self._busy.discard(key)

    def source(self) -> str:
        """The C of every function translated, callees first (prototypes first)."""
        out = []
        protos = [self._prototype(f) + ";" for f in self.order]
        out.append("\n".join(protos))
        for f in self.order:
            out.append(f.code)
        return "\n\n".join(out) + "\n"

    def helper_source(self) -> str:
        parts = []
        for name in sorted(self.helpers):
            parts.append(_HELPERS[name])
        return "\n".join(parts)

    # ---- naming ----
    def _cname(self, py) -> str:
        mod = (py.__module__ or "m").split(".")[-1].lstrip("_")
        if mod.startswith("wmrtrack_"):  # generated modules: wmrtrack_<stem>_<digest>
            mod = mod.split("_")[1]
        base = f"{self.prefix}{mod}_{py.__name__.lstrip('_')}"
        base = "".join(ch if ch.isalnum() or ch == "_" else "_" for ch in base)
        name, k = base, 1
        while name in self.names:
            k += 1
            name = f"{base}_{k}"
        self.names.add(name)
        return name

    # ---- errors ----
    def _error(self, py, node, what):
        try:
            filename = inspect.getsourcefile(py) or "?"
            first = inspect.getsourcelines(py)[1]
        except (OSError, TypeError):
            filename, first = "?", 1
        line = first + (node.lineno - 1 if node is not None and hasattr(node, "lineno") else 0)
        return ExportError(f"{filename}:{line}: cannot export {what} (in {py.__qualname__})")

    def _err(self, ctx, node, what):
        line = ctx.firstline + (getattr(node, "lineno", 1) - 1)
        return ExportError(f"{ctx.filename}:{line}: cannot export {what} (in {ctx.fn.py.__qualname__})")

    # ---- signature ----
    def _cparams(self, f: Function):
        tree = _parse(f.py)[0]
        names = [a.arg for a in tree.args.args]
        parts = []
        for n, t in zip(names, f.argtypes):
            cn = _cvar(n)
            if isinstance(t, Arr):
                const = "" if n in f.written else "const "
                parts.append(f"{const}{t.elem} *{cn}")
                parts += [f"int64_t {cn}__n{k}" for k in range(t.ndim)]
            elif isinstance(t, Tup):  # one parameter per element
                if not all(et in (F, I, B, U) for et in t):
                    raise ExportError(f"{f.py.__qualname__}: a tuple argument holding arrays or tuples")
                parts += [f"{et} {cn}__{k}" for k, et in enumerate(t)]
            else:
                parts.append(f"{t} {cn}")
        if isinstance(f.ret, Tup):
            parts += [f"{t} *ret{k}" for k, t in enumerate(f.ret)]
        return parts

    def _prototype(self, f: Function) -> str:
        ret = f.ret if f.ret in (F, I, B, U) else "void"
        params = ", ".join(self._cparams(f)) or "void"
        return f"static {ret} {f.cname}({params})"

    # ---- translation of one function ----
    def _translate(self, f: Function):
        tree, filename, firstline = _parse(f.py)
        py = f.py
        if tree.args.vararg or tree.args.kwarg or tree.args.kwonlyargs or tree.args.defaults:
            raise self._error(py, tree, "defaults, *args or keyword arguments")
        if py.__closure__:
            raise self._error(py, tree, "a closure (a function defined inside a function)")
        params = [a.arg for a in tree.args.args]
        if len(params) != len(f.argtypes):
            raise self._error(
                py, tree, f"a call with {len(f.argtypes)} arguments of a function of {len(params)}"
            )
        ctx = _Ctx(f, tree, filename, firstline, py.__globals__, dict(zip(params, f.argtypes)))
        # types of the locals: iterate to a fixed point
        ctx.vars = dict(ctx.params)
        ret = None
        for _ in range(8):
            before = dict(ctx.vars)
            ret = self._infer_block(ctx, tree.body, None)
            if ctx.vars == before:
                break
        f.ret = ret
        for n, t in ctx.params.items():
            if ctx.vars[n] != t:
                raise self._err(ctx, tree, f"parameter {n!r} assigned a value of another type")
        # the body
        ctx.lines = []
        ctx.temps = 0
        ctx.tempdecls = []
        self._block(ctx, tree.body)
        locals_ = []  # (C type, C name)
        pointers = []
        for n, t in ctx.vars.items():
            if n in ctx.params:
                continue
            if isinstance(t, Tup):
                locals_ += [(et, f"{_cvar(n)}__{k}") for k, et in enumerate(t)]
            elif isinstance(t, Arr):  # a pointer into an argument's data or a stack array
                pointers.append(f"{t.elem} *{_cvar(n)} = 0;")
                locals_ += [(I, f"{_cvar(n)}__n{k}") for k in range(t.ndim)]
            elif t is not None:
                locals_.append((t, _cvar(n)))
        locals_ += [tuple(d.split()[:2]) for d in ctx.tempdecls]
        decls = ["    " + d for d in ctx.arrays + pointers]
        for ctype in (F, I, B, U):
            names = [n for t, n in locals_ if t == ctype]
            decls += _wrap(f"{ctype} ", [f"{n} = 0" for n in names], ", ", ";")
        # every local and parameter "used": a translation may leave some unread
        used = [n for _, n in locals_] + [d.split("=")[0].split()[-1].lstrip("*") for d in pointers]
        # array parameters whose data is written, directly or by a callee
        head = f"/* {_where(py, filename, firstline)}, for ({', '.join(_tname(t) for t in f.argtypes)}) */"
        for n in params:
            t = ctx.params[n]
            if isinstance(t, Tup):
                used += [f"{_cvar(n)}__{k}" for k in range(len(t))]
                continue
            used.append(_cvar(n))
            if isinstance(t, Arr):
                used += [f"{_cvar(n)}__n{k}" for k in range(t.ndim)]
        decls += _wrap("", [f"(void){n}" for n in used], "; ", ";")
        body = "\n".join(decls + ctx.lines)
        f.code = f"{head}\n{self._prototype(f)}\n{{\n{body}\n}}"

    # ---- type inference ----
    def _infer_block(self, ctx, body, ret):
        for st in body:
            ret = self._infer_stmt(ctx, st, ret)
        return ret

    def _infer_stmt(self, ctx, st, ret):
        if isinstance(st, ast.Assign):
            t = self._type(ctx, st.value)
            for tgt in st.targets:
                self._infer_target(ctx, tgt, t, st)
        elif isinstance(st, ast.AugAssign):
            if isinstance(st.target, ast.Name):
                t = self._binop_type(ctx, st.op, self._type(ctx, st.target), self._type(ctx, st.value), st)
                self._setvar(ctx, st.target.id, t, st)
        elif isinstance(st, ast.AnnAssign):
            raise self._err(ctx, st, "an annotated assignment")
        elif isinstance(st, ast.If):
            ret = self._infer_block(ctx, st.body, ret)
            ret = self._infer_block(ctx, st.orelse, ret)
        elif isinstance(st, ast.For):
            if isinstance(st.target, ast.Name):
                self._setvar(ctx, st.target.id, I, st)
            ret = self._infer_block(ctx, st.body, ret)
            if st.orelse:
                raise self._err(ctx, st, "for ... else")
        elif isinstance(st, ast.While):
            ret = self._infer_block(ctx, st.body, ret)
            if st.orelse:
                raise self._err(ctx, st, "while ... else")
        elif isinstance(st, ast.Return):
            t = None if st.value is None else self._type(ctx, st.value)
            try:
                ret = unify(ret, t)
            except TypeError:
                raise self._err(ctx, st, f"returns of different types ({ret!r}, {t!r})") from None
        return ret

    def _infer_target(self, ctx, tgt, t, st):
        if isinstance(tgt, ast.Name):
            self._setvar(ctx, tgt.id, t, st)
        elif isinstance(tgt, ast.Tuple):
            if t is None:
                return
            if not isinstance(t, Tup) or len(t) != len(tgt.elts):
                raise self._err(ctx, st, "an unpacking of a value that is not a tuple of that length")
            for e, et in zip(tgt.elts, t):
                self._infer_target(ctx, e, et, st)

    def _setvar(self, ctx, name, t, node):
        if t is None:
            return
        old = ctx.vars.get(name)
        if isinstance(t, Arr) != isinstance(old, Arr) and old is not None:
            raise self._err(ctx, node, f"{name!r} holding an array and a number")
        if old is not None and old != t and U in (old, t):  # numba types each assignment apart
            raise self._err(ctx, node, f"{name!r} holding a uint64 and a value of another type")
        try:
            ctx.vars[name] = unify(old, t)
        except TypeError:
            raise self._err(ctx, node, f"{name!r} holding values of different types") from None

    def _type(self, ctx, node):
        """The type of an expression (None: not known yet)."""
        try:
            return self._expr(ctx, node, infer=True).type
        except _Unknown:
            return None

    def _binop_type(self, ctx, op, a, b, node):
        if a is None or b is None:
            return None
        if a not in (F, I, B, U) or b not in (F, I, B, U):
            raise self._err(ctx, node, "arithmetic on an array or a tuple")
        if isinstance(op, ast.Div):
            return F
        if isinstance(op, (ast.BitAnd, ast.BitOr, ast.BitXor, ast.LShift, ast.RShift)):
            if F in (a, b):
                raise self._err(ctx, node, "a bitwise operation on a float")
            if isinstance(op, (ast.LShift, ast.RShift)):
                return U if a == U else I  # numba: the left operand's type
            return U if a == b == U else I
        if F in (a, b):
            return F
        # numba's integer rule: uint64 with uint64 is uint64, with int64 (or bool) int64
        return U if a == b == U else I

    # ---- statements ----
    def _emit(self, ctx, line):
        ctx.lines.append("    " * ctx.indent + line)

    def _temp(self, ctx, t):
        ctx.temps += 1
        name = f"tmp__{ctx.temps}"
        ctx.tempdecls.append(f"{t} {name} = 0;")
        return name

    def _block(self, ctx, body):
        for k, st in enumerate(body):
            if (
                k == 0
                and isinstance(st, ast.Expr)
                and isinstance(st.value, ast.Constant)
                and isinstance(st.value.value, str)
            ):
                continue  # docstring
            self._stmt(ctx, st)

    def _stmt(self, ctx, st):
        if isinstance(st, ast.Assign):
            value = self._expr(ctx, st.value)
            if len(st.targets) > 1 and value.type in (F, I, B, U):
                tmp = self._temp(ctx, value.type)
                self._emit(ctx, f"{tmp} = {value.code};")
                value = Value(tmp, value.type)
            elif (
                isinstance(value.type, Tup)
                and value.pure
                and (len(st.targets) > 1 or isinstance(st.targets[0], ast.Tuple))
            ):
                value = self._materialise(ctx, value)  # a, b = b, a: all read before any is written
            for tgt in st.targets:
                self._assign(ctx, tgt, value, st)
        elif isinstance(st, ast.AugAssign):
            cur = self._expr(ctx, st.target)
            rhs = self._expr(ctx, st.value)
            res = self._binop(ctx, st.op, cur, rhs, st)
            self._assign(ctx, st.target, res, st)
        elif isinstance(st, ast.If):
            cond = self._cond(ctx, st.test)
            self._emit(ctx, f"if ({cond}) {{")
            ctx.indent += 1
            self._block(ctx, st.body)
            ctx.indent -= 1
            orelse = st.orelse  # an elif is an if nested in the else (its test may need statements)
            if orelse:
                self._emit(ctx, "} else {")
                ctx.indent += 1
                self._block(ctx, orelse)
                ctx.indent -= 1
            self._emit(ctx, "}")
        elif isinstance(st, ast.For):
            self._for(ctx, st)
        elif isinstance(st, ast.While):
            # the test may need statements: while (1) { pre; if (!cond) break; ... }
            mark = len(ctx.lines)
            cond = self._cond(ctx, st.test)
            pre = ctx.lines[mark:]
            del ctx.lines[mark:]
            if pre:
                self._emit(ctx, "for (;;) {")
                ctx.lines += ["    " + line for line in pre]
                self._emit(ctx, f"    if (!({cond})) break;")
            else:
                self._emit(ctx, f"while ({cond}) {{")
            ctx.indent += 1
            self._block(ctx, st.body)
            ctx.indent -= 1
            self._emit(ctx, "}")
        elif isinstance(st, ast.Return):
            self._return(ctx, st)
        elif isinstance(st, ast.Expr):
            if isinstance(st.value, ast.Constant) and isinstance(st.value.value, str):
                return
            if not isinstance(st.value, ast.Call):
                raise self._err(ctx, st, "an expression statement that is not a call")
            v = self._expr(ctx, st.value)
            if v.type in (F, I, B, U):
                self._emit(ctx, f"(void){v.code};")
        elif isinstance(st, ast.Pass):
            pass
        elif isinstance(st, ast.Break):
            self._emit(ctx, "break;")
        elif isinstance(st, ast.Continue):
            self._emit(ctx, "continue;")
        else:
            raise self._err(ctx, st, f"the statement {type(st).__name__}")

    def _materialise(self, ctx, value):
        """A tuple value whose elements are plain names (safe for parallel assignment)."""
        codes = []
        for c, t in zip(value.code, value.type):
            tmp = self._temp(ctx, t)
            self._emit(ctx, f"{tmp} = {c};")
            codes.append(tmp)
        return Value(codes, value.type)

    def _assign(self, ctx, tgt, value, st):
        if isinstance(tgt, ast.Name):
            name = tgt.id
            t = ctx.vars.get(name)
            if isinstance(value.type, Tup):
                if not isinstance(t, Tup):
                    raise self._err(ctx, st, "a tuple assigned to a scalar")
                for k, (c, et) in enumerate(zip(value.code, value.type)):
                    self._emit(ctx, f"{_cvar(name)}__{k} = {_cast(c, et, t[k])};")
            elif isinstance(value.type, Arr):
                if not isinstance(t, Arr) or t.ndim != value.type.ndim or t.elem != value.type.elem:
                    raise self._err(ctx, st, f"arrays of different kinds assigned to {name!r}")
                root = _root_name(st.value)
                if root is not None:
                    ctx.alias[name] = ctx.alias.get(root, root)
                self._emit(ctx, f"{_cvar(name)} = ({t.elem} *){value.code};")
                for k, extent in enumerate(value.shape):
                    self._emit(ctx, f"{_cvar(name)}__n{k} = {extent};")
            else:
                self._emit(ctx, f"{_cvar(name)} = {_cast(value.code, value.type, t)};")
        elif isinstance(tgt, ast.Tuple):
            if not isinstance(value.type, Tup) or len(value.type) != len(tgt.elts):
                raise self._err(ctx, st, "an unpacking of a value that is not a tuple of that length")
            for e, c, t in zip(tgt.elts, value.code, value.type):
                self._assign(ctx, e, Value(c, t), st)
        elif isinstance(tgt, ast.Subscript):
            ref = self._subscript(ctx, tgt, store=True)
            if isinstance(value.type, (Tup, Arr)):
                raise self._err(ctx, st, "a tuple or an array stored in an array element")
            self._emit(ctx, f"{ref.code} = {_cast(value.code, value.type, ref.type)};")
        else:
            raise self._err(ctx, st, f"an assignment to {type(tgt).__name__}")

    def _return(self, ctx, st):
        ret = ctx.fn.ret
        if st.value is None:
            self._emit(ctx, "return;")
            return
        v = self._expr(ctx, st.value)
        if isinstance(ret, Tup):
            if not isinstance(v.type, Tup):
                raise self._err(ctx, st, "a return of a scalar where a tuple is returned elsewhere")
            for k, (c, t) in enumerate(zip(v.code, v.type)):
                self._emit(ctx, f"*ret{k} = {_cast(c, t, ret[k])};")
            self._emit(ctx, "return;")
        elif ret is None:
            self._emit(ctx, "return;")
        else:
            self._emit(ctx, f"return {_cast(v.code, v.type, ret)};")

    def _for(self, ctx, st):
        if not isinstance(st.target, ast.Name):
            raise self._err(ctx, st, "a for loop over a tuple target")
        it = st.iter
        if not (
            isinstance(it, ast.Call)
            and isinstance(it.func, ast.Name)
            and it.func.id == "range"
            and self._lookup(ctx, "range", it) is range
            and not it.keywords
            and 1 <= len(it.args) <= 3
        ):
            raise self._err(ctx, st, "a for loop not over range(...)")
        args = [self._expr(ctx, a) for a in it.args]
        for a in args:
            if a.type not in (I, B):
                raise self._err(ctx, st, "range() of a uint64" if a.type == U else "range() of a float")
        if len(args) == 1:
            start, stop, step = "0", args[0].code, 1
        else:
            start, stop = args[0].code, args[1].code
            step = 1
            if len(args) == 3:
                node = it.args[2]
                const = _const_int(node)
                if const is None or const == 0:
                    raise self._err(ctx, st, "range() with a step that is not a nonzero integer constant")
                step = const
        ctx.loopvars += 1
        k = ctx.loopvars
        lo, hi, i = f"lo__{k}", f"hi__{k}", f"i__{k}"
        ctx.tempdecls += [f"int64_t {lo} = 0;", f"int64_t {hi} = 0;", f"int64_t {i} = 0;"]
        self._emit(ctx, f"{lo} = {start};")
        self._emit(ctx, f"{hi} = {stop};")
        cmp = "<" if step > 0 else ">"
        self._emit(ctx, f"for ({i} = {lo}; {i} {cmp} {hi}; {i} += {c_int(step)}) {{")
        ctx.indent += 1
        self._emit(ctx, f"{_cvar(st.target.id)} = {i};")
        self._block(ctx, st.body)
        ctx.indent -= 1
        self._emit(ctx, "}")

    def _cond(self, ctx, node):
        """The C test of ``if`` or ``while``, without the parentheses that enclose it
        whole (clang's -Wparentheses-equality refuses ``if ((a == b))``)."""
        v = self._expr(ctx, node)
        if v.type == B:
            return _unparenthesised(v.code)
        if v.type in (I, U):
            return f"{v.code} != 0"
        if v.type == F:
            return f"{v.code} != 0.0"
        raise self._err(ctx, node, "a test of an array or a tuple")

    # ---- expressions ----
    def _lookup(self, ctx, name, node):
        if name in ctx.globs:
            return ctx.globs[name]
        import builtins

        if hasattr(builtins, name):
            return getattr(builtins, name)
        raise self._err(ctx, node, f"the unknown name {name!r}")

    def _resolve(self, ctx, node):
        """The Python object a global name or attribute chain stands for (or _LOCAL)."""
        if isinstance(node, ast.Name):
            if node.id in ctx.vars or node.id in ctx.params:
                return _LOCAL
            return self._lookup(ctx, node.id, node)
        if isinstance(node, ast.Attribute):
            base = self._resolve(ctx, node.value)
            if base is _LOCAL:
                return _LOCAL
            try:
                return getattr(base, node.attr)
            except AttributeError:
                raise self._err(ctx, node, f"the unknown attribute {ast.unparse(node)!r}") from None
        return _LOCAL

    def _constant(self, ctx, obj, node):
        if isinstance(obj, bool):
            return Value("1" if obj else "0", B)
        if isinstance(obj, (int, enum.IntEnum)) and not isinstance(obj, bool):
            if 2**63 <= obj < 2**64:  # numba types it as a uint64
                return Value(c_uint(int(obj)), U)
            if not -(2**63) <= obj < 2**63:
                raise self._err(ctx, node, f"the integer {ast.unparse(node)!r} (beyond 64 bits)")
            return Value(c_int(int(obj)), I)
        if isinstance(obj, float):
            return Value(c_float(obj), F)
        try:
            import numpy as np

            if isinstance(obj, np.floating):
                return Value(c_float(float(obj)), F)
            if isinstance(obj, np.unsignedinteger):
                if obj.dtype == np.uint64:
                    return Value(c_uint(int(obj)), U)
                what = f"the global {ast.unparse(node)!r} ({type(obj).__name__}: of the unsigned only uint64)"
                raise self._err(ctx, node, what)
            if isinstance(obj, np.integer):
                return Value(c_int(int(obj)), I)
        except ImportError:  # pragma: no cover
            pass
        raise self._err(ctx, node, f"the global {ast.unparse(node)!r} ({type(obj).__name__})")

    def _expr(self, ctx, node, infer=False) -> Value:
        if isinstance(node, ast.Constant):
            v = node.value
            if isinstance(v, (bool, int, float)):
                return self._constant(ctx, v, node)
            raise self._err(ctx, node, f"the constant {v!r}")
        if isinstance(node, ast.Name):
            if node.id in ctx.vars:
                t = ctx.vars[node.id]
                if t is None:
                    raise _Unknown
                if isinstance(t, Tup):
                    return Value([f"{_cvar(node.id)}__{k}" for k in range(len(t))], t)
                if isinstance(t, Arr):
                    return Value(_cvar(node.id), t, [f"{_cvar(node.id)}__n{k}" for k in range(t.ndim)])
                return Value(_cvar(node.id), t)
            if infer and self._assigned_later(ctx, node.id):
                raise _Unknown
            obj = self._lookup(ctx, node.id, node)
            return self._constant(ctx, obj, node)
        if isinstance(node, ast.Attribute):
            obj = self._resolve(ctx, node)
            if obj is _LOCAL:
                raise self._err(ctx, node, f"the attribute {ast.unparse(node)!r}")
            if isinstance(obj, pytypes.ModuleType) or (callable(obj) and not isinstance(obj, enum.Enum)):
                raise self._err(ctx, node, f"{ast.unparse(node)!r} used as a value")
            return self._constant(ctx, obj, node)
        if isinstance(node, ast.BinOp):
            a = self._expr(ctx, node.left, infer)
            b = self._expr(ctx, node.right, infer)
            return self._binop(ctx, node.op, a, b, node)
        if isinstance(node, ast.UnaryOp):
            a = self._expr(ctx, node.operand, infer)
            if isinstance(node.op, ast.USub):
                self._scalar(ctx, a, node)
                return Value(f"(-{a.code})", I if a.type == B else a.type)
            if isinstance(node.op, ast.UAdd):
                self._scalar(ctx, a, node)
                return Value(f"(+{a.code})", I if a.type == B else a.type)
            if isinstance(node.op, ast.Not):
                return Value(f"(!{self._truth(ctx, a, node)})", B)
            if isinstance(node.op, ast.Invert) and a.type in (I, U):
                return Value(f"(~{a.code})", a.type)
            raise self._err(ctx, node, f"the operator {type(node.op).__name__}")
        if isinstance(node, ast.BoolOp):
            op = " && " if isinstance(node.op, ast.And) else " || "
            parts = [self._truth(ctx, self._expr(ctx, v, infer), v) for v in node.values]
            return Value("(" + op.join(parts) + ")", B)
        if isinstance(node, ast.Compare):
            return self._compare(ctx, node, infer)
        if isinstance(node, ast.IfExp):
            c = self._truth(ctx, self._expr(ctx, node.test, infer), node.test)
            a = self._expr(ctx, node.body, infer)
            b = self._expr(ctx, node.orelse, infer)
            self._scalar(ctx, a, node)
            self._scalar(ctx, b, node)
            t = unify(a.type, b.type)
            return Value(f"({c} ? {_cast(a.code, a.type, t)} : {_cast(b.code, b.type, t)})", t)
        if isinstance(node, ast.Tuple):
            vals = [self._expr(ctx, e, infer) for e in node.elts]
            for v in vals:
                self._scalar(ctx, v, node)
            return Value([v.code for v in vals], Tup(v.type for v in vals))
        if isinstance(node, ast.Subscript):
            return self._subscript(ctx, node, infer=infer)
        if isinstance(node, ast.Call):
            return self._call(ctx, node, infer)
        raise self._err(ctx, node, f"the expression {type(node).__name__}")

    def _assigned_later(self, ctx, name):
        if ctx.stored is None:
            ctx.stored = {
                n.id for n in ast.walk(ctx.tree) if isinstance(n, ast.Name) and isinstance(n.ctx, ast.Store)
            }
        return name in ctx.stored

    def _scalar(self, ctx, v, node):
        if v.type not in (F, I, B, U):
            raise self._err(ctx, node, "an array or a tuple where a number is needed")

    def _truth(self, ctx, v, node):
        if v.type == B:
            return v.code
        if v.type in (I, U):
            return f"({v.code} != 0)"
        if v.type == F:
            return f"({v.code} != 0.0)"
        raise self._err(ctx, node, "the truth of an array or a tuple")

    def _binop(self, ctx, op, a, b, node):
        self._scalar(ctx, a, node)
        self._scalar(ctx, b, node)
        t = self._binop_type(ctx, op, a.type, b.type, node)
        if isinstance(op, ast.Pow) and U in (a.type, b.type):
            raise self._err(ctx, node, "** on a uint64")
        if isinstance(op, ast.Pow):
            e = _const_int_value(b)
            if b.type in (I, B) and e is not None and abs(e) <= 64:
                return self._powi(ctx, a, e, node)
            if b.type in (I, B) and a.type == F:
                self.helpers.add("powi")
                return Value(f"wmr__powi({a.code}, {b.code})", F)
            raise self._err(ctx, node, "** with a float or a non-constant exponent (use pmath.pow)")
        if isinstance(op, ast.Mod) and t == F:  # Python's (and numba's) float modulo, exact
            self.helpers.add("fmod")
            return Value(f"wmr__fmod({_cast(a.code, a.type, F)}, {_cast(b.code, b.type, F)})", F)
        if isinstance(op, (ast.FloorDiv, ast.Mod)) and U in (a.type, b.type) and t != F:
            name = ("floordiv" if isinstance(op, ast.FloorDiv) else "mod") + ("u" if t == U else "")
            self.helpers.add(name)  # uint64 with int64: both as int64, numba's signed // and %
            return Value(f"wmr__{name}({_cast(a.code, a.type, t)}, {_cast(b.code, b.type, t)})", t)
        if isinstance(op, (ast.FloorDiv, ast.Mod)):
            if t != I:
                raise self._err(ctx, node, f"{'//' if isinstance(op, ast.FloorDiv) else '%'} on floats")
            name = "floordiv" if isinstance(op, ast.FloorDiv) else "mod"
            self.helpers.add(name)
            return Value(f"wmr__{name}({a.code}, {b.code})", I)
        if isinstance(op, ast.Div):
            return Value(f"({_cast(a.code, a.type, F)} / {_cast(b.code, b.type, F)})", F)
        sym = {
            ast.Add: "+",
            ast.Sub: "-",
            ast.Mult: "*",
            ast.BitAnd: "&",
            ast.BitOr: "|",
            ast.BitXor: "^",
            ast.LShift: "<<",
            ast.RShift: ">>",
        }.get(type(op))
        if sym is None:
            raise self._err(ctx, node, f"the operator {type(op).__name__}")
        if t == U and sym in ("<<", ">>"):
            # LLVM's (and C's) shift by 64 or more is undefined; x86's takes the count mod 64
            k = _const_uint_value(b)
            fixed = b.type == B or (k is not None and 0 <= k < 64)
            amount = b.code if fixed else f"({_cast(b.code, b.type, U)} & 63u)"
            return Value(f"({a.code} {sym} {amount})", U)
        if t == I and U in (a.type, b.type) and sym in ("+", "-", "*"):
            # numba: both as int64, wrapping (in C on the unsigned bits, signed overflow being undefined)
            return Value(f"((int64_t)({_cast(a.code, a.type, U)} {sym} {_cast(b.code, b.type, U)}))", I)
        return Value(f"({_cast(a.code, a.type, t)} {sym} {_cast(b.code, b.type, t)})", t)

    def _powi(self, ctx, a, e, node):
        # numba's static_power_impl: res = 1; while e: if e & 1: res *= val; e >>= 1; val *= val
        if a.type != F and e < 0:
            raise self._err(ctx, node, "an integer to a negative power")
        invert = e < 0
        e = abs(e)
        base = a.code
        if not a.pure or not _simple(base):
            tmp = self._temp(ctx, a.type)
            self._emit(ctx, f"{tmp} = {base};")
            base = tmp
        one = "1.0" if a.type == F else "1"
        res = one
        val = base
        while e:
            if e & 1:
                res = f"({res} * {val})" if res != one else (f"({one} * {val})" if a.type == F else val)
            e >>= 1
            if e:
                val = f"({val} * {val})"
        if invert:
            res = f"(1.0 / {res})"
        return Value(res, a.type)

    def _compare(self, ctx, node, infer):
        vals = [self._expr(ctx, node.left, infer)] + [self._expr(ctx, c, infer) for c in node.comparators]
        parts = []
        for k, op in enumerate(node.ops):
            a, b = vals[k], vals[k + 1]
            self._scalar(ctx, a, node)
            self._scalar(ctx, b, node)
            sym = {ast.Lt: "<", ast.LtE: "<=", ast.Gt: ">", ast.GtE: ">=", ast.Eq: "==", ast.NotEq: "!="}.get(
                type(op)
            )
            if sym is None:
                raise self._err(ctx, node, f"the comparison {type(op).__name__}")
            t = unify(a.type, b.type)
            if t == B:
                t = I
            parts.append(f"({_cast(a.code, a.type, t)} {sym} {_cast(b.code, b.type, t)})")
        return Value(parts[0] if len(parts) == 1 else "(" + " && ".join(parts) + ")", B)

    def _subscript(self, ctx, node, store=False, infer=False):
        sl = node.slice
        # a.shape[k]
        if isinstance(node.value, ast.Attribute) and node.value.attr == "shape":
            base = self._expr(ctx, node.value.value, infer)
            if not isinstance(base.type, Arr):
                raise self._err(ctx, node, "shape of a non-array")
            k = _const_int(sl)
            if k is None or not -base.type.ndim <= k < base.type.ndim:
                raise self._err(ctx, node, "shape[...] with an index that is not a constant in range")
            return Value(base.shape[k % base.type.ndim], I)
        table = self._global_tuple(ctx, node.value)
        if table is not None and self._static_index(ctx, sl) is None:
            return self._table_lookup(ctx, node, table, infer)
        base = self._expr(ctx, node.value, infer)
        if isinstance(base.type, Tup):
            k = self._static_index(ctx, sl)
            if k is None or not -len(base.type) <= k < len(base.type):
                raise self._err(ctx, node, "a tuple index that is not a constant in range")
            if store:
                raise self._err(ctx, node, "an assignment to a tuple element")
            return Value(base.code[k], base.type[k])
        if not isinstance(base.type, Arr):
            raise self._err(ctx, node, "indexing of a number")
        idx = list(sl.elts) if isinstance(sl, ast.Tuple) else [sl]
        if any(isinstance(i, ast.Slice) for i in idx):
            if store:
                raise self._err(ctx, node, "an assignment to a slice")
            return self._slice(ctx, node, base, idx, infer)
        if len(idx) > base.type.ndim or (store and len(idx) != base.type.ndim):
            raise self._err(ctx, node, f"{len(idx)} indices of a {base.type.ndim}-d array")
        if store and isinstance(node.value, ast.Name):
            ctx.fn.written.add(ctx.alias.get(node.value.id, node.value.id))
        codes = []
        for k, i in enumerate(idx):
            v = self._expr(ctx, i, infer)
            if v.type == U:
                v = Value(_cast(v.code, U, I), I)
            if v.type not in (I, B):
                raise self._err(ctx, node, "an array index that is not an integer")
            c = _const_int_value(v)
            if c is not None and c < 0:
                codes.append(f"({base.shape[k]} - {-c})")
            else:
                codes.append(v.code)
        flat = codes[0]
        for k in range(1, len(codes)):
            flat = f"({flat}) * {base.shape[k]} + {codes[k]}"
        rest = base.shape[len(codes) :]
        if rest:  # a[i] of a 2-d array, a[i, j] of a 3-d one: a pointer to that row, C order
            for extent in rest:
                flat = f"({flat}) * {extent}"
            return Value(f"({base.code} + {flat})", Arr((len(rest), *base.type[1:])), list(rest))
        return Value(f"{base.code}[{flat}]", base.type.elem)

    def _slice(self, ctx, node, base, idx, infer):
        # only a leading [lo:hi] on the first axis
        if len(idx) != 1:
            raise self._err(ctx, node, "a slice on more than the first axis")
        s = idx[0]
        if s.step is not None or s.lower is None or s.upper is None:
            raise self._err(ctx, node, "a slice without both bounds, or with a step")
        lo = self._expr(ctx, s.lower, infer)
        hi = self._expr(ctx, s.upper, infer)
        if lo.type not in (I, B) or hi.type not in (I, B):
            raise self._err(ctx, node, "a slice with float or uint64 bounds")
        stride = " * ".join(base.shape[1:]) if base.type.ndim > 1 else None
        off = f"({lo.code}) * {stride}" if stride else lo.code
        shape = [f"(({hi.code}) - ({lo.code}))", *list(base.shape[1:])]
        return Value(f"({base.code} + {off})", base.type, shape)

    def _global_tuple(self, ctx, node):
        """The module-level tuple of numbers ``node`` names (None: not one)."""
        if not isinstance(node, (ast.Name, ast.Attribute)):
            return None
        obj = self._resolve(ctx, node)
        if isinstance(obj, tuple) and obj and all(isinstance(v, (int, float)) for v in obj):
            return obj
        return None

    def _table_lookup(self, ctx, node, table, infer):
        """``T[i]`` of a module-level tuple ``T`` of numbers at a run-time index:
        a constant array local to the function (numba unifies the elements' type)."""
        t = F if any(isinstance(v, float) for v in table) else I
        i = self._expr(ctx, node.slice, infer)
        if i.type not in (I, B):
            raise self._err(ctx, node, "a tuple index that is not an integer")
        items = ", ".join(c_float(v) if t == F else c_int(v) for v in table)
        name = f"{_cvar(ast.unparse(node.value).replace('.', '_'))}__table"
        decl = f"static const {t} {name}[{len(table)}] = {{{items}}};"
        if decl not in ctx.arrays:
            ctx.arrays.append(decl)
        return Value(f"{name}[{i.code}]", t)

    def _static_index(self, ctx, node):
        if isinstance(node, ast.Constant) and isinstance(node.value, int):
            return node.value
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
            k = self._static_index(ctx, node.operand)
            return None if k is None else -k
        obj = self._resolve(ctx, node) if isinstance(node, (ast.Name, ast.Attribute)) else _LOCAL
        if obj is not _LOCAL and isinstance(obj, int) and not isinstance(obj, bool):
            return int(obj)
        return None

    # ---- calls ----
    def _call(self, ctx, node, infer):
        if node.keywords:
            raise self._err(ctx, node, "a call with keyword arguments")
        obj = self._resolve(ctx, node.func)
        if obj is _LOCAL:
            raise self._err(ctx, node, f"a call of {ast.unparse(node.func)!r}")
        args = node.args
        if any(isinstance(a, ast.Starred) for a in args):
            raise self._err(ctx, node, "a call with *args")
        form = getattr(obj, "__dict__", {}).get("c_form")  # not getattr: a LazyKernel would compile
        if form is not None:
            return self._intrinsic(ctx, node, form, infer)
        import builtins

        if obj is builtins.abs:
            a = self._expr(ctx, args[0], infer)
            self._scalar(ctx, a, node)
            if a.type == F:
                return Value(f"fabs({a.code})", F)
            if a.type == U:
                return Value(a.code, U)
            self.helpers.add("absi")
            return Value(f"wmr__absi({a.code})", I)
        if obj in (builtins.min, builtins.max):
            vals = [self._expr(ctx, a, infer) for a in args]
            if len(vals) < 2:
                raise self._err(ctx, node, "min/max of one argument")
            for v in vals:
                self._scalar(ctx, v, node)
            acc = vals[0]
            for v in vals[1:]:  # Python's (and numba's): v replaces acc if v < acc (min)
                t = unify(acc.type, v.type)
                if t == B:
                    t = I
                name = ("min" if obj is builtins.min else "max") + {F: "f", U: "u"}.get(t, "i")
                self.helpers.add(name)
                acc = Value(f"wmr__{name}({_cast(acc.code, acc.type, t)}, {_cast(v.code, v.type, t)})", t)
            return acc
        if obj is builtins.float:
            a = self._expr(ctx, args[0], infer)
            self._scalar(ctx, a, node)
            return Value(_cast(a.code, a.type, F), F)
        if obj is builtins.int:
            a = self._expr(ctx, args[0], infer)
            self._scalar(ctx, a, node)
            if a.type == F:
                self.helpers.add("toint")
                return Value(f"wmr__toint({a.code})", I)
            if a.type == U:  # numba: int() of a uint64 is that uint64
                return Value(a.code, U)
            return Value(a.code, I)
        if obj is builtins.round:
            if len(args) != 1:
                raise self._err(ctx, node, "round() with ndigits")
            a = self._expr(ctx, args[0], infer)
            self._scalar(ctx, a, node)
            if a.type not in (F, U):  # numba rounds a uint64 as a float64
                return Value(a.code, I)
            self.helpers.add("toint")
            return Value(f"wmr__toint(nearbyint({_cast(a.code, a.type, F)}))", I)  # llvm.rint, half to even
        if obj is builtins.len:
            a = self._expr(ctx, args[0], infer)
            if not isinstance(a.type, Arr):
                raise self._err(ctx, node, "len() of a non-array")
            return Value(a.shape[0], I)
        if any(obj is v for v in vars(math).values()) and callable(obj):
            return self._math(ctx, node, obj, args, infer)
        cast = _numpy_scalar(obj)
        if cast is not None:
            return self._numpy_cast(ctx, node, cast, args, infer)
        py = _py_func(obj)
        if py is None:
            raise self._err(ctx, node, f"a call of {ast.unparse(node.func)!r}")
        vals = [self._expr(ctx, a, infer) for a in args]
        types_ = []
        for v in vals:
            if v.type is None:
                raise _Unknown
            types_.append(v.type)
        callee = self.function(obj, types_)
        if infer:
            ret = callee.ret
            if isinstance(ret, Tup):
                return Value(["0"] * len(ret), ret, pure=False)
            return Value("0", ret, pure=False)
        cargs = []
        tree = _parse(callee.py)[0]
        pnames = [a.arg for a in tree.args.args]
        for v, pn, a in zip(vals, pnames, args):
            if isinstance(v.type, Arr):
                if pn in callee.written:
                    root = _root_name(a)
                    if root is not None:
                        ctx.fn.written.add(ctx.alias.get(root, root))
                cargs.append(v.code)
                cargs += list(v.shape)
            elif isinstance(v.type, Tup):
                cargs += list(v.code)
            else:
                cargs.append(v.code)
        ret = callee.ret
        if isinstance(ret, Tup):
            tmps = [self._temp(ctx, t) for t in ret]
            cargs += [f"&{t}" for t in tmps]
            self._emit(ctx, f"{callee.cname}({', '.join(cargs)});")
            return Value(tmps, ret, pure=False)
        call = f"{callee.cname}({', '.join(cargs)})"
        if ret is None:
            self._emit(ctx, f"{call};")
            return Value("", None)
        return Value(call, ret, pure=False)

    def _intrinsic(self, ctx, node, form, infer):
        """A numba intrinsic that declares its C form (its ``c_form`` attribute):
        ``("stack", n)``, an array of n doubles on the stack; ``("view", layout)``,
        ``view(a, off, rows, cols)``, a (rows, cols) array on the data of ``a``
        from element ``off`` (F layout only with one row, where it is C's too)."""
        if form[0] == "stack" and not node.args:
            name = f"stack__{len(ctx.arrays)}"
            ctx.arrays.append(f"double {name}[{int(form[1])}];")
            return Value(name, arr(1), [c_int(form[1])])
        if form[0] == "view" and len(node.args) == 4:
            a, off, rows, cols = (self._expr(ctx, x, infer) for x in node.args)
            if not isinstance(a.type, Arr) or a.type.ndim != 1:
                raise self._err(ctx, node, "a view of an array that is not 1-d")
            if form[1] != "C" and _const_int_value(rows) != 1:
                raise self._err(ctx, node, "an F-layout view of more than one row")
            return Value(f"({a.code} + {off.code})", arr(2, a.type.elem), [rows.code, cols.code])
        raise self._err(ctx, node, f"the intrinsic {ast.unparse(node.func)!r}")

    def entry(self, f: Function, name: str) -> str:
        """An exported C function ``name`` with the parameters of ``f``, calling it."""
        params = self._cparams(f)
        names = [p.split()[-1].lstrip("*") for p in params]
        return f"void {name}({', '.join(params) or 'void'})\n{{\n    {f.cname}({', '.join(names)});\n}}\n"

    def _numpy_cast(self, ctx, node, to, args, infer):
        """``np.uint64(x)``, ``np.int64(x)``, ``np.float64(x)``: numba's casts."""
        name = {U: "np.uint64", I: "np.int64", F: "np.float64"}[to]
        if len(args) != 1:
            raise self._err(ctx, node, f"{name}() of {len(args)} arguments")
        a = self._expr(ctx, args[0], infer)
        if a.type not in (F, I, B, U):
            raise self._err(ctx, node, f"{name}() of an array or a tuple")
        if a.type == to:
            return a
        if to == U:
            k = _const_int_value(a)
            if k is not None:
                return Value(c_uint(k % 2**64), U)  # the bits of the int64
            if a.type == F:  # fptoui
                self.helpers.update(("toint", "touint"))
                return Value(f"wmr__touint({a.code})", U, pure=a.pure)
        if to == I and a.type == F:  # fptosi
            self.helpers.add("toint")
            return Value(f"wmr__toint({a.code})", I, pure=a.pure)
        return Value(_cast(a.code, a.type, to), to, pure=a.pure)

    def _math(self, ctx, node, obj, args, infer):
        name = obj.__name__
        vals = [self._expr(ctx, a, infer) for a in args]
        for v in vals:
            self._scalar(ctx, v, node)
        no_uint = ("floor", "ceil", "trunc") if vals and vals[0].type == U else ()
        if name in no_uint or (name == "ldexp" and len(vals) > 1 and vals[1].type == U):
            # numba has no math.floor etc. of a uint64 (elsewhere a uint64 is converted to float64)
            raise self._err(ctx, node, f"math.{name} of a uint64 (convert it with float() first)")
        fa = [_cast(v.code, v.type, F) for v in vals]
        if name in ("floor", "ceil", "trunc"):
            self.helpers.add("toint")
            return Value(f"wmr__toint({name}({fa[0]}))", I)  # numba: an int64
        if name == "ldexp":
            self.helpers.add("ldexp")
            return Value(f"wmr__ldexp({fa[0]}, {vals[1].code})", F)
        if name == "frexp":
            self.helpers.add("frexp")
            m, e = self._temp(ctx, F), self._temp(ctx, I)
            if not infer:
                self._emit(ctx, f"wmr__frexp({fa[0]}, &{m}, &{e});")
            return Value([m, e], Tup((F, I)))
        if name in ("isnan", "isinf", "isfinite"):
            return Value(f"({name}({fa[0]}) != 0)", B)
        if name in _EXACT_MATH:
            return Value(f"{_EXACT_MATH[name]}({', '.join(fa)})", F)
        if name in _LIBM:
            if not self.libm:
                raise self._err(
                    ctx,
                    node,
                    f"math.{name} (libm: its bits depend on the C library "
                    "and the CPU; use wmrtrack.compile.pmath.{name})".replace("{name}", name),
                )
            return Value(f"{name}({', '.join(fa)})", F)
        raise self._err(ctx, node, f"math.{name}")


class _Unknown(Exception):
    pass


_LOCAL = object()

_HELPERS = {
    "absi": "static int64_t wmr__absi(int64_t a) { return a < 0 ? -a : a; }",
    "minf": "static double wmr__minf(double a, double b) { return b < a ? b : a; }",
    "maxf": "static double wmr__maxf(double a, double b) { return b > a ? b : a; }",
    "mini": "static int64_t wmr__mini(int64_t a, int64_t b) { return b < a ? b : a; }",
    "maxi": "static int64_t wmr__maxi(int64_t a, int64_t b) { return b > a ? b : a; }",
    "minu": "static uint64_t wmr__minu(uint64_t a, uint64_t b) { return b < a ? b : a; }",
    "maxu": "static uint64_t wmr__maxu(uint64_t a, uint64_t b) { return b > a ? b : a; }",
    "floordivu": "static uint64_t wmr__floordivu(uint64_t a, uint64_t b) { return b ? a / b : 0; }",
    "modu": "static uint64_t wmr__modu(uint64_t a, uint64_t b) { return b ? a % b : 0; }",
    "floordiv": (
        "static int64_t wmr__floordiv(int64_t a, int64_t b)\n{\n"
        '    int64_t q;\n    if (b == 0) return 0; /* numba\'s error model "numpy" */\n'
        "    q = a / b;\n    if ((a % b != 0) && ((a < 0) != (b < 0))) q -= 1;\n"
        "    return q;\n}"
    ),
    "mod": (
        "static int64_t wmr__mod(int64_t a, int64_t b)\n{\n"
        "    int64_t r;\n    if (b == 0) return 0;\n    r = a % b;\n"
        "    if (r != 0 && ((r < 0) != (b < 0))) r += b;\n    return r;\n}"
    ),
    "fmod": (
        "/* x % y on floats as Python and numba compute it: fmod (exact), then the\n"
        "   sign of y, and a zero result signed as y */\n"
        "static double wmr__fmod(double x, double y)\n{\n"
        "    double m = fmod(x, y);\n"
        "    if (m != 0.0) {\n        if ((y < 0.0) != (m < 0.0)) m = m + y;\n    } else {\n"
        "        m = copysign(0.0, y);\n    }\n    return m;\n}"
    ),
    "toint": (
        "/* double -> int64 as numba's fptosi runs on x86-64 (out of range or NaN: INT64_MIN) */\n"
        "static int64_t wmr__toint(double x)\n{\n"
        "    if (!(x >= -9223372036854775808.0 && x < 9223372036854775808.0)) "
        "return INT64_MIN;\n    return (int64_t)x;\n}"
    ),
    "touint": (
        "/* double -> uint64 as numba's fptoui runs on x86-64 without AVX-512 (LLVM's\n"
        "   lowering): in [0, 2^64) the value truncated, otherwise the bits of\n"
        "   cvttsd2si(x) | (cvttsd2si(x - 2^63) & the sign of the first) */\n"
        "static uint64_t wmr__touint(double x)\n{\n"
        "    uint64_t a = (uint64_t)wmr__toint(x);\n"
        "    uint64_t b = (uint64_t)wmr__toint(x - 9223372036854775808.0);\n"
        "    return a | (b & ((uint64_t)0 - (a >> 63)));\n}"
    ),
    "powi": (
        "static double wmr__powi(double x, int64_t n)\n{\n"
        "    double r = 1.0;\n    int inv = n < 0;\n    uint64_t e = inv ? (uint64_t)0 - (uint64_t)n "
        ": (uint64_t)n;\n    while (e) {\n        if (e & 1u) r = r * x;\n        e >>= 1;\n"
        "        x = x * x;\n    }\n    return inv ? 1.0 / r : r;\n}"
    ),
    "ldexp": (
        "static double wmr__ldexp(double x, int64_t n)\n{\n"
        "    if (n > 100000) n = 100000;\n    if (n < -100000) n = -100000;\n"
        "    return ldexp(x, (int)n);\n}"
    ),
    "frexp": (
        "static void wmr__frexp(double x, double *m, int64_t *e)\n{\n"
        "    int k = 0;\n    *m = frexp(x, &k);\n    *e = k;\n}"
    ),
}


def _wrap(head, items, sep, end, width=100):
    """C lines of ``head`` + items joined by ``sep``, wrapped, each ended by ``end``."""
    lines, cur = [], []
    for it in items:
        if cur and len("    " + head + sep.join([*cur, it]) + end) > width:
            lines.append("    " + head + sep.join(cur) + end)
            cur = []
        cur.append(it)
    if cur:
        lines.append("    " + head + sep.join(cur) + end)
    return lines


def _unparenthesised(code: str) -> str:
    """``code`` without one pair of parentheses enclosing all of it (``(a == b)`` ->
    ``a == b``; ``(a) == (b)`` stays)."""
    if not (code.startswith("(") and code.endswith(")")):
        return code
    depth = 0
    for i, ch in enumerate(code):
        depth += (ch == "(") - (ch == ")")
        if depth == 0:
            return code[1:-1] if i == len(code) - 1 else code
    return code


def _simple(code: str) -> bool:
    return code.replace("_", "").isalnum()


def _root_name(node):
    """The name an array expression reads its data from (``a`` of ``a[i]``, ``view(a, ...)``)."""
    while True:
        if isinstance(node, ast.Name):
            return node.id
        if isinstance(node, ast.Subscript):
            node = node.value
        elif isinstance(node, ast.Call) and node.args:
            node = node.args[0]
        else:
            return None


def _const_int(node):
    if isinstance(node, ast.Constant) and isinstance(node.value, int) and not isinstance(node.value, bool):
        return node.value
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
        k = _const_int(node.operand)
        return None if k is None else -k
    return None


def _const_int_value(v: Value):
    if v.type not in (I, B) or not isinstance(v.code, str):
        return None
    s = v.code.strip("()")
    try:
        return int(s)
    except ValueError:
        return None


def _const_uint_value(v: Value):
    """The value of an integer constant of type I, B or U (None: not a constant)."""
    if v.type == U and isinstance(v.code, str) and v.code.startswith("UINT64_C(") and v.code.endswith(")"):
        return int(v.code[len("UINT64_C(") : -1], 0)
    return _const_int_value(v)


def _cast(code, frm, to):
    if frm == to or to is None:
        return code
    if to == F:
        return f"((double){code})"  # from uint64: uitofp, both round to nearest
    if to == I:
        return f"((int64_t){code})"
    if to == U:
        return f"((uint64_t){code})"  # from double only in range (np.uint64() calls wmr__touint)
    return code


def _numpy_scalar(obj):
    """The type numba's ``np.uint64`` / ``np.int64`` / ``np.float64`` call casts to (None: not one)."""
    try:
        import numpy as np
    except ImportError:  # pragma: no cover
        return None
    return {np.uint64: U, np.int64: I, np.float64: F}.get(obj) if isinstance(obj, type) else None


def _cvar(name: str) -> str:
    if name in _C_KEYWORDS or name.startswith("tmp__") or "__" in name:
        return f"{name}_py"
    return name


def _tname(t):
    if isinstance(t, Arr):
        return f"array{t.ndim}d"
    return {F: "float", I: "int", B: "bool", U: "uint64"}.get(t, repr(t))


_GENERATED = {
    "kernel": "the kernel template wmrtrack/engine/kernel.py",
    "controller": "the update template of wmrtrack/runtime/compiled.py",
    "reference": "the path's derivative code (wmrtrack/reference/compiled.py)",
}


def _where(py, filename, firstline) -> str:
    """Where a function comes from, stable across caches (generated modules by their template)."""
    mod = py.__module__ or ""
    parts = mod.split("_")
    if mod.startswith("wmrtrack_") and len(parts) >= 3 and parts[1] in _GENERATED:
        return f"{py.__qualname__}, generated from {_GENERATED[parts[1]]}"
    return f"{mod}.{py.__qualname__} ({_short(filename)}:{firstline})"


def _short(filename: str) -> str:
    parts = filename.replace("\\", "/").split("/")
    if "wmrtrack" in parts:
        return "/".join(parts[len(parts) - 1 - parts[::-1].index("wmrtrack") :])
    return parts[-1]


def _py_func(fn):
    """The plain Python function of a function, numba dispatcher or LazyKernel (None otherwise)."""
    from wmrtrack.jit import LazyKernel

    if isinstance(fn, LazyKernel):
        return _py_func(fn.py_func)
    py = getattr(fn, "py_func", None)
    if py is not None and isinstance(py, pytypes.FunctionType):
        return py
    if isinstance(fn, pytypes.FunctionType):
        return fn
    return None


_PARSED = {}


def _parse(py):
    """(the FunctionDef, file name, first line) of a Python function."""
    hit = _PARSED.get(py)
    if hit is not None:
        return hit
    try:
        lines, first = inspect.getsourcelines(py)
        filename = inspect.getsourcefile(py) or "?"
    except (OSError, TypeError):
        raise ExportError(
            f"{py.__module__}.{py.__qualname__}: cannot export a function whose source cannot be read"
        ) from None
    src = textwrap.dedent("".join(lines))
    mod = ast.parse(src)
    fn = mod.body[0]
    if not isinstance(fn, ast.FunctionDef):
        raise ExportError(f"{filename}:{first}: cannot export {py.__qualname__} (not a def)")
    # decorator lines come before the def: line numbers are relative to `first`
    _PARSED[py] = (fn, filename, first)
    return _PARSED[py]
