"""PNG writing and reading of DSEC frames: dsecmod's writer (`encode_png`: UP filter, ISA-L deflate) against
OpenCV's fastest settings (zlib level 1, Huffman coding only, the UP filter: what dsecmod wrote with before), its
default and the explicit zlib levels other tools pass (1 and 3), and decoding what each wrote.

Texture decides PNG speed: it uses the real DSEC frames in ../shared/realdata when present (the 1440x1080 RGB
frame a converter reads and its published 640x480 warp, the size convert writes), else synthetic ones.

    python tools/bench/bench_png.py
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import cv2
import numpy as np
from timing import Row, best

from dsecmod.dsec.images import encode_png, read_rgb

REAL = Path(__file__).resolve().parents[2].parent / "shared/realdata/dsec/interlaken_00_c"
OPENCV_FASTEST = [
    cv2.IMWRITE_PNG_COMPRESSION,
    1,
    cv2.IMWRITE_PNG_STRATEGY,
    cv2.IMWRITE_PNG_STRATEGY_HUFFMAN_ONLY,
    cv2.IMWRITE_PNG_FILTER,
    cv2.IMWRITE_PNG_FILTER_UP,
]


def frames(tmp: str) -> list[tuple[str, np.ndarray]]:
    if REAL.is_dir():
        return [
            ("real DSEC frame 1440x1080 (interlaken_00_c 000000)", read_rgb(REAL / "images_left_rectified_000000.png")),
            ("real DSEC frame warped to 640x480", read_rgb(REAL / "images_left_distorted_000000.png")),
        ]
    from dsecmod.synth.generate import SynthConfig, synthesize

    seq = synthesize(tmp, "s", SynthConfig(seconds=0.3), progress=False).path
    rgb = read_rgb(seq / "images/left/rectified/000002.png")
    return [("synthetic frame 1440x1080", rgb), ("synthetic frame resized to 640x480", cv2.resize(rgb, (640, 480)))]


def main(argv: list[str] | None = None) -> list[Row]:  # no options
    rows = []
    cv2.setNumThreads(1)
    with tempfile.TemporaryDirectory() as tmp:
        for source, rgb in frames(tmp):
            bgr = cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)
            t_ours, ours = best(lambda rgb=rgb: encode_png(rgb), 9)
            decoded = cv2.imdecode(np.frombuffer(ours, np.uint8), cv2.IMREAD_COLOR)
            assert np.array_equal(decoded, bgr)  # lossless
            print(f"{source}, one thread")
            print(f"  write, {'dsecmod encode_png (ISA-L)':38}: {t_ours * 1e3:6.2f} ms  {len(ours) / 1e6:.3f} MB")
            for label, params in (
                ("OpenCV fastest (level 1, Huffman, UP)", OPENCV_FASTEST),
                ("OpenCV default", []),
                ("zlib level 1 explicitly", [cv2.IMWRITE_PNG_COMPRESSION, 1]),
                ("zlib level 3 explicitly", [cv2.IMWRITE_PNG_COMPRESSION, 3]),
            ):
                t, (_, data) = best(lambda bgr=bgr, params=params: cv2.imencode(".png", bgr, params), 9)
                if params is OPENCV_FASTEST:
                    rows.append(Row("png", f"encode_png vs OpenCV's fastest PNG settings ({source})", t, t_ours))
                    rows.append(
                        Row("png", f"PNG bytes, ours vs OpenCV's fastest ({source})", len(data), len(ours), unit="B")
                    )
                print(
                    f"  write, {label:38}: {t * 1e3:6.2f} ms  {len(data) / 1e6:.3f} MB  "
                    f"-> ours {t / t_ours:.2f}x faster, {len(ours) / len(data):.2f}x the bytes"
                )
            for label, data in (("ours", ours), ("OpenCV fastest", cv2.imencode(".png", bgr, OPENCV_FASTEST)[1])):
                t = best(lambda data=data: cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR), 9)[0]
                print(f"  read what {label:15} wrote (cv2.imdecode) : {t * 1e3:6.2f} ms")
    return rows


if __name__ == "__main__":
    main()
