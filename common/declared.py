"""Inputs declared once: frozen dataclasses whose fields carry their type, bounds, default and
meaning (``Annotated[float, msgspec.Meta(gt=0, description=...)]``), read with validation that
names the dotted field and the value, and documented from the same declaration.

- :class:`Declared`: the base of such a dataclass; every float must be finite and every
  :data:`INTERVAL` field a ``[low, high]`` pair with ``low <= high``.
- :func:`read`: a parsed document (TOML, JSON) as the dataclass, or
  :class:`auv_mission.common.validation.InputError` naming the first bad field: an unknown field,
  a missing one, a wrong type, a value out of bounds. A single number is read as ``[x, x]`` where
  an interval is declared.
- :func:`reference`: the declaration as a markdown table (field, default, meaning): what
  ``docs/scenario.md`` shows of each section.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping
from typing import Annotated, Any, TypeVar, get_args, get_origin, get_type_hints

import msgspec

from auv_mission.common.validation import InputError, msgspec_problem

INTERVAL = msgspec.Meta(extra={"interval": True})
"""Marks a ``tuple[low, high]`` field: ``low <= high``, and a single number means ``[x, x]``."""

T = TypeVar("T")


@dataclasses.dataclass(frozen=True)
class Declared:
    """The base of a declared dataclass (module docstring)."""

    def __post_init__(self) -> None:
        hints = _hints(type(self))
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            for where, number in _numbers(f.name, value):
                if not math.isfinite(number):
                    raise ValueError(f"{where} = {number!r}: must be finite")
            if _is_interval(hints[f.name]) and value[0] > value[1]:
                raise ValueError(f"{f.name} = {list(value)!r}: must be [low, high] with low <= high")


def _numbers(name: str, value: object) -> list[tuple[str, float]]:
    """The floats of a field's value, with where they are (``name``, ``name[1]``)."""
    if isinstance(value, float):
        return [(name, value)]
    if isinstance(value, tuple) and not any(dataclasses.is_dataclass(v) for v in value):
        return [pair for i, v in enumerate(value) for pair in _numbers(f"{name}[{i}]", v)]
    return []


_HINTS: dict[str, dict[str, Any]] = {}


def _hints(cls: type) -> dict[str, Any]:
    """The type hints of a declared class, with their ``Meta`` (once per class)."""
    name = f"{cls.__module__}.{cls.__qualname__}"
    if name not in _HINTS:
        _HINTS[name] = get_type_hints(cls, include_extras=True)
    return _HINTS[name]


def _metas(hint: Any) -> list[msgspec.Meta]:
    if get_origin(hint) is Annotated:
        return [m for m in get_args(hint)[1:] if isinstance(m, msgspec.Meta)]
    return []


def _is_interval(hint: Any) -> bool:
    return any(m.extra == INTERVAL.extra for m in _metas(hint))


def _bare(hint: Any) -> Any:
    """The type under ``Annotated``."""
    return get_args(hint)[0] if get_origin(hint) is Annotated else hint


def _declared_in(hint: Any) -> tuple[type | None, bool]:
    """The declared dataclass a field holds (``many``: a tuple of them), or ``(None, False)``."""
    bare = _bare(hint)
    if isinstance(bare, type) and dataclasses.is_dataclass(bare):
        return bare, False
    args = get_args(bare)
    if get_origin(bare) is tuple and len(args) == 2 and args[1] is Ellipsis:
        inner = _bare(args[0])
        if isinstance(inner, type) and dataclasses.is_dataclass(inner):
            return inner, True
    return None, False


def _normalised(cls: type, data: object, path: str, widened: set[str]) -> object:
    """``data`` with single numbers as ``[x, x]`` where an interval is declared (their paths
    added to ``widened``), unknown fields refused (an :class:`InputError` naming the first),
    nested tables done alike."""
    if not isinstance(data, Mapping):
        raise InputError(path or "<root>", data, "must be a table")
    hints = _hints(cls)
    out: dict[str, object] = {}
    for name, value in data.items():
        where = f"{path}.{name}" if path else str(name)
        if name not in hints:
            raise InputError(where, value, "is not a known field")
        hint = hints[name]
        inner, many = _declared_in(hint)
        if inner is not None and many and isinstance(value, list):
            value = [_normalised(inner, item, f"{where}[{i}]", widened) for i, item in enumerate(value)]
        elif inner is not None and not many:
            value = _normalised(inner, value, where, widened)
        elif _is_interval(hint) and isinstance(value, int | float) and not isinstance(value, bool):
            value = [value, value]
            widened.add(where)
        out[str(name)] = value
    return out


def read(cls: type[T], data: object, path: str = "") -> T:
    """``data`` (a parsed TOML or JSON table) as the declared dataclass ``cls`` (module docstring);
    errors name fields below ``path``."""
    widened: set[str] = set()
    document = _normalised(cls, data, path, widened)
    try:
        return msgspec.convert(document, cls)
    except msgspec.ValidationError as exc:
        where, value, problem = msgspec_problem(exc, document)
        name = ".".join(p for p in (path, where) if p).replace(".[", "[")
        scalar = name.rpartition("[")[0]
        if scalar in widened:  # the single number given, not the [x, x] it was read as
            name = scalar
        raise InputError(name or "<root>", value, problem) from None


def reference(cls: type) -> str:
    """The markdown table of ``cls``'s fields: name, default, meaning (nested sections left out;
    a list of declared items gets one row naming the item's fields)."""
    rows = ["| field | default | meaning |", "| --- | --- | --- |"]
    hints = _hints(cls)
    for f in dataclasses.fields(cls):
        hint = hints[f.name]
        inner, many = _declared_in(hint)
        if inner is not None and not many:
            continue
        meaning = next((m.description for m in _metas(hint) if m.description), "")
        if inner is not None:
            item = ", ".join(f"`{g.name}`" for g in dataclasses.fields(inner))
            rows.append(f"| `{f.name}` | none | {meaning}: each with {item} |")
            continue
        factory = f.default_factory
        default = factory() if callable(factory) else f.default
        rows.append(f"| `{f.name}` | {_shown(default)} | {meaning} |")
    return "\n".join(rows)


def _shown(value: object) -> str:
    """A default as the TOML/JSON a user would write (``none`` when there is none)."""
    if value is None or value == ():
        return "none"
    return f"`{json.dumps(list(value) if isinstance(value, tuple) else value)}`"
