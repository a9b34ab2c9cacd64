"""Dataset splits are data (annotations/splits/*.yaml): sequence names per split with their published sizes."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from importlib import resources

import yaml

from dsecmod.errors import DsecmodError


@dataclass(frozen=True)
class Split:
    name: str
    sequences: dict[str, dict[str, tuple[str, ...]]]  # split name ("train", "test") -> sequence names
    frames: dict[str, int]  # sequence -> published frame count
    tubes: dict[str, int]  # sequence -> published tube count

    def split_of(self, sequence: str) -> str | None:
        return next((k for k, names in self.sequences.items() if sequence in names), None)


@cache
def load_split(name: str = "dsec-mod") -> Split:
    folder = resources.files("dsecmod.annotations") / "splits"
    path = folder / f"{name}.yaml"
    if not path.is_file():
        known = sorted(p.name.removesuffix(".yaml") for p in folder.iterdir() if p.name.endswith(".yaml"))
        raise DsecmodError(f"unknown split '{name}'", fix=f"use one of {', '.join(known)}")
    data = yaml.safe_load(path.read_text())
    parts = {k: v for k, v in data.items() if isinstance(v, dict)}
    return Split(
        name=data["name"],
        sequences={k: tuple(v) for k, v in parts.items()},  # type: ignore[misc]
        frames={s: int(e["frames"]) for v in parts.values() for s, e in v.items()},
        tubes={s: int(e["tubes"]) for v in parts.values() for s, e in v.items()},
    )
