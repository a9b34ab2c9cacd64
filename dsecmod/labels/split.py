"""Dataset splits are data (annotations/splits/*.yaml): sequence names per split with their published sizes, and
optionally name patterns for sequences no list names (e.g. synthetic ones)."""

from __future__ import annotations

from dataclasses import dataclass
from fnmatch import fnmatchcase
from functools import cache
from pathlib import Path
from typing import Any

from dsecmod.errors import DsecmodError
from dsecmod.files import load_annotation, read_yaml_mapping

SPLIT_FIX = (
    "a split YAML holds `name`, parts such as `train:`/`test:` (lists of names or {name: {frames, tubes}}) "
    "and optionally `patterns: [{match: GLOB, split: PART}]` (see annotations/splits/)"
)


@dataclass(frozen=True)
class Split:
    """A split (annotations/splits/<name>.yaml or a user's file): the sequences of each part, name patterns for the
    others, and the published frame and tube counts."""

    name: str
    sequences: dict[str, tuple[str, ...]]  # split name ("train", "test") -> sequence names
    frames: dict[str, int]  # sequence -> published frame count (where the split file gives one)
    tubes: dict[str, int]  # sequence -> published tube count (where the split file gives one)
    patterns: tuple[tuple[str, str], ...] = ()  # (glob, part) for sequences no list names, first match wins

    def part_of(self, sequence: str) -> str | None:
        """The part (train, test, ...) `sequence` belongs to: a list naming it, else the first matching pattern."""
        for part, names in self.sequences.items():
            if sequence in names:
                return part
        return next((part for glob, part in self.patterns if fnmatchcase(sequence, glob)), None)

    def parts_of(self, sequences: list[str]) -> dict[str, str]:
        """Each sequence's part; sequences in none are one error listing them."""
        parts = {name: self.part_of(name) for name in sequences}
        loose = [name for name, part in parts.items() if part is None]
        if loose:
            raise DsecmodError(
                f"sequences {loose} are in no part of split '{self.name}'",
                None,
                "give --split-file NAME (annotations/splits/) or --split-file FILE naming them, e.g. "
                "annotations/splits/synthetic.yaml (name patterns)",
            )
        return {name: part for name, part in parts.items() if part is not None}  # none is None after the check


@cache
def load_split(name: str = "dsec-mod") -> Split:
    """A split of annotations/splits/ by name, or a split YAML file by path."""
    if name.endswith((".yaml", ".yml")) or "/" in name:
        fix = f"give a split YAML file or the name of one in annotations/splits/. {SPLIT_FIX}"
        return _split(read_yaml_mapping(name, "split file", fix), Path(name))
    return _split(load_annotation("splits", name, "split"), None)


def _split(data: dict[str, Any], path: Path | None) -> Split:
    try:
        parts = {k: v for k, v in data.items() if k not in ("name", "patterns")}
        entries = {k: dict(v) if isinstance(v, dict) else {str(s): {} for s in v} for k, v in parts.items()}
        return Split(
            name=str(data.get("name", path.stem if path else "split")),
            sequences={k: tuple(v) for k, v in entries.items()},
            frames={s: int(e["frames"]) for v in entries.values() for s, e in v.items() if e and "frames" in e},
            tubes={s: int(e["tubes"]) for v in entries.values() for s, e in v.items() if e and "tubes" in e},
            patterns=tuple((str(p["match"]), str(p["split"])) for p in data.get("patterns") or ()),
        )
    except (TypeError, KeyError, ValueError, AttributeError):
        raise DsecmodError("split is malformed", path, SPLIT_FIX) from None
