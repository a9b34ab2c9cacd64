"""Frame AP (ACT's frameAP): every frame's detections of a class pooled over the sequences, sorted by score,
each matched greedily to the unmatched ground truth of its own frame. Tubelet inputs first become per-frame boxes
(each tubelet gives its box on each of its K frames, with its score); every frame's boxes then go through NMS 0.6
per class, soft by default as in the paper's code (per-frame detection inputs too: that code passes every frame's
detections through it), see `nms`.

Greedy matching in score order only ever looks at one frame's boxes, so each (sequence, class, frame) group is
matched on its own (one numba pass over all groups) and the pooled curve is built afterwards: the same outcomes as
ACT's one global loop.
"""

from __future__ import annotations

import numpy as np

from dsecmod.evaluation.ap import Matched, by_score, greedy_outcomes
from dsecmod.evaluation.coded import CodedBoxes, Coding, code_predictions
from dsecmod.evaluation.iou import box_iou_inclusive_one
from dsecmod.evaluation.nms import group_starts, nms
from dsecmod.evaluation.predictions import empty_detections
from dsecmod.geometry.corners import CORNERS
from dsecmod.jit import njit

FRAME_NMS = 0.6


def frame_detections(predictions: CodedBoxes, nms_mode: str = "soft") -> CodedBoxes:
    """Per-frame boxes (K = 1) to score: tubelets spread over their frames, then NMS 0.6 per frame and class in
    `nms_mode` (per-frame detections, K = 1, are their own spread). Ties in score keep the predictions' order: give
    them in canonical order."""
    n, k = len(predictions), predictions.k
    spread = CodedBoxes(
        np.repeat(predictions.sequence, k),
        np.repeat(predictions.cls, k),
        (predictions.frame[:, None] + np.arange(k)).ravel(),
        predictions.boxes.reshape(n * k, 1, 4),
        np.repeat(predictions.score, k),
        np.repeat(predictions.track, k),
    )
    return nms(spread, FRAME_NMS, mode=nms_mode)


def frame_detection_table(tubelets: np.ndarray, nms_mode: str = "soft") -> np.ndarray:
    """The per-frame detections frame AP scores for a tubelet table (each tubelet on each of its frames, NMS 0.6
    per frame and class, soft by default: overlapping boxes stay with lowered scores), as a detection table: what
    a per-frame viewer or detector-agnostic tool should show."""
    coding = Coding(tuple(sorted(set(tubelets["sequence"].tolist()))), tuple(sorted(set(tubelets["class"].tolist()))))
    rows = frame_detections(code_predictions(tubelets, coding, False).canonical(), nms_mode)
    out = empty_detections(len(rows))
    out["sequence"] = np.array(coding.sequences, dtype=out.dtype["sequence"])[rows.sequence]
    out["class"] = np.array(coding.classes, dtype=out.dtype["class"])[rows.cls]
    out["frame"] = rows.frame
    for k, corner in enumerate(CORNERS):
        out[corner] = rows.boxes[:, 0, k]
    out["score"] = rows.score
    return out


@njit()
def _match_kernel(
    det: np.ndarray,
    det_start: np.ndarray,
    gt: np.ndarray,
    gt_lo: np.ndarray,
    gt_hi: np.ndarray,
    static: np.ndarray,
    static_lo: np.ndarray,
    static_hi: np.ndarray,
    threshold: float,
) -> np.ndarray:
    """Outcomes of (n, 4) detections sorted by group then score; group g's ground truth is gt[gt_lo[g]:gt_hi[g]],
    its static objects static[static_lo[g]:static_hi[g]]."""
    out = np.empty(det.shape[0], np.int8)
    for g in range(det_start.shape[0] - 1):
        a, b = det_start[g], det_start[g + 1]
        iou = np.empty((b - a, gt_hi[g] - gt_lo[g]))
        ignore = np.empty((b - a, static_hi[g] - static_lo[g]))
        for i in range(a, b):
            for j in range(gt_lo[g], gt_hi[g]):
                iou[i - a, j - gt_lo[g]] = box_iou_inclusive_one(det[i], gt[j])
            for j in range(static_lo[g], static_hi[g]):
                ignore[i - a, j - static_lo[g]] = box_iou_inclusive_one(det[i], static[j])
        out[a:b] = greedy_outcomes(iou, ignore, threshold)
    return out


def _frame_key(rows: CodedBoxes, n_classes: int, n_frames: int) -> np.ndarray:
    key: np.ndarray = (rows.sequence * n_classes + rows.cls) * n_frames + rows.frame
    return key


def _ranges(keys: np.ndarray, sorted_keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return np.searchsorted(sorted_keys, keys, "left"), np.searchsorted(sorted_keys, keys, "right")


def match_frames(
    detections: CodedBoxes, truth: CodedBoxes, static: CodedBoxes, threshold: float, shape: tuple[int, int]
) -> Matched:
    """Every detection's outcome against the moving ground truth (`static`: objects whose detections are left out
    of the curve; pass none to count them as false positives). `shape` = (sequences, classes). Ties in score keep
    the detections' order: give them in canonical order."""
    detections = detections.grouped()
    n_frames = int(max(detections.frame.max(initial=0), truth.frame.max(initial=0), static.frame.max(initial=0))) + 1
    det_key = _frame_key(detections, shape[1], n_frames)
    truth = truth.take(np.argsort(_frame_key(truth, shape[1], n_frames), kind="stable"))
    static = static.take(np.argsort(_frame_key(static, shape[1], n_frames), kind="stable"))
    starts = group_starts(det_key)
    group_key = det_key[starts[:-1]]
    gt_lo, gt_hi = _ranges(group_key, _frame_key(truth, shape[1], n_frames))
    static_lo, static_hi = _ranges(group_key, _frame_key(static, shape[1], n_frames))
    outcome = _match_kernel(
        detections.boxes[:, 0],
        starts,
        truth.boxes[:, 0],
        gt_lo,
        gt_hi,
        static.boxes[:, 0],
        static_lo,
        static_hi,
        threshold,
    )
    order = by_score(detections.score)
    counts = np.bincount(truth.sequence * shape[1] + truth.cls, minlength=shape[0] * shape[1]).reshape(shape)
    return Matched(detections.sequence[order], detections.cls[order], outcome[order], counts)
