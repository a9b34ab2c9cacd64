"""`Registry[T]`: the one kind of name -> object table behind every "add one entry" extension point (label formats,
event representations, models, check rules).

One way to register: `REG.register(name, obj)`, or `@REG.register(name)` over a class or function (a decorator
that builds its own entry, as check rules do, calls `REG.register(name, entry)`). A name is registered once (twice
is a programming error, a `ValueError`). `REG[name]` of an unknown name is one `DsecmodError` listing the known
names, so every extension point words it alike; it is also a `KeyError`, so `REG.get(name, default)` is a dict's.
`name in REG`, `len(REG)`, `list(REG)`, `REG.items()` and `REG.values()` go in registration order (the order of
help texts and docs tables). It imports nothing but `errors`: `dsecmod --help` may import any registry.
"""

from __future__ import annotations

from collections.abc import Callable, ItemsView, Iterator, KeysView, Mapping, ValuesView
from typing import TypeVar, cast, overload

from dsecmod.errors import DsecmodError

T = TypeVar("T")
U = TypeVar("U")


class UnknownName(DsecmodError, KeyError):
    """A name no entry of a registry has: a user error (it lists the known names) that is also the `KeyError` a
    mapping raises, so `REG.get(name, default)` works as on a dict."""


class Registry(Mapping[str, T]):
    """Named objects of one kind, in registration order. `what` names the kind in the unknown-name error
    ("unknown label format 'yolo'. Fix: use one of: renet-pkl, ...")."""

    def __init__(self, what: str) -> None:
        self.what = what
        self._entries: dict[str, T] = {}

    @overload
    def register(self, name: str) -> Callable[[U], U]: ...

    @overload
    def register(self, name: str, obj: T) -> T: ...

    def register(self, name: str, obj: T | None = None) -> T | Callable[[U], U]:
        """Register `obj` as `name` and return it; without `obj`, a decorator that registers what it decorates (a
        class or function that is a `T`) and returns it unchanged. A name registered twice is a `ValueError`."""
        if obj is None:

            def decorate(target: U) -> U:
                self._add(name, cast("T", target))
                return target

            return decorate
        self._add(name, obj)
        return obj

    def _add(self, name: str, obj: T) -> None:
        if name in self._entries:
            raise ValueError(f"{self.what} {name!r} is registered twice")
        self._entries[name] = obj

    def __getitem__(self, name: str) -> T:
        """The entry `name`; an unknown name is an `UnknownName` error listing the known ones."""
        try:
            return self._entries[name]
        except KeyError:
            raise UnknownName(f"unknown {self.what} '{name}'", fix=f"use one of: {', '.join(self)}") from None

    def __contains__(self, name: object) -> bool:
        return name in self._entries

    def __iter__(self) -> Iterator[str]:
        return iter(self._entries)

    def __len__(self) -> int:
        return len(self._entries)

    def keys(self) -> KeysView[str]:
        return self._entries.keys()

    def items(self) -> ItemsView[str, T]:
        return self._entries.items()

    def values(self) -> ValuesView[T]:
        return self._entries.values()

    def __repr__(self) -> str:
        return f"Registry({self.what!r}: {', '.join(self)})"
