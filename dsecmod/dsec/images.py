"""DSEC's rectified RGB frames: 8-bit PNG, read with OpenCV and written by `encode_png` (ISA-L deflate), RGB channel
order in memory."""

from __future__ import annotations

import os
import struct
import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np
from isal import isal_zlib

from dsecmod.errors import DsecmodError
from dsecmod.files import read_input_bytes, write_bytes_atomic

IMAGE_FIX = "check the file, or unzip the images again"


def read_bgr(path: str | Path) -> np.ndarray:
    """A BGR uint8 (H, W, 3) image (OpenCV's order) from a PNG or JPEG file; for pipelines that never show it."""
    return decode_image(read_input_bytes(path, IMAGE_FIX), path)


def decode_image(data: bytes, path: str | Path, flags: int = cv2.IMREAD_COLOR) -> np.ndarray:
    """Decode the PNG/JPEG bytes of the file `path` with OpenCV. libpng and libjpeg print their complaint about a
    damaged image on the process's stderr, before dsecmod could say which file it is: it is caught here and becomes
    part of the one `DsecmodError` naming the file."""
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as complaint:
        os.dup2(complaint.fileno(), 2)
        try:
            image = cv2.imdecode(np.frombuffer(data, np.uint8), flags)
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        if image is None:
            complaint.seek(0)
            said = "; ".join(line.strip() for line in complaint.read().decode(errors="replace").splitlines() if line)
            raise DsecmodError(f"image cannot be decoded{f' ({said})' if said else ''}", path, IMAGE_FIX)
    return image


def read_rgb(path: str | Path) -> np.ndarray:
    """An RGB uint8 (H, W, 3) image from a PNG or JPEG file."""
    return cv2.cvtColor(read_bgr(path), cv2.COLOR_BGR2RGB)


def write_bgr_png(path: str | Path, bgr: np.ndarray) -> None:
    """Write a BGR uint8 image (OpenCV's order) as PNG (`encode_png`), atomically."""
    _check_colour(path, bgr)
    write_bytes_atomic(path, encode_png(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)))


def write_rgb_png(path: str | Path, rgb: np.ndarray) -> None:
    """Write an RGB uint8 image as PNG (`encode_png`), atomically."""
    _check_colour(path, rgb)
    write_bytes_atomic(path, encode_png(rgb))


def write_dsec_png(path: str | Path, rgb: np.ndarray) -> None:
    """Write an RGB uint8 image as DSEC wrote its frames, atomically: OpenCV's default PNG settings (zlib level 1,
    run-length matching, the SUB filter) reproduce DSEC's interlaken_00_c frame byte for byte (tested), and so
    decode as slowly as the real files (the synthetic sequences' source images)."""
    _check_colour(path, rgb)
    ok, data = cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    if not ok:
        raise DsecmodError("image could not be encoded", path, "pass an 8-bit 3-channel array")
    write_bytes_atomic(path, data.tobytes())


def _check_colour(path: str | Path, image: np.ndarray) -> None:
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise DsecmodError(
            f"image is {image.shape} {image.dtype}, not (H, W, 3) uint8", path, "pass an 8-bit 3-channel array"
        )


PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
PNG_DEFLATE_LEVEL = 2  # ISA-L's levels run 0..3


def encode_png(rgb: np.ndarray) -> bytes:
    """An (H, W, 3) uint8 RGB image as an 8-bit RGB PNG: every row UP-filtered (the row minus the one above),
    deflated by ISA-L (level 2) in one IDAT chunk: 2.7x (1440x1080) to 3.1x (640x480) faster than OpenCV's fastest
    PNG settings (zlib level 1, Huffman coding only, UP), with 2-5 % fewer bytes, on real DSEC frames
    (bench_png.py). Any PNG decoder reads it."""
    h, w, _ = rgb.shape
    flat = np.ascontiguousarray(rgb).reshape(h, 3 * w)
    rows = np.empty((h, 1 + 3 * w), np.uint8)
    rows[:, 0] = 2  # filter type UP
    rows[0, 1:] = flat[0]  # the row above the first is zero
    np.subtract(flat[1:], flat[:-1], out=rows[1:, 1:])  # modulo 256, as PNG defines it
    header = struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)  # 8 bits, truecolour, deflate, filter set 0, no interlace
    return b"".join(
        (
            PNG_SIGNATURE,
            _chunk(b"IHDR", header),
            _chunk(b"IDAT", isal_zlib.compress(rows, PNG_DEFLATE_LEVEL)),
            _chunk(b"IEND", b""),
        )
    )


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", isal_zlib.crc32(data, isal_zlib.crc32(kind)))


PNG_END = _chunk(b"IEND", b"")  # the last 12 bytes of every whole PNG


def png_dimensions(path: Path, fix: str) -> tuple[int, int]:
    """(width, height) from a PNG's IHDR chunk, without decoding the image; not a PNG is an error with `fix`."""
    with path.open("rb") as f:
        header = f.read(24)
    if len(header) < 24 or header[:8] != PNG_SIGNATURE:
        raise DsecmodError("not a PNG file", path, fix)
    width, height = struct.unpack(">II", header[16:24])
    return width, height


def whole_png_size(path: Path, fix: str) -> int:
    """The size of the whole PNG at `path`, checked cheaply (two short reads, no decode): it starts with the PNG
    signature and ends with the IEND chunk. Missing, cut short or not a PNG is an error naming it, with `fix`."""
    try:
        with path.open("rb") as f:
            head = f.read(len(PNG_SIGNATURE))
            size = f.seek(0, os.SEEK_END)
            f.seek(max(0, size - len(PNG_END)))
            tail = f.read()
    except FileNotFoundError:
        raise DsecmodError("RGB image not found", path, fix) from None
    except OSError as exc:
        raise DsecmodError(f"cannot read file ({exc.strerror or exc})", path, fix) from None
    if head != PNG_SIGNATURE or tail != PNG_END:
        raise DsecmodError("RGB image is not a whole PNG (cut short or damaged)", path, fix)
    return size
