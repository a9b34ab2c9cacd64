"""The byte codecs of shard members: Blosc2 chunks (the event windows and the default RGB), .npy arrays and
OpenCV-encoded images. Compressed members are Blosc2 chunks (LZ4HC level 7, no filter): the codec that decoded
fastest at a tenth of the raw bytes (tools/bench/bench_codecs.py)."""

from __future__ import annotations

import io
import math
from functools import lru_cache

import blosc2
import cv2
import numpy as np
from numpy.typing import DTypeLike

# Blosc2 parameters (bench_codecs.py): LZ4HC-7 decodes the three windows of a frame in 0.3-0.45 ms. Bit shuffle
# (session 8's choice) saved 0-16 % of their bytes but doubled their decode time, the loader's cost; level 9 saves
# another 4-8 % but encodes 3x slower (110 ms a frame). The RGB too: level 9 saved 2-3 % of its bytes, decoded no
# faster and took twice level 7's encode time, most of an export's time (bench_codecs.py, session 14)
_EVENTS_CODEC = {"codec": blosc2.Codec.LZ4HC, "clevel": 7, "filters": [blosc2.Filter.NOFILTER], "typesize": 1}
_RGB_CODEC = _EVENTS_CODEC


def events_bytes(tensor: np.ndarray) -> bytes:
    """An `events_<window>.blosc2` member: one frame's window tensor as a Blosc2 chunk."""
    data: bytes = blosc2.compress2(np.ascontiguousarray(tensor), **_EVENTS_CODEC, nthreads=1)
    return data


def rgb_blosc2_bytes(rgb: np.ndarray) -> bytes:
    """An `rgb.blosc2` member: the (480, 640, 3) uint8 RGB pixels as a Blosc2 chunk."""
    data: bytes = blosc2.compress2(np.ascontiguousarray(rgb), **_RGB_CODEC, nthreads=1)
    return data


def decode_blosc2(data: bytes | memoryview, out: np.ndarray) -> None:
    """Decode a Blosc2 chunk into `out`, which must have exactly its bytes (else a ValueError)."""
    size = blosc2.get_cbuffer_sizes(data)[0]
    if size != out.nbytes:
        raise ValueError(f"a Blosc2 member of {size} bytes, not {out.nbytes}")
    blosc2.decompress2(data, dst=out, nthreads=1)  # one thread: a loader's workers are the parallelism (Blosc2's
    # default, a thread per core in every worker, oversubscribes the cores: ~15 % of bench_loader's 2-worker rate)


def npy_size(shape: tuple[int, ...] | list[int], dtype: DTypeLike) -> int:
    """Bytes of `npy_bytes` for an array of this shape and dtype: the data and the 128-byte version 1.0 header
    (numpy pads it to 64-byte alignment; 128 for the shapes written here)."""
    return int(np.prod(shape)) * np.dtype(dtype).itemsize + 128


def npy_bytes(array: np.ndarray) -> bytes:
    """A .npy member: version 1.0, C order, no pickles."""
    buffer = io.BytesIO()
    np.lib.format.write_array(buffer, np.ascontiguousarray(array), version=(1, 0), allow_pickle=False)
    return buffer.getvalue()


@lru_cache(maxsize=64)
def npy_header(header: bytes) -> tuple[tuple[int, ...], bool, np.dtype]:
    """(shape, fortran order, dtype) of a .npy header (magic to the end of its dict). Cached: the members of a
    split share a few headers, and numpy parses each with `ast.literal_eval`."""
    stream = io.BytesIO(header)
    version = np.lib.format.read_magic(stream)
    read = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
    shape, fortran, dtype = read(stream)
    if dtype.hasobject:
        raise ValueError("a .npy member holds Python objects")
    return shape, fortran, dtype


def read_npy(data: bytes | memoryview) -> np.ndarray:
    """A .npy file's array over its bytes, without a copy (read-only)."""
    length_bytes = 2 if data[6] == 1 else 4  # the format's major version: 1 has a 2-byte header length, 2 and 3 four
    start = 8 + length_bytes + int.from_bytes(data[8 : 8 + length_bytes], "little")
    shape, fortran, dtype = npy_header(bytes(data[:start]))
    array = np.frombuffer(data, dtype, math.prod(shape), start)
    return array.reshape(shape[::-1]).T if fortran else array.reshape(shape)


def decode_image_member(data: bytes | memoryview) -> np.ndarray:
    """An image member (PNG or JPEG bytes) decoded to (H, W, 3) uint8 RGB; a ValueError if it is not an image."""
    rgb = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR_RGB)  # the decoder writes RGB itself
    if rgb is None:
        raise ValueError("an image member is not a decodable image")
    return rgb


def jpeg_bytes(bgr: np.ndarray, quality: int) -> bytes | None:
    """JPEG bytes of a BGR uint8 image at `quality`, None where OpenCV cannot encode it."""
    ok, data = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, quality])
    return data.tobytes() if ok else None
