"""One pass over a sequence's event counts, shared by the event rules: each moving box's active fraction, the
per-frame grids of events per pixel of each cell, and the cells the boxes cover."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from dsecmod.labels.check.sources import EventSource


@dataclass(frozen=True)
class EventScan:
    """One pass over a sequence's event counts: each moving box's active fraction, the per-frame cell grids and the
    cells the boxes cover."""

    active: np.ndarray  # per table row, NaN for rows not measured
    grids: np.ndarray  # (frames, gh, gw) events per pixel of each cell
    covered: np.ndarray  # (frames, gh, gw) cells a box of that frame touches


def scan_events(table: np.ndarray, finite: np.ndarray, boxes: np.ndarray, source: EventSource, cell: int) -> EventScan:
    """The `EventScan` of the labels `table` (its boxes' corners `boxes`, `finite` where all four are) over the
    frames of `source`, on a grid of `cell`-pixel cells."""
    frames = source.frames
    rows = np.flatnonzero(finite & np.isin(table["frame"], frames))
    rows = rows[np.argsort(table["frame"][rows], kind="stable")]
    active = np.full(len(table), np.nan)
    if not len(frames):
        return EventScan(active, np.zeros((0, 0, 0), np.float32), np.zeros((0, 0, 0), bool))
    bounds = np.searchsorted(table["frame"][rows], np.asarray(np.r_[frames, frames[-1] + 1]))
    moving = table["moving"] == 1
    grids = []
    for k, counts in enumerate(source.counts(frames)):
        here = rows[bounds[k] : bounds[k + 1]]
        here = here[moving[here]]
        active[here] = _active_fraction(counts > 0, boxes[here])
        grids.append(_cell_means(counts, cell))
    covered = _cell_masks(table[rows], boxes[rows], frames, grids[0].shape, cell)
    return EventScan(active, np.stack(grids), covered)


def _active_fraction(active: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """Fraction of the pixels each box covers that are True in `active` (NaN for boxes wholly outside), through an
    integral image."""
    h, w = active.shape
    integral = cv2.integral(active.astype(np.uint8))
    c0, r0, c1, r1 = _pixel_span(boxes, w, h, 1)
    total = integral[r1, c1] - integral[r0, c1] - integral[r1, c0] + integral[r0, c0]
    area = (c1 - c0) * (r1 - r0)
    fraction: np.ndarray = np.divide(total, area, out=np.full(len(boxes), np.nan), where=area > 0)
    return fraction


def _pixel_span(boxes: np.ndarray, w: int, h: int, cell: int) -> tuple[np.ndarray, ...]:
    """Columns [c0, c1) and rows [r0, r1) of the `cell`-sized cells (1: pixels) each box touches, clipped."""
    c0 = np.clip(np.floor(boxes[:, 0] / cell), 0, w).astype(np.int64)
    r0 = np.clip(np.floor(boxes[:, 1] / cell), 0, h).astype(np.int64)
    c1 = np.clip(np.ceil(boxes[:, 2] / cell), 0, w).astype(np.int64)
    r1 = np.clip(np.ceil(boxes[:, 3] / cell), 0, h).astype(np.int64)
    return c0, r0, c1, r1


def _cell_means(counts: np.ndarray, cell: int) -> np.ndarray:
    """Events per pixel on a grid of `cell` x `cell` cells (the image zero-padded to whole cells)."""
    h, w = counts.shape
    gh, gw = -(-h // cell), -(-w // cell)
    padded = np.zeros((gh * cell, gw * cell), np.float32)
    padded[:h, :w] = counts
    means: np.ndarray = padded.reshape(gh, cell, gw, cell).sum(axis=(1, 3)) / np.float32(cell * cell)
    return means


def _cell_masks(
    table: np.ndarray, boxes: np.ndarray, frames: np.ndarray, shape: tuple[int, int], cell: int
) -> np.ndarray:
    """(frames, gh, gw) bool: the cells each frame's boxes touch, all boxes drawn at once with a difference grid."""
    gh, gw = shape
    c0, r0, c1, r1 = _pixel_span(boxes, gw, gh, cell)
    keep = (c1 > c0) & (r1 > r0)
    c0, r0, c1, r1 = c0[keep], r0[keep], c1[keep], r1[keep]
    k = np.searchsorted(frames, table["frame"][keep])
    diff = np.zeros((len(frames), gh + 1, gw + 1), np.int32)
    for rows, cols, sign in ((r0, c0, 1), (r0, c1, -1), (r1, c0, -1), (r1, c1, 1)):
        np.add.at(diff, (k, rows, cols), sign)
    return diff.cumsum(axis=1).cumsum(axis=2)[:, :gh, :gw] > 0
