"""No import cycles among the modules of ``wmrtrack``.

The modules under ``src/wmrtrack`` are parsed (never imported) and every import
edge is collected:

* ``import x`` and ``from x import y``, at module level and inside functions,
  relative ones resolved;
* ``importlib.import_module("x")`` and ``__import__("x")`` with a string literal;
* in a module that calls ``importlib.import_module`` or ``__import__``, any
  string literal equal to the dotted name of a ``wmrtrack`` module (such as the
  names in ``TABLE_MODULES`` that a loader imports one by one).

Counting conventions: ``from pkg import name`` is an import of ``pkg.name`` when
that is a module, else of ``pkg``; an import of a package is an import of its
``__init__``; a module importing its own package's ``__init__`` is not counted,
nor is the top-level ``wmrtrack/__init__.py`` (the public facade) as a target.

The strongly connected components of the graph (Tarjan) are the cycle groups;
each is reported with cycles written ``a -> b -> c -> a`` and, for every edge
of those cycles, where it is made.

Read by package (``wmrtrack.engine.batch`` belongs to ``wmrtrack.engine``, a
top-level module such as ``wmrtrack.cli`` is a package of its own), the same
edges form no cycle either: no two packages import each other, and no group
of packages reaches itself (on 24 Dec 2026 the last 9 pairs went; the
layers they stand in are import-linter's contract in pyproject.toml, which
``.ci/lint`` checks).
"""

from __future__ import annotations

import ast
import textwrap
from collections import deque
from dataclasses import dataclass
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"
PACKAGE = "wmrtrack"

_LOADERS = {"import_module", "__import__"}


@dataclass(frozen=True)
class Edge:
    """Where one import edge is made."""

    path: Path
    line: int
    kind: str  # "import", "function-level import", "loader call", "module-name string"


# --------------------------------------------------------------------------- graph


def find_modules(src: Path, package: str) -> dict[str, Path]:
    """Dotted module name -> file, for every ``.py`` file of ``src/package``."""
    out = {}
    for path in sorted((src / package).rglob("*.py")):
        parts = list(path.relative_to(src).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def _resolve_relative(module: str, is_pkg: bool, level: int, name: str | None) -> str | None:
    """Absolute name of ``from <level dots><name> import ...`` written in ``module``."""
    if level == 0:
        return name or ""
    base = module.split(".") if is_pkg else module.split(".")[:-1]
    if level - 1 > len(base) - 1:
        return None  # beyond the top-level package
    base = base[: len(base) - (level - 1)]
    return ".".join(base + ([name] if name else []))


def _walk(tree: ast.AST):
    """Every node of ``tree`` with whether it sits inside a function."""
    todo = [(tree, False)]
    while todo:
        node, in_func = todo.pop()
        yield node, in_func
        inner = in_func or isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
        todo.extend((child, inner) for child in ast.iter_child_nodes(node))


def _is_loader_call(node: ast.AST) -> bool:
    if not isinstance(node, ast.Call):
        return False
    func = node.func
    if isinstance(func, ast.Name):
        return func.id in _LOADERS
    if isinstance(func, ast.Attribute):
        return func.attr in _LOADERS
    return False


def _loader_target(module: str, is_pkg: bool, call: ast.Call) -> str | None:
    """The module named by a string literal as first argument of a loader call."""
    if not call.args:
        return None
    arg = call.args[0]
    if not (isinstance(arg, ast.Constant) and isinstance(arg.value, str)):
        return None
    name = arg.value
    if name.startswith("."):  # import_module(".x", package=__package__)
        level = len(name) - len(name.lstrip("."))
        return _resolve_relative(module, is_pkg, level, name.lstrip(".") or None)
    return name


def import_graph(src: Path, package: str) -> tuple[dict[str, set[str]], dict[tuple[str, str], list[Edge]]]:
    """The import graph of ``src/package`` and, for each edge, where it is made."""
    mods = find_modules(src, package)
    graph: dict[str, set[str]] = {m: set() for m in mods}
    where: dict[tuple[str, str], list[Edge]] = {}

    def add(module: str, target: str | None, edge: Edge) -> None:
        while target and target not in mods:
            target = target.rpartition(".")[0]
        if not target or target == module:
            return
        if module.startswith(target + "."):
            return  # a module importing its own package's __init__
        if target == package:
            return  # the top-level facade
        graph[module].add(target)
        made = where.setdefault((module, target), [])
        if edge not in made:  # `from x import a, b` is one edge, once
            made.append(edge)

    for module, path in mods.items():
        is_pkg = path.name == "__init__.py"
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        nodes = list(_walk(tree))
        calls_loader = any(_is_loader_call(node) for node, _ in nodes)
        for node, in_func in nodes:
            kind = "function-level import" if in_func else "import"
            if isinstance(node, ast.Import):
                for alias in node.names:
                    add(module, alias.name, Edge(path, node.lineno, kind))
            elif isinstance(node, ast.ImportFrom):
                base = _resolve_relative(module, is_pkg, node.level, node.module)
                if base is None:
                    continue
                for alias in node.names:
                    sub = f"{base}.{alias.name}" if base else alias.name
                    add(module, sub if sub in mods else base, Edge(path, node.lineno, kind))
            elif _is_loader_call(node):
                target = _loader_target(module, is_pkg, node)
                add(module, target, Edge(path, node.lineno, "loader call"))
            elif (
                calls_loader
                and isinstance(node, ast.Constant)
                and isinstance(node.value, str)
                and node.value in mods
            ):
                add(module, node.value, Edge(path, node.lineno, "module-name string"))
    return graph, where


# --------------------------------------------------------------------------- cycles


def strongly_connected(graph: dict[str, set[str]]) -> list[list[str]]:
    """Tarjan's strongly connected components of more than one node, sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []

    for root in sorted(graph):
        if root in index:
            continue
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        work = [(root, iter(sorted(graph[root])))]
        while work:
            v, children = work[-1]
            for w in children:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(graph[w]))))
                    break
                if w in on_stack:
                    low[v] = min(low[v], index[w])
            else:
                work.pop()
                if work:
                    parent = work[-1][0]
                    low[parent] = min(low[parent], low[v])
                if low[v] == index[v]:
                    comp = []
                    while True:
                        w = stack.pop()
                        on_stack.discard(w)
                        comp.append(w)
                        if w == v:
                            break
                    if len(comp) > 1:
                        out.append(sorted(comp))
    return sorted(out)


def _shortest_path(graph: dict[str, set[str]], start: str, goal: str, allowed: set[str]) -> list[str]:
    prev = {start: None}
    queue = deque([start])
    while queue:
        v = queue.popleft()
        if v == goal:
            path = []
            while v is not None:
                path.append(v)
                v = prev[v]
            return path[::-1]
        for w in sorted(graph[v]):
            if w in allowed and w not in prev:
                prev[w] = v
                queue.append(w)
    raise AssertionError(f"no path {start} -> {goal} inside its component")


def cycles_of(graph: dict[str, set[str]], comp: list[str]) -> list[list[str]]:
    """Cycles covering every edge of a component: for each edge a -> b, the
    shortest way back from b to a; each as [a, b, ..., a], deduplicated."""
    members = set(comp)
    seen, out = set(), []
    for a in comp:
        for b in sorted(graph[a] & members):
            loop = [a] + _shortest_path(graph, b, a, members)
            body = loop[:-1]
            i = body.index(min(body))
            key = tuple(body[i:] + body[:i])
            if key not in seen:
                seen.add(key)
                out.append(list(key) + [key[0]])
    return sorted(out, key=lambda c: (len(c), c))


def find_cycles(src: Path, package: str) -> list[list[list[str]]]:
    """For each cycle group, its cycles."""
    graph, _ = import_graph(src, package)
    return [cycles_of(graph, comp) for comp in strongly_connected(graph)]


def describe(src: Path, package: str) -> str:
    """Every cycle group with its cycles and where each of their edges is made."""
    graph, where = import_graph(src, package)
    groups = strongly_connected(graph)
    lines = [f"{len(groups)} import cycle group(s) in {src / package}:"]
    for comp in groups:
        lines.append(f"\ngroup of {len(comp)} modules: {', '.join(comp)}")
        cycles = cycles_of(graph, comp)
        edges = sorted({(c[i], c[i + 1]) for c in cycles for i in range(len(c) - 1)})
        for cycle in cycles:
            lines.append("  " + " -> ".join(cycle))
        for a, b in edges:
            for e in sorted(where[(a, b)], key=lambda e: e.line):
                rel = e.path.relative_to(src.parent) if e.path.is_relative_to(src.parent) else e.path
                lines.append(f"    {a} -> {b}: {rel}:{e.line} ({e.kind})")
    return "\n".join(lines)


# --------------------------------------------------------------------------- packages

def package_of(module: str, package: str) -> str:
    """``package.x.y`` -> ``package.x``: the package directly under ``package``
    (or the top-level module) that ``module`` belongs to."""
    return ".".join(module.split(".")[: len(package.split(".")) + 1])


def package_graph(
    graph: dict[str, set[str]], where: dict[tuple[str, str], list[Edge]], package: str
) -> tuple[dict[str, set[str]], dict[tuple[str, str], list[tuple[str, str]]]]:
    """The module graph read by package, and for each package edge its module edges."""
    out: dict[str, set[str]] = {}
    made: dict[tuple[str, str], list[tuple[str, str]]] = {}
    for a, targets in graph.items():
        pa = package_of(a, package)
        out.setdefault(pa, set())
        for b in sorted(targets):
            pb = package_of(b, package)
            if pb != pa:
                out[pa].add(pb)
                made.setdefault((pa, pb), []).append((a, b))
    return out, made


def mutual_pairs(graph: dict[str, set[str]]) -> list[tuple[str, str]]:
    """The pairs (a, b), a < b, where a imports b and b imports a."""
    return sorted((a, b) for a in graph for b in graph[a] if a < b and a in graph.get(b, ()))


def describe_packages(src: Path, package: str) -> str:
    """The pairs of packages that import each other and the imports that make them."""
    graph, where = import_graph(src, package)
    pgraph, made = package_graph(graph, where, package)
    pairs = mutual_pairs(pgraph)
    groups = strongly_connected(pgraph)
    lines = [f"{len(pairs)} pair(s) of packages that import each other; "
             f"cycle groups of {', '.join(str(len(g)) for g in groups) or 'no'} packages:"]
    for a, b in pairs:
        lines.append(f"\n{a} <-> {b}")
        for x, y in ((a, b), (b, a)):
            for m, t in made[(x, y)]:
                for e in sorted(where[(m, t)], key=lambda e: e.line):
                    rel = e.path.relative_to(src.parent) if e.path.is_relative_to(src.parent) else e.path
                    lines.append(f"    {m} -> {t}: {rel}:{e.line} ({e.kind})")
    return "\n".join(lines)


# --------------------------------------------------------------------------- tests


def test_no_import_cycles():
    graph, _ = import_graph(SRC, PACKAGE)
    assert f"{PACKAGE}.scenario.scenario" in graph, "the walker found no wmrtrack modules"
    assert sum(len(t) for t in graph.values()) > 50, "the walker found almost no imports"
    groups = strongly_connected(graph)
    assert not groups, describe(SRC, PACKAGE)


def test_no_package_level_cycles():
    graph, where = import_graph(SRC, PACKAGE)
    pgraph, _ = package_graph(graph, where, PACKAGE)
    assert f"{PACKAGE}.engine" in pgraph and f"{PACKAGE}.cli" in pgraph, "the packages were not found"
    assert not mutual_pairs(pgraph) and not strongly_connected(pgraph), describe_packages(SRC, PACKAGE)


def test_package_walker_finds_a_cycle_of_lazy_imports_between_packages(tmp_path):
    """Two packages whose modules form no cycle, but a function-level import
    each way between the packages: a package pair, and a group of two."""
    pkg = tmp_path / "pkgx"
    for sub, text in {
        "__init__.py": "",
        "low/__init__.py": "",
        "low/a.py": "def f():\n    from pkgx.high.c import g\n    return g\n",
        "low/b.py": "",
        "high/__init__.py": "",
        "high/c.py": "from pkgx.low.b import *\ndef g():\n    return 1\n",
    }.items():
        path = pkg / sub
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    graph, where = import_graph(tmp_path, "pkgx")
    assert not strongly_connected(graph)  # the modules alone: no cycle
    pgraph, _ = package_graph(graph, where, "pkgx")
    assert mutual_pairs(pgraph) == [("pkgx.high", "pkgx.low")]
    assert strongly_connected(pgraph) == [["pkgx.high", "pkgx.low"]]
    assert "pkgx/low/a.py:2 (function-level import)" in describe_packages(tmp_path, "pkgx")


def _write(root: Path, files: dict[str, str]) -> Path:
    src = root / "src"
    for name, text in files.items():
        path = src / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(textwrap.dedent(text), encoding="utf-8")
    return src


def test_walker_finds_cycle_through_function_level_import(tmp_path):
    src = _write(tmp_path, {
        "fake/__init__.py": "",
        "fake/sub/__init__.py": "",
        "fake/sub/a.py": """\
            from fake.sub.b import helper
            X = 1
            """,
        "fake/sub/b.py": """\
            def helper():
                from . import a  # relative, inside a function
                return a.X
            """,
        "fake/c.py": """\
            def late():
                import fake.d
            """,
        "fake/d.py": "from .c import late\n",
    })
    graph, where = import_graph(src, "fake")
    assert graph["fake.sub.b"] == {"fake.sub.a"}
    assert where[("fake.sub.b", "fake.sub.a")][0].kind == "function-level import"
    assert find_cycles(src, "fake") == [
        [["fake.c", "fake.d", "fake.c"]],
        [["fake.sub.a", "fake.sub.b", "fake.sub.a"]],
    ]
    assert "fake.sub.a -> fake.sub.b -> fake.sub.a" in describe(src, "fake")


def test_walker_finds_cycle_through_import_module_strings(tmp_path):
    src = _write(tmp_path, {
        "fake/__init__.py": "",
        "fake/registry.py": """\
            TABLE_MODULES = ("fake.plugin", "fake.missing", "not.fake")

            def load():
                import importlib
                for name in TABLE_MODULES:
                    importlib.import_module(name)
            """,
        "fake/plugin.py": """\
            from fake.registry import load
            """,
        "fake/core.py": """\
            def ext():
                return __import__("fake.ext")
            """,
        "fake/ext.py": """\
            import fake.core
            """,
        "fake/rel.py": """\
            import importlib
            importlib.import_module(".back", package=__package__)
            """,
        "fake/back.py": "from fake import rel\n",
        # a module name in a string, with no loader call in the module: no edge
        "fake/names.py": 'NAME = "fake.tail"\n',
        "fake/tail.py": "import fake.names\n",
    })
    graph, where = import_graph(src, "fake")
    assert graph["fake.registry"] == {"fake.plugin"}
    assert where[("fake.registry", "fake.plugin")][0].kind == "module-name string"
    assert where[("fake.core", "fake.ext")][0].kind == "loader call"
    assert graph["fake.names"] == set()
    assert find_cycles(src, "fake") == [
        [["fake.back", "fake.rel", "fake.back"]],
        [["fake.core", "fake.ext", "fake.core"]],
        [["fake.plugin", "fake.registry", "fake.plugin"]],
    ]
    message = describe(src, "fake")
    assert "3 import cycle group(s)" in message
    assert "fake.plugin -> fake.registry -> fake.plugin" in message


def test_walker_reports_every_cycle_of_a_group(tmp_path):
    src = _write(tmp_path, {
        "fake/__init__.py": "",
        "fake/a.py": "import fake.b\nimport fake.c\n",
        "fake/b.py": "import fake.a\n",
        "fake/c.py": "import fake.b\n",
    })
    assert find_cycles(src, "fake") == [
        [["fake.a", "fake.b", "fake.a"], ["fake.a", "fake.c", "fake.b", "fake.a"]],
    ]


def test_walker_passes_a_package_without_cycles(tmp_path):
    src = _write(tmp_path, {
        # the facade imports everything and is imported back: not counted
        "fake/__init__.py": """\
            from fake.core import run
            from fake.sub import tool
            VERSION = "1"
            """,
        "fake/core.py": """\
            import json
            import numpy.linalg
            from fake import VERSION
            from fake.sub.tool import helper

            def run():
                from fake.sub import tool
                return tool.helper()
            """,
        # a subpackage __init__ re-exporting its modules, which import it back
        "fake/sub/__init__.py": """\
            from .tool import helper
            LIMIT = 3
            """,
        "fake/sub/tool.py": """\
            from fake.sub import LIMIT
            from . import LIMIT as L2

            def helper():
                return LIMIT
            """,
    })
    graph, _ = import_graph(src, "fake")
    assert graph["fake.core"] == {"fake.sub.tool"}
    assert graph["fake.sub.tool"] == set()
    assert graph["fake.sub"] == {"fake.sub.tool"}
    assert find_cycles(src, "fake") == []
    assert strongly_connected(graph) == []


def test_packages_that_import_each_other_are_counted(tmp_path):
    src = _write(tmp_path, {
        "fake/__init__.py": "from fake.low.a import A\n",  # the facade: not counted
        "fake/low/__init__.py": "",
        "fake/low/a.py": "A = 1\ndef up():\n    from fake.high import c\n",  # lazy, still counted
        "fake/high/__init__.py": "",
        "fake/high/b.py": "from fake.low.a import A\n",
        "fake/high/c.py": "C = 2\n",
        "fake/tool.py": "import fake.high.b\n",  # a top-level module is a package of its own
    })
    graph, where = import_graph(src, "fake")
    assert find_cycles(src, "fake") == []  # no cycle between modules ...
    pgraph, made = package_graph(graph, where, "fake")
    assert mutual_pairs(pgraph) == [("fake.high", "fake.low")]  # ... but between packages
    assert strongly_connected(pgraph) == [["fake.high", "fake.low"]]
    assert made[("fake.low", "fake.high")] == [("fake.low.a", "fake.high.c")]
    assert pgraph["fake.tool"] == {"fake.high"}
    message = describe_packages(src, "fake")
    assert message.startswith("1 pair(s)") and "fake.low.a -> fake.high.c: src/fake/low/a.py:3" in message
