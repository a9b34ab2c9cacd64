"""Predictions and ground truth as integer-coded columns, the form the kernels work on: sequence and class are
indices into the evaluation's name lists, boxes are (n, K, 4) float64 (K = 1 for boxes of single frames)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dsecmod.evaluation.predictions import is_tubelets, prediction_boxes
from dsecmod.geometry.corners import table_corners
from dsecmod.labels.collection import LabelSet


@dataclass(frozen=True)
class Coding:
    """The names that the integer codes index."""

    sequences: tuple[str, ...]
    classes: tuple[str, ...]

    @staticmethod
    def codes(names: np.ndarray, known: tuple[str, ...]) -> np.ndarray:
        """Index of each name in `known`, -1 where absent (one vectorised comparison per known name: few names,
        many rows)."""
        out = np.full(len(names), -1, np.int64)
        for i, name in enumerate(known):
            out[names == name] = i
        return out


@dataclass(frozen=True)
class CodedBoxes:
    """Boxes of many frames (or K-frame tubelets starting at `frame`) with their codes, score and track."""

    sequence: np.ndarray  # int64 index into Coding.sequences
    cls: np.ndarray  # int64 index into Coding.classes
    frame: np.ndarray  # int64: the frame, or a tubelet's first frame
    boxes: np.ndarray  # (n, K, 4) float64
    score: np.ndarray  # float64 (1 for ground truth)
    track: np.ndarray  # int64 track id (ground truth; -1 for predictions)

    def __len__(self) -> int:
        return len(self.frame)

    @property
    def k(self) -> int:
        return int(self.boxes.shape[1])

    def take(self, index: np.ndarray) -> CodedBoxes:
        return CodedBoxes(
            self.sequence[index],
            self.cls[index],
            self.frame[index],
            self.boxes[index],
            self.score[index],
            self.track[index],
        )

    def grouped(self) -> CodedBoxes:
        """Sorted by sequence, class, frame, then score (highest first); ties keep their order."""
        return self.take(np.lexsort((-self.score, self.frame, self.cls, self.sequence)))

    def canonical(self) -> CodedBoxes:
        """`grouped`, with ties broken by the corners: a total order, so results never depend on the order
        predictions came in (the corners are sorted on only when a tie needs them)."""
        rows = self.grouped()
        tie = np.ones(max(len(rows) - 1, 0), np.bool_)
        for column in (rows.sequence, rows.cls, rows.frame, rows.score):
            tie &= column[1:] == column[:-1]
        if not tie.any():
            return rows
        flat = self.boxes.reshape(len(self), self.k * 4)
        corners = [flat[:, c] for c in range(self.k * 4 - 1, -1, -1)]
        return self.take(np.lexsort((*corners, -self.score, self.frame, self.cls, self.sequence)))


def code_predictions(table: np.ndarray, coding: Coding, class_agnostic: bool) -> CodedBoxes:
    """A detection or tubelet table coded; rows of sequences or classes outside `coding` get code -1."""
    frame = table["start_frame"] if is_tubelets(table) else table["frame"]
    cls = np.zeros(len(table), np.int64) if class_agnostic else coding.codes(table["class"], coding.classes)
    return CodedBoxes(
        coding.codes(table["sequence"], coding.sequences),
        cls,
        frame.astype(np.int64),
        prediction_boxes(table),
        table["score"].astype(np.float64),
        np.full(len(table), -1, np.int64),
    )


def code_labels(sets: dict[str, LabelSet], coding: Coding, moving: int, class_agnostic: bool) -> CodedBoxes:
    """The boxes of every label set (at least one) whose `moving` flag is `moving` (1: the ground truth, 0: static
    objects)."""
    tables = [s.table[s.table["moving"] == moving] for s in sets.values()]
    table = np.concatenate(tables)
    sequence = np.repeat(coding.codes(np.array(list(sets)), coding.sequences), [len(t) for t in tables])
    cls = np.zeros(len(table), np.int64) if class_agnostic else coding.codes(table["class"], coding.classes)
    boxes = table_corners(table)[:, None, :]
    return CodedBoxes(
        sequence, cls, table["frame"].astype(np.int64), boxes, np.ones(len(table)), table["track_id"].astype(np.int64)
    )
