"""What the rules see of one sequence: the `Subject`, whose tables several rules share (box corners, track keys,
degenerate boxes, the event scan, the motion decisions) are computed once, on first use."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import cast

import numpy as np

from dsecmod.dsec.sequence import Sequence
from dsecmod.geometry.corners import table_corners
from dsecmod.labels.check.config import CheckConfig
from dsecmod.labels.check.records import Needs
from dsecmod.labels.check.scan import EventScan, scan_events
from dsecmod.labels.check.sources import EventSource
from dsecmod.labels.collection import LabelSet
from dsecmod.labels.motion import MotionConfig, TrackMotion, estimate_motion
from dsecmod.labels.split import Split
from dsecmod.labels.taxonomy import Taxonomy, load_taxonomy


@dataclass(frozen=True)
class TrackKeys:
    """The table's (track, frame) keys: `order` sorts rows by track, then frame; `starts` and `sizes` are the runs
    of one key in that order; `frame` and `track` each run's key, sorted."""

    order: np.ndarray
    starts: np.ndarray
    sizes: np.ndarray
    frame: np.ndarray
    track: np.ndarray


@dataclass(frozen=True)
class Subject:
    """What the rules see of one sequence: its labels and thresholds, and where known its frame indices, the split
    and its events. What several rules share is computed once, on first use."""

    name: str
    label_set: LabelSet
    config: CheckConfig
    frames: np.ndarray | None = None
    split: Split | None = None
    source: EventSource | None = None
    raw: Sequence | None = None  # the raw sequence whose event stream the motion rules read

    def has(self, needs: Needs) -> bool:
        """Whether a rule needing `needs` can run."""
        return {
            "table": True,
            "frames": self.frames is not None,
            "split": self.split is not None,
            "events": self.source is not None,
            "motion": self.raw is not None,
        }[needs]

    @property
    def table(self) -> np.ndarray:
        """The label set's table (canonical labels)."""
        return self.label_set.table

    @cached_property
    def frame(self) -> np.ndarray:
        """Each row's frame, as int64."""
        return self.table["frame"].astype(np.int64)

    @cached_property
    def track(self) -> np.ndarray:
        """Each row's track id, as int64."""
        return self.table["track_id"].astype(np.int64)

    @cached_property
    def boxes(self) -> np.ndarray:
        """Each row's box corners (x1, y1, x2, y2)."""
        return table_corners(self.table)

    @cached_property
    def taxonomy(self) -> Taxonomy:
        """The label set's taxonomy."""
        return load_taxonomy(self.label_set.meta.taxonomy)

    @cached_property
    def known(self) -> np.ndarray:
        """Rows whose class is in the set's taxonomy."""
        return np.isin(self.table["class"], self.taxonomy.classes)

    @cached_property
    def finite(self) -> np.ndarray:
        """Rows whose four corners are finite."""
        finite: np.ndarray = np.isfinite(self.boxes).all(axis=1)
        return finite

    @cached_property
    def size(self) -> tuple[np.ndarray, np.ndarray]:
        """Each box's width and height."""
        return self.boxes[:, 2] - self.boxes[:, 0], self.boxes[:, 3] - self.boxes[:, 1]

    @cached_property
    def degenerate(self) -> np.ndarray:
        """Boxes not finite, or narrower or lower than the minimum at the format's two decimals (a 2.00 px wide box
        is not 1.9999847 px wide for float32 corners)."""
        w, h = self.size
        c = self.config
        return cast(
            np.ndarray, ~self.finite | ~(np.round(w, 2) >= c.min_box_w_px) | ~(np.round(h, 2) >= c.min_box_h_px)
        )

    @cached_property
    def keys(self) -> TrackKeys:
        """The table's (track, frame) keys and their runs."""
        order = np.lexsort((self.frame, self.track))
        ft, tt = self.frame[order], self.track[order]
        new_key = np.r_[True, (tt[1:] != tt[:-1]) | (ft[1:] != ft[:-1])] if len(order) else np.zeros(0, bool)
        starts = np.flatnonzero(new_key)
        return TrackKeys(order, starts, np.diff(np.r_[starts, len(order)]), ft[starts], tt[starts])

    @cached_property
    def consecutive(self) -> tuple[np.ndarray, np.ndarray]:
        """Row pairs (a, b): consecutive boxes of a track, neither degenerate nor of a duplicated (frame, track)."""
        keys = self.keys
        sound = ~self.degenerate & ~np.repeat(keys.sizes > 1, keys.sizes)[np.argsort(keys.order)]
        idx = keys.order[sound[keys.order]]
        same = self.track[idx][1:] == self.track[idx][:-1]
        return idx[:-1][same], idx[1:][same]

    @cached_property
    def events(self) -> EventScan:
        """The one pass over the source's event counts the event rules share."""
        assert self.source is not None  # needs="events"
        return scan_events(self.table, self.finite, self.boxes, self.source, self.config.missed_cell_px)

    @cached_property
    def motion(self) -> list[tuple[TrackMotion, float]]:
        """`labels.motion`'s decision on every track of sound boxes (its defaults but for the config's
        `motion_threshold` and `motion_uncertain_band`), with the fraction of its boxes labelled moving."""
        assert self.raw is not None
        sound = self.finite & ~self.degenerate & self.known & (self.frame >= 0)
        if self.frames is not None:
            sound &= self.frame < len(self.frames)
        table = self.table[sound]
        if not len(table):
            return []
        motion = MotionConfig(threshold=self.config.motion_threshold, uncertain_band=self.config.motion_uncertain_band)
        tracks = estimate_motion(self.raw, table, motion).tracks
        labelled = {t.track_id: float(table["moving"][table["track_id"] == t.track_id].mean()) for t in tracks}
        return [(t, labelled[t.track_id]) for t in tracks]
