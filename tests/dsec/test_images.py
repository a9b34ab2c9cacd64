"""The PNG writer: lossless for every decoder, a well-formed file, clear errors for what is not RGB."""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import cv2
import numpy as np
import pytest

from dsecmod.dsec.images import encode_png, read_bgr, read_rgb, write_bgr_png, write_dsec_png, write_rgb_png
from dsecmod.errors import DsecmodError


def images() -> list[np.ndarray]:
    rng = np.random.default_rng(0)
    ramp = np.broadcast_to(np.arange(640, dtype=np.uint8)[None, :, None], (480, 640, 3))
    return [
        rng.integers(0, 256, (480, 640, 3), dtype=np.uint8),  # incompressible
        np.ascontiguousarray(ramp),  # every UP difference 0
        np.zeros((1, 1, 3), np.uint8),
        rng.integers(0, 256, (7, 13, 3), dtype=np.uint8),
        rng.integers(0, 256, (300, 400, 3), dtype=np.uint8)[::2, ::3],
    ]  # a strided view


@pytest.mark.parametrize("index", range(5))
def test_png_is_lossless_and_well_formed(index: int) -> None:
    rgb = images()[index]
    data = encode_png(rgb)
    assert np.array_equal(
        cv2.cvtColor(cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB), rgb
    )
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    offset, kinds = 8, []
    while offset < len(data):  # every chunk's CRC, as a strict reader checks it
        (length,), kind = struct.unpack(">I", data[offset : offset + 4]), data[offset + 4 : offset + 8]
        body = data[offset + 8 : offset + 8 + length]
        assert struct.unpack(">I", data[offset + 8 + length : offset + 12 + length])[0] == zlib.crc32(kind + body)
        kinds.append(kind)
        offset += 12 + length
    assert kinds == [b"IHDR", b"IDAT", b"IEND"]
    assert struct.unpack(">II", data[16:24]) == (rgb.shape[1], rgb.shape[0])


def test_pillow_reads_it_too() -> None:
    pil = pytest.importorskip("PIL.Image")
    import io

    rgb = images()[0]
    assert np.array_equal(np.asarray(pil.open(io.BytesIO(encode_png(rgb)))), rgb)


def test_written_files_read_back(tmp_path: Path) -> None:
    rgb = images()[3]
    write_rgb_png(tmp_path / "rgb.png", rgb)
    write_bgr_png(tmp_path / "bgr.png", rgb[..., ::-1])
    assert np.array_equal(read_rgb(tmp_path / "rgb.png"), rgb)
    assert np.array_equal(read_bgr(tmp_path / "bgr.png"), rgb[..., ::-1])
    assert (tmp_path / "rgb.png").read_bytes() == (tmp_path / "bgr.png").read_bytes()


@pytest.mark.parametrize(
    "bad", [np.zeros((4, 4), np.uint8), np.zeros((4, 4, 4), np.uint8), np.zeros((4, 4, 3), np.uint16)]
)
def test_not_rgb_is_a_clear_error(bad: np.ndarray, tmp_path: Path) -> None:
    with pytest.raises(DsecmodError, match="not \\(H, W, 3\\) uint8"):
        write_rgb_png(tmp_path / "x.png", bad)
    assert not (tmp_path / "x.png").exists()


def test_dsec_png_reproduces_a_real_frame_byte_for_byte(realdata: Path, tmp_path: Path) -> None:
    real = realdata / "dsec/interlaken_00_c/images_left_rectified_000000.png"
    write_dsec_png(tmp_path / "again.png", read_rgb(real))
    assert (tmp_path / "again.png").read_bytes() == real.read_bytes()
