"""`dsecmod convert`: raw DSEC sequences into DSEC-MOD inputs (aligned RGB + event-window tensors + labels).

Per sequence, `OUT/<seq>/` holds meta.yaml, frames.csv, rgb/%06d.png (640x480), events.h5 (one dataset per window,
(frames, C, 480, 640), one frame a chunk, Blosc-ZSTD) and labels.csv/labels.yaml
(the layout's one schema: `dsecmod.converted`). Work is cut into segments of
consecutive frames; each segment reads its span of events once, and is written atomically into
`OUT/.<seq>.partial/`, so a killed run resumes at the first unfinished segment and gives byte-identical output.
When all segments are done they are merged chunk by chunk (no recompression) and the folder is renamed.
Segments run inline, on a local process pool (`--workers N`) or as Ray tasks (`--executor ray`, dsecmod.executor).
"""

from __future__ import annotations

import os
import re
import shutil
import time
from dataclasses import asdict, dataclass, field, fields
from functools import cache
from pathlib import Path
from typing import Any, Literal, NoReturn

import cv2
import h5py
import numpy as np
from tqdm import tqdm

from dsecmod import __version__
from dsecmod.converted import (
    AGAIN_FIX,
    EVENTS_FILE,
    FRAMES_FILE,
    META_FILE,
    RGB_DIR,
    ConvertedMeta,
    FrameRecord,
    rgb_name,
)
from dsecmod.dsec.h5 import blosc_zstd, open_h5
from dsecmod.dsec.illumination import sequence_illumination
from dsecmod.dsec.images import read_bgr, write_bgr_png
from dsecmod.dsec.sequence import EVENT_HEIGHT, EVENT_WIDTH, RGB_HEIGHT, RGB_WIDTH, Sequence, odd_image_sizes
from dsecmod.errors import DsecmodError, one_of
from dsecmod.events.representations import Representation, representation, representation_class
from dsecmod.events.windows import WindowSpec, windows_from_config
from dsecmod.executor import run_tasks
from dsecmod.files import (
    atomic_path,
    crash_point,
    output_folder,
    output_lock,
    read_yaml_mapping,
    refuse_overlap,
    write_bytes_atomic,
)
from dsecmod.geometry.align import EventRectifier, RgbAligner
from dsecmod.geometry.boxes import rectified_to_distorted_boxes
from dsecmod.geometry.homography import rgb_to_event_homography
from dsecmod.geometry.targets import INTERPOLATION_NAMES, TARGET_FRAME_SPACES, TARGETS, Interpolation, Target
from dsecmod.labels.canonical import LabelsMeta, read_labels, write_labels
from dsecmod.protocol import LABEL_FILES, LABELS_CSV, config_hash, run_key
from dsecmod.records import load_config

DEFAULT_SEGMENT_FRAMES = 8
SEGMENTS_DIR = "segments"
RUN_KEY_FILE = "run_key"
FINAL_NAMES = frozenset({META_FILE, FRAMES_FILE, EVENTS_FILE, RGB_DIR, *LABEL_FILES})
PARTIAL_NAMES = FINAL_NAMES | {SEGMENTS_DIR, RUN_KEY_FILE}
SUBFOLDER_FILES = {RGB_DIR: re.compile(r"\d{6}\.png(\.tmp)?"), SEGMENTS_DIR: re.compile(r"\d{6}\.h5(\.tmp)?")}
INTERPOLATION_CHOICES: tuple[Interpolation | Literal["auto"], ...] = ("auto", *INTERPOLATION_NAMES)
DEFAULT_WINDOWS = "dsec-mod"  # the window preset of a config that names none


@dataclass(frozen=True)
class ConvertConfig:
    """What determines a conversion's output; its hash marks finished sequences for resuming."""

    windows: tuple[WindowSpec, ...]
    representation: str = "polarity_histogram"
    representation_params: dict[str, Any] = field(default_factory=dict)
    target: Target = "rectified"
    interpolation: Interpolation | Literal["auto"] = (
        "auto"  # RGB warp: linear into the rectified frame, cubic into the distorted one
    )
    segment_frames: int = DEFAULT_SEGMENT_FRAMES

    def __post_init__(self) -> None:
        one_of(self.target, TARGETS, "target")  # a caller without a type checker may pass any string
        one_of(self.interpolation, INTERPOLATION_CHOICES, "interpolation")
        representation_class(self.representation)  # an unknown name lists the known ones
        try:  # the parameters fit it (e.g. voxel_grid needs bins)
            _ = self.event_representation  # built for its checks
        except DsecmodError as exc:
            raise DsecmodError(exc.problem, fix=CONFIG_FIX) from None
        if self.segment_frames < 1:
            raise DsecmodError("segment_frames must be at least 1", fix=CONFIG_FIX)

    @classmethod
    def load(cls, path: str | Path | None, target: str | None = None) -> ConvertConfig:
        """Defaults (the dsec-mod windows, polarity histograms, rectified) overridden by a YAML file and --target."""
        return load_config(
            cls,
            path,
            "convert config",
            CONFIG_FIX,
            defaults={"windows": DEFAULT_WINDOWS},
            parsers={"windows": windows_from_config, "representation_params": lambda params: params or {}},
            overrides={"target": target} if target else None,
        )

    @property
    def event_representation(self) -> Representation:
        """The representation with its parameters (`events.representations`)."""
        return representation(self.representation, **self.representation_params)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["windows"] = [asdict(w) for w in self.windows]
        return d

    @property
    def hash(self) -> str:
        return config_hash(self.to_dict())


CONFIG_FIX = f"see docs/convert.md for the config keys ({', '.join(f.name for f in fields(ConvertConfig))})"


@dataclass(frozen=True)
class Plan:
    """One sequence's conversion: which frames, their window bounds, where it goes."""

    source: Path
    name: str
    out: Path
    config: ConvertConfig
    frames: np.ndarray  # original frame indices
    bounds: dict[str, tuple[np.ndarray, np.ndarray]]  # window -> (t0, t1) per planned frame
    labels: Path | None
    source_fingerprint: str

    @property
    def run_key(self) -> str:
        """Config, source files and frame range: a finished or partial output with another key is redone."""
        return run_key(self.config.hash, self.source_fingerprint, (self.frames[0], self.frames[-1], len(self.frames)))

    @property
    def partial(self) -> Path:
        """Where the conversion is built; renamed to `out` when finished."""
        return self.out.parent / f".{self.name}.partial"

    @property
    def replaced(self) -> Path:
        """Where an older output of another run waits, during the rename, until the new one is in."""
        return self.out.parent / f".{self.name}.replaced"

    def segments(self) -> list[tuple[int, int]]:
        n, k = len(self.frames), self.config.segment_frames
        return [(a, min(a + k, n)) for a in range(0, n, k)]


@dataclass(frozen=True)
class SegmentResult:
    """One converted segment: its first frame, its number of frames, the events it read and the seconds it took."""

    start: int
    frames: int
    events_read: int
    seconds: float


def plan_sequence(
    source: str | Path, out_root: Path, config: ConvertConfig, frames: slice | None = None, labels: Path | None = None
) -> Plan:
    """Check the sequence and compute every window; errors name the file and the fix."""
    seq = Sequence(source)
    timing = seq.frame_timing
    if not timing.n_frames:
        raise DsecmodError(
            "the sequence has no frames (no image timestamps)",
            seq.require("timestamps"),
            "convert a sequence with images, or unzip its timestamps again",
        )
    chosen = np.arange(timing.n_frames)[_frame_slice(frames, timing.n_frames, seq.path)]
    odd = odd_image_sizes([seq.image_paths[i] for i in chosen])  # also checks that images and timestamps agree
    if odd:
        path, (w, h) = odd[0]
        raise DsecmodError(
            f"image is {w}x{h}, DSEC's rectified RGB is {RGB_WIDTH}x{RGB_HEIGHT} ({len(odd)} such images)",
            path,
            "unzip this sequence's image archive again",
        )
    seq.rectify_map  # noqa: B018  (its shape, before any work)
    bounds: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for window in config.windows:
        t0, t1 = window.bounds(timing)
        bounds[window.name] = (t0[chosen], t1[chosen])
    with seq.events() as stream:
        first, last = stream.t_first_us, stream.t_last_us
        events_path = stream.path
    covered = np.ones(len(chosen), bool)
    for t0, t1 in bounds.values():
        covered &= (t0 >= first) & (t1 <= last + 1)
    if not covered.all():
        bad = chosen[~covered]
        raise DsecmodError(
            f"the event windows of {len(bad)} frames (first {bad[0]}) reach outside the events ({first}..{last} us): "
            f"the image timestamps in {seq.require('timestamps')} do not cover the events",
            events_path,
            "convert only covered frames with --frames A:B, or check that the files belong together",
        )
    label_path = sequence_labels(labels, seq.name) if labels else seq.find("labels")
    return Plan(
        source=seq.path,
        name=seq.name,
        out=out_root / seq.name,
        config=config,
        frames=chosen,
        bounds=bounds,
        labels=label_path,
        source_fingerprint=source_fingerprint(seq, label_path),
    )


def sequence_labels(labels: Path, sequence: str) -> Path:
    """--labels for one sequence: a labels.csv as given; from a folder of `<seq>/labels.csv` (what `labels
    import` writes) the sequence's own; or a folder holding one labels.csv (a sequence's or a labels folder's),
    whose labels.yaml, where it has one, must name this sequence (labels never meet another sequence's frames)."""
    if not labels.is_dir():
        if not labels.is_file():
            raise DsecmodError("no such labels file or folder", labels, "give a labels.csv or a folder holding them")
        return labels
    path = labels / sequence / LABELS_CSV
    if path.is_file():
        return path
    own = labels / LABELS_CSV
    if not own.is_file():
        raise DsecmodError(
            f"the labels folder has no labels for {sequence} ({sequence}/labels.csv, or labels.csv)",
            labels,
            "give the folder `dsecmod labels import` wrote for these sequences, or a labels.csv",
        )
    _, meta = read_labels(own)
    if meta is not None and meta.sequence != sequence:
        raise DsecmodError(
            f"these labels are of sequence {meta.sequence} (labels.yaml), not of {sequence}",
            own,
            f"give the labels of {sequence}, or a folder of <seq>/labels.csv",
        )
    return own


def _frame_slice(frames: slice | None, n_frames: int, folder: Path) -> slice:
    """--frames checked against the sequence's frames: a range that reaches past them is refused rather than
    clipped without a word (the user would get fewer frames than asked for)."""
    if frames is None:
        return slice(None)
    start, stop = frames.start, frames.stop
    if (
        (start is not None and start >= n_frames)
        or (stop is not None and stop > n_frames)
        or not len(range(n_frames)[frames])
    ):
        text = f"{'' if start is None else start}:{'' if stop is None else stop}"
        raise DsecmodError(
            f"--frames {text} reaches outside the sequence's {n_frames} frames",
            folder,
            f"give --frames A:B with 0 <= A < B <= {n_frames}",
        )
    return frames


def source_fingerprint(seq: Sequence, labels: Path | None) -> str:
    """Names, sizes and modification times of the inputs (not their bytes: cheap on any size of file)."""
    files = [seq.find(k) for k in ("events", "rectify_map", "timestamps", "exposure", "calibration")] + [labels]
    parts = [f"{f.name}:{f.stat().st_size}:{f.stat().st_mtime_ns}" for f in files if f is not None]
    parts.append(f"images:{len(seq.image_paths)}")
    return run_key(*parts)


@cache
def _aligner(
    source: str, target: Target, interpolation: Interpolation | Literal["auto"]
) -> tuple[Sequence, RgbAligner, EventRectifier]:
    """Per process: the sequence, its RGB aligner and event rectifier (lookup tables are built once)."""
    seq = Sequence(source)
    return (
        seq,
        RgbAligner.create(seq.calibration, target, seq.rectify_map, interpolation),
        EventRectifier.create(seq.rectify_map, target),
    )


def convert_segment(plan: Plan, start: int, stop: int) -> SegmentResult:
    """Frames [start, stop) of the plan: aligned RGB PNGs and one segment h5, both written atomically."""
    began = time.perf_counter()
    cv2.setNumThreads(1)  # parallelism comes from the worker pool, one core per worker
    seq, aligner, rectifier = _aligner(str(plan.source), plan.config.target, plan.config.interpolation)
    rgb_dir = plan.partial / RGB_DIR
    frames = plan.frames[start:stop]
    for frame in frames:
        # the warp is the same in either channel order: stay in OpenCV's BGR from decode to encode
        write_bgr_png(rgb_dir / rgb_name(int(frame)), aligner.warp(read_bgr(seq.image_paths[frame])))
    span0 = min(int(t0[start:stop].min()) for t0, _ in plan.bounds.values())
    span1 = max(int(t1[start:stop].max()) for _, t1 in plan.bounds.values())
    with seq.events() as stream:
        events = stream.window(span0, span1)  # every event of the segment, decoded once
    # a representation with a one-pass form counts through the rectifier's table; the others get rectified events
    rep = plan.config.event_representation
    lut = rectifier.lut if rep.maps_in_one_pass else None
    rectified = events if lut is not None else rectifier.rectify(events)[0]
    path = plan.partial / SEGMENTS_DIR / f"{start:06d}.h5"
    with atomic_path(path) as tmp, h5py.File(tmp, "w") as out:
        counts = np.zeros((len(frames), len(plan.config.windows)), np.int64)
        for w_index, window in enumerate(plan.config.windows):
            t0s, t1s = (b[start:stop] for b in plan.bounds[window.name])
            raw_lo, raw_hi = np.searchsorted(events.t, t0s), np.searchsorted(events.t, t1s)
            counts[:, w_index] = raw_hi - raw_lo
            if lut is not None:
                tensors = [
                    rep.through_map(
                        events.x[a:b], events.y[a:b], events.p[a:b], lut, rectifier.width, EVENT_HEIGHT, EVENT_WIDTH
                    )
                    for a, b in zip(raw_lo, raw_hi)
                ]
            else:
                tensors = [
                    rep.of_window(
                        rectified.x, rectified.y, rectified.p, rectified.t, int(t0), int(t1), EVENT_HEIGHT, EVENT_WIDTH
                    )
                    for t0, t1 in zip(t0s, t1s)
                ]
            stack = np.stack(tensors)
            out.create_dataset(
                window.name, data=stack, chunks=(1, *stack.shape[1:]), track_times=False, **blosc_zstd(bitshuffle=False)
            )
        out.attrs["counts"] = counts  # events per (frame, window) before rectification
    crash_point("convert.segment")
    return SegmentResult(start=start, frames=len(frames), events_read=len(events), seconds=time.perf_counter() - began)


def _finished_segments(plan: Plan) -> set[int]:
    folder = plan.partial / SEGMENTS_DIR
    return {int(p.stem) for p in folder.glob("*.h5")} if folder.is_dir() else set()


def _meta_run_key(folder: Path) -> str | None:
    """The run key in `folder/meta.yaml` when it is a readable meta.yaml that dsecmod wrote (a mapping with its
    `dsecmod` version and a `run_key`, of any version), else None."""
    if not (folder / META_FILE).is_file():
        return None
    try:
        data = read_yaml_mapping(folder / META_FILE, "meta.yaml", AGAIN_FIX)
    except DsecmodError:
        return None
    key = data.get("run_key")
    return key if "dsecmod" in data and isinstance(key, str) else None


def _not_ours(folder: Path, names: frozenset[str], marked: bool) -> str | None:
    """Why `folder` is not dsecmod's own to replace or remove, or None when it is (or is absent): ours is a folder
    holding only what a conversion writes (an interrupted atomic write's `.tmp` included) and either its marker
    (`marked`) or nothing at all."""
    if not os.path.lexists(folder):
        return None
    if folder.is_symlink() or not folder.is_dir():
        return "it is not a folder"
    entries = sorted(p.name for p in folder.iterdir())
    strangers = [e for e in entries if e.removesuffix(".tmp") not in names]
    for sub, pattern in SUBFOLDER_FILES.items():  # one level down: rgb/ holds frames only, segments/ segments only
        if sub in entries:
            inside = folder / sub
            strangers += [
                f"{sub}/{p.name}"
                for p in (sorted(inside.iterdir()) if inside.is_dir() else [])
                if not (p.is_file() and not p.is_symlink() and pattern.fullmatch(p.name))
            ]
    if strangers:
        return f"it holds {strangers[0]}, which dsecmod does not write"
    if entries and not marked:
        return "it has no readable meta.yaml of dsecmod"
    return None


def _refuse_overlap(plan: Plan) -> None:
    """OUT/<seq> (and its hidden partial and replaced folders) may not be, hold or lie inside the sequence or the
    labels file: `dsecmod convert DIR/seq --out DIR` would replace the raw sequence."""
    inputs = [plan.source, *([plan.labels] if plan.labels else [])]
    for path in (plan.out, plan.partial, plan.replaced):
        refuse_overlap(path, inputs, "converted sequence")


def _check_place(plan: Plan) -> None:
    """Refuse, before any work, to write over a folder that is not dsecmod's own: OUT/<seq> must be absent or a
    finished conversion, OUT/.<seq>.partial absent or a conversion in progress, OUT/.<seq>.replaced absent or an
    older conversion being replaced."""
    key = plan.partial / RUN_KEY_FILE
    partial_marked = (
        key.is_file()
        or _meta_run_key(plan.partial) is not None
        or (plan.partial.is_dir() and {p.name for p in plan.partial.iterdir()} <= {f"{RUN_KEY_FILE}.tmp"})
    )
    for folder, names, marked, what in (
        (plan.out, FINAL_NAMES, _meta_run_key(plan.out) is not None, "a finished dsecmod conversion"),
        (plan.partial, PARTIAL_NAMES, partial_marked, "a dsecmod conversion in progress"),
        (plan.replaced, FINAL_NAMES, _meta_run_key(plan.replaced) is not None, "a replaced dsecmod conversion"),
    ):
        reason = _not_ours(folder, names, marked)
        if reason:
            raise DsecmodError(
                f"is in the way and is not {what} ({reason}); dsecmod removes only its own folders",
                folder,
                "choose another --out, or move it away",
            )


def _remove(folder: Path, markers: tuple[str, ...]) -> None:
    """Remove a folder of ours with its `markers` last, so that a kill midway leaves it recognisably ours (or
    empty) and a rerun finishes the removal."""
    for path in folder.iterdir():
        if path.name not in markers:
            if path.is_dir() and not path.is_symlink():
                shutil.rmtree(path)
            else:
                path.unlink()
    for name in markers:
        (folder / name).unlink(missing_ok=True)
    folder.rmdir()


def _recover(plan: Plan) -> None:
    """Finish an interrupted replacement: the old output moved aside goes back when the new one never came in
    (its replacement is redone), and is removed when it did."""
    if not plan.replaced.exists():
        return
    if os.path.lexists(plan.out):
        _remove(plan.replaced, (META_FILE,))
    else:
        os.replace(plan.replaced, plan.out)


def _state(plan: Plan) -> str:
    """'done' (OUT/<seq> is this run's), 'merged' (this run's partial holds everything: only cleanup and the rename
    are left), 'resume' (this run's partial, segments missing or unmerged) or 'fresh'."""
    if _meta_run_key(plan.out) == plan.run_key:
        return "done"
    if _meta_run_key(plan.partial) == plan.run_key:
        return "merged"
    key = plan.partial / RUN_KEY_FILE
    if key.is_file() and key.read_bytes().strip() == plan.run_key.encode():
        return "resume"
    return "fresh"


def _start(plan: Plan) -> None:
    """A new partial folder (an old one of ours, of another run, removed): the run key first, which marks it ours."""
    if plan.partial.exists():
        _remove(plan.partial, (META_FILE, RUN_KEY_FILE))
    plan.partial.mkdir()
    write_bytes_atomic(plan.partial / RUN_KEY_FILE, plan.run_key.encode())
    (plan.partial / RGB_DIR).mkdir()
    (plan.partial / SEGMENTS_DIR).mkdir()


def _finish(plan: Plan) -> None:
    """Merge (unless a killed run got that far), clean up, and rename the partial to OUT/<seq>."""
    if _meta_run_key(plan.partial) != plan.run_key:
        _merge(plan)
    segments = plan.partial / SEGMENTS_DIR
    if segments.is_dir():  # meta.yaml marks the partial merged from here on
        for path in sorted(segments.iterdir()):
            path.unlink()
            crash_point("convert.cleanup")
        segments.rmdir()
    (plan.partial / RUN_KEY_FILE).unlink(missing_ok=True)
    _install(plan)


def _install(plan: Plan) -> None:
    """Rename the finished partial to OUT/<seq>. An old output of ours is first renamed aside to OUT/.<seq>.replaced
    and removed only once the new one is in: at every instant OUT/<seq> is absent, the old or the new output."""
    if os.path.lexists(plan.out):
        os.replace(plan.out, plan.replaced)
    crash_point("convert.rename")
    os.replace(plan.partial, plan.out)
    crash_point("convert.renamed")
    if plan.replaced.exists():
        _remove(plan.replaced, (META_FILE,))


def _merge(plan: Plan) -> None:
    """Merge the segments into events.h5 chunk by chunk, write frames.csv, labels and meta.yaml (last: it marks
    the partial merged). Every file is written atomically and from the segments alone, so a kill anywhere here is
    redone by the rerun to the same bytes."""
    segments = plan.segments()
    windows = [w.name for w in plan.config.windows]
    counts = []
    folder = plan.partial / SEGMENTS_DIR
    with atomic_path(plan.partial / EVENTS_FILE) as tmp, h5py.File(tmp, "w") as out:
        for name in windows:
            first = open_h5(folder / f"{segments[0][0]:06d}.h5", "segment")
            template = first[name]
            shape = (len(plan.frames), *template.shape[1:])
            ds = out.create_dataset(
                name,
                shape=shape,
                dtype=template.dtype,
                chunks=(1, *shape[1:]),
                track_times=False,
                **blosc_zstd(bitshuffle=False),
            )
            first.close()
            for a, _ in segments:
                with open_h5(folder / f"{a:06d}.h5", "segment") as seg:
                    src = seg[name]
                    for i in range(src.shape[0]):
                        filter_mask, chunk = src.id.read_direct_chunk((i, 0, 0, 0))
                        ds.id.write_direct_chunk((a + i, 0, 0, 0), chunk, filter_mask)
                crash_point("convert.merge")
        for a, _ in segments:
            with open_h5(folder / f"{a:06d}.h5", "segment") as seg:
                counts.append(np.asarray(seg.attrs["counts"]))
    counts_all = np.concatenate(counts)
    seq = Sequence(plan.source)  # one reading of its timestamps and calibration for everything below
    timing = seq.frame_timing
    record = FrameRecord(
        frame=plan.frames,
        t_us=timing.timestamps_us[plan.frames],
        exposure_start_us=timing.exposure_start_us[plan.frames],
        exposure_end_us=timing.exposure_end_us[plan.frames],
        window_t0_us={w: plan.bounds[w][0] for w in windows},
        window_t1_us={w: plan.bounds[w][1] for w in windows},
        window_events={w: counts_all[:, i] for i, w in enumerate(windows)},
    )
    write_bytes_atomic(plan.partial / FRAMES_FILE, record.csv_bytes())
    crash_point("convert.frames")
    _carry_labels(plan, seq)
    write_bytes_atomic(plan.partial / META_FILE, converted_meta(plan, seq, record).yaml_bytes())
    crash_point("convert.meta")


def _carry_labels(plan: Plan, seq: Sequence) -> None:
    if plan.labels is None:
        return
    table, meta = read_labels(plan.labels)
    table = table[np.isin(table["frame"], plan.frames)]
    if plan.config.target == "distorted":
        boxes = np.stack([table["x1"], table["y1"], table["x2"], table["y2"]], axis=1).astype(np.float64)
        moved, valid = rectified_to_distorted_boxes(boxes, seq.calibration)
        table = table[valid]
        for k, col in enumerate(("x1", "y1", "x2", "y2")):
            table[col] = moved[valid, k]
    source = meta.source if meta else str(plan.labels)
    n_frames = seq.frame_timing.n_frames
    taxonomy = meta.taxonomy if meta else LabelsMeta.taxonomy  # the labels' own: the release's is `moving`
    write_labels(
        plan.partial,
        table,
        LabelsMeta(
            sequence=plan.name,
            source=source,
            taxonomy=taxonomy,
            frame_space=TARGET_FRAME_SPACES[plan.config.target],
            n_frames=n_frames,
        ),
    )


def converted_meta(plan: Plan, seq: Sequence, record: FrameRecord) -> ConvertedMeta:
    """meta.yaml of the finished conversion whose frames.csv is `record`."""
    calib = seq.calibration
    return ConvertedMeta(
        dsecmod=__version__,
        sequence=plan.name,
        source=os.path.abspath(plan.source),  # absolute: `labels check --converted` finds it from anywhere
        illumination=sequence_illumination(plan.name, plan.source),
        config_hash=plan.config.hash,
        run_key=plan.run_key,
        source_fingerprint=plan.source_fingerprint,
        config=plan.config.to_dict(),
        target=plan.config.target,
        homography_rgb_rect_to_event_rect=rgb_to_event_homography(calib).round(12).tolist(),
        calibration={
            "camRect0_K": calib.cameras["camRect0"].K.round(9).tolist(),
            "camRect1_K": calib.cameras["camRect1"].K.round(9).tolist(),
            "T_10": calib.T_10.round(12).tolist(),
        },
        source_sizes={"rgb": [1440, 1080], "events": [EVENT_WIDTH, EVENT_HEIGHT]},
        output_size=[EVENT_WIDTH, EVENT_HEIGHT],
        first_frame=int(plan.frames[0]),
        last_frame=int(plan.frames[-1]),
        windows=tuple(w.name for w in plan.config.windows),
        representation=plan.config.representation,
        frames=len(plan.frames),
        events_in_windows={w: int(n.sum()) for w, n in record.window_events.items()},
    )


@dataclass
class SequenceReport:
    """One sequence's outcome of `convert`: its status, the frames converted, the events read, the seconds, and the
    label boxes past its last frame (not carried)."""

    name: str
    status: str  # converted, resumed, replaced (an older conversion of other inputs or config), up to date
    frames: int = 0
    events_read: int = 0
    seconds: float = 0.0
    boxes_past_end: int = 0  # label rows on frames the sequence does not have (not carried)


def convert(
    sources: list[Path],
    out_root: Path,
    config: ConvertConfig,
    workers: int = 1,
    frames: slice | None = None,
    labels: Path | None = None,
    progress: bool = True,
    stop_after_segments: int | None = None,
    executor: str = "local",
) -> list[SequenceReport]:
    """Convert every sequence; segments of all sequences share one pool of `workers` processes (or Ray tasks).
    The whole run holds OUT's lock: a second run into the same OUT fails at once.

    `stop_after_segments` ends the run early after that many new segments (for tests of resuming)."""
    if executor == "ray":  # tasks may run on other nodes, in other working directories
        sources, out_root = [Path(s).resolve() for s in sources], Path(out_root).resolve()
        labels = labels.resolve() if labels else None
    plans = [plan_sequence(s, Path(out_root), config, frames, labels) for s in sources]
    names = [p.name for p in plans]
    if len(set(names)) != len(names):
        raise DsecmodError(f"two sequences share a name: {names}", fix="convert them into different --out folders")
    for plan in plans:  # before OUT is created: it may not lie inside an input
        _refuse_overlap(plan)
    with output_lock(output_folder(out_root, "--out folder")):
        for plan in plans:
            _check_place(plan)
        for plan in plans:
            _recover(plan)
        reports = _convert_plans(plans, workers, progress, stop_after_segments, executor)
    by_name = {plan.name: plan for plan in plans}
    for report in reports:
        report.boxes_past_end = _boxes_past_end(by_name[report.name])
    return reports


def _boxes_past_end(plan: Plan) -> int:
    """Label rows whose frame lies past the sequence's last frame: `_carry_labels` leaves them out, and the user
    hears of it (labels of a longer recording, or of another sequence)."""
    if plan.labels is None:
        return 0
    table, _ = read_labels(plan.labels)
    return int(np.count_nonzero(table["frame"] >= Sequence(plan.source).frame_timing.n_frames))


def _convert_plans(
    plans: list[Plan], workers: int, progress: bool, stop_after_segments: int | None, executor: str
) -> list[SequenceReport]:
    reports: list[SequenceReport] = []
    pending: list[tuple[Plan, int, int]] = []
    bars: dict[str, tqdm[NoReturn]] = {}
    ready: list[Plan] = []  # nothing left to convert, only to finish
    for plan in plans:
        state = _state(plan)
        if state == "done":
            reports.append(SequenceReport(plan.name, "up to date", frames=len(plan.frames)))
            continue
        if state == "fresh":
            _start(plan)
        done = {a for a, _ in plan.segments()} if state == "merged" else _finished_segments(plan)
        status = "replaced" if os.path.lexists(plan.out) else "resumed" if state != "fresh" and done else "converted"
        reports.append(SequenceReport(plan.name, status))
        bars[plan.name] = tqdm(
            total=len(plan.frames),
            desc=plan.name,
            unit="frame",
            disable=not progress,
            initial=sum(b - a for a, b in plan.segments() if a in done),
            mininterval=0.5,
        )
        todo = [(plan, a, b) for a, b in plan.segments() if a not in done]
        pending += todo
        if not todo:
            ready.append(plan)
    by_name = {r.name: r for r in reports}
    remaining = {p.name: sum(1 for q, _, _ in pending if q.name == p.name) for p in plans}
    started = time.perf_counter()
    budget = stop_after_segments

    def finished(plan: Plan, result: SegmentResult) -> None:
        report = by_name[plan.name]
        report.frames += result.frames
        report.events_read += result.events_read
        bars[plan.name].update(result.frames)
        remaining[plan.name] -= 1

    for plan in ready:
        _finish(plan)
    tasks = pending if budget is None else pending[:budget]
    for (plan, _, _), result in run_tasks(convert_segment, tasks, executor, workers):
        finished(plan, result)
        if remaining[plan.name] == 0 and len(_finished_segments(plan)) == len(plan.segments()):
            _finish(plan)
            bars[plan.name].close()
    for bar in bars.values():
        bar.close()
    elapsed = time.perf_counter() - started
    for report in reports:
        if report.status != "up to date":
            report.seconds = elapsed
    return reports
