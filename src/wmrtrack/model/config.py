"""The base of every configuration object."""

from __future__ import annotations

from typing import Any, ClassVar, TypeVar

from pydantic import BaseModel, ConfigDict


class Config(BaseModel):
    """Immutable, strict configuration object: unknown keys are errors, NaN and
    infinities are refused, and values are checked when the object is built."""

    model_config: ClassVar[ConfigDict] = ConfigDict(
        extra="forbid", frozen=True, allow_inf_nan=False, strict=False
    )


_C = TypeVar("_C", bound=Config)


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
