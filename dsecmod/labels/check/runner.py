"""Running the rules: `check` builds each label set's `Subject` (events from a converted folder or a raw sequence)
and runs every registered rule it can; `pair` and `converted_folders` match the label sets with their sources."""

from __future__ import annotations

from pathlib import Path
from typing import TypeVar

import numpy as np

from dsecmod.converted import FRAMES_FILE
from dsecmod.dsec.sequence import Sequence
from dsecmod.errors import DsecmodError
from dsecmod.geometry.targets import RECTIFIED_EVENT_FRAME
from dsecmod.labels.check.config import CheckConfig
from dsecmod.labels.check.records import RULES, Finding
from dsecmod.labels.check.sources import converted_event_source, raw_event_source, raw_source_of
from dsecmod.labels.check.subject import Subject
from dsecmod.labels.collection import LabelSet, require_labels_of
from dsecmod.labels.split import Split, load_split

T = TypeVar("T")


def check(
    sets: dict[str, LabelSet],
    config: CheckConfig,
    sequences: dict[str, Sequence] | None = None,
    converted: dict[str, Path] | None = None,
    split: Split | None = None,
) -> list[Finding]:
    """All findings of every set, sorted by sequence, frame, track and code. Events and frames come from
    `converted[name]` or else `sequences[name]`; without either, event rules are skipped and `frame-outside`
    uses labels.yaml's `n_frames` when known. `split` defaults to `load_split(config.split)`."""
    split = split or load_split(config.split)
    findings: list[Finding] = []
    for name, label_set in sorted(sets.items()):
        source, raw = None, None
        if converted and name in converted:
            source = converted_event_source(Path(converted[name]), label_set.meta.frame_space, config.event_window)
            raw = raw_source_of(Path(converted[name]))
        elif sequences and name in sequences:
            source = raw_event_source(sequences[name], label_set.meta.frame_space, config.event_window)
            raw = sequences[name]
        if label_set.meta.frame_space != RECTIFIED_EVENT_FRAME:
            raw = None  # the motion estimator works in the rectified event frame
        frames = source.frames if source else None
        if frames is None and label_set.meta.n_frames is not None:
            frames = np.arange(label_set.meta.n_frames)
        subject = Subject(name, label_set, config, frames, split, source, raw)
        for r in RULES.values():
            if subject.has(r.needs):
                findings += r.findings(subject)
    return sorted(
        findings,
        key=lambda f: (
            f.sequence,
            -1 if f.frame is None else f.frame,
            -1 if f.track_id is None else f.track_id,
            f.code,
        ),
    )


def converted_folders(path: Path) -> dict[str, Path]:
    """A converted sequence folder (holding frames.csv) or a root of them, keyed by sequence name."""
    if (path / FRAMES_FILE).is_file():
        return {path.name: path}
    found = {p.parent.name: p.parent for p in sorted(path.glob(f"*/{FRAMES_FILE}"))}
    if not found:
        raise DsecmodError(
            "no converted sequence found",
            path,
            "give a folder written by `dsecmod convert` (OUT/<seq>/ with frames.csv) or its OUT",
        )
    return found


def pair(sets: dict[str, LabelSet], sources: dict[str, T], where: str | Path) -> dict[str, T]:
    """Sources keyed by the label set they belong to, by name: labels meet only the sequence they are of (the
    labels of another sequence of the same length would be checked against the wrong events without a word)."""
    if len(sets) == 1 and len(sources) == 1:
        (name, label_set), (source_name, source) = next(iter(sets.items())), next(iter(sources.items()))
        require_labels_of(label_set, source_name, where)
        return {name: source}
    matched = {name: sources[name] for name in sets if name in sources}
    if not matched:
        raise DsecmodError(
            f"none of the sequences {', '.join(sorted(sources))} has labels here ({', '.join(sorted(sets))})",
            where,
            "give the sequences the labels belong to",
        )
    return matched
