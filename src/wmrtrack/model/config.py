"""The base of every configuration object."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar, TypeVar

from pydantic import BaseModel, ConfigDict


class Config(BaseModel):
    """Immutable, strict configuration object: unknown keys are errors, NaN and
    infinities are refused, and values are checked when the object is built."""

    model_config: ClassVar[ConfigDict] = ConfigDict(
        extra="forbid", frozen=True, allow_inf_nan=False, strict=False
    )


_C = TypeVar("_C", bound=Config)


def knows(registry: Mapping[str, Any], name: object) -> bool:
    """Whether ``name`` is a type registered in ``registry`` (the laws', the
    references', the plants' by ``type`` name).  A string not registered first
    loads the installed plugins' entry points (once per process,
    :func:`wmrtrack.plugins.load_entry_points`): a scenario that names no
    plugin's type never looks for them."""
    if not isinstance(name, str):
        return False
    if name not in registry:
        from wmrtrack.plugins import load_entry_points

        load_entry_points()
    return name in registry


def register_type(registry: dict[str, Any], cls: type[_C], what: str) -> type[_C]:
    """Add the Config class ``cls`` to ``registry`` under its ``type`` name
    (the default of its ``type`` field); a name taken by another class is
    refused (ValueError naming it and ``what`` it is, e.g. "velocity law").
    Returns ``cls``, so it serves class decorators."""
    name = cls.model_fields["type"].default
    taken = registry.get(name)
    if taken is not None and (taken.__module__, taken.__qualname__) != (cls.__module__, cls.__qualname__):
        raise ValueError(f"{what} type {name!r} is taken by {taken.__module__}.{taken.__qualname__}")
    registry[name] = cls
    return cls
