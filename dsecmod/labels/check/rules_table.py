"""The rules on single rows of the table: unreadable rows, unknown classes, boxes outside the image or degenerate,
frames the sequence does not have."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from dsecmod.labels.check.records import Hit, rule
from dsecmod.labels.check.subject import Subject


@rule("row-malformed", "error", "a labels.csv row that cannot be read (fields, numbers, ranges, moving flag)")
def _row_malformed(s: Subject) -> Iterator[Hit]:
    """The rows a lenient read left out of the table (`LabelSet.problems`), by line number."""
    for problem in s.label_set.problems:
        yield Hit(None, None, f"labels.csv line {problem.line}: {problem.message}")


@rule("unknown-class", "error", "class not in the label set's taxonomy")
def _unknown_class(s: Subject) -> Iterator[Hit]:
    for i in np.flatnonzero(~s.known):
        yield Hit(s.frame[i], s.track[i], f"class '{s.table['class'][i]}' is not in taxonomy {s.taxonomy.name}")


@rule("box-outside", "error", "a corner more than box_outside_tolerance_px outside the image")
def _box_outside(s: Subject) -> Iterator[Hit]:
    """Finite boxes only (the others are `box-degenerate`)."""
    meta, tol = s.label_set.meta, s.config.box_outside_tolerance_px
    lo, hi = np.array([-tol, -tol]), np.array([meta.image_width + tol, meta.image_height + tol])
    outside = s.finite & ((s.boxes[:, :2] < lo).any(axis=1) | (s.boxes[:, 2:] > hi).any(axis=1))
    for i in np.flatnonzero(outside):
        yield Hit(
            s.frame[i],
            s.track[i],
            f"box {_fmt(s.boxes[i])} reaches more than {tol:g} px outside the "
            f"{meta.image_width}x{meta.image_height} image",
        )


@rule("box-degenerate", "error", "narrower than min_box_w_px, lower than min_box_h_px, or not finite")
def _box_degenerate(s: Subject) -> Iterator[Hit]:
    w, h = s.size
    for i in np.flatnonzero(s.degenerate):
        yield Hit(
            s.frame[i],
            s.track[i],
            f"box {_fmt(s.boxes[i])} is {w[i]:.2f} x {h[i]:.2f} px, below "
            f"{s.config.min_box_w_px:g} x {s.config.min_box_h_px:g}",
        )


@rule("frame-outside", "error", "frame not in the sequence (needs the sequence's frames)", "frames")
def _frame_outside(s: Subject) -> Iterator[Hit]:
    """The frames come from a raw sequence, a converted folder or the label set's `n_frames`."""
    frames = s.frames if s.frames is not None else np.zeros(0, np.int64)
    span = f"{frames[0]}..{frames[-1]}" if len(frames) else "none"
    for i in np.flatnonzero(~np.isin(s.frame, frames)):
        yield Hit(
            s.frame[i], s.track[i], f"frame {s.frame[i]} is not one of the sequence's {len(frames)} frames ({span})"
        )


def _fmt(box: np.ndarray) -> str:
    return "(" + ", ".join(f"{v:.2f}" for v in box) + ")"
