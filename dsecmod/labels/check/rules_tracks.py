"""The rules on tracks: a track id twice in a frame, gaps, short moving tracks, jumps and resizes between
consecutive boxes, near-duplicate boxes of two tracks. Boxes of a duplicated (frame, track) are skipped (which one
continues the track is unknown); jump, resize and near-duplicate also skip degenerate boxes."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from dsecmod.geometry.corners import box_area, paired_iou
from dsecmod.labels.check.records import Hit, rule
from dsecmod.labels.check.subject import Subject


@rule("duplicate-track", "error", "one track id twice in one frame")
def _duplicate_track(s: Subject) -> Iterator[Hit]:
    """Reported once per (frame, track), at its first row; the track rules then leave those boxes out."""
    k = s.keys
    ft, tt = s.frame[k.order], s.track[k.order]
    for start, n in zip(k.starts[k.sizes > 1], k.sizes[k.sizes > 1]):
        yield Hit(ft[start], tt[start], f"track {tt[start]} has {n} boxes in frame {ft[start]}")


@rule("track-gap", "warning", "more than max_track_gap_frames frames missing inside a track")
def _track_gap(s: Subject) -> Iterator[Hit]:
    uf, ut = s.keys.frame, s.keys.track
    same = ut[1:] == ut[:-1]
    missing = uf[1:] - uf[:-1] - 1
    for k in np.flatnonzero(same & (missing > s.config.max_track_gap_frames)):
        span = f"frame {uf[k] + 1}" if missing[k] == 1 else f"frames {uf[k] + 1}..{uf[k + 1] - 1} ({missing[k]})"
        yield Hit(uf[k] + 1, ut[k], f"{span} missing between boxes at frames {uf[k]} and {uf[k + 1]}")


@rule("track-short", "warning", "a moving track with fewer than min_track_frames frames")
def _track_short(s: Subject) -> Iterator[Hit]:
    """A track is moving when any of its boxes is."""
    uf, ut = s.keys.frame, s.keys.track
    tracks, first, length = np.unique(ut, return_index=True, return_counts=True)
    moving_tracks = np.isin(tracks, s.track[s.table["moving"] == 1])
    for k in np.flatnonzero(moving_tracks & (length < s.config.min_track_frames)):
        yield Hit(
            uf[first[k]],
            tracks[k],
            f"moving track has {length[k]} frame{'' if length[k] == 1 else 's'}, "
            f"fewer than {s.config.min_track_frames}",
        )


@rule("track-jump", "warning", "IoU of consecutive boxes of a track below jump_min_iou")
def _track_jump(s: Subject) -> Iterator[Hit]:
    a, b = s.consecutive
    overlap = paired_iou(s.boxes[a], s.boxes[b])
    for k in np.flatnonzero(overlap < s.config.jump_min_iou):
        yield Hit(
            s.frame[b[k]],
            s.track[b[k]],
            f"IoU {overlap[k]:.2f} with its box at frame {s.frame[a[k]]} (below {s.config.jump_min_iou:g})",
        )


@rule("track-resize", "warning", "box area of consecutive boxes of a track changes by more than jump_max_size_ratio")
def _track_resize(s: Subject) -> Iterator[Hit]:
    a, b = s.consecutive
    area_a, area_b = box_area(s.boxes[a]), box_area(s.boxes[b])
    smaller = np.minimum(area_a, area_b)
    ratio = np.divide(np.maximum(area_a, area_b), smaller, out=np.full(len(a), np.inf), where=smaller > 0)
    for k in np.flatnonzero(ratio > s.config.jump_max_size_ratio):
        yield Hit(
            s.frame[b[k]],
            s.track[b[k]],
            f"area {area_b[k]:.0f} px² against {area_a[k]:.0f} px² at frame "
            f"{s.frame[a[k]]} (x{ratio[k]:.1f}, above {s.config.jump_max_size_ratio:g})",
        )


@rule("near-duplicate", "warning", "boxes of two tracks in one frame with IoU above duplicate_iou")
def _near_duplicate(s: Subject) -> Iterator[Hit]:
    """Degenerate boxes left out; reported at the box of the larger track id."""
    frame, track = s.frame, s.track
    rows = np.flatnonzero(~s.degenerate)
    rows = rows[np.lexsort((track[rows], frame[rows]))]
    i, j = _pairs_within(frame[rows])
    i, j = rows[i], rows[j]
    other = track[i] != track[j]
    i, j = i[other], j[other]
    overlap = paired_iou(s.boxes[i], s.boxes[j])
    for k in np.flatnonzero(overlap > s.config.duplicate_iou):
        yield Hit(
            frame[j[k]],
            track[j[k]],
            f"IoU {overlap[k]:.2f} with track {track[i[k]]} (above {s.config.duplicate_iou:g})",
        )


def _pairs_within(groups: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """All index pairs i < j with groups[i] == groups[j], for `groups` sorted."""
    n = len(groups)
    starts = np.flatnonzero(np.r_[True, groups[1:] != groups[:-1]]) if n else np.zeros(0, np.int64)
    sizes = np.diff(np.r_[starts, n])
    later = np.repeat(starts + sizes, sizes) - np.arange(n) - 1
    i = np.repeat(np.arange(n), later)
    j = i + 1 + np.arange(len(i)) - np.repeat(np.cumsum(later) - later, later)
    return i, j
