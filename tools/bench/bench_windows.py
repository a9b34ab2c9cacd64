"""Windowed event reads: `EventStream.window` against a plain h5py decode of exactly the same index range.

The plain decode knows the answer's index range in advance (no ms_to_idx lookup, no binary search): it is the
floor for reading the chunks a window touches. A peer-style reader that loads all of `t` to find a window is
timed too, on a few windows. Each reader has its own copy of the file, so neither profits from the other's chunk cache. Target: ours within 1.5x plain.

    python tools/bench/bench_windows.py [--events 30e6] [--window-ms 50] [--windows 200]
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

import h5py
import hdf5plugin  # noqa: F401
import numpy as np
from timing import Row

from dsecmod.dsec.events import EventStream, write_events
from dsecmod.events.record import Events

T_OFFSET = 51_805_200_000


def make_file(path: Path, n: int, rate_hz: float, seed: int = 0) -> None:
    rng = np.random.default_rng(seed)
    span = int(n / rate_hz * 1e6)
    t = np.sort(rng.integers(0, span, n)).astype(np.int64) + T_OFFSET
    x = rng.integers(0, 640, n).astype(np.uint16)
    y = (rng.normal(240, 80, n).clip(0, 479)).astype(np.uint16)  # some spatial structure, like real data
    p = (rng.random(n) < 0.55).astype(np.uint8)
    write_events(path, Events(x=x, y=y, p=p, t=t), T_OFFSET)


def main(argv: list[str] | None = None) -> list[Row]:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--events", type=float, default=30e6)
    parser.add_argument("--window-ms", type=float, default=50.0)
    parser.add_argument("--windows", type=int, default=100)
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "events.h5"
        n = int(args.events)
        make_file(path, n, rate_hz=6e6)
        rng = np.random.default_rng(1)
        with EventStream(path) as ours, EventStream(path) as reference:
            span = ours.t_last_us - ours.t_first_us
            width = int(args.window_ms * 1000)
            slots = ours.t_first_us + width * np.arange(span // width)  # disjoint windows: no cache reuse
            spare, slots = int(slots[0]), slots[1:]  # the first window warms up, untimed
            starts = rng.permutation(slots)[: args.windows]
            ranges = [reference.index_range(int(s), int(s) + width) for s in starts]
        # HDF5 shares one chunk cache between handles of the same file in a process: each reader gets its own copy
        copy = Path(tmp) / "copy.h5"
        shutil.copy(path, copy)
        plain_file = h5py.File(copy, "r", rdcc_nbytes=64 * 1024**2, rdcc_nslots=100_003)
        plain = [plain_file[f"events/{f}"] for f in "xypt"]
        stream = EventStream(path)
        path.read_bytes(), copy.read_bytes()  # both in the OS page cache alike; chunk caches start cold
        # warm-up outside the timing: the first window read pays numba's start-up (and its cache load) once; it
        # reads a window that is not among the timed ones
        stream.window(spare, spare + width)
        lo, hi = stream.index_range(spare, spare + width)
        _ = [d[lo:hi] for d in plain]
        t_ours = t_plain = 0.0
        total = 0
        for i, (s, (lo, hi)) in enumerate(zip(starts, ranges)):
            for reader in ("plain", "ours") if i % 2 else ("ours", "plain"):  # alternate who goes first
                a = time.perf_counter()
                if reader == "plain":
                    cols = [d[lo:hi] for d in plain]
                    t_plain += time.perf_counter() - a
                else:
                    window = stream.window(int(s), int(s) + width)
                    t_ours += time.perf_counter() - a
            assert len(window) == hi - lo == len(cols[0])
            total += hi - lo
        peer_windows = 3
        a = time.perf_counter()
        for s in starts[:peer_windows]:
            t_all = plain_file["events/t"][:].astype(np.int64) + T_OFFSET
            lo, hi = np.searchsorted(t_all, [s, s + width])
            _ = [plain_file[f"events/{f}"][lo:hi] for f in "xyp"]
        t_peer = (time.perf_counter() - a) / peer_windows
        stream.close()
        plain_file.close()
    per = total / len(starts)
    print(
        f"file: {n / 1e6:.0f} M events (Blosc-ZSTD, 64 k-event chunks); {len(starts)} disjoint windows of "
        f"{args.window_ms:.0f} ms in random order, {per / 1e3:.0f} k events each"
    )
    print(
        f"plain decode of the index range : {total / t_plain / 1e6:7.1f} M events/s  "
        f"({t_plain / len(starts) * 1e3:.2f} ms/window)"
    )
    print(
        f"EventStream.window              : {total / t_ours / 1e6:7.1f} M events/s  "
        f"({t_ours / len(starts) * 1e3:.2f} ms/window)"
    )
    print(f"read-all-t peer (evlib style)   : {per / t_peer / 1e6:7.1f} M events/s  ({t_peer * 1e3:.0f} ms/window)")
    print(
        f"ratio ours / plain time: {t_ours / t_plain:.2f}x (target <= 1.5x); peer / ours: {t_peer / (t_ours / len(starts)):.0f}x"
    )
    ours_s = t_ours / len(starts)
    return [
        Row(
            "windows",
            "EventStream.window vs plain decode of the known range (a window)",
            t_plain / len(starts),
            ours_s,
            1.5,
        ),
        Row("windows", "EventStream.window vs read all t to find it (a window)", t_peer, ours_s),
    ]


if __name__ == "__main__":
    main()
