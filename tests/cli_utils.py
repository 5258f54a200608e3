"""Running the ``wmrtrack`` command line in tests: in-process through
``cli.main`` (fast) or as a subprocess (the real script, signals)."""

from __future__ import annotations

import io
import os
import subprocess
import sys
from contextlib import redirect_stderr, redirect_stdout
from dataclasses import dataclass


@dataclass
class Outcome:
    code: int
    out: str
    err: str

    @property
    def error_lines(self) -> list[str]:
        return [line for line in self.err.splitlines() if line.strip()]


def invoke(*args) -> Outcome:
    """``wmrtrack ARGS`` in this process; the exit code, stdout and stderr."""
    from wmrtrack.cli import main

    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        try:
            code = main([str(a) for a in args])
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else 1
    return Outcome(int(code or 0), out.getvalue(), err.getvalue())


def command(*args) -> list[str]:
    """The argv of ``wmrtrack ARGS`` as a subprocess."""
    return [sys.executable, "-c", "import sys; from wmrtrack.cli import main; sys.exit(main())",
            *[str(a) for a in args]]


def run_subprocess(*args, cwd=None, timeout=600) -> Outcome:
    """``wmrtrack ARGS`` as a subprocess (stdin closed, stderr not a terminal)."""
    proc = subprocess.run(command(*args), capture_output=True, text=True, timeout=timeout,
                          cwd=cwd, env={**os.environ, "PYTHONUNBUFFERED": "1"})
    return Outcome(proc.returncode, proc.stdout, proc.stderr)
