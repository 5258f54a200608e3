"""The expression sandbox: path formulas screened on the syntax tree before sympy sees them.

sympy is imported only when an expression is parsed (a path already seen
is known from the disk cache of :mod:`wmrtrack.reference.derivatives`).
"""

from __future__ import annotations

import ast
import functools
import math
import sys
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


MAX_NESTING = 200
"""Most operations an expression may nest (a sum of n terms nests n - 1):
deeper, Python's parser and sympy run out of stack."""

_EXPONENTIAL = frozenset({"exp", "sinh", "cosh"})
"""The functions whose value at a constant a has about |a| / ln 10 digits."""


def _nesting(tree: ast.AST) -> int:
    """How many operations (+ - * / **, a sign, a call) ``tree`` nests."""
    deepest, stack = 0, [(tree, 0)]
    while stack:
        node, depth = stack.pop()
        if isinstance(node, (ast.BinOp, ast.UnaryOp, ast.Call)):
            depth += 1
        deepest = max(deepest, depth)
        stack.extend((child, depth) for child in ast.iter_child_nodes(node))
    return deepest


def _digits(node, variable: str, found: list[float]):
    """Upper bound of log10(|value| + 1) of a constant subtree; None if it
    uses ``variable``.  The bound of each constant subtree is added to ``found``
    (sympy computes them all: ``cosh(sinh(1e6))`` would take it hours)."""
    d = _bound(node, variable, found)
    if d is not None:
        found.append(d)
    return d


def _bound(node, variable: str, found: list[float]):
    if isinstance(node, ast.Constant):  # a number: the parser admits no other constant
        return math.log10(abs(node.value) + 1)  # pyright: ignore[reportArgumentType]
    if isinstance(node, ast.Name):
        return None if node.id == variable else 1.0
    if isinstance(node, ast.UnaryOp):
        return _digits(node.operand, variable, found)
    if isinstance(node, ast.Call):
        args = [_digits(a, variable, found) for a in node.args]
        if any(a is None for a in args):
            return None
        total = sum(a for a in args if a is not None)
        if isinstance(node.func, ast.Name) and node.func.id in _EXPONENTIAL:
            return 10.0 ** min(total, 300.0) / math.log(10.0) + 1.0
        return 1.0 + total
    if isinstance(node, ast.BinOp):
        left, right = _digits(node.left, variable, found), _digits(node.right, variable, found)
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
    too_deep = f"{text!r} nests more than {MAX_NESTING} operations"
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as exc:
        raise ExpressionError(f"cannot parse {text!r}: {exc.msg} at column {exc.offset}") from None
    except RecursionError:
        raise ExpressionError(too_deep) from None
    if _nesting(tree) > MAX_NESTING:
        raise ExpressionError(too_deep)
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
    found: list[float] = []
    _digits(tree.body, variable, found)
    if found and max(found) > MAX_CONSTANT_DIGITS:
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
    problem = value_problem(expr)
    if problem is not None:
        raise ExpressionError(f"{text!r} {problem}")
    return expr


_LITERAL_BITS = int(MAX_CONSTANT_DIGITS * math.log2(10))


def _approx(value: sp.Basic) -> str:
    """``value`` to 3 digits, as ``1.00e+400`` or ``1.57 - 1.32*I``."""
    import sympy as sp

    return str(sp.N(value, 3)).replace("E", "e")


def _beyond(value) -> bool:
    """Whether the real sympy number ``value`` is non-zero and outside the
    normal floating-point range (1/value would overflow where it is tiny)."""
    import sympy as sp

    size = abs(value)
    return bool(
        size != 0 and (size > sp.Rational(sys.float_info.max) or size < sp.Rational(sys.float_info.min))
    )


def _number_problem(number: sp.Number) -> str | None:
    """Why code on floats cannot hold the sympy number ``number``, or None."""
    import sympy as sp

    if isinstance(number, sp.Rational) and (
        max(abs(int(number.p)).bit_length(), int(number.q).bit_length()) > _LITERAL_BITS
    ):
        return f"holds a number of more than {MAX_CONSTANT_DIGITS} digits ({_approx(number)})"
    if _beyond(number):
        return f"holds a number beyond the floating-point range ({_approx(number)})"
    return None


def _shown(expr: sp.Expr, part: sp.Basic, how: str) -> str:
    """``how expr`` when short enough to read on one line, else ``how part``."""
    try:
        text = str(expr)
    except ValueError:  # an integer too long to print
        text = ""
    if text and len(text) <= 60:
        return f"{how} {text}"
    return f"{how.replace(' it ', ' part of it ')} {part}"


def _fractional(exponent: sp.Expr) -> bool:
    """Whether ``exponent`` may be other than a whole number (a negative base
    to it is complex)."""
    if not exponent.is_number:
        return True
    try:
        value = float(exponent)
    except (TypeError, ValueError, OverflowError):
        return True
    return value != math.floor(value)


@functools.cache
def _computable_functions() -> frozenset:
    """The sympy classes of :data:`FUNCTIONS` (``sqrt`` is a power to sympy)."""
    return frozenset(f for f in _sympy_names().values() if isinstance(f, type))


def value_problem(expr: sp.Expr, how: str = "sympy simplifies it to") -> str | None:
    """What code on floats cannot compute in ``expr``, or None: a value that
    is infinite or undefined (sympy's ``zoo``, ``oo``, ``-oo``, ``nan``,
    ``AccumBounds``), not real (``I``, a constant such as ``asin(2)`` or
    ``(-2)**(1/3)`` that is complex, a power of a negative base such as
    ``(-exp(x))**0.5``), a number beyond the floating-point
    range (either way), or a function sympy rewrote it with that is none of
    :data:`FUNCTIONS` (``asin(tan(acos(9)))`` is ``I*asinh(4*sqrt(5)/9)``).
    The problem reads after the expression: ``"x/0" is infinite or
    undefined (sympy simplifies it to zoo*x)``; ``how`` introduces sympy's form."""
    import sympy as sp
    from sympy.core.function import Application

    undefined = (sp.S.ComplexInfinity, sp.S.Infinity, sp.S.NegativeInfinity, sp.S.NaN)
    for node in sp.preorder_traversal(expr):
        if node in undefined or isinstance(node, sp.AccumBounds):
            return f"is infinite or undefined ({_shown(expr, node, how)})"
        if node == sp.I:
            return f"is not real ({_shown(expr, node, how)})"
        if isinstance(node, Application) and node.func not in _computable_functions():
            return f"needs {node.func.__name__}, which a path cannot use ({_shown(expr, node, how)})"
        if isinstance(node, sp.Pow) and not node.is_number and _fractional(node.exp):
            try:
                negative = bool(node.base.is_extended_negative)
            except Exception:  # sympy's assumptions raise many types
                negative = False
            if negative:
                return f"is not real ({node} is complex, {node.base} being negative)"
        if isinstance(node, sp.Number):
            problem = _number_problem(node)
            if problem is not None:
                return problem
        elif getattr(node, "is_number", False) and not isinstance(node, sp.NumberSymbol):
            try:
                real, imag = sp.N(node, 15).as_real_imag()
                complex_value, beyond = bool(imag != 0), _beyond(real)
            except (TypeError, ValueError, ArithmeticError):  # no numeric value: left to the evaluation
                continue
            if complex_value and node.has(sp.I):
                return f"is not real ({_shown(expr, node, how)})"
            if complex_value:
                return f"is not real ({node} is complex, {_approx(node)})"
            if beyond:
                return f"holds a number beyond the floating-point range ({node} = {_approx(node)})"
    return None


PATH_DERIVATIVES = 3  # "three" in the messages
"""Continuous derivatives a path needs: the steering law feeds forward
omega_d', which holds the third derivative of x_d and y_d (Eq 5)."""

_ORDINALS = {1: "first", 2: "second", 3: "third"}


@functools.lru_cache(maxsize=256)
def _derivatives(expr: sp.Expr, variable: str) -> tuple[sp.Expr, ...]:
    """The first ``PATH_DERIVATIVES`` derivatives of ``expr`` in ``variable``."""
    import sympy as sp

    sym = sp.Symbol(variable, real=True)
    out = [expr]
    for _ in range(PATH_DERIVATIVES):
        try:
            out.append(sp.diff(out[-1], sym))
        except Exception as exc:  # sympy raises many types (a ZeroDivisionError in its assumptions)
            raise ExpressionError(f"sympy fails to differentiate it ({type(exc).__name__})") from None
    return tuple(out[1:])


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
    for k, d in enumerate(_derivatives(expr, variable), start=1):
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


def _require_derivatives(expr: sp.Expr, variable: str) -> sp.Expr:
    """``expr`` if smooth (:func:`require_smooth`) and floating-point code can
    compute its derivatives (:func:`value_problem`: that of ``0**x`` is
    undefined), else :class:`ExpressionError`."""
    require_smooth(expr, variable)
    for k, d in enumerate(_derivatives(expr, variable), start=1):
        problem = value_problem(d, "sympy writes it as")
        if problem is not None:
            raise ExpressionError(f"the {_ORDINALS[k]} derivative in {variable} {problem}")
    return expr


def require_path(expr: sp.Expr, variable: str) -> sp.Expr:
    """``expr`` (a sympy expression) if floating-point code can compute it
    and its derivatives and it is smooth, else :class:`ExpressionError`."""
    problem = value_problem(expr)
    if problem is not None:
        raise ExpressionError(f"{expr} {problem}")
    return _require_derivatives(expr, variable)


def parse_path(text: str, variable: str) -> sp.Expr:
    """:func:`parse_expression`, then the checks of :func:`require_path`: a coordinate of a path."""
    return _require_derivatives(parse_expression(text, variable), variable)
