"""`dsecmod labels stats`: per split, sequence and class: frames, tracks, boxes, track lengths, box sizes and
objects per frame, from any label set (on the real DSEC-GT.pkl it reproduces the published figures)."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from dsecmod.labels.canonical import LABEL_DTYPE
from dsecmod.labels.collection import LabelSet
from dsecmod.labels.split import Split


@dataclass(frozen=True)
class Stats:
    """Figures of one group of boxes (a sequence, a class, a split or everything)."""

    sequences: int
    frames: int
    tracks: int
    boxes: int
    track_length: tuple[int, float, int]  # min, median, max frames
    box_width: tuple[float, float, float]
    box_height: tuple[float, float, float]
    objects_per_frame: tuple[float, int]  # mean over labelled frames, max


def frames_of(s: LabelSet) -> int:
    """The sequence's frame count: from its metadata, else its last labelled frame + 1."""
    return int(s.meta.n_frames) if s.meta.n_frames is not None else int(s.table["frame"].max(initial=-1)) + 1


def stats_of(sets: list[LabelSet], cls: str | None = None) -> Stats:
    """The figures of `sets` (of class `cls` only, when given): sequences, frames, tracks, boxes, track length in frames
    and box width and height in pixels (min, median, max), objects per frame (mean, max)."""
    tables = [s.table if cls is None else s.table[s.table["class"] == cls] for s in sets]
    lengths = np.concatenate([np.unique(t["track_id"], return_counts=True)[1] for t in tables] + [np.zeros(0, int)])
    per_frame = np.concatenate([np.unique(t["frame"], return_counts=True)[1] for t in tables] + [np.zeros(0, int)])
    boxes = np.concatenate(tables) if tables else np.zeros(0, LABEL_DTYPE)
    w = boxes["x2"] - boxes["x1"] if len(boxes) else np.zeros(0)
    h = boxes["y2"] - boxes["y1"] if len(boxes) else np.zeros(0)

    def spread(a: np.ndarray) -> tuple[float, float, float]:
        return (float(a.min()), float(np.median(a)), float(a.max())) if len(a) else (0.0, 0.0, 0.0)

    lo, med, hi = spread(lengths)
    return Stats(
        sequences=len(sets),
        frames=sum(frames_of(s) for s in sets),
        tracks=int(len(lengths)),
        boxes=int(len(boxes)),
        track_length=(int(lo), med, int(hi)),
        box_width=spread(w),
        box_height=spread(h),
        objects_per_frame=(float(per_frame.mean()) if len(per_frame) else 0.0, int(per_frame.max(initial=0))),
    )


def label_stats(sets: dict[str, LabelSet], split: Split | None) -> dict[str, Any]:
    """Nested figures: overall, per split (when the sequences are in `split`), per sequence, per class."""
    groups: dict[str, list[str]] = {}
    if split is not None:
        for part, names in split.sequences.items():
            inside = [n for n in names if n in sets]
            if inside:
                groups[part] = inside
    classes = sorted({str(c) for s in sets.values() for c in s.table["class"]})
    every = list(sets.values())
    return {
        "all": asdict(stats_of(every)),
        "splits": {k: asdict(stats_of([sets[n] for n in v])) for k, v in groups.items()},
        "sequences": {n: asdict(stats_of([s])) for n, s in sorted(sets.items())},
        "classes": {c: asdict(stats_of(every, c)) for c in classes},
    }


def format_stats(report: dict[str, Any]) -> str:
    """The table `dsecmod labels stats` prints from its report: a row for all, each split, each sequence and each
    class."""
    header = (
        f"{'':28} {'seqs':>5} {'frames':>8} {'tracks':>7} {'boxes':>8} {'track len min/med/max':>22} "
        f"{'box w med':>9} {'box h med':>9} {'obj/frame mean/max':>19}"
    )
    lines = [header]

    def row(name: str, s: dict[str, Any]) -> str:
        lo, med, hi = s["track_length"]
        mean, top = s["objects_per_frame"]
        return (
            f"{name:28} {s['sequences']:5d} {s['frames']:8,d} {s['tracks']:7,d} {s['boxes']:8,d} "
            f"{f'{lo}/{med:g}/{hi}':>22} {s['box_width'][1]:9.1f} {s['box_height'][1]:9.1f} "
            f"{f'{mean:.2f}/{top}':>19}"
        )

    lines.append(row("all", report["all"]))
    for name, s in report["splits"].items():
        lines.append(row(f"split {name}", s))
    lines.append("per sequence:")
    lines += [row(f"  {n}", s) for n, s in report["sequences"].items()]
    lines.append("per class:")
    lines += [row(f"  {c}", s) for c, s in report["classes"].items()]
    return "\n".join(lines)
