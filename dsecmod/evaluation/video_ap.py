"""Video AP (ACT's videoAP): per video and class the detected tubes go through 3D NMS 0.3, then, pooled per class
and sorted by score, each is matched greedily to the unmatched ground-truth tube of its own video with the highest
spatio-temporal IoU (temporal IoU x mean box IoU over the shared frames)."""

from __future__ import annotations

import numpy as np

from dsecmod.evaluation.ap import Matched, by_score, greedy_outcomes
from dsecmod.evaluation.iou import tube_iou, tube_iou_matrix
from dsecmod.evaluation.nms import group_starts
from dsecmod.evaluation.tubes import Tubes
from dsecmod.jit import njit

TUBE_NMS = 0.3


@njit()
def _tube_nms_kernel(
    start: np.ndarray,
    length: np.ndarray,
    offset: np.ndarray,
    boxes: np.ndarray,
    group_start: np.ndarray,
    threshold: float,
) -> np.ndarray:
    """Keep flags of tubes sorted by group then score descending: suppressed when the spatio-temporal IoU with a
    kept one exceeds `threshold`."""
    keep = np.zeros(start.shape[0], np.bool_)
    for g in range(group_start.shape[0] - 1):
        a, b = group_start[g], group_start[g + 1]
        suppressed = np.zeros(b - a, np.bool_)
        for i in range(a, b):
            if suppressed[i - a]:
                continue
            keep[i] = True
            rows_i = boxes[offset[i] : offset[i] + length[i]]
            for j in range(i + 1, b):
                if not suppressed[j - a]:
                    rows_j = boxes[offset[j] : offset[j] + length[j]]
                    if tube_iou(start[i], length[i], rows_i, start[j], length[j], rows_j) > threshold:
                        suppressed[j - a] = True
    return keep


def _by_group_then_score(tubes: Tubes) -> Tubes:
    return tubes.take(np.lexsort((-tubes.score, tubes.cls, tubes.sequence)))


def nms_tubes(tubes: Tubes, threshold: float = TUBE_NMS) -> Tubes:
    """The tubes that survive 3D NMS within their (sequence, class), sorted by sequence, class, score."""
    tubes = _by_group_then_score(tubes)
    keep = _tube_nms_kernel(
        tubes.start, tubes.length, tubes.offset, tubes.boxes, group_starts(tubes.sequence, tubes.cls), threshold
    )
    return tubes.take(keep)


def _iou_to(tubes: Tubes, index: np.ndarray, others: Tubes, other_index: np.ndarray) -> np.ndarray:
    a, b = tubes.take(index), others.take(other_index)
    return tube_iou_matrix(a.start, a.length, a.offset, a.boxes, b.start, b.length, b.offset, b.boxes)


def match_tubes(
    detected: Tubes, truth: Tubes, static: Tubes, thresholds: tuple[float, ...], shape: tuple[int, int]
) -> dict[float, Matched]:
    """Every detected tube's outcome at each threshold against the ground-truth tubes of its video and class
    (`static`: tubes whose detections are left out of the curve; pass none to count them as false positives)."""
    detected = detected.take(by_score(detected.score))
    outcome = {t: np.empty(len(detected), np.int8) for t in thresholds}
    for s, c in {(int(s), int(c)) for s, c in zip(detected.sequence, detected.cls)}:
        rows = np.flatnonzero((detected.sequence == s) & (detected.cls == c))
        iou = _iou_to(detected, rows, truth, np.flatnonzero((truth.sequence == s) & (truth.cls == c)))
        ignore = _iou_to(detected, rows, static, np.flatnonzero((static.sequence == s) & (static.cls == c)))
        for t in thresholds:
            outcome[t][rows] = greedy_outcomes(iou, ignore, t)
    counts = np.bincount(truth.sequence * shape[1] + truth.cls, minlength=shape[0] * shape[1]).reshape(shape)
    return {t: Matched(detected.sequence, detected.cls, outcome[t], counts) for t in thresholds}
