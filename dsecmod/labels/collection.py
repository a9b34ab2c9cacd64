"""Label sets of many sequences: what every `labels` command reads and writes.

LABELS (here and in every command) is a labels.csv, a folder holding one, or a folder of sequence folders
`DIR/<seq>/labels.csv` as `dsecmod labels import --out DIR` writes them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from dsecmod.errors import DsecmodError
from dsecmod.labels.canonical import LabelsMeta, read_labels, write_labels


@dataclass(frozen=True)
class LabelSet:
    """One sequence's boxes (LABEL_DTYPE table) with its metadata; the sequence's frame count, where known, is
    `meta.n_frames` (labels.yaml's), its one home."""

    sequence: str
    table: np.ndarray
    meta: LabelsMeta


@dataclass
class ImportResult:
    """What an importer produced, and what the source held that the canonical format cannot (never silent)."""

    sets: dict[str, LabelSet]
    warnings: list[str] = field(default_factory=list)
    splits: dict[str, list[str]] = field(default_factory=dict)  # e.g. {"train": [...], "test": [...]}


def load_label_sets(path: str | Path) -> dict[str, LabelSet]:
    """Every sequence's labels under `path` (see the module docstring), keyed by sequence name."""
    path = Path(path)
    if path.is_file() or (path / "labels.csv").is_file():
        table, meta = read_labels(path)
        folder = path.parent if path.is_file() else path
        name = meta.sequence if meta else folder.name
        return {name: LabelSet(name, table, meta or LabelsMeta(sequence=name, source=str(path)))}
    if path.is_dir():
        sets = {}
        for csv_path in sorted(path.glob("*/labels.csv")):
            table, meta = read_labels(csv_path)
            name = csv_path.parent.name
            sets[name] = LabelSet(name, table, meta or LabelsMeta(sequence=name, source=str(csv_path)))
        if sets:
            return sets
    raise DsecmodError("no labels found", path, "give a labels.csv, a folder holding one, or DIR/<seq>/labels.csv")


def write_label_sets(out: str | Path, sets: dict[str, LabelSet]) -> list[Path]:
    """Write `out/<seq>/labels.csv` + labels.yaml per sequence (atomic per file); returns the csv paths."""
    out = Path(out)
    return [write_labels(out / name, s.table, s.meta) for name, s in sorted(sets.items())]
