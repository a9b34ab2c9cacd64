"""The ground truth an evaluation scores against: the label sets of one part of a split, and their illumination."""

from __future__ import annotations

from pathlib import Path

from dsecmod.converted import META_FILE, ConvertedSequence
from dsecmod.dsec.illumination import sequence_illumination
from dsecmod.errors import DsecmodError
from dsecmod.labels.collection import LabelSet
from dsecmod.labels.split import load_split
from dsecmod.protocol import LABELS_CSV


def split_part(sets: dict[str, LabelSet], part: str, split_file: str, gt: str | Path) -> dict[str, LabelSet]:
    """The label sets of one part of the split (`part` 'all': every one)."""
    if part == "all":
        return sets
    split = load_split(split_file)
    if part not in split.sequences:
        raise DsecmodError(
            f"split {split.name} has no part '{part}'", gt, f"use --part all or one of {', '.join(split.sequences)}"
        )
    chosen = {name: s for name, s in sets.items() if split.part_of(name) == part}
    if not chosen:
        raise DsecmodError(
            f"none of the {len(sets)} sequences ({', '.join(list(sets)[:4])}) is in {split.name}'s {part} part",
            gt,
            "use --part all (the default), or a --split-file naming them",
        )
    return chosen


def illumination_by_sequence(names: list[str], gt: str | Path) -> dict[str, str | None]:
    """Each sequence's illumination, from its converted meta.yaml, else the known or synthetic one; an error when
    none is known."""
    illumination = {name: _illumination(name, _folder(Path(gt), name)) for name in names}
    if not any(illumination.values()):
        raise DsecmodError(
            "the illumination of no sequence is known",
            gt,
            "convert the sequences (meta.yaml records it), or list them in annotations/illumination.yaml",
        )
    return illumination


def _folder(gt: Path, name: str) -> Path:
    """The folder of sequence `name`'s labels.csv under LABELS (see load_label_sets)."""
    if gt.is_file():
        return gt.parent
    return gt if (gt / LABELS_CSV).is_file() else gt / name


def _illumination(name: str, folder: Path) -> str | None:
    if (folder / META_FILE).is_file():
        return ConvertedSequence.open(folder).illumination
    return sequence_illumination(name, folder)
