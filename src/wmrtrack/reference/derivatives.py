"""The derivative code of a path, made by sympy once and kept on disk.

A parametric path's x(t), y(t) and their first three derivatives are
evaluated by one NumPy function that sympy writes (``lambdify`` with common
subexpressions).  Differentiating costs milliseconds, but importing sympy
costs about 0.3 s, so the function's source is kept in the kernel cache
folder (:func:`wmrtrack.compile.cache.writable_kernel_dir`, emptied by
``wmrtrack cache clear``), one small JSON file per path, named by a digest
of the path's description (its expression strings and numbers), the
wmrtrack version and the source files of :mod:`wmrtrack.reference`.  A
path seen before is then evaluated without importing sympy.  So are the
facts a scenario's validation asks of an expression (it parses, it has
three continuous derivatives): :func:`known`, :func:`remember`.

A file is trusted only as far as it is checked: it must name its own path
(key) and hold a digest of its contents, and the source must be a single
function of ``t`` made of arithmetic, NumPy's elementary functions and
local names (checked on its syntax tree, :func:`screen`) before it is run,
with nothing but those functions in its namespace.  A file that fails any
of these is ignored and written again; a source sympy writes that would
not pass is used as sympy made it, and not kept.

The paper's path (``[reference]``'s default) ships with the package
(:data:`SHIPPED`, checked against sympy by the tests), so the paper's
scenarios need no sympy even on a fresh machine.
"""

from __future__ import annotations

import ast
import functools
import hashlib
import json
import math
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

FORMAT = 1
"""The version of the file layout (part of every digest)."""

_NUMPY_NAMES = (
    "sin",
    "cos",
    "tan",
    "exp",
    "log",
    "sqrt",
    "sinh",
    "cosh",
    "tanh",
    "arctan",
    "arcsin",
    "arccos",
    "abs",
    "absolute",
    "sign",
    "pi",
    "e",
)
"""The NumPy functions and constants generated code may use (what sympy's
NumPy printer writes for :data:`wmrtrack.reference.expressions.FUNCTIONS`)."""

_NODES = (
    ast.Module,
    ast.FunctionDef,
    ast.arguments,
    ast.arg,
    ast.Assign,
    ast.Return,
    ast.List,
    ast.Tuple,
    ast.Name,
    ast.Load,
    ast.Store,
    ast.Constant,
    ast.BinOp,
    ast.UnaryOp,
    ast.Call,
    ast.Add,
    ast.Sub,
    ast.Mult,
    ast.Div,
    ast.Pow,
    ast.USub,
    ast.UAdd,
)

FUNCTION_NAME = "_lambdifygenerated"

_MEMO: dict = {}

PAPER_PATH = "sin(0.5*x) + 0.5*x + 1"
"""y = g(x) of the paper's reference (Eq 4), the default of ``[reference] g``."""

SHIPPED: dict[tuple[Any, ...], Any] = {
    ("path", "x", PAPER_PATH): True,
    ("derivatives", "graph", PAPER_PATH, 1.0, 0.0): (
        "def _lambdifygenerated(t):\n"
        "    x0 = 0.5*t\n"
        "    x1 = sin(x0)\n"
        "    x2 = cos(x0)\n"
        "    return [1.0*t, 1.00000000000000, 0, 0, x0 + x1 + 1, 0.5*x2 + 0.5, -0.25*x1, -0.125*x2]\n"
    ),
}
"""Entries known without sympy: the paper's path at speed 1 from x = 0
(what sympy writes for it; ``tests/test_cold_start.py`` regenerates them)."""


@functools.cache
def _sources_digest() -> str:
    """The wmrtrack version and a digest of the source files of :mod:`wmrtrack.reference`."""
    from wmrtrack.provenance import __version__

    h = hashlib.sha256(__version__.encode() + b"\0")
    for path in sorted(Path(__file__).parent.glob("*.py")):
        h.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()


def _folder() -> Path:
    from wmrtrack.compile.cache import writable_kernel_dir

    return writable_kernel_dir()


def _normal(key) -> list:
    """``key`` as JSON writes it back (tuples become lists, floats by repr)."""
    return json.loads(json.dumps(key))


def _file(key) -> Path:
    text = json.dumps([FORMAT, _sources_digest(), _normal(key)])
    return _folder() / f"path_{hashlib.sha256(text.encode()).hexdigest()[:24]}.json"


def _content_digest(key, value) -> str:
    return hashlib.sha256(json.dumps([_normal(key), value], sort_keys=True).encode()).hexdigest()


def _read(key):
    """The value stored for ``key`` (:data:`SHIPPED`, else its file), or None
    when missing or not as written."""
    if key in SHIPPED:
        return SHIPPED[key]
    path = _file(key)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        if (
            isinstance(data, dict)
            and data.get("key") == _normal(key)
            and data.get("digest") == _content_digest(key, data.get("value"))
        ):
            return data["value"]
    except FileNotFoundError:
        return None
    except (OSError, ValueError, TypeError, AttributeError):
        pass
    if path.exists():  # its name holds the digest of its key: damaged, or not ours
        print(f"wmrtrack: warning: the cache file {path} is damaged; computing it again", file=sys.stderr)
    return None


def _write(key, value) -> None:
    """Store ``value`` for ``key`` (whole or not at all; a folder that cannot
    be written only costs the next process the work again)."""
    try:
        path = _file(key)
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        data = {"key": _normal(key), "value": value, "digest": _content_digest(key, value)}
        tmp.write_text(json.dumps(data), encoding="utf-8")
        os.replace(tmp, path)
    except OSError:
        pass


def known(key: tuple[Any, ...]) -> bool:
    """Whether the fact ``key`` (e.g. ``("path", "x", text)``: the text parses and
    is smooth) was established and remembered before."""
    if key in _MEMO:
        return True
    if _read(key) is True:
        _MEMO[key] = True
        return True
    return False


def remember(key: tuple[Any, ...]) -> None:
    """Record that the fact ``key`` holds (see :func:`known`)."""
    _MEMO[key] = True
    _write(key, True)


def screen(source: str) -> bool:
    """Whether ``source`` is one function ``_lambdifygenerated(t)`` of plain
    assignments and a returned list, using only arithmetic, numbers, local
    names and the NumPy names of :data:`_NUMPY_NAMES` (nothing else runs)."""
    try:
        tree = ast.parse(source)
    except (SyntaxError, ValueError):
        return False
    if len(tree.body) != 1 or not isinstance(tree.body[0], ast.FunctionDef):
        return False
    fn = tree.body[0]
    args = fn.args
    if (
        fn.name != FUNCTION_NAME
        or fn.decorator_list
        or fn.returns
        or [a.arg for a in args.args] != ["t"]
        or args.posonlyargs
        or args.kwonlyargs
        or args.vararg
        or args.kwarg
        or args.defaults
    ):
        return False
    if not fn.body or not isinstance(fn.body[-1], ast.Return):
        return False
    local = {"t"}
    for stmt in fn.body[:-1]:
        if not (
            isinstance(stmt, ast.Assign) and len(stmt.targets) == 1 and isinstance(stmt.targets[0], ast.Name)
        ):
            return False
        local.add(stmt.targets[0].id)
    for node in ast.walk(fn):
        if not isinstance(node, _NODES):
            return False
        if isinstance(node, ast.Constant) and (
            isinstance(node.value, bool) or not isinstance(node.value, (int, float))
        ):
            return False
        if isinstance(node, ast.Call) and (
            not isinstance(node.func, ast.Name) or node.keywords or node.func.id not in _NUMPY_NAMES
        ):
            return False
        if isinstance(node, ast.Name) and node.id not in local and node.id not in _NUMPY_NAMES:
            return False
    return True


def _function(source: str):
    namespace = {"__builtins__": {}, **{name: getattr(np, name) for name in _NUMPY_NAMES}}
    exec(compile(source, f"<wmrtrack path {FUNCTION_NAME}>", "exec"), namespace)
    return namespace[FUNCTION_NAME]


_ARITHMETIC = {
    ast.Add: lambda a, b: a + b,
    ast.Sub: lambda a, b: a - b,
    ast.Mult: lambda a, b: a * b,
    ast.Div: lambda a, b: a / b,
}


def _exact(node) -> int | float | None:
    """The value, as Python computes it (whole numbers stay whole), of an
    expression made of numbers and + - * / ** only, else None."""
    if (
        isinstance(node, ast.Constant)
        and isinstance(node.value, (int, float))
        and not isinstance(node.value, bool)
    ):
        return node.value
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
        v = _exact(node.operand)
        return None if v is None else (-v if isinstance(node.op, ast.USub) else v)
    if isinstance(node, ast.BinOp) and isinstance(node.op, ast.Pow):
        a, b = _exact(node.left), _exact(node.right)
        if a is None or b is None or (a == 0 and b < 0):
            return None
        if isinstance(a, int) and isinstance(b, int) and b >= 0:
            return a**b if a.bit_length() * b <= 2**16 else None
        try:
            v = float(a) ** b
        except OverflowError:
            return None
        return v if isinstance(v, float) else None  # a complex root: left to the code
    if isinstance(node, ast.BinOp) and type(node.op) in _ARITHMETIC:
        a, b = _exact(node.left), _exact(node.right)
        if a is None or b is None:
            return None
        try:
            return _ARITHMETIC[type(node.op)](a, b)
        except (OverflowError, ZeroDivisionError):  # left to the code
            return None
    return None


_INT64 = 2**63


class _WideInts(ast.NodeTransformer):
    """Each whole number outside int64 to a float (a constant subexpression
    judged by its value, as Python folds it: ``1/10**30`` is a float already)."""

    changed = False

    def visit(self, node):
        if isinstance(node, ast.expr):
            v = _exact(node)
            if v is None:
                return super().visit(node)
            if isinstance(v, int) and not -_INT64 <= v < _INT64:
                self.changed = True
                try:
                    wide = float(v)
                except OverflowError:
                    wide = math.inf if v > 0 else -math.inf
                return ast.copy_location(ast.Constant(wide), node)
            return node
        return super().visit(node)


def floats_for_wide_ints(source: str) -> str:
    """``source`` with each whole number outside int64 written as the float it
    is: sympy prints 2**70 t**70 as ``1180591620717411303424*t**70``, which
    NumPy's ufuncs (``cos`` of it) refuse and numba cannot type.  Returned
    unchanged when there is none."""
    tree = ast.parse(source)
    wide = _WideInts()
    tree = wide.visit(tree)
    return ast.unparse(ast.fix_missing_locations(tree)) + "\n" if wide.changed else source


def _generate(exprs):
    """sympy's function of t of the expressions in t, and its source
    (:func:`floats_for_wide_ints`)."""
    import inspect

    import sympy as sp

    t = sp.Symbol("t", real=True)
    ex, ey = exprs
    derivatives = [sp.diff(e, t, k) for e in (ex, ey) for k in range(4)]
    fn = sp.lambdify(t, derivatives, modules="numpy", cse=True)
    printed = inspect.getsource(fn)
    source = floats_for_wide_ints(printed)
    if source != printed:  # the same function, with those floats
        namespace = dict(fn.__globals__)
        exec(compile(source, f"<wmrtrack path {FUNCTION_NAME}>", "exec"), namespace)
        fn = namespace[FUNCTION_NAME]
    return fn, source


def derivative_code(
    key: tuple[Any, ...], exprs: Callable[[], tuple[Any, Any]]
) -> tuple[Callable[..., Any], str]:
    """``(fn, source)``: one NumPy function of t returning (x, x', x'', x''',
    y, y', y'', y''') and its source, which :mod:`wmrtrack.reference.compiled`
    compiles on the portable math.

    ``key`` describes the path in JSON-able values (strings, numbers);
    ``exprs()`` returns its two sympy expressions in ``t`` and is called
    only when the function is not already known in this process or on
    disk.  The function is the same code whether made now or read back.
    """
    key = ("derivatives", *key)
    hit = _MEMO.get(key)
    if hit is not None:
        return hit
    source = _read(key)
    if isinstance(source, str) and screen(source):
        fn = _function(source)
    else:
        fn, source = _generate(exprs())
        if screen(source):
            fn = _function(source)
            _write(key, source)
    _MEMO[key] = (fn, source)
    return fn, source


def derivatives_function(key: tuple[Any, ...], exprs: Callable[[], tuple[Any, Any]]) -> Callable[..., Any]:
    """The NumPy function of :func:`derivative_code`."""
    return derivative_code(key, exprs)[0]
