"""`dsecmod export renet`: the layout RENet's public training code reads.

`OUT/RGB-images/<seq>/%06d.png` (the aligned RGB), `OUT/Event-images/<seq>/%06d.png` (shortest window),
`Event-images_30ms/` (middle) and `Event-images_50ms/` (longest), numbered from 1 (file n is the original 0-based
frame n - 1), plus `OUT/DSEC-GT.pkl` in the release's format (moving boxes only, class 'Moving', train/test videos
from the split) through the one release-pickle writer (labels/formats/renet_pkl.py).

Event PNGs are 8-bit RGB in the style of the release (representations.renet_image_from_counts) drawn from the
converted polarity histograms, or copied when the conversion's representation is already renet_image. Windows go
by duration: the conversion's three windows sorted by mean length (or --windows SHORT,MIDDLE,LONG). Work is cut
into chunks of frames, one task each; every PNG is written atomically, DSEC-GT.pkl last (removed first), under
OUT's lock. A rerun with the same run key
(`OUT/.renet_run_key`) keeps the PNGs that exist; another key first removes what was there for these sequences.
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass, replace
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from dsecmod.converted import META_FILE, ConvertedSequence
from dsecmod.dsec.images import write_rgb_png
from dsecmod.errors import DsecmodError
from dsecmod.events.representations import (
    REPRESENTATIONS,
    Representation,
    renet_image_from_counts,
    representation_class,
)
from dsecmod.executor import run_tasks
from dsecmod.files import crash_point, output_folder, output_lock, read_input_bytes, write_bytes_atomic
from dsecmod.labels.canonical import LabelsMeta, read_labels_or_empty
from dsecmod.labels.collection import LabelSet
from dsecmod.labels.formats import renet_pkl
from dsecmod.labels.split import load_split
from dsecmod.protocol import run_key
from dsecmod.shardformat.sources import labelled_sequences

RGB_DIR = "RGB-images"
EVENT_DIRS = ("Event-images", "Event-images_30ms", "Event-images_50ms")  # shortest, middle, longest window
PICKLE = "DSEC-GT.pkl"
PROGRESS_FILE = ".renet_run_key"
CHUNK_FRAMES = 64
RENET_CLASS = "Moving"  # the release is class-agnostic (taxonomy `moving`)


@dataclass(frozen=True)
class RenetTask:
    """Rows [start, stop) of one converted sequence into the layout under `out`."""

    folder: str
    start: int
    stop: int
    out: Path
    windows: tuple[str, str, str]  # shortest, middle, longest


@dataclass(frozen=True)
class RenetReport:
    """What the RENet export wrote: each sequence's split part, the number of frames, and the warnings to print."""

    sequences: dict[str, str]  # name -> split part
    frames: int
    warnings: list[str]


def window_order(seq: ConvertedSequence, chosen: tuple[str, ...] = ()) -> tuple[str, str, str]:
    """The windows for Event-images, _30ms and _50ms: `chosen` as given, else the conversion's three by mean
    duration (shortest first; ties keep the conversion's order)."""
    names = chosen or seq.window_names
    if len(names) != 3 or any(w not in seq.window_names for w in names):
        raise DsecmodError(
            f"the RENet layout needs 3 windows, the conversion has {', '.join(seq.window_names)}"
            + (f" and --windows gave {', '.join(chosen)}" if chosen else ""),
            seq.folder / META_FILE,
            "give --windows SHORT,MIDDLE,LONG among the converted windows",
        )
    if not chosen:
        fr = seq.frames
        length = {w: float(np.mean(fr.window_t1_us[w] - fr.window_t0_us[w])) for w in names}
        names = tuple(sorted(names, key=lambda w: length[w]))
    short, middle, long = names
    return short, middle, long


def drawable(rep: type[Representation]) -> bool:
    """Whether the layout's event PNGs can be made of this representation: RGB images as they are, or counts."""
    return rep.drawing == "image" or rep.counts


def event_image(tensor: np.ndarray, rep: type[Representation]) -> np.ndarray:
    """(480, 640, 3) RGB uint8 of one converted window tensor of representation `rep`."""
    if rep.drawing == "image":
        return np.ascontiguousarray(tensor.transpose(1, 2, 0))
    return np.ascontiguousarray(renet_image_from_counts(tensor).transpose(1, 2, 0))


def png_name(frame: int) -> str:
    """The layout's file name of original 0-based frame `frame`: numbered from 1."""
    return f"{frame + 1:06d}.png"


def write_chunk(task: RenetTask) -> int:
    """RGB and the three event PNGs of rows [start, stop); returns the frames written."""
    cv2.setNumThreads(1)
    seq = ConvertedSequence.open(task.folder)
    rep = representation_class(seq.meta.representation)
    folders = [task.out / RGB_DIR / seq.name] + [task.out / d / seq.name for d in EVENT_DIRS]
    for folder in folders:
        folder.mkdir(parents=True, exist_ok=True)
    with seq.events() as f:
        for row in range(task.start, task.stop):
            name = png_name(int(seq.frames.frame[row]))
            rgb_path = folders[0] / name
            if not rgb_path.is_file():  # a PNG there was written whole by this run key (atomic)
                write_bytes_atomic(rgb_path, read_input_bytes(seq.rgb_path(row), "convert the sequence again"))
            for folder, window in zip(folders[1:], task.windows):
                if not (folder / name).is_file():
                    write_rgb_png(folder / name, event_image(f[window][row], rep))
            crash_point("export.renet")
    return task.stop - task.start


def _label_sets(sources: list[ConvertedSequence]) -> dict[str, LabelSet]:
    """Each sequence's labels as the release holds them: one class, frames up to the last converted one."""
    sets = {}
    for seq in sources:
        table, meta = read_labels_or_empty(seq.folder)
        table = table.copy()
        table["class"] = RENET_CLASS
        labels_meta = replace(
            meta or LabelsMeta(sequence=seq.name, source=str(seq.folder)),
            taxonomy="moving",
            n_frames=int(seq.frames.frame[-1]) + 1,
        )
        sets[seq.name] = LabelSet(seq.name, table, labels_meta)
    return sets


def _clear(out: Path, sources: list[ConvertedSequence]) -> None:
    """Remove what another run key wrote for these sequences, so that every PNG left belongs to this run."""
    for folder in (RGB_DIR, *EVENT_DIRS):
        for seq in sources:
            shutil.rmtree(out / folder / seq.name, ignore_errors=True)
    (out / PICKLE).unlink(missing_ok=True)


def export_renet(
    root: str | Path,
    out: str | Path,
    split_name: str = "dsec-mod",
    windows: tuple[str, ...] = (),
    executor: str = "local",
    workers: int = 1,
    progress: bool = True,
) -> RenetReport:
    """Write the RENet layout of every labelled converted sequence in the split, then DSEC-GT.pkl, holding OUT's
    lock (`files.output_lock`)."""
    out = output_folder(Path(out).resolve(), "export folder")
    with output_lock(out):
        return _export(root, out, split_name, windows, executor, workers, progress)


def _export(
    root: str | Path, out: Path, split_name: str, windows: tuple[str, ...], executor: str, workers: int, progress: bool
) -> RenetReport:
    found = labelled_sequences(root, split_name)
    sources, parts = found.sequences, found.parts
    renet_pkl.train_or_test([s.name for s in sources], load_split(split_name), out / PICKLE)  # before any file
    warnings = [f"{name}: no labels.csv, left out" for name in found.unlabelled]
    orders = {}
    for seq in sources:
        if not drawable(representation_class(seq.meta.representation)):
            usable = " or ".join(name for name, rep in REPRESENTATIONS.items() if drawable(rep))
            raise DsecmodError(
                f"event images are drawn from {usable}, this conversion holds {seq.meta.representation}",
                seq.folder / META_FILE,
                "convert with representation: polarity_histogram (the default)",
            )
        orders[seq.name] = window_order(seq, windows)
        seq.check_whole()  # the PNGs are copied as they are: a cut one would pass for a frame
        if int(seq.frames.frame[0]) != 0:
            warnings.append(
                f"{seq.name}: converted from frame {seq.frames.frame[0]}, so files 1..{seq.frames.frame[0]} are absent"
            )
    key = run_key(*((s.name, s.meta.run_key, orders[s.name]) for s in sources))
    progress_file = out / PROGRESS_FILE
    if not (progress_file.is_file() and progress_file.read_text().strip() == key):
        _clear(out, sources)
        write_bytes_atomic(progress_file, key.encode())
    (out / PICKLE).unlink(missing_ok=True)  # written last: its presence means the layout is whole
    tasks = [
        (RenetTask(str(s.folder), a, min(a + CHUNK_FRAMES, s.n_frames), out, orders[s.name]),)
        for s in sources
        for a in range(0, s.n_frames, CHUNK_FRAMES)
    ]
    total = sum(s.n_frames for s in sources)
    with tqdm(total=total, unit="frame", desc="renet layout", disable=not progress) as bar:
        for _, frames in run_tasks(write_chunk, tasks, executor, workers):
            bar.update(frames)
    written = renet_pkl.write(_label_sets(sources), out / PICKLE, load_split(split_name), overwrite=True)  # its own
    return RenetReport(parts, total, warnings + written.warnings)
