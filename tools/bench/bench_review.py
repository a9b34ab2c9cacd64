"""`dsecmod review --save` against per-frame `rr.log` of the same content, on a 1,000-frame converted sequence.

The baseline logs, frame by frame, the decoded RGB and each window's colour image as `rr.Image`, the boxes and the
counts, as a straightforward script would. Ours (`dsecmod.review.record`) sends columns of a batch of frames per
call, the RGB as the PNG bytes already on disk. Both write an .rrd file on one core; the sequence is a short
synthetic conversion tiled to 1,000 frames (frames.csv, RGB files, events.h5 chunks and labels repeated).

    python tools/bench/bench_review.py [--frames 1000]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import cv2
import h5py
import numpy as np
import rerun as rr
from timing import Row

from dsecmod.convert import ConvertConfig, convert
from dsecmod.converted import EVENTS_FILE, FRAMES_FILE, META_FILE, RGB_DIR, ConvertedSequence, FrameRecord, rgb_name
from dsecmod.dsec.h5 import blosc_zstd
from dsecmod.events.representations import PolarityHistogram
from dsecmod.labels.canonical import LabelsMeta, read_labels_or_empty, write_labels
from dsecmod.review.inputs import load_review_inputs
from dsecmod.review.record import save
from dsecmod.review.render import window_image
from dsecmod.synth.generate import SynthConfig, synthesize


def tile(source: ConvertedSequence, out: Path, n: int) -> ConvertedSequence:
    """A converted sequence of `n` frames made by repeating `source` (same layout, frame indices 0..n-1)."""
    (out / RGB_DIR).mkdir(parents=True)
    m, fr = source.n_frames, source.frames
    period = int(fr.t_us[-1] - fr.t_us[0]) + int(np.diff(fr.t_us).mean())
    rows, shift = np.arange(n) % m, (np.arange(n) // m) * period  # times move on by one period per repetition
    record = FrameRecord(
        frame=np.arange(n),
        t_us=fr.t_us[rows] + shift,
        exposure_start_us=fr.exposure_start_us[rows] + shift,
        exposure_end_us=fr.exposure_end_us[rows] + shift,
        window_t0_us={w: t[rows] + shift for w, t in fr.window_t0_us.items()},
        window_t1_us={w: t[rows] + shift for w, t in fr.window_t1_us.items()},
        window_events={w: c[rows] for w, c in fr.window_events.items()},
    )
    (out / FRAMES_FILE).write_bytes(record.csv_bytes())
    for i in range(n):
        os.link(source.rgb_path(i % m), out / RGB_DIR / rgb_name(i))
    with source.events() as f, h5py.File(out / EVENTS_FILE, "w") as g:
        for w in source.window_names:
            ds = g.create_dataset(
                w,
                shape=(n, *f[w].shape[1:]),
                dtype=f[w].dtype,
                chunks=(1, *f[w].shape[1:]),
                **blosc_zstd(bitshuffle=False),
            )
            for i in range(n):
                mask, chunk = f[w].id.read_direct_chunk((i % m, 0, 0, 0))
                ds.id.write_direct_chunk((i, 0, 0, 0), chunk, mask)
    table, meta = read_labels_or_empty(source.folder)
    tiled = np.concatenate([table] * (-(-n // m)))
    for k in range(-(-n // m)):
        part = slice(k * len(table), (k + 1) * len(table))
        tiled["frame"][part] += k * m
        tiled["track_id"][part] += k * 1000
    write_labels(out, tiled[tiled["frame"] < n], LabelsMeta(sequence=source.name, source="tiled", n_frames=n))
    (out / META_FILE).write_bytes(replace(source.meta, frames=n, first_frame=0, last_frame=n - 1).yaml_bytes())
    return ConvertedSequence.open(out)


def per_frame_log(seq: ConvertedSequence, path: Path) -> None:
    """The baseline: one `rr.log` per entity and frame, images raw."""
    table, _ = read_labels_or_empty(seq.folder)
    drawing = PolarityHistogram.drawing  # bench data: the default conversion
    rec = rr.RecordingStream("bench-baseline")
    rec.save(path)
    with seq.events() as f:
        for row in range(seq.n_frames):
            frame = int(seq.frames.frame[row])
            rec.set_time("frame", sequence=frame)
            rec.log("rgb", rr.Image(seq.rgb(row)))
            for w in seq.window_names:
                rec.log(f"events/{w}", rr.Image(window_image(f[w][row], drawing)))
                rec.log(f"scalars/events/{w}", rr.Scalars(float(seq.frames.window_events[w][row])))
            boxes = table[table["frame"] == frame]
            rec.log(
                "boxes/gt",
                rr.Boxes2D(
                    array=np.stack([boxes["x1"], boxes["y1"], boxes["x2"], boxes["y2"]], 1),
                    array_format=rr.Box2DFormat.XYXY,
                    labels=[f"{c} #{t}" for c, t in zip(boxes["class"], boxes["track_id"])],
                ),
            )
    rec.flush()
    rec.disconnect()


def main(argv: list[str] | None = None) -> list[Row]:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=1000)
    args = parser.parse_args(argv)
    cv2.setNumThreads(1)
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        raw = synthesize(root / "raw", "bench", SynthConfig(seconds=2.0, seed=5), progress=False).path
        convert([raw], root / "conv", ConvertConfig.load(None), progress=False)
        seq = tile(ConvertedSequence.open(root / "conv" / "bench"), root / "tiled", args.frames)
        for p in (seq.folder / "rgb").iterdir():  # page cache warm for both
            p.read_bytes()
        a = time.perf_counter()
        per_frame_log(seq, root / "baseline.rrd")
        t_base = time.perf_counter() - a
        a = time.perf_counter()
        save(load_review_inputs(seq.folder), root / "ours.rrd", progress=False)
        t_ours = time.perf_counter() - a
        size_base, size_ours = (root / "baseline.rrd").stat().st_size, (root / "ours.rrd").stat().st_size
    n = args.frames
    print(f"review of {n} frames (RGB + {len(seq.window_names)} windows + boxes + counts) into an .rrd file")
    print(f"  per-frame rr.log, raw images : {t_base:6.1f} s  {n / t_base:6.1f} frames/s  {size_base / 1e6:7.0f} MB")
    print(f"  dsecmod review (send_columns): {t_ours:6.1f} s  {n / t_ours:6.1f} frames/s  {size_ours / 1e6:7.0f} MB")
    print(f"  speed-up {t_base / t_ours:.2f}x, file {size_base / size_ours:.2f}x smaller")
    return [
        Row("review", f"review --save vs per-frame rr.log ({n} frames)", t_base, t_ours),
        Row("review", f".rrd bytes, ours vs per-frame rr.log ({n} frames)", size_base, size_ours, unit="B"),
    ]


if __name__ == "__main__":
    main()
