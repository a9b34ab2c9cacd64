"""Non-maximum suppression of boxes (K = 1) or K-frame tubelets within each (sequence, class, frame) group, in the
three modes `dsecmod eval --nms` offers.

- ``soft`` (the default; what the DSEC-MOD paper's evaluation code, shared with MOC, does in both places): walk
  the rows by falling score; a row whose IoU summed over the K frames with the current top row exceeds
  threshold * K is not dropped: its score is multiplied by 1 - summed IoU (negative where the sum exceeds 1) and it
  is not compared again. Then the group is re-sorted by the new scores and its top k kept.
- ``hard``: the same walk, but such a row is dropped (ACT's description, and common practice).
- ``none``: nothing suppressed or rescored; only the top k kept (for detectors that did their own NMS).

Ties: rows come in canonical order (score descending, then the fixed order of `CodedBoxes.canonical`), and every
sort here is stable, so of two rows with equal (new) scores the one earlier in that order ranks first.
"""

from __future__ import annotations

import numpy as np

from dsecmod.evaluation.coded import CodedBoxes
from dsecmod.evaluation.iou import box_iou_inclusive_one
from dsecmod.evaluation.options import NMS_MODES
from dsecmod.jit import njit


@njit()
def _walk_kernel(boxes: np.ndarray, group_start: np.ndarray, threshold: float, soft: bool) -> np.ndarray:
    """Score weights of (n, K, 4) rows sorted by group, then score descending (group g: rows group_start[g] ..
    group_start[g+1]-1): 1 for a row that was never suppressed; 1 - summed IoU (soft) or 0 (hard, meaning dropped)
    for a row whose summed IoU with an unsuppressed higher row first exceeded threshold * K."""
    weight = np.ones(boxes.shape[0])
    k = boxes.shape[1]
    for g in range(group_start.shape[0] - 1):
        a, b = group_start[g], group_start[g + 1]
        suppressed = np.zeros(b - a, np.bool_)
        for i in range(a, b):
            if suppressed[i - a]:
                continue
            for j in range(i + 1, b):
                if not suppressed[j - a]:
                    total = 0.0
                    for q in range(k):
                        total += box_iou_inclusive_one(boxes[i, q], boxes[j, q])
                    if total > threshold * k:
                        suppressed[j - a] = True
                        weight[j] = 1.0 - total if soft else 0.0
    return weight


def group_starts(*columns: np.ndarray) -> np.ndarray:
    """Boundaries of the runs of equal rows in `columns` (sorted by them): (groups + 1,) int64."""
    n = len(columns[0])
    changed = np.zeros(max(n - 1, 0), np.bool_)
    for c in columns:
        changed |= c[1:] != c[:-1]
    return np.concatenate([[0], np.flatnonzero(changed) + 1, [n] if n else []]).astype(np.int64)


def _top_k(rows: CodedBoxes, top_k: int) -> CodedBoxes:
    """The first `top_k` rows of each (sequence, class, frame) group of grouped rows (top_k < 0: all)."""
    if top_k < 0:
        return rows
    starts = group_starts(rows.sequence, rows.cls, rows.frame)
    rank = np.arange(len(rows)) - np.repeat(starts[:-1], np.diff(starts))
    return rows.take(np.flatnonzero(rank < top_k))


def nms(rows: CodedBoxes, threshold: float, top_k: int = -1, mode: str = "soft") -> CodedBoxes:
    """The rows of each (sequence, class, frame) group after NMS in `mode` (module docstring), grouped with their
    (new) scores descending, at most `top_k` a group (top_k < 0: all). Give rows in canonical order."""
    if mode not in NMS_MODES:
        raise ValueError(f"unknown NMS mode {mode!r}: one of {', '.join(NMS_MODES)}")
    rows = rows.grouped()
    if mode != "none":
        weight = _walk_kernel(rows.boxes, group_starts(rows.sequence, rows.cls, rows.frame), threshold, mode == "soft")
        if mode == "hard":
            rows = rows.take(np.flatnonzero(weight > 0))
        else:
            rows = CodedBoxes(
                rows.sequence, rows.cls, rows.frame, rows.boxes, rows.score * weight, rows.track
            ).grouped()
    return _top_k(rows, top_k)
