"""Event rectification and RGB alignment: ours against the obvious baselines, in one process.

Events: the plain numpy way (fancy-index `rectify_map[y, x]`, round, bounds check, filter) against `EventRectifier`
(a precomputed int32 table of target pixels, read in one numba pass that also filters and splits x, y). Both
produce the same Events; the bench checks it.
Frames: `RgbAligner.warp` (precomputed fixed-point remap maps) against `cv2.warpPerspective` for the rectified
target, and the distorted target for reference. Uses the real interlaken_00_c calibration and frame in
../shared/realdata when present, else the synthetic rig and a noise frame.

    python tools/bench/bench_rectify.py [--events 20e6] [--repeats 5]
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
from timing import Row, best

from dsecmod.dsec.calibration import Calibration, read_calibration
from dsecmod.dsec.images import read_rgb
from dsecmod.dsec.rectify import RectifyMap
from dsecmod.events.record import Events
from dsecmod.geometry.align import EventRectifier, RgbAligner
from dsecmod.synth.calibration import synthetic_calibration

REAL = Path(__file__).resolve().parents[2].parent / "shared/realdata/dsec/interlaken_00_c"


def timed(f: Callable[[], object], repeats: int) -> float:
    f()  # warm: first-touch page faults and OpenCV's thread pool
    return best(f, repeats)[0]


def baseline_rectify(events: Events, rectify_map: RectifyMap) -> tuple[Events, int]:
    xy = rectify_map.xy[events.y, events.x]
    x, y = np.round(xy[:, 0]), np.round(xy[:, 1])
    keep = (x >= 0) & (x < rectify_map.width) & (y >= 0) & (y < rectify_map.height)
    kept = Events(x=x[keep].astype(np.uint16), y=y[keep].astype(np.uint16), p=events.p[keep], t=events.t[keep])
    return kept, len(events) - len(kept)


def load() -> tuple[Calibration, np.ndarray, str]:
    if (REAL / "cam_to_cam.yaml").is_file():
        return (
            read_calibration(REAL / "cam_to_cam.yaml"),
            read_rgb(REAL / "images_left_rectified_000000.png"),
            "real interlaken_00_c calibration and frame",
        )
    rng = np.random.default_rng(0)
    return synthetic_calibration(), rng.integers(0, 256, (1080, 1440, 3), dtype=np.uint8), "synthetic rig, noise frame"


def main(argv: list[str] | None = None) -> list[Row]:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--events", type=float, default=20e6)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)
    calib, rgb, source = load()
    rectify_map = RectifyMap.from_calibration(calib)
    n = int(args.events)
    rng = np.random.default_rng(1)
    events = Events(
        x=rng.integers(0, 640, n).astype(np.uint16),
        y=rng.integers(0, 480, n).astype(np.uint16),
        p=rng.integers(0, 2, n).astype(np.uint8),
        t=np.sort(rng.integers(0, 10**9, n)).astype(np.int64),
    )

    t_table = timed(lambda: EventRectifier.create(rectify_map), args.repeats)
    rectifier = EventRectifier.create(rectify_map)
    ours, dropped = rectifier.rectify(events)
    reference, reference_dropped = baseline_rectify(events, rectify_map)
    assert dropped == reference_dropped and all(
        np.array_equal(getattr(ours, f), getattr(reference, f)) for f in ("x", "y", "p", "t")
    )
    t_base = timed(lambda: baseline_rectify(events, rectify_map), args.repeats)
    t_ours = timed(lambda: rectifier.rectify(events), args.repeats)
    print(f"{source}; {n / 1e6:.0f} M random events, {dropped / n:.1%} land outside the rectified frame")
    print(f"baseline map[y, x] + round + bounds : {n / t_base / 1e6:7.1f} M events/s")
    print(
        f"EventRectifier (table + numba pass)  : {n / t_ours / 1e6:7.1f} M events/s  "
        f"(table built once in {t_table * 1e3:.1f} ms)"
    )
    print(f"ratio ours / baseline speed: {t_base / t_ours:.2f}x")
    assert rectifier.lut is not None
    lut = rectifier.lut
    flat = events.y.astype(np.int32) * 640 + events.x
    t_fancy = timed(lambda: rectify_map.xy[events.y, events.x], args.repeats)
    t_take = timed(lambda: np.take(lut, flat), args.repeats)
    print(
        f"lookup alone: map[y, x] {n / t_fancy / 1e6:.1f} M events/s, np.take(lut, flat) {n / t_take / 1e6:.1f} "
        f"M events/s ({t_fancy / t_take:.2f}x)"
    )

    rectified = RgbAligner.create(calib, "rectified", interpolation="linear")
    distorted = RgbAligner.create(calib, "distorted", rectify_map, "linear")
    frames = 50
    H = rectified.homography

    def warp_perspective() -> None:
        for _ in range(frames):
            cv2.warpPerspective(rgb, H, (640, 480), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)

    def warp(aligner: RgbAligner) -> Callable[[], None]:
        def run() -> None:
            for _ in range(frames):
                aligner.warp(rgb)

        return run

    t_wp = timed(warp_perspective, args.repeats) / frames
    t_rect = timed(warp(rectified), args.repeats) / frames
    t_dist = timed(warp(distorted), args.repeats) / frames
    cubic = RgbAligner.create(calib, "distorted", rectify_map, "cubic")
    t_cubic = timed(warp(cubic), args.repeats) / frames
    print(f"1440x1080 -> 640x480, {cv2.getNumThreads()} OpenCV threads")
    print(f"cv2.warpPerspective (rectified)     : {t_wp * 1e3:6.3f} ms/frame")
    print(f"RgbAligner.warp rectified, linear   : {t_rect * 1e3:6.3f} ms/frame")
    print(f"RgbAligner.warp distorted, linear   : {t_dist * 1e3:6.3f} ms/frame")
    print(f"RgbAligner.warp distorted, cubic    : {t_cubic * 1e3:6.3f} ms/frame")
    print(f"ratio RgbAligner / warpPerspective time (rectified): {t_rect / t_wp:.2f}x")
    return [
        Row("rectify", f"EventRectifier vs map[y, x] + round + bounds ({n / 1e6:.0f} M events)", t_base, t_ours),
        Row("rectify", "RgbAligner.warp vs cv2.warpPerspective (a frame)", t_wp, t_rect),
    ]


if __name__ == "__main__":
    main()
