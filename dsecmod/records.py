"""Typed records from what a JSON or YAML file held: `record_from_data(cls, data)` builds a frozen dataclass and
checks every value against its field's type, so a schema is its dataclass alone (no second list of keys).

Configs a user writes go through `load_config(cls, path, ...)` (a YAML file) or `config_from_data(cls, data, where,
...)` (a mapping read otherwise): a key left out takes its default, an unknown key, a value of the wrong type or one
the dataclass refuses (its `__post_init__` checks) is one `DsecmodError` naming the file and the fix. A new config
key is one field of its dataclass; nothing else lists the keys.

Types understood: dataclasses, `Literal[...]`, `dict[K, V]`, `list[X]`, `tuple[X, ...]` (from a list), `X | None`, `Any`,
and plain classes (`int` takes no bool, `float` also takes an int).
"""

from __future__ import annotations

import dataclasses
import types
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, Literal, TypeVar, Union, get_args, get_origin, get_type_hints

from dsecmod.errors import DsecmodError
from dsecmod.files import read_yaml_mapping

T = TypeVar("T")


class RecordError(ValueError):
    """A value that does not fit the record; the message names it by its path, e.g. `splits.train.samples`."""


def record_from_data(cls: type[T], data: object) -> T:
    """`data` as a record of dataclass `cls`, every value checked against its field's type; a RecordError naming the
    first value that does not fit."""
    built: T = _build(cls, data, "")
    return built


def _build(hint: Any, value: object, where: str) -> Any:
    """`value` as type `hint` (containers rebuilt, records constructed), else a RecordError naming `where`."""
    if dataclasses.is_dataclass(hint) and isinstance(hint, type):
        if isinstance(value, hint):  # a record already built (e.g. by a config's parser)
            return value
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
    if isinstance(hint, types.UnionType) or origin is Union:  # X | Y, and Literal[...] | Literal[...]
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


def field_defaults(cls: type[Any]) -> dict[str, Any]:
    """The default of each field of dataclass `cls` that has one (a `default_factory` called)."""
    out: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        if f.default is not dataclasses.MISSING:
            out[f.name] = f.default
        elif f.default_factory is not dataclasses.MISSING:
            out[f.name] = f.default_factory()
    return out


def config_from_data(
    cls: type[T],
    data: object,
    where: str | Path | None,
    what: str,
    fix: str | None = None,
    defaults: Mapping[str, Any] | None = None,
    parsers: Mapping[str, Callable[[Any], Any]] | None = None,
) -> T:
    """The config dataclass `cls` from the mapping `data` the user wrote in `where` (`what` it is, e.g. "model
    config"). A key `data` leaves out takes `defaults`' value, else the field's default; `parsers` turn a written value
    into the field's (e.g. a window preset name into its windows). An unknown key, a value of the wrong type, or one
    the dataclass or a parser refuses is one `DsecmodError` naming `where` (an error naming its own file keeps it)
    and `fix` (by default: the known keys)."""
    names = [f.name for f in dataclasses.fields(cls)]  # type: ignore[arg-type]  # cls is a dataclass
    keys_fix = f"use only: {', '.join(sorted(names))}"
    if not isinstance(data, dict):
        raise DsecmodError(f"{what} must be a mapping of keys to values, not a {type(data).__name__}", where, fix)
    unknown = sorted(set(data) - set(names))
    if unknown:
        raise DsecmodError(f"unknown {what} keys {unknown}", where, fix or keys_fix)
    written = {**(defaults or {}), **data}
    missing = [n for n in names if n not in written and n not in field_defaults(cls)]
    if missing:
        raise DsecmodError(f"{what} lacks {', '.join(missing)}", where, fix or f"give {', '.join(missing)}")
    try:
        values = {k: (parsers[k](v) if parsers and k in parsers else v) for k, v in written.items()}
        return record_from_data(cls, {**field_defaults(cls), **values})
    except RecordError as exc:
        raise DsecmodError(f"{what} {exc}", where, fix or "correct that value") from None
    except DsecmodError as exc:  # a value the dataclass (its __post_init__) or a parser refuses
        raise DsecmodError(exc.problem, exc.path or where, exc.fix) from None


def load_config(
    cls: type[T],
    path: str | Path | None,
    what: str,
    fix: str | None = None,
    section: str | None = None,
    defaults: Mapping[str, Any] | None = None,
    parsers: Mapping[str, Callable[[Any], Any]] | None = None,
    overrides: Mapping[str, Any] | None = None,
) -> T:
    """The config `cls` from the YAML file `path` (its `section`, where it holds several; None: no file, every key
    its default), `overrides` (e.g. command-line options) over what the file says; see `config_from_data`. A file
    that is missing, unreadable or not a YAML mapping is one `DsecmodError` naming it too."""
    data: object = {} if path is None else read_yaml_mapping(path, what, fix or "correct the file")
    if section is not None and isinstance(data, dict):
        data = data.get(section) or {}
    if overrides and isinstance(data, dict):
        data = {**data, **overrides}
    return config_from_data(cls, data, path, what, fix, defaults, parsers)
