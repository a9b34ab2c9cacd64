"""The one table of the rgb member's image codecs (`--image-format`): for each its member extension, how the
export encodes a converted frame's PNG, how readers decode the member, and the export's size estimate. Light to
import (the command line builds `--image-format`'s choices from it): a codec imports numpy, OpenCV and Blosc2 when
it first runs."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from dsecmod.errors import DsecmodError
from dsecmod.files import read_input_bytes

if TYPE_CHECKING:
    import numpy as np

RGB_SHAPE = (480, 640, 3)  # of the decoded rgb member: uint8, RGB
JPEG_QUALITY = 95
BLOSC2_RGB_PER_PNG_BYTE = 1.35  # size estimate of a Blosc2 RGB chunk against the converted PNG's size (measured on
# synthetic day and night frames, with margin)


@dataclass(frozen=True)
class ImageCodec:
    """One `--image-format`: the rgb member `rgb.<extension>`, written by `encode` (the member's bytes from a
    converted frame's PNG file), read by `decode` (the member's bytes into a (480, 640, 3) uint8 RGB array), its
    bytes estimated by `estimate` (from the converted PNGs' sizes, for cutting shards before writing them)."""

    name: str
    extension: str
    lossless: bool
    encode: Callable[[Path], bytes]
    decode: Callable[[bytes | memoryview, np.ndarray], None]
    estimate: Callable[[np.ndarray], np.ndarray]


def _encode_blosc2(path: Path) -> bytes:
    from dsecmod.dsec.images import read_rgb
    from dsecmod.shardformat.chunks import rgb_blosc2_bytes

    return rgb_blosc2_bytes(read_rgb(path))


def _encode_png(path: Path) -> bytes:
    return read_input_bytes(path, "convert the sequence again")  # the converted PNG as it is: no decode, no encode


def _encode_jpg(path: Path) -> bytes:
    from dsecmod.dsec.images import read_bgr
    from dsecmod.shardformat.chunks import jpeg_bytes

    data = jpeg_bytes(read_bgr(path), JPEG_QUALITY)
    if data is None:
        raise DsecmodError("image could not be encoded as JPEG", path, "check the converted PNG")
    return data


def _encode_npy(path: Path) -> bytes:
    from dsecmod.dsec.images import read_rgb
    from dsecmod.shardformat.chunks import npy_bytes

    return npy_bytes(read_rgb(path))


def _decode_blosc2(data: bytes | memoryview, out: np.ndarray) -> None:
    from dsecmod.shardformat.chunks import decode_blosc2

    decode_blosc2(data, out)


def _decode_image(data: bytes | memoryview, out: np.ndarray) -> None:
    from dsecmod.shardformat.chunks import decode_image_member

    out[...] = decode_image_member(data)


def _decode_npy(data: bytes | memoryview, out: np.ndarray) -> None:
    from dsecmod.shardformat.chunks import read_npy

    out[...] = read_npy(data)


def _estimate_blosc2(png_sizes: np.ndarray) -> np.ndarray:
    import numpy as np

    estimate: np.ndarray = np.ceil(png_sizes * BLOSC2_RGB_PER_PNG_BYTE)
    return estimate


def _estimate_png(png_sizes: np.ndarray) -> np.ndarray:
    return png_sizes  # exact for png, an upper bound for jpg


def _estimate_npy(png_sizes: np.ndarray) -> np.ndarray:
    import numpy as np

    from dsecmod.shardformat.chunks import npy_size

    return np.full(len(png_sizes), npy_size(RGB_SHAPE, np.uint8))


IMAGE_CODECS: dict[str, ImageCodec] = {  # blosc2 (lossless) is the default
    c.name: c
    for c in (
        ImageCodec("blosc2", "blosc2", True, _encode_blosc2, _decode_blosc2, _estimate_blosc2),
        ImageCodec("png", "png", True, _encode_png, _decode_image, _estimate_png),
        ImageCodec("jpg", "jpg", False, _encode_jpg, _decode_image, _estimate_png),
        ImageCodec("npy", "npy", True, _encode_npy, _decode_npy, _estimate_npy),
    )
}
IMAGE_FORMATS = tuple(IMAGE_CODECS)
DEFAULT_IMAGE_FORMAT = IMAGE_FORMATS[0]


def image_codec(name: str) -> ImageCodec:
    """The codec of `--image-format name`; an unknown name is a DsecmodError listing the formats."""
    try:
        return IMAGE_CODECS[name]
    except KeyError:
        raise DsecmodError(f"unknown image format '{name}'", fix=f"use {', '.join(IMAGE_FORMATS)}") from None
