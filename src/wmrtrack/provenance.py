"""What produced an output: the versions of wmrtrack, numba, NumPy and Python, and the CPU."""

from __future__ import annotations

import functools
import sys

__version__ = "0.2.0"
"""wmrtrack's version (the package re-exports it as ``wmrtrack.__version__``)."""


@functools.lru_cache(maxsize=1)
def cpu() -> str:
    """The CPU's model name (from /proc/cpuinfo where there is one)."""
    import platform  # not at the top: ``import wmrtrack`` loads this module, platform costs 10 ms

    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _version(package: str) -> str:
    """The version of ``package``: the loaded module's, else the installed
    distribution's (so that asking does not import numba)."""
    module = sys.modules.get(package)
    if module is not None and hasattr(module, "__version__"):
        return module.__version__
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(package)
    except PackageNotFoundError:
        return "not installed"


def environment() -> dict[str, str]:
    """``{"wmrtrack", "numba", "numpy", "python", "cpu"}`` of this process."""
    import platform

    return {
        "wmrtrack": __version__,
        "numba": _version("numba"),
        "numpy": _version("numpy"),
        "python": platform.python_version(),
        "cpu": cpu(),
    }


def one_line(env: dict[str, str] | None = None) -> str:
    """The environment as one line, e.g. for a comment at the top of a text file."""
    env = env or environment()
    return (
        f"wmrtrack {env['wmrtrack']}, numba {env['numba']}, numpy {env['numpy']}, "
        f"python {env['python']}, cpu {env['cpu']}"
    )
