"""Helpers shared by the frozen configuration dataclasses."""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import MISSING, Field, field, fields, is_dataclass
from typing import Any, TypeVar

from boidlab.core.errors import ConfigError

T = TypeVar("T")


def doc(text: str, default: Any = MISSING, **kwargs: Any) -> Any:
    """A dataclass field with a help text (shown by ``--help`` and in the docs)."""
    return field(default=default, metadata={"help": text}, **kwargs)


def require_positive(owner: str, **values: float) -> None:
    """Raise ConfigError naming the first value that is not a finite number > 0."""
    for name, value in values.items():
        if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
            raise ConfigError(f"{owner}.{name} must be a number greater than 0, got {value!r}")


def require_probability(owner: str, **values: float) -> None:
    """Raise ConfigError naming the first value outside [0, 1]."""
    for name, value in values.items():
        if not (isinstance(value, int | float) and 0.0 <= value <= 1.0):
            raise ConfigError(f"{owner}.{name} must be between 0 and 1, got {value!r}")


def require_choice(owner: str, name: str, value: str, choices: Iterable[str]) -> None:
    """Raise ConfigError if ``value`` is not one of ``choices``, listing them."""
    valid = sorted(choices)
    if value not in valid:
        raise ConfigError(f"{owner}.{name} must be one of {', '.join(valid)}, got {value!r}")


def help_of(f: Field[Any]) -> str:
    """The help text of a dataclass field, or an empty string."""
    return str(f.metadata.get("help", ""))


def to_dict(config: Any) -> dict[str, Any]:
    """A nested plain-dict copy of a (frozen) dataclass, for JSON files."""
    out: dict[str, Any] = {}
    for f in fields(config):
        value = getattr(config, f.name)
        out[f.name] = to_dict(value) if is_dataclass(value) else value
    return out


def from_dict(cls: type[T], data: Mapping[str, Any], where: str = "config") -> T:
    """Build ``cls`` from a nested dict, rejecting unknown keys by name."""
    known = {f.name: f for f in fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(data) - set(known))
    if unknown:
        raise ConfigError(
            f"{where} has unknown key {unknown[0]!r}; expected some of {', '.join(sorted(known))}"
        )
    kwargs: dict[str, Any] = {}
    for name, value in data.items():
        default = known[name].default
        if is_dataclass(default) and isinstance(value, Mapping):
            value = from_dict(type(default), value, f"{where}.{name}")
        kwargs[name] = value
    return cls(**kwargs)


def describe_fields(config: Any, prefix: str = "") -> list[tuple[str, str, Any, str]]:
    """Every field of a configuration, nested sections flattened to dotted names (as
    ``--set`` names them): (name, type, default value, help), in declaration order.

    >>> from boidlab.core.world import WorldConfig
    >>> describe_fields(WorldConfig())[0][:3]
    ('width', 'float', 1000.0)
    """
    rows: list[tuple[str, str, Any, str]] = []
    for f in fields(config):
        value = getattr(config, f.name)
        name = prefix + f.name
        if is_dataclass(value):
            rows += describe_fields(value, name + ".")
        else:
            rows.append((name, type(value).__name__, value, help_of(f)))
    return rows
