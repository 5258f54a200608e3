"""The expression sandbox: path formulas screened on the syntax tree before sympy sees them.

sympy is imported only when an expression is parsed (a path already seen
is known from the disk cache of :mod:`wmrtrack.reference.derivatives`).
"""

from __future__ import annotations

import ast
import functools
import math
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # pragma: no cover
    import sympy as sp


class ExpressionError(ValueError):
    """An expression string that does not parse or uses unknown names."""


FUNCTIONS = (
    "sin",
    "cos",
    "tan",
    "exp",
    "log",
    "sqrt",
    "sinh",
    "cosh",
    "tanh",
    "atan",
    "asin",
    "acos",
    "Abs",
    "abs",
    "sign",
)
"""The functions an expression may call (``abs`` is ``Abs``)."""

CONSTANTS = ("pi", "E")
"""The named constants an expression may use."""

_ALLOWED_NAMES = frozenset(FUNCTIONS + CONSTANTS)


@functools.cache
def _sympy_names() -> dict:
    """Each allowed name -> its sympy function or constant."""
    import sympy as sp

    names = {name: getattr(sp, name) for name in FUNCTIONS if name != "abs"}
    names.update({"abs": sp.Abs, "pi": sp.pi, "E": sp.E})
    return names


_SAFE_NODES = (
    ast.Expression,
    ast.BinOp,
    ast.UnaryOp,
    ast.Call,
    ast.Name,
    ast.Load,
    ast.Constant,
    ast.Add,
    ast.Sub,
    ast.Mult,
    ast.Div,
    ast.Pow,
    ast.UAdd,
    ast.USub,
)


MAX_CONSTANT_DIGITS = 4000
"""Most digits of a constant an expression may build (sympy would compute 9**9**9**9
exactly; Python refuses to print integers of more than 4300 digits)."""


def _digits(node, variable: str):
    """Upper bound of log10(|value| + 1) of a constant subtree; None if it uses ``variable``."""
    if isinstance(node, ast.Constant):  # a number: the parser admits no other constant
        return math.log10(abs(float(node.value)) + 1.0)  # pyright: ignore[reportArgumentType]
    if isinstance(node, ast.Name):
        return None if node.id == variable else 1.0
    if isinstance(node, ast.UnaryOp):
        return _digits(node.operand, variable)
    if isinstance(node, ast.Call):
        args = [_digits(a, variable) for a in node.args]
        return None if any(a is None for a in args) else 1.0 + sum(args)
    if isinstance(node, ast.BinOp):
        left, right = _digits(node.left, variable), _digits(node.right, variable)
        if left is None or right is None:
            return None
        if isinstance(node.op, ast.Pow):
            return left * 10.0 ** min(right, 300.0)
        if isinstance(node.op, ast.Mult):
            return left + right
        if isinstance(node.op, ast.Div):
            return left + right  # a bound for 1/tiny too
        return max(left, right) + 1.0
    return None


def _screen(text: str, variable: str) -> None:
    """Refuse anything but arithmetic on numbers, ``variable`` and the allowed
    functions, before sympy (whose parser evaluates Python code) sees ``text``."""
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as exc:
        raise ExpressionError(f"cannot parse {text!r}: {exc.msg} at column {exc.offset}") from None
    for node in ast.walk(tree):
        if isinstance(node, ast.BitXor):
            raise ExpressionError(f"cannot parse {text!r}: write powers as **, not ^")
        if isinstance(node, ast.Name) and node.id != variable and node.id not in _ALLOWED_NAMES:
            raise ExpressionError(f"{text!r} uses {node.id}; only {variable} is allowed")
        if isinstance(node, ast.Call):
            if not isinstance(node.func, ast.Name) or node.keywords:
                raise ExpressionError(f"cannot parse {text!r}: only calls like sin(...) are allowed")
            if node.func.id not in FUNCTIONS:
                raise ExpressionError(f"{text!r} calls unknown function {node.func.id}")
        if isinstance(node, ast.Constant) and (
            isinstance(node.value, bool) or not isinstance(node.value, (int, float))
        ):
            raise ExpressionError(f"cannot parse {text!r}: {node.value!r} is not a number")
        if not isinstance(node, _SAFE_NODES):
            raise ExpressionError(f"cannot parse {text!r}: {type(node).__name__} is not allowed")
    digits = _digits(tree.body, variable)
    if digits is not None and digits > MAX_CONSTANT_DIGITS:
        raise ExpressionError(f"{text!r} builds a constant of more than {MAX_CONSTANT_DIGITS} digits")
    for node in ast.walk(tree):
        if isinstance(node, ast.BinOp) and isinstance(node.op, ast.Pow):
            d = _digits(node, variable)
            if d is not None and d > MAX_CONSTANT_DIGITS:
                raise ExpressionError(f"{text!r} builds a constant of more than {MAX_CONSTANT_DIGITS} digits")


def parse_expression(text: str, variable: str) -> sp.Expr:
    """Parse ``text`` as an expression in the single variable ``variable``.

    Only numbers, ``variable``, + - * / **, parentheses and the functions of
    :data:`FUNCTIONS` and :data:`CONSTANTS` are accepted (checked on the syntax tree first, so no
    Python code in a scenario file is ever run).  Raises
    :class:`ExpressionError` naming what is wrong.
    """
    if not isinstance(text, str) or not text.strip():
        raise ExpressionError("expression is empty")
    _screen(text, variable)
    import sympy as sp
    from sympy.core.function import AppliedUndef

    sym = sp.Symbol(variable, real=True)
    local = dict(_sympy_names())
    local[variable] = sym
    try:
        expr = sp.parse_expr(text, local_dict=local, evaluate=True)
    except Exception as exc:  # sympy raises many types for bad syntax
        raise ExpressionError(f"cannot parse {text!r}: {type(exc).__name__}") from None
    if not isinstance(expr, sp.Expr):
        raise ExpressionError(f"{text!r} is not a numeric expression")
    others = sorted(str(s) for s in expr.free_symbols if s != sym)
    if others:
        raise ExpressionError(f"{text!r} uses {', '.join(others)}; only {variable} is allowed")
    undef = sorted({str(f.func) for f in expr.atoms(AppliedUndef)})
    if undef:
        raise ExpressionError(f"{text!r} calls unknown function {', '.join(undef)}")
    return expr


PATH_DERIVATIVES = 3  # "three" in the messages
"""Continuous derivatives a path needs: the steering law feeds forward
omega_d', which holds the third derivative of x_d and y_d (Eq 5)."""


@functools.lru_cache(maxsize=256)
def smoothness_problem(expr: sp.Expr, variable: str) -> str | None:
    """Why ``expr`` lacks ``PATH_DERIVATIVES`` continuous derivatives in
    ``variable``, or None.

    Checked on sympy's derivatives: a jump or a corner (``sign``, ``Abs``)
    shows as ``DiracDelta`` or ``Heaviside`` in one of the first three, or
    as ``sign`` in the third; a derivative sympy cannot write out shows as
    ``Derivative`` or ``Subs``.  None of these can be evaluated on the grid.
    (``Abs(x)**4`` is ``x**4`` to sympy, hence accepted.)
    """
    import sympy as sp

    sym = sp.Symbol(variable, real=True)
    bad = False
    d = expr
    for k in range(1, PATH_DERIVATIVES + 1):
        d = sp.diff(d, sym)
        if d.has(sp.DiracDelta, sp.Heaviside, sp.Derivative, sp.Subs) or (
            k == PATH_DERIVATIVES and d.has(sp.sign)
        ):
            bad = True
            break
    if not bad:
        return None
    rule = "the path needs three continuous derivatives (omega_d' uses the third)"
    for node in sp.preorder_traversal(expr):
        if isinstance(node, (sp.Abs, sp.sign, sp.Heaviside, sp.DiracDelta)) and node.has(sym):
            arg = node.args[0]
            return f"{rule}; {node} is not smooth where {arg} = 0"
    return f"{rule}; sympy cannot write out those of {expr}"


def require_smooth(expr: sp.Expr, variable: str) -> sp.Expr:
    """``expr`` if it has the derivatives a path needs, else :class:`ExpressionError`."""
    problem = smoothness_problem(expr, variable)
    if problem is not None:
        raise ExpressionError(problem)
    return expr


def parse_path(text: str, variable: str) -> sp.Expr:
    """:func:`parse_expression`, then :func:`require_smooth`: a coordinate of a path."""
    return require_smooth(parse_expression(text, variable), variable)
