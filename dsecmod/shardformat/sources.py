"""What both exports and `ConvertedClips` take: the labelled converted sequences under a root, each with its split
part, named so that they make valid WebDataset keys."""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from dsecmod.converted import ConvertedSequence, find_converted
from dsecmod.errors import DsecmodError
from dsecmod.labels.split import load_split
from dsecmod.protocol import LABELS_CSV

SAFE_NAME = re.compile(r"^[A-Za-z0-9_-]+$")  # no dot: WebDataset splits key and extension at the first dot


@dataclass(frozen=True)
class Labelled:
    """The labelled converted sequences under a root, their split parts, and the unlabelled ones left out."""

    sequences: list[ConvertedSequence]  # labelled, by name
    parts: dict[str, str]  # sequence -> split part
    unlabelled: list[str]  # converted sequences without labels.csv, left out


def labelled_sequences(root: str | Path, split_name: str) -> Labelled:
    """Every converted sequence under `root` that has labels, with its part of split `split_name` (a name in
    annotations/splits/ or a file). Folders are absolute: tasks may run in other processes and on other nodes."""
    split = load_split(split_name)
    found = find_converted(Path(root).resolve())
    sequences = [s for s in found if (s.folder / LABELS_CSV).is_file()]
    if not sequences:
        raise DsecmodError(
            "no converted sequence has labels (labels.csv)",
            root,
            "convert sequences that have labels, or give convert --labels",
        )
    bad = [s.name for s in sequences if not SAFE_NAME.match(s.name)]
    if bad:
        raise DsecmodError(
            f"sequence names {bad} hold characters other than letters, digits, _ and -",
            sequences[0].folder.parent,
            "rename them (a dot would break WebDataset's keys)",
        )
    parts = split.parts_of([s.name for s in sequences])
    if not all(SAFE_NAME.match(p) for p in parts.values()):
        raise DsecmodError(
            f"split parts {sorted(set(parts.values()))} must be letters, digits, _ and -",
            split_name,
            "rename the parts in the split file",
        )
    return Labelled(sequences, parts, [s.name for s in found if s not in sequences])
