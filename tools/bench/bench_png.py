"""PNG I/O of DSEC's 1440x1080 RGB frames: the settings dsecmod writes with (`PNG_PARAMS`: zlib level 1, Huffman
only, UP filter) against OpenCV's default and the explicit zlib levels other tools pass (1 and 3), and decoding.

Uses the real DSEC frame in ../shared/realdata when present (texture decides PNG speed), else a synthetic one.

    python tools/bench/bench_png.py
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import cv2
from timing import best

from dsecmod.dsec.images import read_rgb, write_rgb_png

REAL = Path(__file__).resolve().parents[2].parent / "shared/realdata/dsec/interlaken_00_c/images_left_rectified_000000.png"


def main() -> None:
    cv2.setNumThreads(1)
    with tempfile.TemporaryDirectory() as tmp:
        if REAL.is_file():
            source, rgb = "real DSEC frame (interlaken_00_c 000000)", read_rgb(REAL)
        else:
            from dsecmod.synth.generate import SynthConfig, synthesize

            seq = synthesize(tmp, "s", SynthConfig(seconds=0.3), progress=False).path
            source, rgb = "synthetic frame", read_rgb(seq / "images/left/rectified/000002.png")
        bgr = cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)
        ours = Path(tmp) / "ours.png"
        t_ours = best(lambda: write_rgb_png(ours, rgb), 7)[0]
        assert (read_rgb(ours) == rgb).all()  # lossless
        print(f"{source}, 1440x1080, one thread")
        print(f"write, dsecmod PNG_PARAMS       : {t_ours * 1e3:5.0f} ms  {ours.stat().st_size / 1e6:.2f} MB")
        for label, params in (("OpenCV default", []), ("zlib level 1 explicitly", [cv2.IMWRITE_PNG_COMPRESSION, 1]),
                              ("zlib level 3 explicitly", [cv2.IMWRITE_PNG_COMPRESSION, 3])):
            other = Path(tmp) / "other.png"
            t = best(lambda: cv2.imwrite(str(other), bgr, params), 7)[0]
            print(f"write, {label:24} : {t * 1e3:5.0f} ms  {other.stat().st_size / 1e6:.2f} MB  "
                  f"-> ours {t / t_ours:.2f}x faster")
        t_read = best(lambda: read_rgb(ours), 7)[0]
        print(f"read (cv2.imread + RGB)         : {t_read * 1e3:5.0f} ms  ({1 / t_read:.0f} frames/s per core)")


if __name__ == "__main__":
    main()
