"""Property: an expression built at random from the grammar the sandbox
allows (numbers, the variable, + - * / **, the allowed functions, nested)
either makes a path whose derivative code is built, or is refused with one
ScenarioError line naming the key and the problem; never any other
exception.  Nothing here compiles: the path's code is checked as the
compiler would receive it (:func:`wmrtrack.reference.compiled.numba_source`).

The number of examples is the hypothesis profile's (``tests/conftest.py``):
a short run by default, 2,000 with ``--hypothesis-profile=fuzz2000``.
"""

from __future__ import annotations

import contextlib
import signal
import types
import warnings

import numpy as np
import pytest
from cli_utils import invoke
from hypothesis import given
from hypothesis import strategies as st

from wmrtrack import ScenarioError, parse_scenario
from wmrtrack.reference.compiled import numba_source
from wmrtrack.reference.derivatives import floats_for_wide_ints, screen
from wmrtrack.reference.expressions import CONSTANTS, FUNCTIONS
from wmrtrack.scenario.validation import show

MAX_DEPTH = 4

NUMBERS = st.one_of(
    st.integers(0, 12).map(str),
    st.sampled_from(["0.5", "1.5", "2.0", "0.1", "1e-3", "100", "1e6", "(1/3)"]),
    st.sampled_from(CONSTANTS),
)

EXPONENTS = st.one_of(
    st.integers(-3, 6).map(lambda n: f"({n})"),
    st.sampled_from(["0.5", "(1/3)", "1.5", "(-0.5)", "pi", "E"]),
)
"""Exponents other than the variable, small: sympy's derivatives of
tanh((1/10000 - x**pi)**100) take it 15 s, of the same to the 6th 0.5 s."""


@st.composite
def expressions(draw, variable: str, depth: int = MAX_DEPTH) -> str:
    """An expression string in ``variable`` of at most ``depth`` nested operations."""
    form = draw(st.sampled_from(["leaf", "binary", "power", "call", "minus"])) if depth else "leaf"
    if form == "leaf":
        return draw(st.one_of(st.just(variable), NUMBERS))
    sub = expressions(variable, depth - 1)
    if form == "binary":
        return f"({draw(sub)} {draw(st.sampled_from(['+', '-', '*', '/']))} {draw(sub)})"
    if form == "power":
        return f"({draw(sub)})**{draw(st.one_of(EXPONENTS, st.just(variable)))}"
    if form == "call":
        return f"{draw(st.sampled_from(FUNCTIONS))}({draw(sub)})"
    return f"-({draw(sub)})"


CASES = st.one_of(
    expressions("x").map(lambda e: ("graph", "g", e)),
    expressions("t").map(lambda e: ("parametric", "y", e)),
)


def _table(kind: str, key: str, text: str) -> dict:
    return {"type": kind, key: text, **({"x": "t"} if kind == "parametric" else {})}


def _outcome(kind: str, key: str, text: str):
    """(scenario, None) or (None, the ScenarioError) of a scenario with this reference."""
    try:
        return parse_scenario({"reference": _table(kind, key, text)}), None
    except ScenarioError as err:
        return None, err


def _refusal(err: ScenarioError, key: str, text: str) -> str:
    """The rule of the one line ``err`` holds, checked to name the table, and
    the key and value unless the problem is the reference's as a whole."""
    assert len(err.problems) == 1, err.problems
    line = err.problems[0]
    assert line.strip() and "\n" not in line, line
    head = f"[reference] {key} = {show(text)}: "
    if not line.startswith(head):  # the reference as a whole (e.g. not finite at t = 0)
        head = "[reference] "
    assert line.startswith(head), line
    rule = line[len(head) :]
    assert rule.strip(), line
    # the grammar writes only valid syntax: sympy failing on it is no parse error
    assert "cannot parse" not in rule, line
    if not rule.startswith("sympy fails to differentiate it ("):  # a sympy bug, named
        assert "Error" not in rule, line
    return rule


_INT64 = 2**63


def _constants(code: types.CodeType):
    """The constants of compiled code and of the functions in it, as Python
    folds them (numba reads these)."""
    for c in code.co_consts:
        if isinstance(c, types.CodeType):
            yield from _constants(c)
        elif isinstance(c, tuple):
            yield from c
        else:
            yield c


def _assert_compilable(source: str) -> None:
    """The derivative code passes its screen, and the module made of it for
    the compiler holds only constants numba types: floats and int64 integers."""
    assert screen(source), source
    module = numba_source(source)
    for c in _constants(compile(module, "<reference>", "exec")):
        if isinstance(c, int) and not isinstance(c, bool):
            assert -_INT64 <= c < _INT64, module


def _assert_path(sc) -> None:
    """The reference builds, its code is compilable and NumPy evaluates it to
    real numbers (non-finite ones are the run's check to name)."""
    ref = sc.reference.build()
    _assert_compilable(ref.derivative_source)
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("error")  # e.g. a complex value cast to float
        table = ref.evaluate(np.linspace(-2.0, 2.0, 9))
    assert table.shape == (9, 7) and table.dtype == np.float64


@pytest.fixture(autouse=True, scope="module")
def sympy_loaded():
    """sympy imported and warm before the first example is timed."""
    _outcome("graph", "g", "sin(x)**2 + x")


@given(CASES)
def test_an_expression_is_a_path_or_one_clear_line(case):
    kind, key, text = case
    sc, err = _outcome(kind, key, text)
    if err is not None:
        _refusal(err, key, text)
    else:
        _assert_path(sc)


FOUND = [
    ("1/({v}-{v})", "is infinite or undefined (sympy simplifies it to zoo)"),
    ("{v}/0", "is infinite or undefined (sympy simplifies it to zoo*{v})"),
    ("log(0*{v})", "is infinite or undefined (sympy simplifies it to zoo)"),
    ("0/0 + {v}", "is infinite or undefined (sympy simplifies it to nan)"),
    ("atan(1/({v}-{v}))", "is infinite or undefined (sympy simplifies it to AccumBounds(-pi/2, pi/2))"),
    ("tan(pi/2) + {v}", "is infinite or undefined (sympy simplifies it to zoo)"),
    ("0**{v}", "the first derivative in {v} is infinite or undefined (sympy writes it as nan)"),
    ("sqrt(-1)*{v}", "is not real (sympy simplifies it to I*{v})"),
    ("asin(2)*{v}", "is not real (asin(2) is complex, 1.57 - 1.32*I)"),
    ("(-2)**(1/3) + {v}", "is not real ((-2)**(1/3) is complex, 0.63 + 1.09*I)"),
    ("(-2)**{v}", "is not real ((-2)**{v} is complex, -2 being negative)"),
    ("(-exp({v}))**0.5", "is not real (sympy simplifies it to (1.0*I)*exp(0.5*{v}))"),
    ("(-tanh(E*11))**{v}",  # its derivative: a ZeroDivisionError in sympy, for some hash seeds
     "is not real ((-tanh(11*E))**{v} is complex, -tanh(11*E) being negative)"),
    ("(-(1/3)**{v} - atan(acos(0.1)))**(1/3)",  # the graph's code held (-1)**(1/3), a complex
     "is not real ((-0.973632528117712 - 1/3**{v})**(1/3) is complex, "
     "-0.973632528117712 - 1/3**{v} being negative)"),
    ("10**300*{v}*10**300", "holds a number beyond the floating-point range (1.00e+600)"),
    ("exp(1000)*{v}", "holds a number beyond the floating-point range (exp(1000) = 1.97e+434)"),
    ("exp(10**200*{v})",
     "the second derivative in {v} holds a number beyond the floating-point range (1.00e+400)"),
    ("({v}/10**1000)**5", "holds a number of more than 4000 digits (1.00e-5000)"),
    ("1" + "0" * 400 + "*{v}", "holds a number beyond the floating-point range (1.00e+400)"),
    ("cosh(sinh(1e6))*{v}", "builds a constant of more than 4000 digits"),  # sympy: hours
    ("1/10**400 + {v}", "holds a number beyond the floating-point range (1.00e-400)"),
    ("cosh(({v}/pi**100)**8)",  # printed as v**8/pi**800: pi**800 overflows (OverflowError)
     "holds a number beyond the floating-point range (pi**(-800) = 1.91e-398)"),
    ("Abs(asin(tan(acos(9))))*{v}",
     "needs asinh, which a path cannot use (sympy simplifies it to {v}*asinh(4*sqrt(5)/9))"),
    ("log(sin(4))*{v}", "is not real (sympy simplifies it to {v}*(log(-sin(4)) + I*pi))"),
    ("1+" * 300 + "{v}", "nests more than 200 operations"),  # was a RecursionError
]
"""Expressions in ``{v}`` once accepted that the derivative code could not
represent (an internal error, a complex value cast to float, a wrong path)
or that sympy could not finish, each with the rule its line now gives."""


@contextlib.contextmanager
def _at_most(seconds: float):
    """Fail, rather than hang, when the block takes longer than ``seconds``
    (where the platform has SIGALRM)."""
    if not hasattr(signal, "SIGALRM"):
        yield
        return

    def expire(*_):
        raise TimeoutError(f"took more than {seconds} s")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


@pytest.mark.parametrize("kind,key,variable", [("graph", "g", "x"), ("parametric", "y", "t")])
@pytest.mark.parametrize("text,rule", FOUND, ids=[t if len(t) < 40 else t[:20] + "..." for t, _ in FOUND])
def test_an_expression_floats_cannot_compute_is_refused_by_name(text, rule, kind, key, variable):
    text, rule = text.format(v=variable), rule.format(v=variable)
    with _at_most(60):
        _, err = _outcome(kind, key, text)
    assert err is not None, f"{text} accepted"
    assert err.problems == [f"[reference] {key} = {show(text)}: {rule}"]


@pytest.mark.parametrize("command", ["check", "run"])
@pytest.mark.parametrize("text,rule", FOUND[:3])
def test_the_command_line_names_the_expression_in_one_line(command, text, rule, tmp_path):
    """``wmrtrack check`` and ``run`` of x/0 and the like: one error line with
    the file, line, key and problem, exit code 2 (it was "internal error:
    KeyError: 'ComplexInfinity'", exit code 1)."""
    text, rule = text.format(v="x"), rule.format(v="x")
    scenario = tmp_path / "s.toml"
    scenario.write_text(f'[reference]\ntype = "graph"\ng = "{text}"\n')
    res = invoke(command, scenario, *(["--out", tmp_path / "out"] if command == "run" else []))
    assert res.code == 2, res.err
    assert res.error_lines == [f"error: {scenario}:3: [reference] g = {show(text)}: {rule}"]
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("kind,key,text", [
    ("parametric", "y", "(2*t)**70"),
    ("parametric", "y", "-(2*t)**70 + 2**80*t"),
    ("graph", "g", "cos((4)**100) + x"),
])
def test_whole_numbers_beyond_int64_reach_numpy_and_numba_as_floats(kind, key, text):
    """sympy prints 2**70 t**70 as 1180591620717411303424*t**70 and cos(4**100)
    with its 61 digits: numba types no integer that wide ("Int value is too
    large") and NumPy's cos refuses it (TypeError)."""
    sc, err = _outcome(kind, key, text)
    assert err is None, err
    _assert_path(sc)


def test_wide_integers_become_floats_where_python_does_not_fold_them():
    source = "def _lambdifygenerated(t):\n    return [1180591620717411303424*t, -2**70, 1/10**30, 7*t]\n"
    out = floats_for_wide_ints(source)
    assert "1180591620717411303424" not in out
    assert "[1.1805916207174113e+21 * t, -1.1805916207174113e+21, 1 / 10 ** 30, 7 * t]" in out
    unchanged = "def _lambdifygenerated(t):\n    return [1.00000000000000*t, 1/3]\n"
    assert floats_for_wide_ints(unchanged) is unchanged


def test_a_parametric_path_is_validated_without_simplify(monkeypatch):
    """sympy's simplify of the speed took minutes and all memory for
    y = "tanh((-((t + t)))**9)"; a path at rest is still refused by name."""
    import sympy

    def refuse(*args, **kwargs):
        raise AssertionError("simplify called")

    monkeypatch.setattr(sympy, "simplify", refuse)
    sc, err = _outcome("parametric", "y", "tanh((-((t + t)))**9)")
    assert err is None, err
    _assert_path(sc)
    with pytest.raises(ScenarioError) as at_rest:
        parse_scenario({"reference": {"type": "parametric", "x": "sin(t)**2 + cos(t)**2", "y": "1 + 2"}})
    rule = "x and y do not change with t: the reference speed v_d is zero"
    assert at_rest.value.problems == [f"[reference] {rule}"]


def test_sympy_failing_to_differentiate_is_one_line(monkeypatch):
    """sympy's diff raises ZeroDivisionError on some expressions (as its
    assumptions evaluate them, depending on the hash seed)."""
    import sympy

    def fail(*args, **kwargs):
        raise ZeroDivisionError

    monkeypatch.setattr(sympy, "diff", fail)
    text = "sin(x) + 0.123456789*x"
    _, err = _outcome("graph", "g", text)
    assert err is not None
    rule = "sympy fails to differentiate it (ZeroDivisionError)"
    assert err.problems == [f"[reference] g = {show(text)}: {rule}"]
