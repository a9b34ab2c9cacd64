"""Dataset splits are data (annotations/splits/*.yaml): sequence names per split with their published sizes."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

from dsecmod.files import load_annotation


@dataclass(frozen=True)
class Split:
    name: str
    sequences: dict[str, dict[str, tuple[str, ...]]]  # split name ("train", "test") -> sequence names
    frames: dict[str, int]  # sequence -> published frame count
    tubes: dict[str, int]  # sequence -> published tube count


@cache
def load_split(name: str = "dsec-mod") -> Split:
    data = load_annotation("splits", name, "split")
    parts = {k: v for k, v in data.items() if isinstance(v, dict)}
    return Split(
        name=data["name"],
        sequences={k: tuple(v) for k, v in parts.items()},  # type: ignore[misc]
        frames={s: int(e["frames"]) for v in parts.values() for s, e in v.items()},
        tubes={s: int(e["tubes"]) for v in parts.values() for s, e in v.items()},
    )
