"""Where the event rules' events come from: per-frame event counts of a raw DSEC sequence or of a converted folder,
in the frame of the labels, and the raw sequence a converted folder was made from (for the motion rules)."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dsecmod.converted import META_FILE, ConvertedSequence
from dsecmod.dsec.h5 import open_h5, reading
from dsecmod.dsec.sequence import EVENT_HEIGHT, EVENT_WIDTH, Sequence
from dsecmod.errors import DsecmodError
from dsecmod.events.representations import representation_class
from dsecmod.events.windows import windows_from_config
from dsecmod.geometry.align import EventRectifier
from dsecmod.geometry.targets import FRAME_SPACES, Target

# labels.yaml frame_space -> the event frame the events must be brought into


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


def raw_source_of(folder: Path) -> Sequence | None:
    """The raw sequence a converted folder was made from (meta.yaml's `source`), where it is still there: the
    motion rules need its event stream, which the converted windows do not keep."""
    source, problem = _raw_source(folder)
    return None if problem else Sequence(source)


def raw_source_problem(folder: Path) -> str | None:
    """Why `raw_source_of(folder)` finds no raw sequence (for the note that says the motion rules were skipped), or
    None where it finds one."""
    return _raw_source(folder)[1]


def _raw_source(folder: Path) -> tuple[Path, str | None]:
    """meta.yaml's `source` and what keeps it from being the raw sequence: a relative source (written by an earlier
    dsecmod, relative to a directory nobody recorded), a folder of another name, or one that is not there."""
    source = Path(ConvertedSequence.open(folder).meta.source)
    if not source.is_absolute():
        return source, f"meta.yaml's source {source} is a relative path (convert it again to record it whole)"
    if source.name != folder.name:
        return source, f"meta.yaml's source {source} is a folder of another name than {folder.name}"
    if not (source / "events").is_dir():
        return source, f"the raw sequence meta.yaml names ({source}) is not there"
    return source, None


def _target(frame_space: str, where: Path) -> Target:
    if frame_space not in FRAME_SPACES:
        raise DsecmodError(
            f"labels are in frame space '{frame_space}'; event rules need one of {', '.join(FRAME_SPACES)}",
            where,
            "check those labels without events",
        )
    return FRAME_SPACES[frame_space]
