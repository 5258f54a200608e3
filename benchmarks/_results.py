"""Results files: the figures a benchmark measured, with the machine and load.

A benchmark writes ``benchmarks/results/<name>.json`` (schema in
benchmarks/README.md, "Results files")::

    from _results import Results

    rec = Results("bench_reproduce")          # load average and date now
    rec.figure("cold_median_s", 16.2, "s", values=[15.9, 16.2, 17.0])
    rec.figure("m4_text_bytes", 13512, "B", lo=13472, hi=13552)
    rec.write()                               # load average after; returns the path

Markdown quotes a figure with a marker just before it,
``<!-- fig: bench_reproduce.cold_median_s -->16.2 s``; :func:`check_markdown`
finds every marker and checks the quoted number against the file.
"""

from __future__ import annotations

import datetime as _dt
import json
import math
import os
import platform
import re
import shlex
import statistics
import subprocess
import sys
from pathlib import Path

SCHEMA = 1
"""Version of the results-file layout (bump when a key changes meaning)."""

ROOT = Path(__file__).resolve().parents[1]
RESULTS_DIR = ROOT / "benchmarks" / "results"


def _load1() -> float | None:
    try:
        return round(os.getloadavg()[0], 2)
    except (AttributeError, OSError):
        return None


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith(("model name", "hardware", "cpu model")):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    try:
        out = subprocess.run(["lscpu"], check=False, capture_output=True, text=True, timeout=5).stdout
        for line in out.splitlines():
            if line.startswith("Model name:"):
                return line.split(":", 1)[1].strip()
    except (OSError, subprocess.SubprocessError):
        pass
    return platform.processor() or platform.machine()


def _version(module: str) -> str | None:
    try:
        from importlib.metadata import version

        return version(module)
    except Exception:
        return None


def _git(*args: str) -> str | None:
    try:
        proc = subprocess.run(
            ["git", "-C", str(ROOT), *args], check=False, capture_output=True, text=True, timeout=10
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return proc.stdout.strip() if proc.returncode == 0 else None


def machine() -> dict:
    """CPU model, cores, OS, Python, numpy / numba / wmrtrack versions and git commit."""
    status = _git("status", "--porcelain", "--untracked-files=no", "--", "src")
    return {
        "cpu": _cpu_model(),
        "arch": platform.machine(),
        "cores": os.cpu_count(),
        "os": f"{platform.system()} {platform.release()}",
        "python": platform.python_version(),
        "numpy": _version("numpy"),
        "numba": _version("numba"),
        "wmrtrack": _version("wmrtrack"),
        "commit": _git("rev-parse", "HEAD"),
        "src_modified": None if status is None else bool(status),
    }


def _now() -> str:
    return _dt.datetime.now(_dt.UTC).replace(microsecond=0).isoformat().replace("+00:00", "Z")


def default_path(name: str) -> Path:
    """``benchmarks/results/<name>.json``."""
    return RESULTS_DIR / f"{name}.json"


class Results:
    """The figures of one benchmark run; :meth:`write` saves them.

    Created at the start of the run: it records the command line, the start
    date and the 1-minute load average before the measurement.  ``name``
    names the file; ``script`` the benchmark (default ``<name>.py``).
    """

    def __init__(
        self,
        name: str,
        argv: list[str] | None = None,
        provenance: str = "measured",
        script: str | None = None,
    ):
        self.name = name
        self.script = script or (name if name.endswith(".py") else f"{name}.py")
        self.argv = list(sys.argv if argv is None else argv)
        self.provenance = provenance
        self.started = _now()
        self.load_before = _load1()
        self.figures: dict[str, dict] = {}
        self.notes: dict = {}

    def figure(
        self,
        name: str,
        value: float,
        unit: str,
        *,
        lo: float | None = None,
        hi: float | None = None,
        values: list[float] | None = None,
        note: str | None = None,
    ) -> dict:
        """Record figure ``name``: ``value`` in ``unit`` ("s", "ms", "B", "x", "" for a count).

        ``values``: per-round values (``value`` should be their median);
        ``lo``, ``hi``: a range (default: the extremes of ``values``).
        """
        if not re.fullmatch(r"[A-Za-z0-9_]+", name):
            raise ValueError(f"figure name {name!r}: letters, digits and _ only")
        fig = {"value": _num(value), "unit": unit}
        if values is not None:
            fig["values"] = [_num(v) for v in values]
            fig["median"] = _num(statistics.median(values))
            lo = min(values) if lo is None else lo
            hi = max(values) if hi is None else hi
        if lo is not None:
            fig["lo"] = _num(lo)
        if hi is not None:
            fig["hi"] = _num(hi)
        if note:
            fig["note"] = note
        self.figures[name] = fig
        return fig

    def document(self) -> dict:
        """The results file's content, with the load average now as "after"."""
        return {
            "schema": SCHEMA,
            "benchmark": self.script,
            "command": shlex.join(["python", _relative(self.argv[0]), *self.argv[1:]]) if self.argv else None,
            "date": _now(),
            "started": self.started,
            "provenance": self.provenance,
            "machine": machine(),
            "load_1min": {"before": self.load_before, "after": _load1()},
            "figures": self.figures,
            **({"notes": self.notes} if self.notes else {}),
        }

    def write(self, path: str | os.PathLike | None = None) -> Path:
        """Write the results file (default ``benchmarks/results/<name>.json``); return its path."""
        path = Path(path) if path is not None else default_path(self.name)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(self.document(), indent=2, ensure_ascii=False) + "\n")
        return path


def _relative(arg: str) -> str:
    try:
        return str(Path(arg).resolve().relative_to(ROOT))
    except (ValueError, OSError):
        return arg


def _num(v):
    """A JSON number: ints stay ints, floats to 9 significant digits."""
    if isinstance(v, bool) or v is None:
        raise TypeError("a figure is a number")
    if isinstance(v, int) or (hasattr(v, "dtype") and v.dtype.kind in "iu"):
        return int(v)
    v = float(v)
    if not math.isfinite(v):
        raise ValueError("a figure is finite")
    return float(f"{v:.9g}")


def add_results_argument(ap, name: str) -> None:
    """``--results [PATH]``: write the results file (default benchmarks/results/<name>.json)."""
    ap.add_argument(
        "--results",
        nargs="?",
        const=str(default_path(name)),
        default=None,
        metavar="PATH",
        help=f"write the results file (schema in benchmarks/README.md; default "
        f"benchmarks/results/{name}.json)",
    )


# ---- markers in Markdown -------------------------------------------------------------------

MARKER = re.compile(r"<!--\s*fig:\s*(?P<file>[A-Za-z0-9_.-]+?)\.(?P<fig>[A-Za-z0-9_]+)\s*-->")
"""``<!-- fig: <results file name>.<figure> -->``, the quoted figure right after it."""

_NUMBER = r"[0-9][0-9,]*(?:\.[0-9]+)?"
QUOTE = re.compile(rf"\s*(?P<a>{_NUMBER})(?:\s*[–—-]\s*(?P<b>{_NUMBER}))?(?P<rest>.*)", re.S)
_UNIT_ALIASES = {"x": ("x", "×"), "×": ("x", "×"), "us": ("us", "µs", "μs"), "µs": ("us", "µs", "μs")}


class FigureError(AssertionError):
    """A marker whose quoted figure is not the results file's."""


def parse_number(text: str) -> tuple[float, int]:
    """``"13,552"`` -> (13552.0, 0); ``"16.2"`` -> (16.2, 1): the value and its decimals."""
    text = text.replace(",", "")
    decimals = len(text.split(".", 1)[1]) if "." in text else 0
    return float(text), decimals


def rounds_to(quoted: str, value: float) -> bool:
    """Whether ``value`` rounds to ``quoted`` at the decimals shown ("16.2": 16.15 to 16.25)."""
    q, decimals = parse_number(quoted)
    half = 0.5 * 10.0**-decimals
    return abs(value - q) <= half * (1 + 1e-9) + 1e-12


_CODE = re.compile(r"^(```|~~~).*?^\1[^\n]*$|`[^`\n]+`", re.S | re.M)


def _without_code(text: str) -> str:
    """``text`` with fenced blocks and code spans blanked (they show a marker, not quote a figure)."""
    return _CODE.sub(lambda m: re.sub(r"[^\n]", " ", m[0]), text)


def find_markers(text: str) -> list[dict]:
    """Every marker of ``text`` outside code: line, results file, figure, quoted number(s), text after."""
    text = _without_code(text)
    out = []
    for m in MARKER.finditer(text):
        line = text.count("\n", 0, m.start()) + 1
        q = QUOTE.match(text, m.end())
        out.append(
            {
                "line": line,
                "file": m["file"],
                "figure": m["fig"],
                "a": q["a"] if q else None,
                "b": q["b"] if q else None,
                "rest": q["rest"][:20] if q else text[m.end() : m.end() + 20],
            }
        )
    return out


def load(name: str, results_dir: Path = RESULTS_DIR) -> dict:
    """The results file ``<results_dir>/<name>.json``."""
    path = Path(results_dir) / f"{name}.json"
    if not path.is_file():
        raise FigureError(f"no results file {path}")
    doc = json.loads(path.read_text())
    if doc.get("schema") != SCHEMA:
        raise FigureError(f"{path}: schema {doc.get('schema')!r}, expected {SCHEMA}")
    return doc


def check_marker(marker: dict, results_dir: Path = RESULTS_DIR, where: str = "") -> None:
    """Raise :class:`FigureError` unless the quoted number is the results file's figure.

    One number matches ``value`` at the rounding shown; a range "a–b" matches
    the figure's ``lo`` and ``hi``.  A figure with a unit must have it written
    right after the number ("x" and "×", "us" and "µs" alike).
    """
    at = f"{where}:{marker['line']}: {marker['file']}.{marker['figure']}"
    doc = load(marker["file"], results_dir)
    fig = doc.get("figures", {}).get(marker["figure"])
    if fig is None:
        raise FigureError(f"{at}: no such figure (the file has {sorted(doc.get('figures', {}))})")
    if marker["a"] is None:
        raise FigureError(f"{at}: no number right after the marker ({marker['rest']!r})")
    if marker["b"] is None:
        if not rounds_to(marker["a"], fig["value"]):
            raise FigureError(f"{at}: quoted {marker['a']}, the results file has {fig['value']}")
    else:
        if "lo" not in fig or "hi" not in fig:
            raise FigureError(f"{at}: quoted a range {marker['a']}–{marker['b']}, the figure has no lo/hi")
        if not (rounds_to(marker["a"], fig["lo"]) and rounds_to(marker["b"], fig["hi"])):
            raise FigureError(
                f"{at}: quoted {marker['a']}–{marker['b']}, the results file has {fig['lo']}–{fig['hi']}"
            )
    unit = fig.get("unit", "")
    if unit:
        rest = marker["rest"].lstrip(" \u00a0\u202f")
        if not rest.startswith(_UNIT_ALIASES.get(unit, (unit,))):
            raise FigureError(f"{at}: unit {unit!r} not written after the number ({marker['rest']!r})")


def check_markdown(text: str, results_dir: Path = RESULTS_DIR, where: str = "") -> list[dict]:
    """Check every marker of ``text``; return the markers.  Raises on the first wrong one."""
    markers = find_markers(text)
    for marker in markers:
        check_marker(marker, results_dir, where)
    return markers
