"""Greedy non-maximum suppression as ACT does it: highest score first, a box (or K-frame tubelet, by its mean IoU over
the K frames) is suppressed when its overlap with a kept one exceeds the threshold; optionally only the top k kept."""

from __future__ import annotations

import numba
import numpy as np

from dsecmod.evaluation.coded import CodedBoxes
from dsecmod.evaluation.iou import box_iou_one


@numba.njit(cache=True, nogil=True)
def _nms_kernel(boxes: np.ndarray, group_start: np.ndarray, threshold: float, top_k: int) -> np.ndarray:
    """Keep flags for (n, K, 4) rows sorted by group, then score descending; group g is rows
    group_start[g]..group_start[g+1]-1. ACT's test: sum of the K IoUs > threshold * K suppresses."""
    keep = np.zeros(boxes.shape[0], np.bool_)
    k = boxes.shape[1]
    for g in range(group_start.shape[0] - 1):
        a, b = group_start[g], group_start[g + 1]
        suppressed = np.zeros(b - a, np.bool_)
        kept = 0
        for i in range(a, b):
            if suppressed[i - a]:
                continue
            keep[i] = True
            kept += 1
            if kept == top_k:
                break
            for j in range(i + 1, b):
                if not suppressed[j - a]:
                    total = 0.0
                    for q in range(k):
                        total += box_iou_one(boxes[i, q], boxes[j, q])
                    if total > threshold * k:
                        suppressed[j - a] = True
    return keep


def group_starts(*columns: np.ndarray) -> np.ndarray:
    """Boundaries of the runs of equal rows in `columns` (sorted by them): (groups + 1,) int64."""
    n = len(columns[0])
    changed = np.zeros(max(n - 1, 0), np.bool_)
    for c in columns:
        changed |= c[1:] != c[:-1]
    return np.concatenate([[0], np.flatnonzero(changed) + 1, [n] if n else []]).astype(np.int64)


def nms(rows: CodedBoxes, threshold: float, top_k: int = -1) -> CodedBoxes:
    """The rows that survive NMS within each (sequence, class, frame) group, grouped (top_k < 0: all). Ties in
    score keep the rows' order: give them in canonical order."""
    rows = rows.grouped()
    starts = group_starts(rows.sequence, rows.cls, rows.frame)
    return rows.take(_nms_kernel(rows.boxes, starts, threshold, top_k))
