"""Validation at the boundary: typed field readers that name the field and the value.

Every file and message that enters the system (scenario files, route problems, later the bus
messages) is read through :class:`Fields`, so a bad input always fails with an
:class:`InputError` whose text names the dotted field path and the offending value, e.g.
``map.cell_m = -5: must be > 0``. The command line turns that error into exit code 2.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Mapping, Sequence
from typing import Any, TypeVar

T = TypeVar("T")


class InputError(ValueError):
    """A bad input value: ``field`` is the dotted path, ``value`` what was given."""

    def __init__(self, field: str, value: object, expected: str) -> None:
        self.field = field
        self.value = value
        self.expected = expected
        super().__init__(f"{field} = {_show(value)}: {expected}")


def _show(value: object) -> str:
    """The value as the user wrote it; long lists and tables are cut, strings (paths) never."""
    text = repr(value)
    return text if isinstance(value, str) or len(text) <= 80 else text[:77] + "..."


_MISSING = object()


def _is_number(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def check_number(
    field: str,
    value: object,
    *,
    gt: float | None = None,
    ge: float | None = None,
    lt: float | None = None,
    le: float | None = None,
) -> float:
    """``value`` as a finite float within the given bounds, else :class:`InputError`."""
    if not _is_number(value):
        raise InputError(field, value, "must be a number")
    number = float(value)  # type: ignore[arg-type]
    if not math.isfinite(number):
        raise InputError(field, value, "must be finite")
    if gt is not None and not number > gt:
        raise InputError(field, value, f"must be > {gt:g}")
    if ge is not None and not number >= ge:
        raise InputError(field, value, f"must be >= {ge:g}")
    if lt is not None and not number < lt:
        raise InputError(field, value, f"must be < {lt:g}")
    if le is not None and not number <= le:
        raise InputError(field, value, f"must be <= {le:g}")
    return number


class Fields:
    """Reads one table (a mapping) of an input, field by field, and rejects unknown fields.

    ``path`` is the dotted prefix used in messages (``"map"``, ``"edges[3]"``). Call
    :meth:`done` once every field was read: a field nobody read is a typo and an error.
    """

    def __init__(self, table: object, path: str = "") -> None:
        if not isinstance(table, Mapping):
            raise InputError(path or "<root>", table, "must be a table/object")
        self._table: Mapping[str, Any] = table
        self._path = path
        self._seen: set[str] = set()

    def name(self, key: str) -> str:
        """The dotted path of ``key`` within this table."""
        return f"{self._path}.{key}" if self._path else key

    def raw(self, key: str, default: Any = _MISSING) -> Any:
        """The value as given; a missing field without a default is an error."""
        self._seen.add(key)
        if key in self._table:
            return self._table[key]
        if default is _MISSING:
            raise InputError(self.name(key), None, "is required")
        return default

    def number(
        self,
        key: str,
        default: float | None = None,
        *,
        gt: float | None = None,
        ge: float | None = None,
        lt: float | None = None,
        le: float | None = None,
    ) -> float:
        value = self.raw(key, _MISSING if default is None else default)
        return check_number(self.name(key), value, gt=gt, ge=ge, lt=lt, le=le)

    def integer(
        self, key: str, default: int | None = None, *, ge: int | None = None, le: int | None = None
    ) -> int:
        value = self.raw(key, _MISSING if default is None else default)
        if not isinstance(value, int) or isinstance(value, bool):
            raise InputError(self.name(key), value, "must be an integer")
        check_number(self.name(key), value, ge=ge, le=le)
        return value

    def optional_integer(self, key: str, *, ge: int | None = None) -> int | None:
        if self.raw(key, None) is None:
            return None
        return self.integer(key, ge=ge)

    def string(self, key: str, default: str | None = None, *, choices: Sequence[str] = ()) -> str:
        value = self.raw(key, _MISSING if default is None else default)
        if not isinstance(value, str):
            raise InputError(self.name(key), value, "must be a string")
        if choices and value not in choices:
            raise InputError(self.name(key), value, "must be one of " + ", ".join(choices))
        return value

    def boolean(self, key: str, default: bool) -> bool:
        value = self.raw(key, default)
        if not isinstance(value, bool):
            raise InputError(self.name(key), value, "must be true or false")
        return value

    def vector(self, key: str, length: int, default: Sequence[float] | None = None) -> tuple[float, ...]:
        """A list of ``length`` finite numbers."""
        value = self.raw(key, _MISSING if default is None else list(default))
        return check_vector(self.name(key), value, length)

    def interval(
        self,
        key: str,
        default: tuple[float, float],
        *,
        ge: float | None = None,
        le: float | None = None,
        gt: float | None = None,
    ) -> tuple[float, float]:
        """A ``[low, high]`` pair with low <= high (a single number means ``[x, x]``)."""
        value = self.raw(key, list(default))
        name = self.name(key)
        if _is_number(value):
            value = [value, value]
        low, high = check_vector(name, value, 2)
        for bound in (low, high):
            check_number(name, bound, ge=ge, le=le, gt=gt)
        if low > high:
            raise InputError(name, value, "must be [low, high] with low <= high")
        return low, high

    def table(self, key: str) -> Fields:
        """A nested table (missing means empty)."""
        return Fields(self.raw(key, {}), self.name(key))

    def tables(self, key: str) -> list[Fields]:
        """A list of nested tables (missing means none)."""
        value = self.raw(key, [])
        if not isinstance(value, list):
            raise InputError(self.name(key), value, "must be a list of tables")
        return [Fields(item, f"{self.name(key)}[{i}]") for i, item in enumerate(value)]

    def done(self) -> None:
        """Reject any field that was given but never read."""
        unknown = sorted(set(self._table) - self._seen)
        if unknown:
            raise InputError(self.name(unknown[0]), self._table[unknown[0]], "is not a known field")


def check_vector(field: str, value: object, length: int) -> tuple[float, ...]:
    """``value`` as a tuple of ``length`` finite floats."""
    if not isinstance(value, list | tuple) or len(value) != length:
        raise InputError(field, value, f"must be a list of {length} numbers")
    return tuple(check_number(f"{field}[{i}]", v) for i, v in enumerate(value))


def within(prefix: str, strip: str, read: Callable[[Any], T], data: object) -> T:
    """``read(data)``, an :class:`InputError` renamed from the message's root.

    E.g. a path problem read from a request's ``body.problem``: its ``start`` becomes
    ``body.problem.start``; ``strip`` drops a prefix the reader adds (``"path_planner."``).
    """
    try:
        return read(data)
    except InputError as exc:
        inner = "" if strip and exc.field == strip.rstrip(".") else exc.field.removeprefix(strip)
        name = prefix if inner in ("", "<root>") else f"{prefix}.{inner}"
        raise InputError(name, exc.value, exc.expected) from exc


_PATH_STEP = re.compile(r"\.([A-Za-z_][A-Za-z0-9_]*)|\[(\d+)\]")
_PHRASES = (
    (
        re.compile(r"Expected `(?:float|int)` (>=|>|<=|<) (-?[\d.e+]+)$"),
        lambda m: f"must be {m[1]} {float(m[2]):g}",
    ),
    (re.compile(r"Expected `float`, got `\w+`$"), lambda m: "must be a number"),
    (re.compile(r"Expected `int`, got `\w+`$"), lambda m: "must be an integer"),
    (re.compile(r"Expected `bool`, got `\w+`$"), lambda m: "must be true or false"),
    (re.compile(r"Expected `str`, got `\w+`$"), lambda m: "must be a string"),
    (re.compile(r"Expected `object`, got `\w+`$"), lambda m: "must be a table"),
    (re.compile(r"Expected `array`, got `\w+`$"), lambda m: "must be a list"),
    (re.compile(r"Expected `array` of length (\d+), got \d+$"), lambda m: f"must be a list of {m[1]}"),
    (re.compile(r"Invalid enum value (.*)$"), lambda m: "is not one of the names allowed here"),
)


def msgspec_problem(exc: Exception, document: object) -> tuple[str, object, str]:
    """``(field, value, problem)`` of a ``msgspec.ValidationError`` on ``document``.

    msgspec says ``"PROBLEM - at `$.a.b[2]`"``: the field is the dotted path below the document
    (``a.b[2]``; ``""`` for the document itself), the value is looked up in ``document``, and the
    problem is said as :class:`InputError` says it (``must be > 0``). A ``__post_init__`` check
    that says ``"name = value: problem"`` names its field below the path.
    """
    text = str(exc)
    problem, at, where = text.rpartition(" - at `")
    if not at:  # an error of the document as a whole
        problem, where = text, "$`"
    path = where.rstrip("`")[1:]
    value: object = document
    for name, index in _PATH_STEP.findall(path):
        try:
            value = value[name] if name else value[int(index)]  # type: ignore[index]
        except (KeyError, IndexError, TypeError):
            value = None
            break
    field = path.removeprefix(".")
    inner = re.match(r"(\w+)((?:\[\d+\])?) = (.*?): (.*)$", problem)  # a __post_init__ check
    missing = re.match(r"Object missing required field `(\w+)`$", problem)
    unknown = re.match(r"Object contains unknown field `(\w+)`$", problem)
    if inner or missing or unknown:
        match = inner or missing or unknown
        assert match is not None
        name, index = match.group(1), inner.group(2) if inner else ""
        field = f"{field}.{name}{index}" if field else f"{name}{index}"
        value = value.get(name) if isinstance(value, Mapping) else None
        if index and isinstance(value, list):
            value = value[int(index[1:-1])]
        problem = inner.group(4) if inner else "is required" if missing else "is not a known field"
    for pattern, phrase in _PHRASES:
        found = pattern.match(problem)
        if found:
            problem = phrase(found)
            break
    return field, value, problem
