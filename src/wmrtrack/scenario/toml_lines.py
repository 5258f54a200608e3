"""Where keys are in a TOML text, so problems can name their line."""

from __future__ import annotations

import re

_HEADER = re.compile(
    r"^\s*\[\[?\s*((?:[A-Za-z0-9_-]+|\"[^\"]*\"|'[^']*')"
    r"(?:\s*\.\s*(?:[A-Za-z0-9_-]+|\"[^\"]*\"|'[^']*'))*)\s*\]\]?"
)


_KEY = re.compile(
    r"^\s*((?:[A-Za-z0-9_-]+|\"[^\"]*\"|'[^']*')"
    r"(?:\s*\.\s*(?:[A-Za-z0-9_-]+|\"[^\"]*\"|'[^']*'))*)\s*="
)


_PART = re.compile(r"[A-Za-z0-9_-]+|\"[^\"]*\"|'[^']*'")


def _split_key(text: str) -> tuple:
    return tuple(p[1:-1] if p[0] in "\"'" else p for p in _PART.findall(text))


def key_lines(text: str) -> dict[tuple[str, ...], int]:
    """First line (1-based) of every table header and key path in TOML ``text``.

    A light scan (headers, ``key =`` lines, multi-line strings skipped), good
    enough to point at the line of a problem; inline tables map to their key.
    """
    lines: dict[tuple, int] = {}
    table: tuple = ()
    in_string = None
    for n, raw in enumerate(text.splitlines(), start=1):
        if in_string:
            if raw.count(in_string) % 2 == 1:
                in_string = None
            continue
        m = _HEADER.match(raw)
        if m and not _KEY.match(raw):
            table = _split_key(m.group(1))
            lines.setdefault(table, n)
            continue
        m = _KEY.match(raw)
        if m:
            lines.setdefault(table + _split_key(m.group(1)), n)
            rest = raw[m.end() :]
            for q in ('"""', "'''"):
                if rest.count(q) % 2 == 1:
                    in_string = q
    return lines


def locate(lines: dict[tuple[str, ...], int], loc: tuple[str | int, ...]) -> int | None:
    """The line of ``loc``, or of its nearest enclosing key or table."""
    loc = tuple(p for p in loc if not isinstance(p, int))
    while loc:
        if loc in lines:
            return lines[loc]
        loc = loc[:-1]
    return None
