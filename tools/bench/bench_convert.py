"""`dsecmod convert` against its floor: decoding every source PNG and every event once.

The floor is what no converter can avoid (PNG decode is the biggest fixed cost, then Blosc decode of the events);
`convert` adds the warp, the rectification, the histograms, the PNG and h5 writes. Targets: one worker at most
1.5x the floor; two workers at least 1.7x faster than one.

    python tools/bench/bench_convert.py [--seconds 4]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import cv2
from timing import Row

from dsecmod.convert import ConvertConfig, convert
from dsecmod.dsec.images import read_bgr
from dsecmod.dsec.sequence import Sequence
from dsecmod.synth.generate import SynthConfig, synthesize


def main(argv: list[str] | None = None) -> list[Row]:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=4.0)
    args = parser.parse_args(argv)
    cv2.setNumThreads(1)
    with tempfile.TemporaryDirectory() as tmp:
        seq = Sequence(synthesize(tmp, "bench", SynthConfig(seconds=args.seconds), progress=False).path)
        n_frames = seq.frame_timing.n_frames
        for path in seq.image_paths:  # page cache warm for everyone
            path.read_bytes()
        a = time.perf_counter()
        for path in seq.image_paths:
            read_bgr(path)
        t_png = time.perf_counter() - a
        a = time.perf_counter()
        with seq.events() as stream:
            n_events = sum(len(chunk) for chunk in stream.iter_chunks())
        t_events = time.perf_counter() - a
        floor = t_png + t_events
        config = ConvertConfig.load(None)
        convert([seq.path], Path(tmp) / "warmup", config, workers=1, frames=slice(0, 2), progress=False)
        a = time.perf_counter()
        convert([seq.path], Path(tmp) / "one", config, workers=1, progress=False)
        t_one = time.perf_counter() - a
        a = time.perf_counter()
        convert([seq.path], Path(tmp) / "two", config, workers=2, progress=False)
        t_two = time.perf_counter() - a
    print(f"sequence: {n_frames} frames, {n_events / 1e6:.1f} M events ({args.seconds:.0f} s synthetic day)")
    print(
        f"floor: decode PNGs {t_png:.2f} s + decode events {t_events:.2f} s = {floor:.2f} s "
        f"({n_frames / floor:.1f} frames/s)"
    )
    print(
        f"convert, 1 worker : {t_one:.2f} s ({n_frames / t_one:.1f} frames/s) = {t_one / floor:.2f}x the floor "
        f"(target <= 1.5x)"
    )
    print(
        f"convert, 2 workers: {t_two:.2f} s ({n_frames / t_two:.1f} frames/s) = {t_one / t_two:.2f}x faster than "
        f"1 worker (target >= 1.7x)"
    )
    return [
        Row("convert", "convert, 1 worker vs decode floor (PNGs + events)", floor, t_one, 1.5),
        Row("convert", "convert, 2 workers vs 1 worker", t_one, t_two, 1 / 1.7),
    ]


if __name__ == "__main__":
    main()
