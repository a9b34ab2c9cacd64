"""Tubes: detected ones linked from tubelets by MOC's rules, ground-truth ones from label tracks.

Linking (MOC / ACT, per sequence and class, start frame by start frame): keep the top 10 tubelets after NMS 0.6
(soft by default, as the paper's code: overlapping tubelets are rescored, not dropped, and the top 10 taken by the
new scores; see `nms`);
visit the live tubes by mean score, highest first; a tube takes the highest-scored free tubelet whose mean IoU with
its last tubelet over the frames they share (or, when they share none, between its last box and the tubelet's first)
is >= 0.5; a tube that has gone K start frames without one is finished; every free tubelet starts a tube. A tube's
boxes are the mean of its tubelets' boxes on each frame, its score the mean tubelet score; tubes scoring < 0.005 or
shorter than 15 frames are dropped. Per-frame detections are tubelets with K = 1.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dsecmod.evaluation.coded import CodedBoxes
from dsecmod.evaluation.iou import box_iou_inclusive_one
from dsecmod.evaluation.nms import group_starts, nms
from dsecmod.jit import njit


@dataclass(frozen=True)
class TubeRules:
    """MOC's tube-building constants."""

    nms: float = 0.6
    top_k: int = 10
    link_iou: float = 0.5
    min_score: float = 0.005
    min_length: int = 15


DEFAULT_TUBE_RULES = TubeRules()
"""The paper's linking rules."""


@dataclass(frozen=True)
class Tubes:
    """Ragged tubes: tube i covers frames start[i] .. start[i] + length[i] - 1 with boxes rows offset[i] .. of
    `boxes`."""

    sequence: np.ndarray  # int64
    cls: np.ndarray  # int64
    score: np.ndarray  # float64
    start: np.ndarray  # int64
    length: np.ndarray  # int64
    boxes: np.ndarray  # (length.sum(), 4) float64

    def __len__(self) -> int:
        return len(self.start)

    @property
    def offset(self) -> np.ndarray:
        return np.concatenate([[0], np.cumsum(self.length)[:-1]]).astype(np.int64) if len(self) else self.length

    def take(self, index: np.ndarray) -> Tubes:
        index = np.asarray(index)
        if index.dtype == np.bool_:
            index = np.flatnonzero(index)
        rows = ragged_rows(self.offset[index], self.length[index])
        return Tubes(
            self.sequence[index],
            self.cls[index],
            self.score[index],
            self.start[index],
            self.length[index],
            self.boxes[rows],
        )


def ragged_rows(offset: np.ndarray, length: np.ndarray) -> np.ndarray:
    """Row indices offset[i] .. offset[i] + length[i] - 1 of every i, concatenated."""
    total = int(length.sum())
    firsts = np.repeat(offset - np.concatenate([[0], np.cumsum(length)[:-1]]), length) if len(length) else offset
    rows: np.ndarray = (np.arange(total) + firsts).astype(np.int64)
    return rows


def ground_truth_tubes(boxes: CodedBoxes) -> Tubes:
    """One tube per run of consecutive frames of a track (a track with gaps becomes several tubes, as in the
    release), score 1."""
    boxes = boxes.take(np.lexsort((boxes.frame, boxes.track, boxes.cls, boxes.sequence)))
    starts = group_starts(boxes.sequence, boxes.cls, boxes.track, boxes.frame - np.arange(len(boxes)))
    first = starts[:-1]
    return Tubes(
        boxes.sequence[first],
        boxes.cls[first],
        np.ones(len(first)),
        boxes.frame[first],
        np.diff(starts),
        boxes.boxes[:, 0],
    )


@njit()
def _link_kernel(
    start: np.ndarray, boxes: np.ndarray, score: np.ndarray, group_start: np.ndarray, link_iou: float
) -> np.ndarray:
    """The tube (id) of each tubelet; rows sorted by group (sequence, class), start frame, then score descending."""
    n, k = boxes.shape[0], boxes.shape[1]
    tube_of = np.full(n, -1, np.int64)
    last_row = np.empty(n, np.int64)
    last_frame = np.empty(n, np.int64)
    total = np.empty(n)
    count = np.empty(n)
    live = np.empty(n, np.int64)
    n_tubes = 0
    for g in range(group_start.shape[0] - 1):
        n_live = 0
        i = group_start[g]
        while i < group_start[g + 1]:
            frame = start[i]
            end = i
            while end < group_start[g + 1] and start[end] == frame:
                end += 1
            kept = 0
            for a in range(n_live):  # a tube K frames without extension has finished
                if frame - last_frame[live[a]] <= k:
                    live[kept] = live[a]
                    kept += 1
            n_live = kept
            mean = np.empty(n_live)
            for a in range(n_live):
                mean[a] = -total[live[a]] / count[live[a]]
            free = np.ones(end - i, np.bool_)
            for a in np.argsort(mean, kind="mergesort"):
                t = live[a]
                offset = frame - last_frame[t]
                previous = last_row[t]
                best = -1
                for j in range(i, end):
                    if not free[j - i]:
                        continue
                    if offset < k:
                        overlap = 0.0
                        for q in range(k - offset):
                            overlap += box_iou_inclusive_one(boxes[j, q], boxes[previous, q + offset])
                        overlap /= k - offset
                    else:
                        overlap = box_iou_inclusive_one(boxes[j, 0], boxes[previous, k - 1])
                    if overlap >= link_iou and (best < 0 or score[j] > score[best]):
                        best = j
                if best >= 0:
                    free[best - i] = False
                    tube_of[best] = t
                    last_row[t] = best
                    last_frame[t] = frame
                    total[t] += score[best]
                    count[t] += 1
            for j in range(i, end):
                if free[j - i]:
                    tube_of[j] = n_tubes
                    last_row[n_tubes] = j
                    last_frame[n_tubes] = frame
                    total[n_tubes] = score[j]
                    count[n_tubes] = 1
                    live[n_live] = n_tubes
                    n_live += 1
                    n_tubes += 1
            i = end
    return tube_of


def build_tubes(tubelets: CodedBoxes, rules: TubeRules = DEFAULT_TUBE_RULES, nms_mode: str = "soft") -> Tubes:
    """Tubes linked from K-frame tubelets (per-frame detections: K = 1) by MOC's rules, with tubelet NMS in
    `nms_mode`; give them in canonical order (ties in score keep it)."""
    kept = nms(tubelets, rules.nms, rules.top_k, nms_mode)  # grouped: sequence, class, start frame, new score desc
    tube_of = _link_kernel(kept.frame, kept.boxes, kept.score, group_starts(kept.sequence, kept.cls), rules.link_iou)
    order = np.argsort(tube_of, kind="stable")  # each tube's tubelets together, by start frame
    kept, tube_of = kept.take(order), tube_of[order]
    first = group_starts(tube_of)
    n_members = np.diff(first)
    begin = kept.frame[first[:-1]]
    length = kept.frame[first[1:] - 1] + kept.k - begin
    score = np.add.reduceat(kept.score, first[:-1]) / n_members if len(kept) else np.zeros(0)
    good = (score >= rules.min_score) & (length >= rules.min_length)
    offset = np.concatenate([[0], np.cumsum(np.where(good, length, 0))[:-1]]).astype(np.int64)
    member = good[tube_of]
    frame_row = (offset[tube_of] + kept.frame - begin[tube_of])[member, None] + np.arange(kept.k)
    total = int(np.where(good, length, 0).sum())
    weights = kept.boxes[member].reshape(-1, 4)
    sums = np.stack([np.bincount(frame_row.ravel(), weights[:, c], minlength=total) for c in range(4)], axis=1)
    boxes = sums.astype(np.float64) / np.bincount(frame_row.ravel(), minlength=total)[:, None]
    head = first[:-1][good]
    return Tubes(kept.sequence[head], kept.cls[head], score[good], begin[good], length[good], boxes)
