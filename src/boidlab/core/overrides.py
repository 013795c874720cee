"""``--set section.field=value``: change any configuration field from the command line."""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import fields, is_dataclass
from typing import Any, TypeVar

from boidlab.core.config import from_dict, to_dict
from boidlab.core.errors import BoidlabError

T = TypeVar("T")


def parse_value(text: str) -> Any:
    """A JSON value (number, true, false, string in quotes), or the text itself."""
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def assigned(assignments: Sequence[str], name: str, default: Any = None) -> Any:
    """The value the last ``name=value`` of ``assignments`` gives ``name`` (parsed as
    :func:`parse_value` parses it), or ``default`` where none does."""
    value = default
    for item in assignments:
        key, sep, raw = item.partition("=")
        if sep and key == name:
            value = parse_value(raw)
    return value


def apply_overrides(config: T, assignments: Sequence[str], where: str = "--set") -> T:
    """A copy of ``config`` with each ``dotted.name=value`` applied; bad names are errors."""
    data = to_dict(config)
    for item in assignments:
        key, sep, raw = item.partition("=")
        if not sep or not key:
            raise BoidlabError(f"{where} expects NAME=VALUE, got {item!r}")
        node: dict[str, Any] = data
        parts = key.split(".")
        owner: Any = config
        for depth, part in enumerate(parts):
            names = [f.name for f in fields(owner)] if is_dataclass(owner) else []
            if part not in names:
                prefix = ".".join(parts[:depth]) or "the configuration"
                raise BoidlabError(
                    f"{where} {key}: {prefix} has no field {part!r}; "
                    f"valid fields are {', '.join(names) or 'none'}"
                )
            owner = getattr(owner, part)
            if depth < len(parts) - 1:
                if not is_dataclass(owner):
                    raise BoidlabError(f"{where} {key}: {part!r} is not a section")
                node = node[part]
        if is_dataclass(owner):
            raise BoidlabError(f"{where} {key}: {key!r} is a section; name one of its fields")
        node[parts[-1]] = parse_value(raw)
    try:
        return from_dict(type(config), data)
    except TypeError as exc:
        raise BoidlabError(f"{where}: {exc}") from None
