"""`dsecmod export shards`: converted sequences into WebDataset tar shards, each frame stored once, a clip for each
labelled key frame.

The sample (a frame: its key, members and their content), its image codecs, how clips are assembled from frames,
the shard reader and index.json are defined in the format package `dsecmod.shardformat`; this module writes them.

The whole clip list is planned first and cut into shards by a size estimate computed from the inputs alone, so
the shards do not depend on the executor or the worker count. Each shard is one task writing `name.tar.tmp` and
renaming it; members carry fixed metadata (mtime 0, uid/gid 0, no user names) in sorted order, so the same input
gives byte-identical shards and a rerun of a killed export skips finished shards and rewrites the rest. index.json
(shardformat/manifest.py) is written last: its presence means the export finished. The export holds OUT's lock,
and removes only files it wrote (docs/export.md).
"""

from __future__ import annotations

import hashlib
import io
import re
import tarfile
from dataclasses import asdict, dataclass
from functools import cached_property
from itertools import groupby
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from dsecmod import __version__
from dsecmod.converted import META_FILE, ConvertedSequence
from dsecmod.errors import DsecmodError
from dsecmod.executor import run_tasks
from dsecmod.files import (
    LOCK_FILE,
    atomic_path,
    crash_point,
    output_folder,
    output_lock,
    write_bytes_atomic,
)
from dsecmod.labels.canonical import read_labels_or_empty, sort_labels
from dsecmod.labels.taxonomy import load_taxonomy
from dsecmod.protocol import LABELS_CSV, config_hash, file_sha256, run_key
from dsecmod.shardformat.chunks import events_bytes, npy_size
from dsecmod.shardformat.images import DEFAULT_IMAGE_FORMAT, image_codec
from dsecmod.shardformat.manifest import (
    FORMAT_VERSION,
    MANIFEST,
    Manifest,
    ShardRecord,
    SourceRecord,
    SplitRecord,
    TaxonomyRecord,
    check_shard,
    load_manifest,
    shard_entries,
    write_manifest,
)
from dsecmod.shardformat.sample import (
    DEFAULT_CLIP,
    LABELS_MEMBER,
    META_MEMBER,
    events_member,
    frame_labels,
    frame_meta,
    key_rows,
    rgb_member,
    sample_key,
    sample_layout,
)
from dsecmod.shardformat.sources import labelled_sequences

DEFAULT_SHARD_MB = 256.0
PROGRESS_FILE = ".export_run_key"  # the run key of an unfinished export in OUT: its finished shards are kept
OUR_FILES = {MANIFEST, f"{MANIFEST}.tmp", PROGRESS_FILE, f"{PROGRESS_FILE}.tmp", LOCK_FILE}
SHARD_NAME = re.compile(r"^[A-Za-z0-9_-]+-\d{6}\.tar(\.tmp)?$")
MEMBER_OVERHEAD = 1024  # a tar header block and the padding of the last block, at most
JSON_ESTIMATE = 2048  # labels.json + meta.json of one frame, for the size estimate only
# Size estimate of a Blosc2 window from the inputs alone, against its event count (measured on synthetic day and
# night frames, with margin; the rgb member's is its codec's, images.IMAGE_CODECS)
BLOSC2_WINDOW_BYTES = (4096, 1.0)  # fixed + per event
TAR_END = 2 * tarfile.RECORDSIZE  # end-of-archive blocks and the padding to a whole record, at most


@dataclass(frozen=True)
class ShardOptions:
    """What determines the shards besides the inputs; its hash is the manifest's config_hash."""

    clip: int = DEFAULT_CLIP
    stride: int = 1
    shard_bytes: int = int(DEFAULT_SHARD_MB * 1e6)
    image_format: str = DEFAULT_IMAGE_FORMAT
    windows: tuple[str, ...] = ()  # () = every window of the converted sequences
    split: str = "dsec-mod"

    def __post_init__(self) -> None:
        if self.clip < 1 or self.stride < 1:
            raise DsecmodError(
                f"--clip {self.clip} and --stride {self.stride} must be at least 1", fix="e.g. --clip 3 --stride 1"
            )
        if self.shard_bytes < 1:
            raise DsecmodError("--shard-size must be positive", fix="e.g. --shard-size 256 (MB)")
        image_codec(self.image_format)  # an unknown format: the error naming the formats

    @property
    def config_hash(self) -> str:
        return config_hash({**asdict(self), "format_version": FORMAT_VERSION})


@dataclass(frozen=True)
class SampleRef:
    """One clip: the `clip` rows of the converted sequence in `folder` starting at `row`."""

    folder: str
    row: int


@dataclass(frozen=True)
class ShardTask:
    """One shard: its file and the clips it holds, in order (their frames are its samples)."""

    path: Path
    split: str
    samples: tuple[SampleRef, ...]
    options: ShardOptions


@dataclass(frozen=True)
class Source:
    """A converted, labelled sequence in a split, with its key frames."""

    seq: ConvertedSequence
    split: str
    rows: np.ndarray  # the rows that start a clip
    frame_bytes: np.ndarray  # estimated bytes of each row's frame sample

    @cached_property
    def labels_sha256(self) -> str:
        return file_sha256(self.seq.folder / LABELS_CSV)


@dataclass(frozen=True)
class ShardPlan:
    """The whole export, planned from the inputs alone: the output folder, the options, the labelled sources, the
    unlabelled sequences left out, one task per shard, the taxonomy and each window's dtype and shape."""

    out: Path
    options: ShardOptions
    sources: tuple[Source, ...]
    unlabelled: tuple[str, ...]
    tasks: tuple[ShardTask, ...]
    taxonomy: str
    windows: dict[str, dict[str, Any]]  # name -> dtype, shape of one sample's array

    @cached_property
    def run_key(self) -> str:
        """Config and inputs (each sequence's conversion run key and labels): another key means start over."""
        return run_key(
            self.options.config_hash,
            *((s.seq.name, s.seq.meta.run_key, s.labels_sha256, s.split) for s in self.sources),
        )


def plan_shards(root: str | Path, out: str | Path, options: ShardOptions) -> ShardPlan:
    """Every sample of every labelled sequence in the split, cut into shards of at most `shard_bytes` (estimated:
    a sample larger than that gets a shard of its own)."""
    found = labelled_sequences(root, options.split)
    labelled, parts = found.sequences, found.parts
    windows = options.windows or labelled[0].window_names
    sources: list[Source] = []
    shapes: dict[str, dict[str, Any]] = {}
    for seq in labelled:
        missing = [w for w in windows if w not in seq.window_names]
        if missing:
            raise DsecmodError(
                f"windows {missing} are not in this conversion ({', '.join(seq.window_names)})",
                seq.folder / META_FILE,
                "choose --windows among the converted ones",
            )
        rgb_sizes = seq.check_whole()
        with seq.events() as f:
            here = {w: {"dtype": str(f[w].dtype), "shape": list(f[w].shape[1:])} for w in windows}
        if shapes and here != shapes:
            raise DsecmodError(
                f"window tensors {here} differ from the other sequences' {shapes}",
                seq.folder,
                "export sequences converted with the same config together",
            )
        shapes = here
        rows = key_rows(seq.frames.frame, options.clip, options.stride)
        sources.append(Source(seq, parts[seq.name], rows, _frame_bytes(seq, rgb_sizes, here, windows, options)))
    if not any(len(s.rows) for s in sources):
        longest = max(sources, key=lambda s: s.seq.n_frames).seq
        raise DsecmodError(
            f"--clip {options.clip} is longer than every sequence (the longest, {longest.name}, has "
            f"{longest.n_frames} frames): nothing to export",
            root,
            f"use --clip {longest.n_frames} or less",
        )
    metas = (read_labels_or_empty(s.seq.folder)[1] for s in sources)
    taxonomies = {m.taxonomy for m in metas if m is not None} or {"dsec-mod"}
    if len(taxonomies) > 1:
        raise DsecmodError(
            f"the sequences' labels mix taxonomies {sorted(taxonomies)}",
            root,
            "export sequences of one taxonomy together",
        )
    out = Path(out).resolve()
    tasks = _cut(out, sources, options)
    return ShardPlan(out, options, tuple(sources), tuple(found.unlabelled), tasks, taxonomies.pop(), shapes)


def _frame_bytes(
    seq: ConvertedSequence,
    rgb_sizes: np.ndarray,
    shapes: dict[str, dict[str, Any]],
    windows: tuple[str, ...],
    options: ShardOptions,
) -> np.ndarray:
    """Estimated tar bytes of each row's frame sample: RGB from the converted PNG's size (exact for png and npy,
    an upper bound for jpg), each window from its event count (at most its raw size), JSON and tar headers."""
    rgb = image_codec(options.image_format).estimate(rgb_sizes).astype(np.int64)
    fixed, per_event = BLOSC2_WINDOW_BYTES
    events = sum(
        np.minimum(fixed + per_event * seq.frames.window_events[w], npy_size(shapes[w]["shape"], shapes[w]["dtype"]))
        for w in windows
    )
    sizes: np.ndarray = rgb + np.asarray(events, np.int64) + JSON_ESTIMATE + (len(windows) + 3) * MEMBER_OVERHEAD
    return sizes


def _cut(out: Path, sources: list[Source], options: ShardOptions) -> tuple[ShardTask, ...]:
    """Per split, clips in sequence order cut into shards by the size estimate of the frames they add."""
    tasks: list[ShardTask] = []
    for part in sorted({s.split for s in sources}):
        current: list[SampleRef] = []
        size = TAR_END
        shards: list[tuple[SampleRef, ...]] = []
        for source in (s for s in sources if s.split == part):
            stored = 0  # rows below this are in the current shard already
            for row in source.rows.tolist():
                added = int(source.frame_bytes[max(row, stored) : row + options.clip].sum())
                if current and size + added > options.shard_bytes:
                    shards.append(tuple(current))
                    current, size, stored = [], TAR_END, 0
                    added = int(source.frame_bytes[row : row + options.clip].sum())
                current.append(SampleRef(str(source.seq.folder), int(row)))
                size += added
                stored = row + options.clip
        if current:
            shards.append(tuple(current))
        tasks += [ShardTask(out / f"{part}-{i:06d}.tar", part, refs, options) for i, refs in enumerate(shards)]
    return tuple(tasks)


# --- writing ------------------------------------------------------------------------------------------------------


class _HashingWriter:
    """A write-only file wrapper that hashes and counts what passes through (tarfile needs write and tell)."""

    def __init__(self, raw: io.BufferedWriter) -> None:
        self.raw = raw
        self.sha = hashlib.sha256()
        self.count = 0

    def write(self, data: bytes) -> int:
        self.sha.update(data)
        self.count += len(data)
        return self.raw.write(data)

    def tell(self) -> int:
        return self.count


def _add(tar: tarfile.TarFile, name: str, data: bytes) -> None:
    info = tarfile.TarInfo(name)
    info.size, info.mtime, info.mode, info.uid, info.gid, info.uname, info.gname = len(data), 0, 0o644, 0, 0, "", ""
    tar.addfile(info, io.BytesIO(data))


def write_shard(task: ShardTask) -> ShardRecord:
    """Write one shard atomically: the frames of its clips, each once, in sequence and frame order; returns its
    clip count, size and sha256."""
    clip = task.options.clip
    codec = image_codec(task.options.image_format)
    with atomic_path(task.path) as tmp, tmp.open("wb") as raw:
        out = _HashingWriter(raw)
        # typeshed's tarfile asks every fileobj for read/seek/close too; mode "w" only writes and tells
        with tarfile.open(fileobj=out, mode="w", format=tarfile.USTAR_FORMAT) as tar:  # type: ignore[call-overload]
            for folder, refs in groupby(task.samples, key=lambda r: r.folder):
                seq = ConvertedSequence.open(folder)
                table, meta = read_labels_or_empty(seq.folder)
                table = sort_labels(table)  # by frame: each frame's boxes are one slice
                classes = load_taxonomy(meta.taxonomy if meta else "dsec-mod").classes
                starts = {ref.row for ref in refs}
                rows = _stored_rows(starts, clip)
                windows = task.options.windows or seq.window_names
                with seq.events() as f:
                    for row in rows:
                        frame = int(seq.frames.frame[row])
                        members = {
                            rgb_member(task.options.image_format): codec.encode(seq.rgb_path(row)),
                            LABELS_MEMBER: frame_labels(table, frame, classes).to_json(),
                            META_MEMBER: frame_meta(seq, task.split, row, windows, row in starts).to_json(),
                        }
                        members |= {events_member(w): events_bytes(f[w][row]) for w in windows}
                        key = sample_key(seq.name, frame)
                        for name in sorted(members):
                            _add(tar, f"{key}.{name}", members[name])
    return ShardRecord(task.path.name, len(task.samples), _frame_count(task), out.count, out.sha.hexdigest())


def _stored_rows(starts: set[int], clip: int) -> list[int]:
    """The rows a shard stores for clips starting at `starts`: each clip's frames, each once."""
    return sorted({r for start in starts for r in range(start, start + clip)})


def _frame_count(task: ShardTask) -> int:
    return sum(
        len(_stored_rows({r.row for r in refs}, task.options.clip))
        for _, refs in groupby(task.samples, key=lambda r: r.folder)
    )


# --- the export ---------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ExportReport:
    """What `export_shards` did: its status (exported, resumed, up to date, interrupted), the shards written and kept,
    the samples per split, and the manifest (None when interrupted)."""

    status: str  # exported, resumed, up to date
    shards_written: int
    shards_kept: int
    samples: dict[str, int]  # split -> samples
    manifest: Manifest | None  # None when interrupted


def export_shards(
    root: str | Path,
    out: str | Path,
    options: ShardOptions,
    executor: str = "local",
    workers: int = 1,
    progress: bool = True,
    stop_after_shards: int | None = None,
) -> ExportReport:
    """Plan, write the missing shards (all of them unless a killed run with the same run key left some), then
    index.json, holding OUT's lock (`files.output_lock`). `stop_after_shards` ends early after that many new shards
    (for tests of resuming)."""
    out = output_folder(out, "export folder")
    with output_lock(out):
        return _export(root, out, options, executor, workers, progress, stop_after_shards)


def _export(
    root: str | Path,
    out: Path,
    options: ShardOptions,
    executor: str,
    workers: int,
    progress: bool,
    stop_after_shards: int | None,
) -> ExportReport:
    plan = plan_shards(root, out, options)
    progress_file = out / PROGRESS_FILE
    finished = _finished_manifest(out)
    if finished is not None and finished.run_key == plan.run_key:
        if not _remove_damaged(out, finished):
            progress_file.unlink(missing_ok=True)  # left by a run killed right after writing index.json
            return ExportReport("up to date", 0, len(plan.tasks), _samples(plan), finished)
        write_bytes_atomic(progress_file, plan.run_key.encode())  # finished once: keep the whole shards
    resuming = progress_file.is_file() and progress_file.read_text().strip() == plan.run_key
    if not resuming:
        _clear(out)
        write_bytes_atomic(progress_file, plan.run_key.encode())
    (out / MANIFEST).unlink(missing_ok=True)
    todo = [(t,) for t in plan.tasks if not t.path.is_file()]
    kept = {t.path.name: _result_of(t) for t in plan.tasks if t.path.is_file()}
    if stop_after_shards is not None:
        todo = todo[:stop_after_shards]
    results = dict(kept)
    with tqdm(total=len(plan.tasks), initial=len(kept), unit="shard", desc="shards", disable=not progress) as bar:
        for (task,), result in run_tasks(write_shard, todo, executor, workers):
            results[task.path.name] = result
            bar.update(1)
            crash_point("export.shard")
    if len(results) < len(plan.tasks):
        return ExportReport("interrupted", len(results) - len(kept), len(kept), _samples(plan), None)
    manifest = build_manifest(plan, results)
    crash_point("export.index")  # before index.json: the rerun keeps every shard and writes it
    write_manifest(out, manifest)
    crash_point("export.index")  # after: finished; the rerun is up to date and removes the run key
    progress_file.unlink()
    return ExportReport(
        "resumed" if resuming and kept else "exported", len(results) - len(kept), len(kept), _samples(plan), manifest
    )


def _finished_manifest(out: Path) -> Manifest | None:
    """The manifest of the export finished in `out`, None where there is none. A corrupt index.json is taken for an
    unfinished export of ours (and redone) only where `out` holds nothing but what an export writes; in a folder
    with other files it may be another tool's, so it is an error and nothing is touched."""
    if not (out / MANIFEST).is_file():
        return None
    try:
        return load_manifest(out)
    except DsecmodError as exc:
        foreign = sorted(p.name for p in out.iterdir() if not _ours(p.name))
        if foreign:
            raise DsecmodError(
                f"{exc.problem}; the folder also holds files no export wrote ({', '.join(foreign[:3])})",
                exc.path,
                "choose another --out, or remove index.json if this folder is an export (it is then written again)",
            ) from None
        return None


def _ours(name: str) -> bool:
    """Whether a file of this name in OUT is one an export writes."""
    return name in OUR_FILES or bool(SHARD_NAME.match(name))


def _remove_damaged(out: Path, manifest: Manifest) -> int:
    """Remove the shards of a finished export that are missing or differ from the manifest (size and sha256: what
    `export verify` checks, so that exporting again repairs what it finds); how many."""
    damaged = 0
    for entry in shard_entries(out, manifest):
        try:
            check_shard(entry)
        except DsecmodError:
            entry.path.unlink(missing_ok=True)
            damaged += 1
    return damaged


def _clear(out: Path) -> None:
    """Remove another run's shards and manifest. Files named like shards are another run's only where it left its
    index.json or run key; without them they are someone else's: an error, nothing removed."""
    shards = sorted(p for p in out.iterdir() if p.is_file() and SHARD_NAME.match(p.name))
    if shards and not ((out / MANIFEST).is_file() or (out / PROGRESS_FILE).is_file()):
        raise DsecmodError(
            f"the export folder holds {len(shards)} files named like shards that no export wrote "
            f"(there is no {MANIFEST})",
            shards[0],
            "choose an empty --out, or move those files away",
        )
    for path in shards:
        path.unlink()
    (out / MANIFEST).unlink(missing_ok=True)


def _result_of(task: ShardTask) -> ShardRecord:
    """A finished shard of an interrupted run (complete: it was renamed into place), hashed again."""
    return ShardRecord(
        task.path.name, len(task.samples), _frame_count(task), task.path.stat().st_size, file_sha256(task.path)
    )


def _samples(plan: ShardPlan) -> dict[str, int]:
    counts: dict[str, int] = {}
    for task in plan.tasks:
        counts[task.split] = counts.get(task.split, 0) + len(task.samples)
    return counts


def build_manifest(plan: ShardPlan, results: dict[str, ShardRecord]) -> Manifest:
    """index.json: what the shards hold and how a sample is laid out (docs/export.md)."""
    taxonomy = load_taxonomy(plan.taxonomy)
    splits: dict[str, SplitRecord] = {}
    for split, group in groupby(plan.tasks, key=lambda t: t.split):
        tasks = list(group)
        splits[split] = SplitRecord(
            samples=sum(len(t.samples) for t in tasks),
            pattern=f"{split}-{{000000..{len(tasks) - 1:06d}}}.tar",
            shards=tuple(results[t.path.name] for t in tasks),
        )
    options = plan.options
    return Manifest(
        dsecmod=__version__,
        config_hash=options.config_hash,
        run_key=plan.run_key,
        config={**asdict(options), "windows": list(options.windows or plan.windows)},
        sample=sample_layout(options.clip, options.image_format, plan.windows),
        taxonomy=TaxonomyRecord(taxonomy.name, tuple(taxonomy.classes)),
        sources={
            s.seq.name: SourceRecord(
                split=s.split,
                illumination=s.seq.illumination,
                frames=s.seq.n_frames,
                first_frame=int(s.seq.frames.frame[0]),
                samples=len(s.rows),
                convert_run_key=s.seq.meta.run_key,
                labels_sha256=s.labels_sha256,
            )
            for s in plan.sources
        },
        unlabelled=plan.unlabelled,
        splits=splits,
    )
