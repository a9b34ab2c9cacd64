"""Polarity histogram of 20 M random events into 2x480x640 uint8: `np.add.at` and `np.bincount` on a flat index
(both then clipped to 255) against our numba kernel, in one process on the same events; also the voxel grid
(5 bins) and the time surface. Target: ours at least 4x np.bincount.

Run it pinned to one core:

    taskset -c 0 python tools/bench/bench_histogram.py [--events 20e6] [--repeats 5]
"""

from __future__ import annotations

import argparse

import numpy as np
from timing import Row, best

from dsecmod.events.representations import (
    polarity_histogram,
    polarity_histogram_reference,
    time_surface,
    voxel_grid,
)

H, W = 480, 640
SPAN_US = 1_000_000


def add_at(x: np.ndarray, y: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Baseline 1: np.add.at into a wide counter, then clipped to uint8."""
    index = (p != 0).astype(np.intp) * (H * W) + y.astype(np.intp) * W + x.astype(np.intp)
    counts = np.zeros(2 * H * W, np.int64)
    np.add.at(counts, index, 1)
    return np.minimum(counts, 255).astype(np.uint8).reshape(2, H, W)


def main(argv: list[str] | None = None) -> list[Row]:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--events", type=float, default=20e6)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)
    n = int(args.events)
    rng = np.random.default_rng(0)
    x = rng.integers(0, W, n).astype(np.uint16)
    y = rng.integers(0, H, n).astype(np.uint16)
    p = rng.integers(0, 2, n).astype(np.uint8)
    t = np.sort(rng.integers(0, SPAN_US, n)).astype(np.int64)
    polarity_histogram(x[:10], y[:10], p[:10], H, W)  # warm-up: compile or load numba's cache
    voxel_grid(x[:10], y[:10], p[:10], t[:10], 0, SPAN_US, 5, H, W)
    time_surface(x[:10], y[:10], p[:10], t[:10], SPAN_US, 50_000, H, W)

    t_add_at, h_add_at = best(lambda: add_at(x, y, p), 1)  # ~4 s a call: once is enough
    t_bincount, h_bincount = best(lambda: polarity_histogram_reference(x, y, p, H, W), args.repeats)
    t_ours, h_ours = best(lambda: polarity_histogram(x, y, p, H, W), args.repeats)
    assert (h_ours == h_bincount).all() and (h_ours == h_add_at).all()
    t_voxel, _ = best(lambda: voxel_grid(x, y, p, t, 0, SPAN_US, 5, H, W), args.repeats)
    t_surface, _ = best(lambda: time_surface(x, y, p, t, SPAN_US, 50_000, H, W), args.repeats)

    print(f"{n / 1e6:.0f} M random events, {W}x{H}, one thread; best of {args.repeats} (np.add.at: 1 call)")
    print(f"polarity histogram, np.add.at + clip       : {n / t_add_at / 1e6:7.1f} M events/s")
    print(f"polarity histogram, np.bincount + clip     : {n / t_bincount / 1e6:7.1f} M events/s")
    print(f"polarity histogram, ours (numba, uint8 sat): {n / t_ours / 1e6:7.1f} M events/s")
    print(f"ratio ours / bincount: {t_bincount / t_ours:.1f}x (target >= 4x); ours / add.at: {t_add_at / t_ours:.0f}x")
    print(f"voxel grid, 5 bins (numba)                 : {n / t_voxel / 1e6:7.1f} M events/s")
    print(f"time surface, tau 50 ms (numba + exp)      : {n / t_surface / 1e6:7.1f} M events/s")
    return [
        Row("histogram", f"numba polarity histogram vs np.bincount ({n / 1e6:.0f} M events)", t_bincount, t_ours, 0.25),
        Row("histogram", f"numba polarity histogram vs np.add.at ({n / 1e6:.0f} M events)", t_add_at, t_ours),
    ]


if __name__ == "__main__":
    main()
