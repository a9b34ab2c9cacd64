"""Greedy matching and average precision as ACT computes them, shared by frame AP and video AP.

Matching: predictions in score order, each to the unmatched ground truth of its frame (or video) with the highest
IoU, a true positive when that IoU >= threshold. With `static="ignore"`, an unmatched prediction whose IoU with a
static object reaches the threshold is left out of the curve instead of counted as a false positive.
AP (ACT's `pr_to_ap`): the precision/recall curve starts at (recall 0, precision 1), one point per prediction, and
is integrated by trapezoids: sum of (r[i] - r[i-1]) * (p[i] + p[i-1]) / 2, no interpolation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dsecmod.jit import njit

TRUE_POSITIVE, FALSE_POSITIVE, IGNORED = 1, 0, -1


@njit()
def greedy_outcomes(iou: np.ndarray, ignore_iou: np.ndarray, threshold: float) -> np.ndarray:
    """Outcome of each prediction (rows of `iou`, in score order) against ground truth (columns) and static
    objects (columns of `ignore_iou`, none when it has no columns). Ties in IoU go to the first column."""
    out = np.full(iou.shape[0], FALSE_POSITIVE, np.int8)
    taken = np.zeros(iou.shape[1], np.bool_)
    for i in range(iou.shape[0]):
        best = -1
        best_iou = -1.0
        for j in range(iou.shape[1]):
            if not taken[j] and iou[i, j] > best_iou:
                best = j
                best_iou = iou[i, j]
        if best >= 0 and best_iou >= threshold:
            taken[best] = True
            out[i] = TRUE_POSITIVE
            continue
        for j in range(ignore_iou.shape[1]):
            if ignore_iou[i, j] >= threshold:
                out[i] = IGNORED
                break
    return out


def pr_to_ap(precision: np.ndarray, recall: np.ndarray) -> float:
    """ACT's integral of a precision/recall curve given point by point (the (0, 1) start point is added here)."""
    p = np.concatenate([[1.0], precision])
    r = np.concatenate([[0.0], recall])
    return float(np.sum((r[1:] - r[:-1]) * (p[1:] + p[:-1]) * 0.5))


def average_precision(outcome: np.ndarray, n_ground_truth: int) -> float:
    """AP of predictions in score order with their outcomes; NaN when there is no ground truth (undefined)."""
    if n_ground_truth == 0:
        return float("nan")
    counted = outcome[outcome != IGNORED]
    tp = np.cumsum(counted == TRUE_POSITIVE)
    fp = np.cumsum(counted == FALSE_POSITIVE)
    return pr_to_ap(tp / (tp + fp), tp / n_ground_truth)


@dataclass(frozen=True)
class Matched:
    """Every prediction (boxes or tubes) with its outcome at one threshold, highest score first, and the ground-truth
    count per (sequence, class): enough for the AP of any subset of sequences."""

    sequence: np.ndarray  # int64
    cls: np.ndarray  # int64
    outcome: np.ndarray  # int8 TRUE_POSITIVE / FALSE_POSITIVE / IGNORED
    ground_truth: np.ndarray  # (sequences, classes) int64

    def class_aps(self, sequences: np.ndarray) -> np.ndarray:
        """(classes,) AP over the sequences flagged in `sequences` (bool per sequence); NaN without ground truth."""
        chosen = sequences[self.sequence]
        counts = self.ground_truth[sequences].sum(axis=0)
        return np.array(
            [
                average_precision(self.outcome[chosen & (self.cls == c)], int(counts[c]))
                for c in range(self.ground_truth.shape[1])
            ]
        )

    def predictions(self, sequences: np.ndarray) -> np.ndarray:
        """(classes,) number of predictions in the chosen sequences."""
        chosen = sequences[self.sequence]
        return np.bincount(self.cls[chosen], minlength=self.ground_truth.shape[1])


def by_score(score: np.ndarray) -> np.ndarray:
    """Highest score first; ties keep the (canonical) order they are in."""
    return np.argsort(-score, kind="stable")
