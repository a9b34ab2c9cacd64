"""Rule-based checks of label sets, with events where a raw sequence or a converted folder is given.

`check(sets, config, sequences, converted)` returns `Finding`s. Every rule is one function registered in `RULES`
by `@rule(code, severity, text, needs)`: its stable code, its severity, the one line docs/labels.md shows (the table
there is generated from `RULES` by tools/make_rules_table.py; a test fails when it is stale) and what it needs
besides the table (the sequence's frames, the split, the events). The function's docstring says the details.
A rule reads its sequence through a `Subject`, which computes what several rules share once.

Track rules skip boxes of a duplicated (frame, track) (which one continues the track is unknown); jump, resize and
near-duplicate also skip degenerate boxes. Event rules count the events of `event_window` (a window of the dsec-mod
preset; a raw sequence's events are rectified when the labels are) in every frame of the sequence. They are
heuristics, hence warnings. Thresholds are data: annotations/checks.yaml, overlaid by `load_check_config(path)`.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, fields
from functools import cached_property
from importlib import resources
from pathlib import Path
from typing import Literal, TypeVar, cast

import cv2
import numpy as np
import yaml

from dsecmod.converted import FRAMES_FILE, META_FILE, ConvertedSequence
from dsecmod.dsec.h5 import open_h5, reading
from dsecmod.dsec.sequence import EVENT_HEIGHT, EVENT_WIDTH, Sequence
from dsecmod.errors import DsecmodError
from dsecmod.events.representations import representation_class
from dsecmod.events.windows import load_window_preset, windows_from_config
from dsecmod.files import read_yaml_mapping
from dsecmod.geometry.align import EventRectifier
from dsecmod.geometry.corners import box_area, paired_iou, table_corners
from dsecmod.geometry.targets import Target
from dsecmod.labels.collection import LabelSet
from dsecmod.labels.motion import MotionConfig, TrackMotion, estimate_motion
from dsecmod.labels.split import Split, load_split
from dsecmod.labels.taxonomy import Taxonomy, load_taxonomy

Severity = Literal["error", "warning"]
T = TypeVar("T")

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


@dataclass(frozen=True)
class Hit:
    """What a rule reports, before the registry adds its code, severity and sequence."""

    frame: int | np.integer | None
    track_id: int | np.integer | None
    message: str
    box: tuple[float, float, float, float] | None = None


Needs = Literal["table", "frames", "split", "events", "motion"]
RuleFunction = Callable[["Subject"], Iterator[Hit]]


@dataclass(frozen=True)
class Rule:
    """A registered rule: code, severity, the docs' one line, what it needs besides the table, and its function."""

    code: str
    severity: Severity
    text: str
    needs: Needs
    run: RuleFunction

    def findings(self, subject: Subject) -> list[Finding]:
        """The rule's findings on one sequence; numpy integers become ints."""
        return [
            Finding(
                self.code,
                self.severity,
                subject.name,
                None if h.frame is None else int(h.frame),
                None if h.track_id is None else int(h.track_id),
                h.message,
                h.box,
            )
            for h in self.run(subject)
        ]


RULES: dict[str, Rule] = {}
"""Every rule by code, in the order of the docs table and of a report's `by_code`."""


def rule(code: str, severity: Severity, text: str, needs: Needs = "table") -> Callable[[RuleFunction], RuleFunction]:
    """Register the decorated function as the rule `code`; a code registered twice is a programming error."""

    def register(run: RuleFunction) -> RuleFunction:
        if code in RULES:
            raise ValueError(f"rule {code!r} is registered twice")
        RULES[code] = Rule(code, severity, text, needs, run)
        return run

    return register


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
        for key, value in read_yaml_mapping(path, "check thresholds", CHECKS_FIX).items():
            if key not in values:
                raise DsecmodError(f"unknown check setting '{key}'", path, f"use one of {', '.join(values)}")
            values[key] = _typed(key, value, values[key], path)
    known = [w["name"] for w in load_window_preset("dsec-mod")]
    if values["event_window"] not in known:
        raise DsecmodError(
            f"event_window '{values['event_window']}' is not a dsec-mod window", path, f"use one of {', '.join(known)}"
        )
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
    """A converted sequence folder (`dsecmod.converted`): the event counts of `window` in events.h5 (a
    representation that declares `counts`), rows as in frames.csv, already in the frame of its labels."""
    seq = ConvertedSequence.open(folder)
    try:
        representation_class(seq.meta.representation).require_counts("the event rules")
    except DsecmodError as exc:
        raise DsecmodError(exc.problem, folder / META_FILE, exc.fix) from None
    if FRAME_SPACES.get(frame_space) != seq.target:
        raise DsecmodError(
            f"labels are in frame space '{frame_space}' but the events in the {seq.target} frame",
            folder / META_FILE,
            "check labels converted with the same --target",
        )
    frames = seq.frames.frame
    row_of = {int(f): i for i, f in enumerate(frames)}
    path = seq.events_path

    def counts(wanted: np.ndarray) -> Iterator[np.ndarray]:
        with open_h5(path, "converted events file") as file, reading(path, "converted events file"):
            if window not in file:
                raise DsecmodError(f"no dataset '{window}'", path, "convert with the dsec-mod windows")
            dataset = file[window]
            for f in wanted:
                yield dataset[row_of[int(f)]].sum(axis=0, dtype=np.int32)

    return EventSource(frames, counts)


def _raw_source_of(folder: Path) -> Sequence | None:
    """The raw sequence a converted folder was made from (meta.yaml's `source`), where it is still there: the
    motion rules need its event stream, which the converted windows do not keep."""
    source = Path(ConvertedSequence.open(folder).meta.source)
    return Sequence(source) if (source / "events").is_dir() else None


def _target(frame_space: str, where: Path) -> Target:
    if frame_space not in FRAME_SPACES:
        raise DsecmodError(
            f"labels are in frame space '{frame_space}'; event rules need one of {', '.join(FRAME_SPACES)}",
            where,
            "check those labels without events",
        )
    return FRAME_SPACES[frame_space]


def check(
    sets: dict[str, LabelSet],
    config: CheckConfig,
    sequences: dict[str, Sequence] | None = None,
    converted: dict[str, Path] | None = None,
    split: Split | None = None,
) -> list[Finding]:
    """All findings of every set, sorted by sequence, frame, track and code. Events and frames come from
    `converted[name]` or else `sequences[name]`; without either, event rules are skipped and `frame-outside`
    uses labels.yaml's `n_frames` when known. `split` defaults to `load_split(config.split)`."""
    split = split or load_split(config.split)
    findings: list[Finding] = []
    for name, label_set in sorted(sets.items()):
        source, raw = None, None
        if converted and name in converted:
            source = converted_event_source(Path(converted[name]), label_set.meta.frame_space, config.event_window)
            raw = _raw_source_of(Path(converted[name]))
        elif sequences and name in sequences:
            source = raw_event_source(sequences[name], label_set.meta.frame_space, config.event_window)
            raw = sequences[name]
        if label_set.meta.frame_space != "rectified-event-640x480":
            raw = None  # the motion estimator works in the rectified event frame
        frames = source.frames if source else None
        if frames is None and label_set.meta.n_frames is not None:
            frames = np.arange(label_set.meta.n_frames)
        subject = Subject(name, label_set, config, frames, split, source, raw)
        for r in RULES.values():
            if subject.has(r.needs):
                findings += r.findings(subject)
    return sorted(
        findings,
        key=lambda f: (
            f.sequence,
            -1 if f.frame is None else f.frame,
            -1 if f.track_id is None else f.track_id,
            f.code,
        ),
    )


def converted_folders(path: Path) -> dict[str, Path]:
    """A converted sequence folder (holding frames.csv) or a root of them, keyed by sequence name."""
    if (path / FRAMES_FILE).is_file():
        return {path.name: path}
    found = {p.parent.name: p.parent for p in sorted(path.glob(f"*/{FRAMES_FILE}"))}
    if not found:
        raise DsecmodError(
            "no converted sequence found",
            path,
            "give a folder written by `dsecmod convert` (OUT/<seq>/ with frames.csv) or its OUT",
        )
    return found


def pair(sets: dict[str, LabelSet], sources: dict[str, T], where: str | Path) -> dict[str, T]:
    """Sources keyed by the label set they belong to: by name, or the only source to the only set."""
    if len(sets) == 1 and len(sources) == 1:
        return {next(iter(sets)): next(iter(sources.values()))}
    matched = {name: sources[name] for name in sets if name in sources}
    if not matched:
        raise DsecmodError(
            f"none of the sequences {', '.join(sorted(sources))} has labels here ({', '.join(sorted(sets))})",
            where,
            "give the sequences the labels belong to",
        )
    return matched


def _pairs_within(groups: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """All index pairs i < j with groups[i] == groups[j], for `groups` sorted."""
    n = len(groups)
    starts = np.flatnonzero(np.r_[True, groups[1:] != groups[:-1]]) if n else np.zeros(0, np.int64)
    sizes = np.diff(np.r_[starts, n])
    later = np.repeat(starts + sizes, sizes) - np.arange(n) - 1
    i = np.repeat(np.arange(n), later)
    j = i + 1 + np.arange(len(i)) - np.repeat(np.cumsum(later) - later, later)
    return i, j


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
        return self.label_set.table

    @cached_property
    def frame(self) -> np.ndarray:
        return self.table["frame"].astype(np.int64)

    @cached_property
    def track(self) -> np.ndarray:
        return self.table["track_id"].astype(np.int64)

    @cached_property
    def boxes(self) -> np.ndarray:
        return table_corners(self.table)

    @cached_property
    def taxonomy(self) -> Taxonomy:
        return load_taxonomy(self.label_set.meta.taxonomy)

    @cached_property
    def known(self) -> np.ndarray:
        """Rows whose class is in the set's taxonomy."""
        return np.isin(self.table["class"], self.taxonomy.classes)

    @cached_property
    def finite(self) -> np.ndarray:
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
        return _scan_events(self)

    @cached_property
    def motion(self) -> list[tuple[TrackMotion, float]]:
        """`labels.motion`'s decision on every track of sound boxes, with the fraction of its boxes labelled moving."""
        assert self.raw is not None
        sound = self.finite & ~self.degenerate & self.known & (self.frame >= 0)
        if self.frames is not None:
            sound &= self.frame < len(self.frames)
        table = self.table[sound]
        if not len(table):
            return []
        tracks = estimate_motion(self.raw, table).tracks
        labelled = {t.track_id: float(table["moving"][table["track_id"] == t.track_id].mean()) for t in tracks}
        return [(t, labelled[t.track_id]) for t in tracks]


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


@rule("duplicate-track", "error", "one track id twice in one frame")
def _duplicate_track(s: Subject) -> Iterator[Hit]:
    """Reported once per (frame, track), at its first row; the track rules then leave those boxes out."""
    k = s.keys
    ft, tt = s.frame[k.order], s.track[k.order]
    for start, n in zip(k.starts[k.sizes > 1], k.sizes[k.sizes > 1]):
        yield Hit(ft[start], tt[start], f"track {tt[start]} has {n} boxes in frame {ft[start]}")


@rule("track-gap", "warning", "more than max_track_gap_frames frames missing inside a track")
def _track_gap(s: Subject) -> Iterator[Hit]:
    uf, ut = s.keys.frame, s.keys.track
    same = ut[1:] == ut[:-1]
    missing = uf[1:] - uf[:-1] - 1
    for k in np.flatnonzero(same & (missing > s.config.max_track_gap_frames)):
        span = f"frame {uf[k] + 1}" if missing[k] == 1 else f"frames {uf[k] + 1}..{uf[k + 1] - 1} ({missing[k]})"
        yield Hit(uf[k] + 1, ut[k], f"{span} missing between boxes at frames {uf[k]} and {uf[k + 1]}")


@rule("track-short", "warning", "a moving track with fewer than min_track_frames frames")
def _track_short(s: Subject) -> Iterator[Hit]:
    """A track is moving when any of its boxes is."""
    uf, ut = s.keys.frame, s.keys.track
    tracks, first, length = np.unique(ut, return_index=True, return_counts=True)
    moving_tracks = np.isin(tracks, s.track[s.table["moving"] == 1])
    for k in np.flatnonzero(moving_tracks & (length < s.config.min_track_frames)):
        yield Hit(
            uf[first[k]],
            tracks[k],
            f"moving track has {length[k]} frame{'' if length[k] == 1 else 's'}, "
            f"fewer than {s.config.min_track_frames}",
        )


@rule("track-jump", "warning", "IoU of consecutive boxes of a track below jump_min_iou")
def _track_jump(s: Subject) -> Iterator[Hit]:
    a, b = s.consecutive
    overlap = paired_iou(s.boxes[a], s.boxes[b])
    for k in np.flatnonzero(overlap < s.config.jump_min_iou):
        yield Hit(
            s.frame[b[k]],
            s.track[b[k]],
            f"IoU {overlap[k]:.2f} with its box at frame {s.frame[a[k]]} (below {s.config.jump_min_iou:g})",
        )


@rule("track-resize", "warning", "box area of consecutive boxes of a track changes by more than jump_max_size_ratio")
def _track_resize(s: Subject) -> Iterator[Hit]:
    a, b = s.consecutive
    area_a, area_b = box_area(s.boxes[a]), box_area(s.boxes[b])
    smaller = np.minimum(area_a, area_b)
    ratio = np.divide(np.maximum(area_a, area_b), smaller, out=np.full(len(a), np.inf), where=smaller > 0)
    for k in np.flatnonzero(ratio > s.config.jump_max_size_ratio):
        yield Hit(
            s.frame[b[k]],
            s.track[b[k]],
            f"area {area_b[k]:.0f} px² against {area_a[k]:.0f} px² at frame "
            f"{s.frame[a[k]]} (x{ratio[k]:.1f}, above {s.config.jump_max_size_ratio:g})",
        )


@rule("near-duplicate", "warning", "boxes of two tracks in one frame with IoU above duplicate_iou")
def _near_duplicate(s: Subject) -> Iterator[Hit]:
    """Degenerate boxes left out; reported at the box of the larger track id."""
    frame, track = s.frame, s.track
    rows = np.flatnonzero(~s.degenerate)
    rows = rows[np.lexsort((track[rows], frame[rows]))]
    i, j = _pairs_within(frame[rows])
    i, j = rows[i], rows[j]
    other = track[i] != track[j]
    i, j = i[other], j[other]
    overlap = paired_iou(s.boxes[i], s.boxes[j])
    for k in np.flatnonzero(overlap > s.config.duplicate_iou):
        yield Hit(
            frame[j[k]],
            track[j[k]],
            f"IoU {overlap[k]:.2f} with track {track[i[k]]} (above {s.config.duplicate_iou:g})",
        )


@rule("few-moving-classes", "warning", "fewer than min_moving_classes classes among the moving boxes")
def _few_moving_classes(s: Subject) -> Iterator[Hit]:
    """Skipped for taxonomies with fewer classes than `min_moving_classes`."""
    t, wanted = s.table, s.config.min_moving_classes
    moving_classes = sorted(set(t["class"][(t["moving"] == 1) & s.known].tolist()))
    if len(s.taxonomy.classes) >= wanted > len(moving_classes):
        yield Hit(
            None,
            None,
            f"{len(moving_classes)} moving classes ({', '.join(moving_classes) or 'none'}), fewer than {wanted}",
        )


@rule("split-overlap", "error", "the sequence is in more than one part of the split", "split")
def _split_overlap(s: Subject) -> Iterator[Hit]:
    """The split is the config's `split` unless `check` is given one."""
    assert s.split is not None  # needs="split"
    parts = [part for part, names in s.split.sequences.items() if s.name in names]
    if len(parts) > 1:
        yield Hit(None, None, f"in {' and '.join(parts)} of split {s.split.name}")


@dataclass(frozen=True)
class EventScan:
    """One pass over a sequence's event counts: each moving box's active fraction, the per-frame cell grids and the
    cells the boxes cover."""

    active: np.ndarray  # per table row, NaN for rows not measured
    grids: np.ndarray  # (frames, gh, gw) events per pixel of each cell
    covered: np.ndarray  # (frames, gh, gw) cells a box of that frame touches


def _scan_events(s: Subject) -> EventScan:
    assert s.source is not None  # needs="events"
    table, frames, cell = s.table, s.source.frames, s.config.missed_cell_px
    rows = np.flatnonzero(s.finite & np.isin(table["frame"], frames))
    rows = rows[np.argsort(table["frame"][rows], kind="stable")]
    active = np.full(len(table), np.nan)
    if not len(frames):
        return EventScan(active, np.zeros((0, 0, 0), np.float32), np.zeros((0, 0, 0), bool))
    bounds = np.searchsorted(table["frame"][rows], np.asarray(np.r_[frames, frames[-1] + 1]))
    moving = table["moving"] == 1
    grids = []
    for k, counts in enumerate(s.source.counts(frames)):
        here = rows[bounds[k] : bounds[k + 1]]
        here = here[moving[here]]
        active[here] = _active_fraction(counts > 0, s.boxes[here])
        grids.append(_cell_means(counts, cell))
    covered = _cell_masks(table[rows], s.boxes[rows], frames, grids[0].shape, cell)
    return EventScan(active, np.stack(grids), covered)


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


def _fmt(box: np.ndarray) -> str:
    return "(" + ", ".join(f"{v:.2f}" for v in box) + ")"


@rule(
    "moving-looks-static",
    "warning",
    "a track labelled moving whose events say it stands still (labels motion)",
    "motion",
)
def _moving_looks_static(s: Subject) -> Iterator[Hit]:
    """Tracks with most boxes labelled moving that `dsecmod.labels.motion` decides static (not uncertain ones)."""
    for track, labelled in s.motion:
        if labelled >= 0.5 and track.decision == "static":
            yield Hit(
                None,
                track.track_id,
                f"{track.cls} labelled moving, events say static (score "
                f"{track.score:.2f} below {MotionConfig().threshold:g}): {track.why}",
            )


@rule("static-looks-moving", "warning", "a track labelled static whose events say it moves (labels motion)", "motion")
def _static_looks_moving(s: Subject) -> Iterator[Hit]:
    """Tracks with most boxes labelled static that `dsecmod.labels.motion` decides moving."""
    for track, labelled in s.motion:
        if labelled < 0.5 and track.decision == "moving":
            yield Hit(
                None,
                track.track_id,
                f"{track.cls} labelled static, events say moving (score "
                f"{track.score:.2f} above {MotionConfig().threshold:g}): {track.why}",
            )
