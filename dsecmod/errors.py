"""The one exception type for user errors: it names the file and the fix.

The CLI catches it once and prints a single line without a traceback; anything else is a bug.
"""

from __future__ import annotations

from pathlib import Path
from typing import TypeVar

Name = TypeVar("Name", bound=str)


class DsecmodError(Exception):
    """A problem with the user's input, not with dsecmod: says which file and how to fix it."""

    def __init__(self, problem: str, path: str | Path | None = None, fix: str | None = None) -> None:
        self.problem = problem
        self.path = None if path is None else Path(path)
        self.fix = fix
        super().__init__(str(self))

    def __reduce__(self) -> tuple[type[DsecmodError], tuple[str, Path | None, str | None]]:
        """Rebuilt from its parts when it crosses a process boundary (pools, Ray)."""
        return (DsecmodError, (self.problem, self.path, self.fix))

    def __str__(self) -> str:
        where = f"{self.path}: " if self.path is not None else ""
        fix = f" Fix: {self.fix}" if self.fix else ""
        return f"{where}{self.problem}.{fix}"


def one_of(name: str, known: tuple[Name, ...], what: str) -> Name:
    """`name` as the one of `known` it equals (a Literal name narrowed for the type checker); another name is a
    `DsecmodError` listing the known ones."""
    for option in known:
        if name == option:
            return option
    raise DsecmodError(f"unknown {what} '{name}'", fix=f"use one of: {', '.join(known)}")
