"""Rule-based checks of label sets, with events where a raw sequence or a converted folder is given.

`check(sets, config, sequences, converted)` returns `Finding`s; every rule has a stable code (also in `RULES`):

| code | severity | finding |
|---|---|---|
| `unknown-class` | error | class not in the label set's taxonomy |
| `box-outside` | error | a corner more than `box_outside_tolerance_px` outside the image |
| `box-degenerate` | error | narrower than `min_box_w_px`, lower than `min_box_h_px`, or not finite |
| `frame-outside` | error | frame not in the sequence (needs its frames: a raw sequence, a converted folder or `n_frames`) |
| `duplicate-track` | error | one track id twice in one frame |
| `track-gap` | warning | more than `max_track_gap_frames` frames missing inside a track |
| `track-short` | warning | a moving track (any box moving) with fewer than `min_track_frames` frames |
| `track-jump` | warning | IoU of consecutive boxes of a track below `jump_min_iou` |
| `track-resize` | warning | box area of consecutive boxes of a track changes by more than `jump_max_size_ratio` |
| `near-duplicate` | warning | boxes of two tracks in one frame with IoU above `duplicate_iou` |
| `few-moving-classes` | warning | fewer than `min_moving_classes` classes move (skipped for taxonomies with fewer classes) |
| `split-overlap` | error | the sequence is in more than one part of the split (`split`) |
| `box-no-events` | warning | a moving box of which at most `empty_box_max_active_fraction` of the pixels saw an event |
| `missed-cluster` | warning | a dense cluster of events above the background that touches no box |

Track rules skip boxes of a duplicated (frame, track) (which one continues the track is unknown); jump, resize and
near-duplicate also skip degenerate boxes. Event rules count the events of `event_window` (a window of the dsec-mod
preset; a raw sequence's events are rectified when the labels are) in every frame of the sequence.
`missed-cluster` compares each cell of a grid with the same cell in nearby frames where no box touches it
(`missed_*` keys: ego motion makes facades as dense as vehicles, so density alone cannot tell); clusters touching
a box of frame f or f-1 (whose object leaves events in f's window) are not reported: an object labelled in
neighbouring frames but not in f is a `track-gap`. These two rules are heuristics, hence warnings.
Thresholds are data: annotations/checks.yaml, overlaid by `load_check_config(path)`.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, fields
from importlib import resources
from pathlib import Path
from typing import Literal

import cv2
import numpy as np
import yaml

from dsecmod.converted import META_FILE, ConvertedSequence
from dsecmod.dsec.h5 import open_h5, reading
from dsecmod.dsec.sequence import EVENT_HEIGHT, EVENT_WIDTH, Sequence
from dsecmod.errors import DsecmodError
from dsecmod.events.windows import load_window_preset, windows_from_config
from dsecmod.files import read_input_bytes
from dsecmod.geometry.align import EventRectifier, Target
from dsecmod.labels.collection import LabelSet
from dsecmod.labels.split import Split, load_split
from dsecmod.labels.taxonomy import load_taxonomy

Severity = Literal["error", "warning"]

RULES: dict[str, tuple[Severity, str]] = {
    "unknown-class": ("error", "class not in the label set's taxonomy"),
    "box-outside": ("error", "a corner more than box_outside_tolerance_px outside the image"),
    "box-degenerate": ("error", "narrower than min_box_w_px, lower than min_box_h_px, or not finite"),
    "frame-outside": ("error", "frame not in the sequence (needs the sequence's frames)"),
    "duplicate-track": ("error", "one track id twice in one frame"),
    "track-gap": ("warning", "more than max_track_gap_frames frames missing inside a track"),
    "track-short": ("warning", "a moving track with fewer than min_track_frames frames"),
    "track-jump": ("warning", "IoU of consecutive boxes of a track below jump_min_iou"),
    "track-resize": ("warning", "box area of consecutive boxes of a track changes by more than jump_max_size_ratio"),
    "near-duplicate": ("warning", "boxes of two tracks in one frame with IoU above duplicate_iou"),
    "few-moving-classes": ("warning", "fewer than min_moving_classes classes among the moving boxes"),
    "split-overlap": ("error", "the sequence is in more than one part of the split"),
    "box-no-events": ("warning", "a moving box with (almost) no events in its frame's window"),
    "missed-cluster": ("warning", "a dense cluster of events above the background that touches no box"),
}
# labels.yaml frame_space -> the event frame the events must be brought into
FRAME_SPACES: dict[str, Target] = {"rectified-event-640x480": "rectified", "distorted-event-640x480": "distorted"}
CHECKS_FIX = "use the keys of annotations/checks.yaml with values of the same type"


@dataclass(frozen=True)
class Finding:
    """One rule's verdict on one box, track, frame or sequence (frame and track_id None where not about one)."""

    code: str
    severity: Severity
    sequence: str
    frame: int | None
    track_id: int | None
    message: str
    box: tuple[float, float, float, float] | None = None  # the region concerned where no labelled box names it


def finding(code: str, sequence: str, frame: int | np.integer | None, track_id: int | np.integer | None,
            message: str, box: tuple[float, float, float, float] | None = None) -> Finding:
    """A `Finding` with the severity of `RULES[code]`; numpy integers become ints."""
    return Finding(code, RULES[code][0], sequence, None if frame is None else int(frame),
                   None if track_id is None else int(track_id), message, box)


@dataclass(frozen=True)
class CheckConfig:
    """The thresholds of the rules; see annotations/checks.yaml for each key's meaning and default."""

    box_outside_tolerance_px: float
    min_box_w_px: float
    min_box_h_px: float
    duplicate_iou: float
    min_track_frames: int
    max_track_gap_frames: int
    jump_min_iou: float
    jump_max_size_ratio: float
    min_moving_classes: int
    split: str
    event_window: str
    empty_box_max_active_fraction: float
    missed_cell_px: int
    missed_background_frames: int
    missed_background_percentile: float
    missed_ratio: float
    missed_min_excess_per_px: float
    missed_cluster_min_events: float
    missed_cluster_min_area_px: float


def load_check_config(path: Path | None = None) -> CheckConfig:
    """annotations/checks.yaml overlaid by the YAML mapping at `path`: unknown keys or wrong types -> DsecmodError."""
    values = yaml.safe_load((resources.files("dsecmod.annotations") / "checks.yaml").read_text())
    if path is not None:
        try:
            user = yaml.safe_load(read_input_bytes(path, "give a YAML file of check thresholds"))
        except yaml.YAMLError as exc:
            raise DsecmodError(f"invalid YAML ({str(exc).splitlines()[0]})", path, CHECKS_FIX) from None
        if not isinstance(user, dict | None):
            raise DsecmodError("expected a mapping of threshold names to values", path, CHECKS_FIX)
        for key, value in (user or {}).items():
            if key not in values:
                raise DsecmodError(f"unknown check setting '{key}'", path, f"use one of {', '.join(values)}")
            values[key] = _typed(key, value, values[key], path)
    known = [w["name"] for w in load_window_preset("dsec-mod")]
    if values["event_window"] not in known:
        raise DsecmodError(f"event_window '{values['event_window']}' is not a dsec-mod window", path,
                           f"use one of {', '.join(known)}")
    return CheckConfig(**{f.name: values[f.name] for f in fields(CheckConfig)})


def _typed(key: str, value: object, default: object, path: Path) -> object:
    """`value` in the type of the default (an int is a valid float), else DsecmodError."""
    if isinstance(default, str) and isinstance(value, str):
        return value
    if not isinstance(default, str) and isinstance(value, int | float) and not isinstance(value, bool):
        if isinstance(default, float):
            return float(value)
        if isinstance(value, int):
            return value
    expected = {str: "text", int: "an integer", float: "a number"}[type(default)]
    raise DsecmodError(f"'{key}' is {value!r}, expected {expected}", path, CHECKS_FIX)


@dataclass(frozen=True)
class EventSource:
    """Per-frame event counts of one sequence: the frames it has and, for given frames, (H, W) count images."""

    frames: np.ndarray
    counts: Callable[[np.ndarray], Iterator[np.ndarray]]


def raw_event_source(seq: Sequence, frame_space: str, window: str) -> EventSource:
    """A raw DSEC sequence: events of `window` brought into the labels' frame (rectified through the rectify map)."""
    target = _target(frame_space, seq.path)
    (spec,) = (s for s in windows_from_config("dsec-mod") if s.name == window)
    t0, t1 = spec.bounds(seq.frame_timing)

    def counts(frames: np.ndarray) -> Iterator[np.ndarray]:
        rectifier = EventRectifier.create(seq.rectify_map if target == "rectified" else None, target)
        with seq.events() as stream:
            for f in frames:
                events, _ = rectifier.rectify(stream.window(int(t0[f]), int(t1[f])))
                flat = events.y.astype(np.int64) * EVENT_WIDTH + events.x
                yield np.bincount(flat, minlength=EVENT_WIDTH * EVENT_HEIGHT).reshape(EVENT_HEIGHT, EVENT_WIDTH)

    return EventSource(np.arange(seq.frame_timing.n_frames), counts)


def converted_event_source(folder: Path, frame_space: str, window: str) -> EventSource:
    """A converted sequence folder (`dsecmod.converted`): polarity histograms of `window` in events.h5, rows as in
    frames.csv, already in the frame of its labels."""
    seq = ConvertedSequence.open(folder)
    fix = "convert with the polarity_histogram representation and the dsec-mod windows"
    if seq.meta.representation != "polarity_histogram":
        raise DsecmodError(f"events are {seq.meta.representation}, event rules count polarity histograms",
                           folder / META_FILE, fix)
    if FRAME_SPACES.get(frame_space) != seq.target:
        raise DsecmodError(f"labels are in frame space '{frame_space}' but the events in the {seq.target} "
                           f"frame", folder / META_FILE, "check labels converted with the same --target")
    frames = seq.frames.frame
    row_of = {int(f): i for i, f in enumerate(frames)}
    path = seq.events_path

    def counts(wanted: np.ndarray) -> Iterator[np.ndarray]:
        with open_h5(path, "converted events file") as file, reading(path, "converted events file"):
            if window not in file:
                raise DsecmodError(f"no dataset '{window}'", path, fix)
            dataset = file[window]
            for f in wanted:
                yield dataset[row_of[int(f)]].sum(axis=0, dtype=np.int32)

    return EventSource(frames, counts)


def _target(frame_space: str, where: Path) -> Target:
    if frame_space not in FRAME_SPACES:
        raise DsecmodError(f"labels are in frame space '{frame_space}'; event rules need one of "
                           f"{', '.join(FRAME_SPACES)}", where, "check those labels without events")
    return FRAME_SPACES[frame_space]


def check(sets: dict[str, LabelSet], config: CheckConfig, sequences: dict[str, Sequence] | None = None,
          converted: dict[str, Path] | None = None, split: Split | None = None) -> list[Finding]:
    """All findings of every set, sorted by sequence, frame, track and code. Events and frames come from
    `converted[name]` or else `sequences[name]`; without either, event rules are skipped and `frame-outside`
    uses labels.yaml's `n_frames` when known. `split` defaults to `load_split(config.split)`."""
    split = split or load_split(config.split)
    findings: list[Finding] = []
    for name, label_set in sorted(sets.items()):
        source = None
        if converted and name in converted:
            source = converted_event_source(Path(converted[name]), label_set.meta.frame_space, config.event_window)
        elif sequences and name in sequences:
            source = raw_event_source(sequences[name], label_set.meta.frame_space, config.event_window)
        frames = source.frames if source else None
        if frames is None and label_set.meta.n_frames is not None:
            frames = np.arange(label_set.meta.n_frames)
        findings += table_findings(name, label_set, config, frames)
        findings += split_findings(name, split)
        if source is not None:
            findings += event_findings(name, label_set.table, config, source)
    return sorted(findings, key=lambda f: (f.sequence, -1 if f.frame is None else f.frame,
                                           -1 if f.track_id is None else f.track_id, f.code))


def _boxes(table: np.ndarray) -> np.ndarray:
    return np.stack([table[c].astype(np.float64) for c in ("x1", "y1", "x2", "y2")], axis=1)


def _area(b: np.ndarray) -> np.ndarray:
    return (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])


def iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise IoU of two (N, 4) corner arrays."""
    iw = np.clip(np.minimum(a[:, 2], b[:, 2]) - np.maximum(a[:, 0], b[:, 0]), 0, None)
    ih = np.clip(np.minimum(a[:, 3], b[:, 3]) - np.maximum(a[:, 1], b[:, 1]), 0, None)
    inter = iw * ih
    union = _area(a) + _area(b) - inter
    return np.divide(inter, union, out=np.zeros_like(inter), where=union > 0)


def _pairs_within(groups: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """All index pairs i < j with groups[i] == groups[j], for `groups` sorted."""
    n = len(groups)
    starts = np.flatnonzero(np.r_[True, groups[1:] != groups[:-1]]) if n else np.zeros(0, np.int64)
    sizes = np.diff(np.r_[starts, n])
    later = np.repeat(starts + sizes, sizes) - np.arange(n) - 1
    i = np.repeat(np.arange(n), later)
    j = i + 1 + np.arange(len(i)) - np.repeat(np.cumsum(later) - later, later)
    return i, j


def table_findings(name: str, label_set: LabelSet, config: CheckConfig, frames: np.ndarray | None) -> list[Finding]:
    """The rules on the table alone; `frames` (the sequence's frame indices) enables `frame-outside`."""
    t = label_set.table
    meta = label_set.meta
    taxonomy = load_taxonomy(meta.taxonomy)
    out: list[Finding] = []
    frame, track = t["frame"].astype(np.int64), t["track_id"].astype(np.int64)
    boxes = _boxes(t)
    w, h = boxes[:, 2] - boxes[:, 0], boxes[:, 3] - boxes[:, 1]

    known = np.isin(t["class"], taxonomy.classes)
    for i in np.flatnonzero(~known):
        out.append(finding("unknown-class", name, frame[i], track[i],
                           f"class '{t['class'][i]}' is not in taxonomy {taxonomy.name}"))
    finite = np.isfinite(boxes).all(axis=1)
    # at the format's two decimals: a 2.00 px wide box is not 1.9999847 px wide for float32 corners
    degenerate = ~finite | ~(np.round(w, 2) >= config.min_box_w_px) | ~(np.round(h, 2) >= config.min_box_h_px)
    for i in np.flatnonzero(degenerate):
        out.append(finding("box-degenerate", name, frame[i], track[i],
                           f"box {_fmt(boxes[i])} is {w[i]:.2f} x {h[i]:.2f} px, below {config.min_box_w_px:g} x "
                           f"{config.min_box_h_px:g}"))
    tol = config.box_outside_tolerance_px
    lo, hi = np.array([-tol, -tol]), np.array([meta.image_width + tol, meta.image_height + tol])
    outside = finite & ((boxes[:, :2] < lo).any(axis=1) | (boxes[:, 2:] > hi).any(axis=1))
    for i in np.flatnonzero(outside):
        out.append(finding("box-outside", name, frame[i], track[i], f"box {_fmt(boxes[i])} reaches more than "
                           f"{tol:g} px outside the {meta.image_width}x{meta.image_height} image"))
    if frames is not None:
        for i in np.flatnonzero(~np.isin(frame, frames)):
            span = f"{frames[0]}..{frames[-1]}" if len(frames) else "none"
            out.append(finding("frame-outside", name, frame[i], track[i],
                               f"frame {frame[i]} is not one of the sequence's {len(frames)} frames ({span})"))

    # tracks: rows sorted by track, then frame; a duplicated (track, frame) is reported once, then left out
    order = np.lexsort((frame, track))
    ft, tt = frame[order], track[order]
    new_key = np.r_[True, (tt[1:] != tt[:-1]) | (ft[1:] != ft[:-1])] if len(t) else np.zeros(0, bool)
    starts = np.flatnonzero(new_key)
    sizes = np.diff(np.r_[starts, len(t)])
    for s, n in zip(starts[sizes > 1], sizes[sizes > 1]):
        out.append(finding("duplicate-track", name, ft[s], tt[s], f"track {tt[s]} has {n} boxes in frame {ft[s]}"))
    uf, ut = ft[starts], tt[starts]  # unique (track, frame), sorted
    same = ut[1:] == ut[:-1]
    missing = uf[1:] - uf[:-1] - 1
    for k in np.flatnonzero(same & (missing > config.max_track_gap_frames)):
        span = f"frame {uf[k] + 1}" if missing[k] == 1 else f"frames {uf[k] + 1}..{uf[k + 1] - 1} ({missing[k]})"
        out.append(finding("track-gap", name, uf[k] + 1, ut[k],
                           f"{span} missing between boxes at frames {uf[k]} and {uf[k + 1]}"))
    tracks, first, length = np.unique(ut, return_index=True, return_counts=True)
    moving_tracks = np.isin(tracks, track[t["moving"] == 1])
    for k in np.flatnonzero(moving_tracks & (length < config.min_track_frames)):
        out.append(finding("track-short", name, uf[first[k]], tracks[k], f"moving track has {length[k]} frame"
                           f"{'' if length[k] == 1 else 's'}, fewer than {config.min_track_frames}"))

    sound = ~degenerate & ~np.repeat(sizes > 1, sizes)[np.argsort(order)]
    idx = order[sound[order]]
    same = track[idx][1:] == track[idx][:-1]
    a, b = idx[:-1][same], idx[1:][same]
    overlap = iou(boxes[a], boxes[b])
    smaller = np.minimum(_area(boxes[a]), _area(boxes[b]))
    ratio = np.divide(np.maximum(_area(boxes[a]), _area(boxes[b])), smaller, out=np.full(len(a), np.inf),
                      where=smaller > 0)
    for k in np.flatnonzero(overlap < config.jump_min_iou):
        out.append(finding("track-jump", name, frame[b[k]], track[b[k]],
                           f"IoU {overlap[k]:.2f} with its box at frame {frame[a[k]]} (below {config.jump_min_iou:g})"))
    for k in np.flatnonzero(ratio > config.jump_max_size_ratio):
        out.append(finding("track-resize", name, frame[b[k]], track[b[k]], f"area {_area(boxes[b[k:k + 1]])[0]:.0f} "
                           f"px² against {_area(boxes[a[k:k + 1]])[0]:.0f} px² at frame {frame[a[k]]} "
                           f"(x{ratio[k]:.1f}, above {config.jump_max_size_ratio:g})"))

    rows = np.flatnonzero(~degenerate)
    rows = rows[np.lexsort((track[rows], frame[rows]))]
    i, j = _pairs_within(frame[rows])
    i, j = rows[i], rows[j]
    other = track[i] != track[j]
    i, j = i[other], j[other]
    overlap = iou(boxes[i], boxes[j])
    for k in np.flatnonzero(overlap > config.duplicate_iou):
        out.append(finding("near-duplicate", name, frame[j[k]], track[j[k]],
                           f"IoU {overlap[k]:.2f} with track {track[i[k]]} (above {config.duplicate_iou:g})"))

    moving_classes = sorted(set(t["class"][(t["moving"] == 1) & known].tolist()))
    if len(taxonomy.classes) >= config.min_moving_classes > len(moving_classes):
        out.append(finding("few-moving-classes", name, None, None,
                           f"{len(moving_classes)} moving classes ({', '.join(moving_classes) or 'none'}), "
                           f"fewer than {config.min_moving_classes}"))
    return out


def split_findings(name: str, split: Split) -> list[Finding]:
    parts = [part for part, names in split.sequences.items() if name in names]
    if len(parts) < 2:
        return []
    return [finding("split-overlap", name, None, None, f"in {' and '.join(parts)} of split {split.name}")]


def event_findings(name: str, table: np.ndarray, config: CheckConfig, source: EventSource) -> list[Finding]:
    """`box-no-events` and `missed-cluster` over every frame of the source."""
    frames = source.frames
    if not len(frames):
        return []
    boxes = _boxes(table)
    finite = np.isfinite(boxes).all(axis=1)
    rows = np.flatnonzero(finite & np.isin(table["frame"], frames))
    rows = rows[np.argsort(table["frame"][rows], kind="stable")]
    bounds = np.searchsorted(table["frame"][rows], np.r_[frames, frames[-1] + 1])
    moving = table["moving"] == 1
    active = np.full(len(table), np.nan)
    cell = config.missed_cell_px
    grids = []
    for k, counts in enumerate(source.counts(frames)):
        here = rows[bounds[k]:bounds[k + 1]]
        here = here[moving[here]]
        active[here] = _active_fraction(counts > 0, boxes[here])
        grids.append(_cell_means(counts, cell))
    out = []
    for i in np.flatnonzero(active <= config.empty_box_max_active_fraction):
        out.append(finding("box-no-events", name, table["frame"][i], table["track_id"][i],
                           f"{100 * active[i]:.1f}% of the moving box's pixels saw an event in window "
                           f"{config.event_window} (at most {100 * config.empty_box_max_active_fraction:g}%)"))
    covered = _cell_masks(table[rows], boxes[rows], frames, grids[0].shape, cell)
    out += _missed_clusters(name, np.stack(grids), covered, frames, config)
    return out


def _active_fraction(active: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """Fraction of the pixels each box covers that are True in `active` (NaN for boxes wholly outside), through an
    integral image."""
    h, w = active.shape
    integral = cv2.integral(active.astype(np.uint8))
    c0, r0, c1, r1 = _pixel_span(boxes, w, h, 1)
    total = integral[r1, c1] - integral[r0, c1] - integral[r1, c0] + integral[r0, c0]
    area = (c1 - c0) * (r1 - r0)
    return np.divide(total, area, out=np.full(len(boxes), np.nan), where=area > 0)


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
    return padded.reshape(gh, cell, gw, cell).sum(axis=(1, 3)) / np.float32(cell * cell)


def _cell_masks(table: np.ndarray, boxes: np.ndarray, frames: np.ndarray, shape: tuple[int, int], cell: int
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


def _missed_clusters(name: str, grids: np.ndarray, covered: np.ndarray, frames: np.ndarray, config: CheckConfig
                     ) -> list[Finding]:
    """Cells denser than their background, joined into clusters; clusters touching no box of f or f-1 reported."""
    n = len(grids)
    near = covered.copy()
    near[1:] |= covered[:-1]
    near[:-1] |= covered[1:]
    kernel = np.ones((3, 3), np.uint8)
    near = np.stack([cv2.dilate(m.astype(np.uint8), kernel) > 0 for m in near]) if n else near
    free = np.where(near, np.nan, grids)
    own = covered.copy()
    own[1:] |= covered[:-1]
    cell_area = config.missed_cell_px ** 2
    out = []
    for k in range(n):
        lo, hi = max(0, k - config.missed_background_frames), min(n, k + config.missed_background_frames + 1)
        background = _nan_percentile(np.concatenate([free[lo:k], free[k + 1:hi]]), config.missed_background_percentile)
        dense = grids[k] > config.missed_ratio * background + config.missed_min_excess_per_px  # False for NaN
        count, labels, stats, _ = cv2.connectedComponentsWithStats(dense.astype(np.uint8), connectivity=8)
        excess = np.bincount(labels.ravel(), weights=np.where(dense, grids[k] - background, 0).ravel() * cell_area,
                             minlength=count)
        touches = np.bincount(labels.ravel(), weights=own[k].ravel(), minlength=count) > 0
        area = stats[:, cv2.CC_STAT_AREA] * cell_area
        for c in range(1, count):
            if touches[c] or excess[c] < config.missed_cluster_min_events or area[c] < config.missed_cluster_min_area_px:
                continue
            x, y, w, h = (int(v) * config.missed_cell_px for v in stats[c, :4])
            out.append(finding("missed-cluster", name, frames[k], None,
                               f"{excess[c]:.0f} events above the background in {area[c]} px at x {x}..{x + w}, "
                               f"y {y}..{y + h} touch no box", box=(x, y, x + w, y + h)))
    return out


def _nan_percentile(stack: np.ndarray, q: float) -> np.ndarray:
    """Per-cell percentile (nearest rank) over axis 0, ignoring NaN; NaN where a cell has no value."""
    if not len(stack):
        return np.full(stack.shape[1:], np.nan, np.float32)
    valid = np.count_nonzero(~np.isnan(stack), axis=0)
    ranked = np.sort(stack, axis=0)  # NaN last
    index = np.round(q / 100 * np.maximum(valid - 1, 0)).astype(np.int64)
    value = np.take_along_axis(ranked, index[None], axis=0)[0]
    return np.where(valid > 0, value, np.nan)


def _fmt(box: np.ndarray) -> str:
    return "(" + ", ".join(f"{v:.2f}" for v in box) + ")"
