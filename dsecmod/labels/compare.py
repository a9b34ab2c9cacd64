"""Two label sets of the same sequences, track against track: how a user measures proposals (e.g. `labels motion`
on DSEC-Detection tracks) against the release's labels.

Tracks are matched per sequence by spatio-temporal IoU: the sum over the frames both hold of the boxes' IoU,
over the frames either holds (so a track matched over half its life scores at most 0.5). Pairs at or above
`min_st_iou` are matched greedily, best first (each track at most once). Boxes are matched within matched tracks,
frame by frame, where their IoU is at least `min_box_iou`. Agreement of the moving flag is counted over matched
boxes and over matched tracks (a track's flag is the majority of its boxes); of the class over matched tracks.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from dsecmod.geometry.corners import paired_iou, table_corners
from dsecmod.labels.collection import LabelSet


@dataclass(frozen=True)
class TrackPair:
    """Two matched tracks of a sequence: their ids, their spatio-temporal IoU, their classes and their moving flags (the
    majority of each track's boxes)."""

    sequence: str
    track_a: int
    track_b: int
    st_iou: float
    class_a: str
    class_b: str
    moving_a: bool
    moving_b: bool


@dataclass(frozen=True)
class SequenceComparison:
    """One sequence's figures; the lists name the tracks (ids) concerned."""

    sequence: str
    tracks_a: int
    tracks_b: int
    matched: list[TrackPair]
    only_a: list[int]
    only_b: list[int]
    boxes_a: int
    boxes_b: int
    boxes_matched: int
    boxes_moving_agree: int
    tracks_moving_agree: int
    tracks_class_agree: int


@dataclass(frozen=True)
class Comparison:
    """All sequences of both sets: those in only one of them are listed, not compared."""

    sequences: list[SequenceComparison]
    only_in_a: list[str] = field(default_factory=list)
    only_in_b: list[str] = field(default_factory=list)

    def total(self, name: str) -> int:
        return sum(len(v) if isinstance(v := getattr(s, name), list) else int(v) for s in self.sequences)


def _tracks(table: np.ndarray) -> dict[int, dict[int, int]]:
    """track id -> {frame: row} (the last row of a duplicated frame)."""
    tracks: dict[int, dict[int, int]] = {}
    for row, (tid, frame) in enumerate(zip(table["track_id"].tolist(), table["frame"].tolist(), strict=True)):
        tracks.setdefault(int(tid), {})[int(frame)] = row
    return tracks


def compare_sequence(
    name: str, a: np.ndarray, b: np.ndarray, min_st_iou: float = 0.3, min_box_iou: float = 0.5
) -> SequenceComparison:
    """Label tables `a` and `b` of sequence `name` compared: tracks matched greedily by spatio-temporal IoU (at least
    `min_st_iou`), boxes within them by IoU (at least `min_box_iou`), and the moving flags and classes that agree."""
    tracks_a, tracks_b = _tracks(a), _tracks(b)
    by_frame_b: dict[int, list[int]] = {}
    for tid, frames in tracks_b.items():
        for frame in frames:
            by_frame_b.setdefault(frame, []).append(tid)
    scores: list[tuple[float, int, int]] = []
    for ta, frames_a in tracks_a.items():
        candidates = {tb for f in frames_a for tb in by_frame_b.get(f, ())}
        for tb in candidates:
            frames_b = tracks_b[tb]
            common = sorted(set(frames_a) & set(frames_b))
            ious = paired_iou(
                table_corners(a[[frames_a[f] for f in common]]), table_corners(b[[frames_b[f] for f in common]])
            )
            st = float(ious.sum()) / len(set(frames_a) | set(frames_b))
            if st >= min_st_iou:
                scores.append((st, ta, tb))
    used_a: set[int] = set()
    used_b: set[int] = set()
    pairs: list[TrackPair] = []
    boxes_matched = moving_agree = 0
    for st, ta, tb in sorted(scores, key=lambda s: (-s[0], s[1], s[2])):
        if ta in used_a or tb in used_b:
            continue
        used_a.add(ta)
        used_b.add(tb)
        rows_a, rows_b = list(tracks_a[ta].values()), list(tracks_b[tb].values())
        pairs.append(
            TrackPair(
                name,
                ta,
                tb,
                round(st, 4),
                str(a["class"][rows_a[0]]),
                str(b["class"][rows_b[0]]),
                bool(a["moving"][rows_a].mean() >= 0.5),
                bool(b["moving"][rows_b].mean() >= 0.5),
            )
        )
        common = sorted(set(tracks_a[ta]) & set(tracks_b[tb]))
        ra, rb = [tracks_a[ta][f] for f in common], [tracks_b[tb][f] for f in common]
        good = paired_iou(table_corners(a[ra]), table_corners(b[rb])) >= min_box_iou
        boxes_matched += int(good.sum())
        moving_agree += int(np.sum(good & (a["moving"][ra] == b["moving"][rb])))
    return SequenceComparison(
        name,
        len(tracks_a),
        len(tracks_b),
        pairs,
        sorted(set(tracks_a) - used_a),
        sorted(set(tracks_b) - used_b),
        len(a),
        len(b),
        boxes_matched,
        moving_agree,
        sum(p.moving_a == p.moving_b for p in pairs),
        sum(p.class_a == p.class_b for p in pairs),
    )


def compare(
    a: dict[str, LabelSet], b: dict[str, LabelSet], min_st_iou: float = 0.3, min_box_iou: float = 0.5
) -> Comparison:
    """Every sequence in both sets, compared; the others named."""
    both = sorted(set(a) & set(b))
    return Comparison(
        [compare_sequence(n, a[n].table, b[n].table, min_st_iou, min_box_iou) for n in both],
        sorted(set(a) - set(b)),
        sorted(set(b) - set(a)),
    )
