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


MAX_MAGNITUDE = 1e9
"""Largest magnitude any number in a configuration may have: far beyond every sensible
setting, and small enough that positions, speeds and rewards built from it stay finite."""

MAX_COUNT = 10**9
"""Largest count (episodes, steps, birds, seeds) a configuration or a flag may hold."""


def check_fields(config: Any, owner: str) -> None:
    """Raise ConfigError naming the first field of ``config`` whose value does not have
    its default's type (a bool where a number goes, text where a number goes), or is a
    number that is not finite or beyond :data:`MAX_MAGNITUDE` (counts: :data:`MAX_COUNT`).

    Every configuration calls it in ``__post_init__`` (after turning the lists a JSON
    file gives into its tuples), so that whatever builds one (a flag, ``--set``, a file,
    the Python API) hands the kernels only finite numbers of the right kind; the class's
    own checks are left with the ranges.
    Fields whose default is None or a section (checked by its own class) are left alone.
    """
    for f in fields(config):
        if f.default is not MISSING:
            default = f.default
        elif f.default_factory is not MISSING:
            default = f.default_factory()
        else:
            continue
        check_value(f"{owner}.{f.name}", getattr(config, f.name), default)


def check_value(name: str, value: Any, default: Any) -> None:
    """Raise ConfigError if ``value`` cannot stand where ``default`` stands (see
    :func:`check_fields`); ``name`` is what the message calls it."""
    if default is None or is_dataclass(default):
        return
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ConfigError(f"{name} must be true or false, got {value!r}")
    elif isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{name} must be a whole number, got {value!r}")
        if abs(value) > MAX_COUNT:
            raise ConfigError(f"{name} must be at most {MAX_COUNT:,} in size, got {value!r}")
    elif isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{name} must be a number, got {value!r}")
        if not math.isfinite(value) or abs(value) > MAX_MAGNITUDE:
            raise ConfigError(
                f"{name} must be a finite number of at most {MAX_MAGNITUDE:g} in size, "
                f"got {value!r}"
            )
    elif isinstance(default, str):
        if not isinstance(value, str):
            raise ConfigError(f"{name} must be text, got {value!r}")
    elif isinstance(default, tuple):
        if not isinstance(value, tuple):
            raise ConfigError(f"{name} must be a list, got {value!r}")
        if default and not is_dataclass(default[0]):
            for k, item in enumerate(value):
                check_value(f"{name}[{k}]", item, default[0])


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
