"""Scenario validation messages: one line per problem, naming the place.

The machinery is generic over :class:`~wmrtrack.model.config.Config` models, so a
table added later (a registry keyed by ``type``, nested tables, dicts and
lists of models) gets the same treatment without code here:

* a :class:`Problem` carries the location (table, key, sub-key ...) and the
  text; :func:`locate` finds the line of a location in the TOML source;
* :func:`model_problems` validates one table's dict with its model and turns
  pydantic's errors into short rules ("must be > 0", "must be a number, not a
  string"), merges the alternatives of a union into one line, suggests the
  closest valid key for an unknown one, and refuses the silent conversions
  pydantic's lax mode makes from TOML values (``"9"`` or ``true`` for a
  number, ``1`` or ``"yes"`` for a boolean).
"""

from __future__ import annotations

import datetime
import difflib
import json
import math
import re
import types
import typing
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any, Literal, Union, get_args, get_origin

from pydantic import BaseModel, ValidationError

from wmrtrack.errors import Problem

MAX_LIST_SHOWN = 40
"""Longest rendering of a value quoted in a message [characters]."""


_BARE = re.compile(r"^[A-Za-z0-9_-]+$")


def toml_key(part: object) -> str:
    """A key as TOML writes it (quoted unless bare)."""
    part = str(part)
    return part if _BARE.match(part) else json.dumps(part)


def path_text(path: Iterable[str | int]) -> str:
    """(a, b, 0, c) -> 'a.b[0].c'."""
    out = ""
    for p in path:
        if isinstance(p, int):
            out += f"[{p}]"
        else:
            out += ("." if out else "") + toml_key(p)
    return out


def toml_type(value: object) -> str:
    """The TOML name of a value's type, for messages."""
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, int):
        return "an integer"
    if isinstance(value, float):
        return "a float"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, dict):
        return "a table"
    if isinstance(value, (list, tuple)):
        return "an array"
    if isinstance(value, (datetime.date, datetime.time)):
        return "a date or time"
    return type(value).__name__


def show(value: object) -> str:
    """A value as it would appear in TOML, shortened."""
    if isinstance(value, bool):
        text = "true" if value else "false"
    elif isinstance(value, float):
        text = (
            "nan"
            if math.isnan(value)
            else ("inf" if value == math.inf else "-inf" if value == -math.inf else repr(value))
        )
    elif isinstance(value, str):
        text = json.dumps(value)
    elif isinstance(value, (list, tuple)):
        text = "[" + ", ".join(show(v) for v in value) + "]"
    elif isinstance(value, dict):
        text = "{" + ", ".join(f"{toml_key(k)} = {show(v)}" for k, v in value.items()) + "}"
    elif isinstance(value, (datetime.date, datetime.time)):
        text = value.isoformat()
    else:
        text = repr(value)
    return text if len(text) <= MAX_LIST_SHOWN else text[: MAX_LIST_SHOWN - 3] + "..."


def _num(x) -> str:
    return f"{x:g}" if isinstance(x, float) else str(x)


def suggest(word: str, valid: Iterable[object]) -> str | None:
    """The closest valid name to ``word`` (case-insensitive), or None."""
    valid = [str(v) for v in valid]
    lower = {v.lower(): v for v in valid}
    if str(word).lower() in lower:
        return lower[str(word).lower()]
    close = difflib.get_close_matches(str(word).lower(), list(lower), n=1, cutoff=0.6)
    return lower[close[0]] if close else None


def _literal_text(expected: str) -> str:
    # pydantic writes "'a', 'b' or 'c'"; TOML users write double quotes
    return re.sub(r"'([^']*)'", r'"\1"', expected)


def _strip(ann):
    """Drop Optional / Annotated wrappers."""
    while True:
        origin = get_origin(ann)
        if origin is typing.Annotated:
            ann = get_args(ann)[0]
            continue
        if origin in (Union, types.UnionType):
            members = [a for a in get_args(ann) if a is not type(None)]
            if len(members) == 1:
                ann = members[0]
                continue
        return ann


def _is_model(ann) -> bool:
    return isinstance(ann, type) and issubclass(ann, BaseModel)


def _members(ann):
    return [a for a in get_args(ann) if a is not type(None)]


def _match_member(ann, tag):
    """The member of union ``ann`` that pydantic's loc part ``tag`` names."""
    for member in _members(ann):
        m = _strip(member)
        if _is_model(m):
            if tag == m.__name__:
                return m
            for f in m.model_fields.values():
                if get_origin(f.annotation) is Literal and tag in get_args(f.annotation):
                    return m
    return None


@dataclass
class _Walk:
    keys: tuple  # the location as the user wrote it
    parent: Any  # model (or None) holding the last key
    ann: Any  # annotation of the last key (or None)
    tagged: bool  # a union member tag was dropped


def _walk(model, loc) -> _Walk:
    keys: list = []
    ann: Any = model
    parent = model
    tagged = False
    for part in loc:
        ann = _strip(ann)
        origin = get_origin(ann)
        if _is_model(ann):
            parent = ann
            keys.append(part)
            field = ann.model_fields.get(part) if isinstance(part, str) else None
            ann = field.annotation if field is not None else None
        elif origin in (Union, types.UnionType):
            tagged = True
            ann = _match_member(ann, part)
        elif origin in (dict, typing.Mapping) or ann is dict:
            parent = None
            keys.append(part)
            args = get_args(ann)
            ann = args[1] if len(args) == 2 else None
        elif origin in (list, tuple, set, frozenset, typing.Sequence) or ann in (list, tuple):
            parent = None
            keys.append(part)
            args = get_args(ann)
            if origin is tuple and args and args[-1] is not Ellipsis:
                ann = args[part] if isinstance(part, int) and part < len(args) else None
            else:
                ann = args[0] if args else None
        else:
            keys.append(part)
            parent, ann = None, None
    return _Walk(tuple(keys), parent, ann, tagged)


_TYPE_RULES = {
    "float_type": "must be a number",
    "float_parsing": "must be a number",
    "int_type": "must be a whole number",
    "int_parsing": "must be a whole number",
    "int_from_float": "must be a whole number",
    "bool_type": "must be true or false",
    "bool_parsing": "must be true or false",
    "string_type": "must be a string",
    "dict_type": "must be a table",
    "model_type": "must be a table",
    "model_attributes_type": "must be a table",
    "list_type": "must be an array",
    "tuple_type": "must be an array",
    "set_type": "must be an array",
    "finite_number": "must be a finite number (not nan or inf)",
}


def _rule(e: Mapping[str, Any]) -> str:
    kind, ctx = e["type"], e.get("ctx") or {}
    if kind in _TYPE_RULES:
        return _TYPE_RULES[kind]
    if kind == "greater_than":
        return f"must be > {_num(ctx['gt'])}"
    if kind == "greater_than_equal":
        return f"must be >= {_num(ctx['ge'])}"
    if kind == "less_than":
        return f"must be < {_num(ctx['lt'])}"
    if kind == "less_than_equal":
        return f"must be <= {_num(ctx['le'])}"
    if kind == "multiple_of":
        return f"must be a multiple of {_num(ctx['multiple_of'])}"
    if kind in ("literal_error", "enum"):
        return f"must be {_literal_text(str(ctx.get('expected', '')))}"
    if kind == "too_short":
        return f"must have at least {ctx.get('min_length')} items"
    if kind == "too_long":
        return f"must have at most {ctx.get('max_length')} items"
    if kind == "missing":
        return "is required"
    msg = e["msg"]
    for prefix in ("Value error, ", "Assertion failed, "):
        if msg.startswith(prefix):
            msg = msg[len(prefix) :]
    return msg


def _is_type_error(kind: str) -> bool:
    return kind in _TYPE_RULES and kind != "finite_number"


def _value_at(data, keys):
    value = data
    for k in keys:
        try:
            value = value[k]
        except (KeyError, IndexError, TypeError):
            return _MISSING
    return value


_MISSING = object()


def _clean(text: str, value) -> str:
    """Drop a repeat of the value from a validator's own message."""
    if isinstance(value, str):
        for quoted in (repr(value), json.dumps(value)):
            text = text.replace(f"cannot parse {quoted}: ", "cannot parse: ")
            if text.startswith(quoted + " "):
                text = text[len(quoted) + 1 :]
    return text


def _path(table) -> tuple:
    """A table's path: ``"robot"`` or ``("condition", "hot", "plant")``."""
    return tuple(table) if isinstance(table, tuple) else (table,)


def _where(table, keys: tuple) -> tuple[str, str]:
    """('[robot]', 'mass') for a location; nested keys go into the brackets."""
    *head, last = keys
    inner = path_text((*_path(table), *head))
    if isinstance(last, int):
        return f"[{inner}]", f"[{last}]"
    return f"[{inner}]", toml_key(last)


def _line(table, keys: tuple, rule: str, value) -> str:
    if not keys:
        return f"[{path_text(_path(table))}] {rule}"
    where, key = _where(table, keys)
    if value is _MISSING:
        return f"{where} {key}: {rule}"
    if isinstance(value, dict) and not rule.startswith("must be a table"):
        return f"{where} {key}: {rule}"
    sep = "" if key.startswith("[") else " "
    return f"{where}{sep}{key} = {show(value)}: {rule}"


def _unknown_key(table, label: str, w: _Walk, others: dict) -> str:
    key = w.keys[-1]
    where, _ = _where(table, w.keys)
    if label:
        where = f"{where} ({label})"
    valid = list(w.parent.model_fields) if w.parent is not None else []
    text = f"unknown key {str(key)!r} in {where}"
    close = suggest(key, valid) if valid else None
    if close is not None:
        return f"{text}; did you mean {close!r}?"
    homes = [name for name, fields in others.items() if key in fields]
    if homes:
        return f"{text}; it belongs in {', '.join(homes)}"
    if valid:
        return f"{text}; valid keys: {', '.join(valid)}"
    return text


def _loc_of(table, w: _Walk, text: str) -> tuple:
    """Location of a problem; a model-level message that starts with one of
    the model's keys ("control_period = ... is not ...") points at that key."""
    if w.parent is not None and not (w.keys and w.keys[-1] in w.parent.model_fields):
        m = re.match(r"\s*([A-Za-z_][A-Za-z0-9_]*)\b", text)
        if m and m.group(1) in w.parent.model_fields:
            return (*_path(table), *w.keys, m.group(1))
    return (*_path(table), *w.keys)


def model_problems(
    table: str | tuple[str, ...],
    model: type[BaseModel],
    data: dict[str, Any],
    label: str = "",
    others: dict[str, Any] | None = None,
) -> tuple[Any, list[Problem]]:
    """Validate ``data`` (one table) with ``model``.

    ``table`` is the table's name, or its path as a tuple for a table inside
    others (``("condition", "hot", "plant")`` is written ``[condition.hot.plant]``
    and located there).  Returns ``(instance, [])`` or ``(None, problems)``.  ``label`` qualifies
    the table in unknown-key messages (e.g. ``type "ismc"``); ``others`` maps
    a description of other tables to their key names, so a key written in the
    wrong table is pointed to the right one.
    """
    others = others or {}
    problems: list[Problem] = []
    seen: set = set()
    obj = None
    try:
        obj = model.model_validate(data)
    except ValidationError as err:
        merged: dict[tuple, list[str]] = {}
        for e in err.errors():
            w = _walk(model, e["loc"])
            if e["type"] == "extra_forbidden":
                problems.append(Problem((*_path(table), *w.keys), _unknown_key(table, label, w, others)))
                seen.add(w.keys)
                continue
            rule = _rule(e)
            value = _value_at(data, w.keys)
            if e["type"] == "missing" and w.keys and isinstance(w.keys[-1], int):
                # a fixed-length array with too few items
                w = _walk(model, e["loc"][:-1])
                value = _value_at(data, w.keys)
                n = len(get_args(_strip(w.ann))) if w.ann is not None else None
                rule = f"must have {n} items" if n else "has too few items"
            if _is_type_error(e["type"]) and value is not _MISSING:
                rule = f"{rule}, not {toml_type(value)}"
            rule = _clean(rule, value)
            if w.tagged:
                merged.setdefault(w.keys, []).append(rule)
                continue
            for part in rule.split("\n"):  # a validator may report several problems
                problems.append(Problem(_loc_of(table, w, part), _line(table, w.keys, part, value)))
            seen.add(w.keys)
        for keys, rules in merged.items():
            value = _value_at(data, keys)
            alts = []
            for given in rules:
                r = re.sub(r", not (an? \w+)$", "", given)
                r = r.removeprefix("must be ")
                if r not in alts:
                    alts.append(r)
            rule = "must be " + " or ".join(alts)
            if value is not _MISSING and not isinstance(value, (dict, list)):
                rule += f", not {toml_type(value)}"
            problems.append(Problem((*_path(table), *keys), _line(table, keys, rule, value)))
            seen.add(keys)
    depth = len(_path(table))
    problems.extend(p for p in _strict_scalars(table, model, data, ()) if p.loc[depth:] not in seen)
    if problems:
        return None, problems
    return obj, []


def _accepts(ann):
    """Python types a scalar annotation takes from TOML, or None (not a scalar)."""
    ann = _strip(ann)
    if ann is float:
        return {int, float}
    if ann is int:
        return {int}
    if ann is bool:
        return {bool}
    if ann is str:
        return {str}
    origin = get_origin(ann)
    if origin is Literal:
        return {type(a) for a in get_args(ann)}
    if origin in (Union, types.UnionType):
        out = set()
        for m in _members(ann):
            acc = _accepts(m)
            if acc is None:
                return None
            out |= acc
        return out
    return None


def _kind_text(acc: set) -> str:
    parts = []
    if float in acc:
        parts.append("a number")
    elif int in acc:
        parts.append("a whole number")
    if bool in acc:
        parts.append("true or false")
    if str in acc:
        parts.append("a string")
    return " or ".join(parts)


def _strict_scalars(table, model, data, prefix) -> list[Problem]:
    out = []
    if not isinstance(data, dict) or not _is_model(model):
        return out
    for key, value in data.items():
        field = model.model_fields.get(key)
        if field is None:
            continue
        ann = _strip(field.annotation)
        keys = (*prefix, key)
        if _is_model(ann):
            out.extend(_strict_scalars(table, ann, value, keys))
            continue
        if get_origin(ann) in (dict, typing.Mapping) and isinstance(value, dict):
            args = get_args(ann)
            if len(args) == 2 and _is_model(_strip(args[1])):
                for k, v in value.items():
                    out.extend(_strict_scalars(table, _strip(args[1]), v, (*keys, k)))
            continue
        acc = _accepts(ann)
        if acc is None or type(value) in acc:
            continue
        if get_origin(ann) is Literal and str not in acc:
            continue
        rule = f"must be {_kind_text(acc)}, not {toml_type(value)}"
        if get_origin(ann) is Literal or (str in acc and len(acc) > 1):
            lits = [json.dumps(a) for a in _literals(ann)]
            if lits:
                num = "a number or " if (float in acc or int in acc) else ""
                rule = f"must be {num}{' or '.join(lits)}, not {toml_type(value)}"
        out.append(Problem((*_path(table), *keys), _line(table, keys, rule, value)))
    return out


def _literals(ann):
    ann = _strip(ann)
    if get_origin(ann) is Literal:
        return list(get_args(ann))
    if get_origin(ann) in (Union, types.UnionType):
        return [a for m in _members(ann) for a in _literals(m)]
    return []
