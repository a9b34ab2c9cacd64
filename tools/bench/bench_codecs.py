"""Codecs for the compact shards: bytes per frame and decode time per frame, on converted synthetic day and night
frames (the three DSEC-MOD windows as (2, 480, 640) uint8 polarity histograms, and the aligned 640x480 RGB).

Every codec decodes on one thread (as a DataLoader worker does) and is checked to give back the exact array
(lossy JPEG: its PSNR instead). The baseline is what the shards hold today: .npy events and the converted PNG.

    python tools/bench/bench_codecs.py [--converted DIR ...] [--frames 40]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import blosc2
import cv2
import lz4.frame
import numpy as np
import qoi
import zstandard
from isal import isal_zlib
from timing import Row

from dsecmod.converted import ConvertedSequence

blosc2.set_nthreads(1)
cv2.setNumThreads(1)
Codec = tuple[Callable[[np.ndarray], bytes], Callable[[bytes, np.ndarray], np.ndarray]]


def _blosc(codec: blosc2.Codec, level: int, filters: list[blosc2.Filter]) -> Codec:
    params = {"codec": codec, "clevel": level, "filters": filters, "typesize": 1, "nthreads": 1}
    return (
        lambda a: blosc2.compress2(np.ascontiguousarray(a), **params),
        lambda b, like: np.frombuffer(blosc2.decompress2(b), np.uint8).reshape(like.shape),
    )


def _bytes_codec(compress: Callable[[bytes], bytes], decompress: Callable[[bytes], bytes]) -> Codec:
    return (
        lambda a: compress(np.ascontiguousarray(a).tobytes()),
        lambda b, like: np.frombuffer(decompress(b), np.uint8).reshape(like.shape),
    )


def _sparse(level: int) -> Codec:
    """Nonzero pixels only: the flat indices as uint32 deltas and the values, ZSTD over both."""
    cctx, dctx = zstandard.ZstdCompressor(level=level), zstandard.ZstdDecompressor()

    def encode(a: np.ndarray) -> bytes:
        flat = a.reshape(-1)
        where = np.flatnonzero(flat).astype(np.uint32)
        deltas = np.diff(where, prepend=np.uint32(0)).astype(np.uint32)
        return cctx.compress(len(where).to_bytes(4, "little") + deltas.tobytes() + flat[where].tobytes())

    def decode(b: bytes, like: np.ndarray) -> np.ndarray:
        raw = dctx.decompress(b)
        n = int.from_bytes(raw[:4], "little")
        where = np.cumsum(np.frombuffer(raw, np.uint32, n, 4), dtype=np.int64)
        out = np.zeros(like.size, np.uint8)
        out[where] = np.frombuffer(raw, np.uint8, n, 4 + 4 * n)
        return out.reshape(like.shape)

    return encode, decode


def _zstd(level: int) -> Codec:
    cctx, dctx = zstandard.ZstdCompressor(level=level), zstandard.ZstdDecompressor()
    return _bytes_codec(cctx.compress, dctx.decompress)


EVENT_CODECS: dict[str, Codec] = {
    "npy (today)": (
        lambda a: np.ascontiguousarray(a).tobytes(),
        lambda b, like: np.frombuffer(b, np.uint8).reshape(like.shape),
    ),
    "zlib-1 (isal)": _bytes_codec(lambda d: isal_zlib.compress(d, 1), isal_zlib.decompress),
    "lz4": _bytes_codec(lz4.frame.compress, lz4.frame.decompress),
    "zstd-1": _zstd(1),
    "zstd-3": _zstd(3),
    "blosc2 lz4 bitshuffle": _blosc(blosc2.Codec.LZ4, 5, [blosc2.Filter.BITSHUFFLE]),
    "blosc2 zstd-1 bitshuffle": _blosc(blosc2.Codec.ZSTD, 1, [blosc2.Filter.BITSHUFFLE]),
    "blosc2 zstd-3 bitshuffle": _blosc(blosc2.Codec.ZSTD, 3, [blosc2.Filter.BITSHUFFLE]),
    "sparse + zstd-3": _sparse(3),
    "blosc2 lz4hc-5 bitshuffle": _blosc(blosc2.Codec.LZ4HC, 5, [blosc2.Filter.BITSHUFFLE]),
    "blosc2 lz4hc-5": _blosc(blosc2.Codec.LZ4HC, 5, [blosc2.Filter.NOFILTER]),
    "blosc2 lz4hc-7": _blosc(blosc2.Codec.LZ4HC, 7, [blosc2.Filter.NOFILTER]),
    "blosc2 lz4hc-9": _blosc(blosc2.Codec.LZ4HC, 9, [blosc2.Filter.NOFILTER]),
}


def _cv2_codec(ext: str, params: list[int]) -> Codec:
    def encode(rgb: np.ndarray) -> bytes:
        ok, data = cv2.imencode(ext, cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), params)
        assert ok
        return data.tobytes()

    return encode, lambda b, like: cv2.imdecode(np.frombuffer(b, np.uint8), cv2.IMREAD_COLOR_RGB)


RGB_CODECS: dict[str, Codec] = {
    "png (today: the converted file)": (lambda a: b"", lambda b, like: like),  # placeholder, measured from the file
    "png level 1": _cv2_codec(".png", [cv2.IMWRITE_PNG_COMPRESSION, 1]),
    "qoi": (lambda a: qoi.encode(np.ascontiguousarray(a)), lambda b, like: qoi.decode(b)),
    "blosc2 zstd-3 shuffle": _blosc(blosc2.Codec.ZSTD, 3, [blosc2.Filter.SHUFFLE]),
    "blosc2 zstd-3 delta": _blosc(blosc2.Codec.ZSTD, 3, [blosc2.Filter.DELTA]),
    "blosc2 lz4hc-7": _blosc(blosc2.Codec.LZ4HC, 7, [blosc2.Filter.NOFILTER]),
    "blosc2 lz4hc-9": _blosc(blosc2.Codec.LZ4HC, 9, [blosc2.Filter.NOFILTER]),
    "webp lossless": _cv2_codec(".webp", [cv2.IMWRITE_WEBP_QUALITY, 101]),
    "jpeg q95 (lossy)": _cv2_codec(".jpg", [cv2.IMWRITE_JPEG_QUALITY, 95]),
}


def measure(codec: Codec, arrays: list[np.ndarray], exact: bool = True) -> tuple[float, float, float, float]:
    """(mean bytes, mean decode ms, worst PSNR or inf, mean encode ms) over `arrays`."""
    encode, decode = codec
    start = time.perf_counter()
    blobs = [encode(a) for a in arrays]
    encode_ms = (time.perf_counter() - start) / len(arrays) * 1e3
    start = time.perf_counter()
    decoded = [decode(b, a) for b, a in zip(blobs, arrays)]
    ms = (time.perf_counter() - start) / len(arrays) * 1e3
    psnr = float("inf")
    for a, d in zip(arrays, decoded):
        if exact:
            assert np.array_equal(a, d), "not lossless"
        else:
            mse = float(np.mean((a.astype(np.float64) - d) ** 2))
            psnr = min(psnr, 10 * np.log10(255**2 / max(mse, 1e-12)))
    return float(np.mean([len(b) for b in blobs])), ms, psnr, encode_ms


def synthetic(root: Path, seconds: float = 2.0) -> list[Path]:
    from dsecmod.convert import ConvertConfig, convert
    from dsecmod.synth.generate import SynthConfig, synthesize

    for name, light in (("bench_day", "day"), ("bench_night", "night")):
        synthesize(root / "raw", name, SynthConfig(seconds=seconds, seed=5, illumination=light), progress=False)
    convert(
        [root / "raw" / "bench_day", root / "raw" / "bench_night"],
        root / "converted",
        ConvertConfig.load(None),
        progress=False,
    )
    return [root / "converted" / "bench_day", root / "converted" / "bench_night"]


def main(argv: list[str] | None = None) -> list[Row]:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--converted", nargs="*", type=Path, help="converted sequences (default: 2 s day + night)")
    parser.add_argument("--frames", type=int, default=40)
    parser.add_argument("--seconds", type=float, default=2.0, help="length of the synthetic sequences")
    args = parser.parse_args(argv)
    table_rows = []
    with tempfile.TemporaryDirectory() as tmp:
        folders = args.converted or synthetic(Path(tmp), args.seconds)
        for folder in folders:
            seq = ConvertedSequence.open(folder)
            rows = np.linspace(0, seq.n_frames - 1, min(args.frames, seq.n_frames)).astype(int)
            with seq.events() as f:
                windows = [np.stack([f[w][r] for w in seq.window_names]) for r in rows]  # (3, 2, 480, 640)
            rgbs = [seq.rgb(int(r)) for r in rows]
            pngs = [seq.rgb_path(int(r)).read_bytes() for r in rows]
            raw = windows[0].nbytes + rgbs[0].nbytes
            print(
                f"\n{seq.name} ({seq.illumination}, {len(rows)} frames): raw {raw / 1e3:.0f} kB a frame "
                f"(RGB {rgbs[0].nbytes / 1e3:.0f} kB + 3 windows {windows[0].nbytes / 1e3:.0f} kB)"
            )
            print(f"  {'events codec':28s} {'kB/frame':>9s} {'of raw':>7s} {'decode ms':>10s} {'encode ms':>10s}")
            measured = {}
            for name, codec in EVENT_CODECS.items():
                size, ms, _, encode_ms = measure(codec, windows)
                measured[name] = size, ms
                print(f"  {name:28s} {size / 1e3:9.1f} {size / windows[0].nbytes:7.3f} {ms:10.2f} {encode_ms:10.2f}")
            (_, npy_ms), (size, ms) = measured["npy (today)"], measured["blosc2 lz4hc-7"]
            table_rows.append(
                Row(
                    "codecs",
                    f"window bytes, blosc2 LZ4HC-7 vs raw ({seq.illumination})",
                    windows[0].nbytes,
                    size,
                    unit="B",
                )
            )
            table_rows.append(
                Row("codecs", f"window decode, blosc2 LZ4HC-7 vs npy ({seq.illumination})", npy_ms / 1e3, ms / 1e3)
            )
            print(f"  {'RGB codec':28s} {'kB/frame':>9s} {'of raw':>7s} {'decode ms':>10s} {'encode ms':>10s}")
            start = time.perf_counter()
            for png in pngs:
                cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR_RGB)
            png_ms = (time.perf_counter() - start) / len(pngs) * 1e3
            size = float(np.mean([len(p) for p in pngs]))
            print(f"  {'png (the converted file)':28s} {size / 1e3:9.1f} {size / rgbs[0].nbytes:7.3f} {png_ms:10.2f}")
            rgb_measured = {}
            for name, codec in list(RGB_CODECS.items())[1:]:
                lossy = "lossy" in name
                size, ms, psnr, encode_ms = measure(codec, rgbs, exact=not lossy)
                rgb_measured[name] = size, encode_ms
                extra = f"   PSNR >= {psnr:.1f} dB" if lossy else ""
                print(
                    f"  {name:28s} {size / 1e3:9.1f} {size / rgbs[0].nbytes:7.3f} {ms:10.2f} {encode_ms:10.2f}{extra}"
                )
            (size_9, encode_9), (size_7, encode_7) = rgb_measured["blosc2 lz4hc-9"], rgb_measured["blosc2 lz4hc-7"]
            table_rows.append(
                Row("codecs", f"RGB encode, blosc2 LZ4HC-7 vs -9 ({seq.illumination})", encode_9 / 1e3, encode_7 / 1e3)
            )
            table_rows.append(
                Row("codecs", f"RGB bytes, blosc2 LZ4HC-7 vs -9 ({seq.illumination})", size_9, size_7, unit="B")
            )
    return table_rows


if __name__ == "__main__":
    main()
