"""Argument values shared by several commands, parsed into what the library takes."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from dsecmod.errors import DsecmodError


def frame_range(text: str | None) -> slice | None:
    """--frames 'A:B' (either side may be empty) -> slice(A, B); None when not given."""
    if not text:
        return None
    try:
        a, b = text.split(":")
        return slice(int(a) if a else None, int(b) if b else None)
    except ValueError:
        raise DsecmodError(f"--frames '{text}' is not A:B", fix="e.g. --frames 0:100 or --frames 50:") from None


def name_list(text: str) -> tuple[str, ...]:
    """'a,b, c' -> ('a', 'b', 'c'), empty items dropped."""
    return tuple(item.strip() for item in text.split(",") if item.strip())


class _DeprecatedAlias(argparse.Action):
    """An old spelling of an option: sets the new option's value and says once, on stderr, what to write now."""

    def __init__(self, option_strings: list[str], dest: str, new: str = "", **kwargs: Any) -> None:
        super().__init__(option_strings, dest, **kwargs)
        self.new = new

    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: Any,
        option_string: str | None = None,
    ) -> None:
        print(
            f"{parser.prog}: warning: {option_string} is deprecated here and will go in the next release; "
            f"use {self.new}",
            file=sys.stderr,
        )
        setattr(namespace, self.dest, values)


def deprecated_alias(parser: argparse.ArgumentParser, old: str, new: argparse.Action) -> None:
    """Accept `old` (hidden from --help) as a deprecated spelling of the option `new` for one release."""
    converts: dict[str, Any] = {} if new.type is None else {"type": new.type}  # typeshed takes no type=None
    parser.add_argument(
        old,
        dest=new.dest,
        action=_DeprecatedAlias,
        new=new.option_strings[0],
        **converts,
        metavar=new.metavar,
        choices=new.choices,
        help=argparse.SUPPRESS,
    )
