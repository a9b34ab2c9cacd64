"""The rules on events (a raw sequence or a converted folder given): moving boxes without events, and dense clusters
of events that no box touches. They count the events of `event_window` in every frame of the sequence; heuristics,
hence warnings."""

from __future__ import annotations

from collections.abc import Iterator

import cv2
import numpy as np

from dsecmod.labels.check.records import Hit, rule
from dsecmod.labels.check.subject import Subject


@rule("box-no-events", "warning", "a moving box with (almost) no events in its frame's window", "events")
def _box_no_events(s: Subject) -> Iterator[Hit]:
    """At most `empty_box_max_active_fraction` of the moving box's pixels saw an event of `event_window`."""
    active, c = s.events.active, s.config
    for i in np.flatnonzero(active <= c.empty_box_max_active_fraction):
        yield Hit(
            s.table["frame"][i],
            s.table["track_id"][i],
            f"{100 * active[i]:.1f}% of the moving box's pixels "
            f"saw an event in window {c.event_window} (at most {100 * c.empty_box_max_active_fraction:g}%)",
        )


@rule("missed-cluster", "warning", "a dense cluster of events above the background that touches no box", "events")
def _missed_cluster(s: Subject) -> Iterator[Hit]:
    """Each cell of a grid is compared with the same cell in nearby frames where no box touches it (`missed_*`
    keys: ego motion makes facades as dense as vehicles, so density alone cannot tell); denser cells are joined
    into clusters. Clusters touching a box of frame f or f-1 (whose object leaves events in f's window) are not
    reported: an object labelled in neighbouring frames but not in f is a `track-gap`."""
    assert s.source is not None  # needs="events"
    grids, covered, frames, config = s.events.grids, s.events.covered, s.source.frames, s.config
    n = len(grids)
    near = covered.copy()
    near[1:] |= covered[:-1]
    near[:-1] |= covered[1:]
    kernel = np.ones((3, 3), np.uint8)
    near = np.stack([cv2.dilate(m.astype(np.uint8), kernel) > 0 for m in near]) if n else near
    free = np.where(near, np.nan, grids)
    own = covered.copy()
    own[1:] |= covered[:-1]
    cell_area = config.missed_cell_px**2
    for k in range(n):
        lo, hi = max(0, k - config.missed_background_frames), min(n, k + config.missed_background_frames + 1)
        background = _nan_percentile(
            np.concatenate([free[lo:k], free[k + 1 : hi]]), config.missed_background_percentile
        )
        dense = grids[k] > config.missed_ratio * background + config.missed_min_excess_per_px  # False for NaN
        count, labels, stats, _ = cv2.connectedComponentsWithStats(dense.astype(np.uint8), connectivity=8)
        excess = np.bincount(
            labels.ravel(), weights=np.where(dense, grids[k] - background, 0).ravel() * cell_area, minlength=count
        )
        touches = np.bincount(labels.ravel(), weights=own[k].ravel(), minlength=count) > 0
        area = stats[:, cv2.CC_STAT_AREA] * cell_area
        for c in range(1, count):
            if (
                touches[c]
                or excess[c] < config.missed_cluster_min_events
                or area[c] < config.missed_cluster_min_area_px
            ):
                continue
            x, y, w, h = (int(v) * config.missed_cell_px for v in stats[c, :4])
            yield Hit(
                frames[k],
                None,
                f"{excess[c]:.0f} events above the background in {area[c]} px at x "
                f"{x}..{x + w}, y {y}..{y + h} touch no box",
                box=(x, y, x + w, y + h),
            )


def _nan_percentile(stack: np.ndarray, q: float) -> np.ndarray:
    """Per-cell percentile (nearest rank) over axis 0, ignoring NaN; NaN where a cell has no value."""
    if not len(stack):
        return np.full(stack.shape[1:], np.nan, np.float32)
    valid = np.count_nonzero(~np.isnan(stack), axis=0)
    ranked = np.sort(stack, axis=0)  # NaN last
    index = np.round(q / 100 * np.maximum(valid - 1, 0)).astype(np.int64)
    value = np.take_along_axis(ranked, index[None], axis=0)[0]
    return np.where(valid > 0, value, np.nan)
