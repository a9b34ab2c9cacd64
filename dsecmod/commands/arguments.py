"""Argument values shared by several commands, parsed into what the library takes."""

from __future__ import annotations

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
