"""Synthesis speed: seconds of wall time per second of synthetic DSEC sequence, on one core.

Run it pinned to one core (`taskset -c 0`); OpenCV is limited to one thread here. The target is 10 s of
sequence in under 60 s. Also times the alternative the generator avoids: numpy's stable argsort against the
counting sort that orders each simulation step's events.

    taskset -c 0 python tools/bench/bench_synth.py [--seconds 10] [--illumination day]
"""

from __future__ import annotations

import argparse
import tempfile
import time

import cv2
import numpy as np
from timing import Row, best

from dsecmod.synth.dvs import assemble_step
from dsecmod.synth.generate import SynthConfig, synthesize


def main(argv: list[str] | None = None) -> list[Row]:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--illumination", default="day", choices=("day", "twilight", "night"))
    args = parser.parse_args(argv)
    cv2.setNumThreads(1)
    with tempfile.TemporaryDirectory() as tmp:
        synthesize(tmp, "warmup", SynthConfig(seconds=0.2), progress=False)  # numba compile / cache load
        start = time.perf_counter()
        result = synthesize(
            tmp, "bench", SynthConfig(seconds=args.seconds, illumination=args.illumination), progress=False
        )
        elapsed = time.perf_counter() - start
    print(
        f"synth {args.seconds:.0f} s {args.illumination}: {elapsed:.1f} s wall on one core "
        f"({elapsed / args.seconds:.2f} s per sequence second; target < 6.0), "
        f"{result.n_events / 1e6:.1f} M events, {result.n_frames} frames, {result.n_boxes} boxes"
    )

    rng = np.random.default_rng(0)
    n = 20_000
    pixel, times, pol = rng.integers(0, 640 * 480, n), rng.uniform(0, 2000, n), rng.integers(0, 2, n).astype(np.uint8)
    assemble_step(pixel, times, pol, n, 0.0, 640)
    t_sort, _ = best(lambda: np.argsort(times, kind="stable"), 50)
    t_count, _ = best(lambda: assemble_step(pixel, times, pol, n, 0.0, 640), 50)
    print(
        f"ordering one step's {n} events: np.argsort {t_sort * 1e3:.2f} ms, counting sort with column output "
        f"{t_count * 1e3:.2f} ms: {t_sort / t_count:.1f}x"
    )
    return [
        Row(
            "synth",
            f"seconds a sequence second ({args.seconds:g} s {args.illumination}) vs the budget (60 s for 10 s)",
            6.0,
            elapsed / args.seconds,
            1.0,
        ),
        Row("synth", f"counting sort vs np.argsort stable (one step, {n} events)", t_sort, t_count),
    ]


if __name__ == "__main__":
    main()
