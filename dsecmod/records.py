"""Typed records from what a JSON or YAML file held: `record_from_data(cls, data)` builds a frozen dataclass and
checks every value against its field's type, so a schema is its dataclass alone (no second list of keys).

Types understood: dataclasses, `Literal[...]`, `dict[K, V]`, `list[X]`, `tuple[X, ...]` (from a list), `X | None`, `Any`, and
plain classes (`int` takes no bool, `float` also takes an int).
"""

from __future__ import annotations

import dataclasses
import types
from typing import Any, Literal, TypeVar, get_args, get_origin, get_type_hints

T = TypeVar("T")


class RecordError(ValueError):
    """A value that does not fit the record; the message names it by its path, e.g. `splits.train.samples`."""


def record_from_data(cls: type[T], data: object) -> T:
    built: T = _build(cls, data, "")
    return built


def _build(hint: Any, value: object, where: str) -> Any:
    """`value` as type `hint` (containers rebuilt, records constructed), else a RecordError naming `where`."""
    if dataclasses.is_dataclass(hint) and isinstance(hint, type):
        if not isinstance(value, dict):
            raise RecordError(f"{where or 'the file'} is a {type(value).__name__}, not a mapping")
        names = [f.name for f in dataclasses.fields(hint)]
        missing = [n for n in names if n not in value]
        if missing:
            raise RecordError(f"{where or 'the file'} lacks {', '.join(missing)}")
        hints = get_type_hints(hint)
        return hint(**{n: _build(hints[n], value[n], f"{where}.{n}" if where else n) for n in names})
    if hint is Any:
        return value
    origin, args = get_origin(hint), get_args(hint)
    if isinstance(hint, types.UnionType):
        for arg in args:
            try:
                return _build(arg, value, where)
            except RecordError:
                continue
        raise RecordError(f"{where} is {value!r:.60}, expected {hint}")
    if origin is Literal:
        if value in args:
            return value
        raise RecordError(f"{where} is {value!r:.60}, expected one of {', '.join(map(str, args))}")
    if origin is dict and isinstance(value, dict):
        return {_build(args[0], k, where): _build(args[1], v, f"{where}.{k}") for k, v in value.items()}
    if origin in (list, tuple) and isinstance(value, list | tuple):
        items = [_build(args[0], v, f"{where}[{i}]") for i, v in enumerate(value)]
        return items if origin is list else tuple(items)
    if isinstance(hint, type) and origin is None:
        if hint is float and isinstance(value, int) and not isinstance(value, bool):
            return value
        if isinstance(value, hint) and (hint is bool or not isinstance(value, bool)):
            return value
    raise RecordError(f"{where} is {value!r:.60}, expected {getattr(hint, '__name__', hint)}")
