"""Opening DSEC's HDF5 files with the Blosc filter registered and user errors translated.

DSEC compresses events with HDF5 filter 32001 (Blosc, ZSTD codec); h5py can read it only after
`import hdf5plugin`. Every h5 file in dsecmod is opened here, so that a missing filter, a missing or truncated
file becomes one `DsecmodError` that names the file and the fix.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import h5py

from dsecmod.errors import DsecmodError

try:
    import hdf5plugin  # noqa: F401  (registers the Blosc filter 32001 with HDF5 on import)

    HDF5PLUGIN_ERROR: str | None = None
except ImportError as exc:  # reported when a file that needs the filter is read
    HDF5PLUGIN_ERROR = str(exc)

BLOSC_FILTER_ID = 32001
DEFAULT_CHUNK_CACHE_BYTES = 8 * 1024**2  # per dataset: a 2 M-event window's chunks of t; bounded, so memory stays flat
INSTALL_PLUGIN_FIX = "install the HDF5 filter plugins with `pip install hdf5plugin` (dsecmod imports it itself)"


def blosc_zstd(clevel: int = 1, bitshuffle: bool = True) -> dict[str, Any]:
    """h5py dataset keywords for DSEC's compression: Blosc with ZSTD, bit shuffle by default (the DSEC writers'
    choice for events). uint8 tensors compress as well without it and decode twice as fast."""
    if HDF5PLUGIN_ERROR is not None:
        raise DsecmodError(f"cannot write Blosc-compressed HDF5 ({HDF5PLUGIN_ERROR})", fix=INSTALL_PLUGIN_FIX)
    shuffle = hdf5plugin.Blosc.BITSHUFFLE if bitshuffle else hdf5plugin.Blosc.NOSHUFFLE
    return dict(hdf5plugin.Blosc(cname="zstd", clevel=clevel, shuffle=shuffle))


def open_h5(path: str | Path, what: str, cache_bytes: int = DEFAULT_CHUNK_CACHE_BYTES) -> h5py.File:
    """Open `path` read-only with a chunk cache of `cache_bytes`; `what` names the file's role in messages."""
    path = Path(path)
    if not path.is_file():
        raise DsecmodError(f"{what} not found", path, "check the path; a DSEC sequence keeps it under events/left/")
    try:
        return h5py.File(path, "r", rdcc_nbytes=cache_bytes, rdcc_nslots=100_003)
    except OSError as exc:
        raise DsecmodError(
            f"{what} is not a readable HDF5 file ({_first_line(exc)}); it is probably truncated or corrupt",
            path,
            "download or unzip it again and compare its size with the original",
        ) from None


@contextmanager
def reading(path: str | Path, what: str) -> Iterator[None]:
    """Translate HDF5 read errors inside the block (missing filter, damaged chunks) into `DsecmodError`."""
    try:
        yield
    except OSError as exc:
        raise translate_read_error(exc, path, what) from None


REFETCH_FIX = "download or unzip it again"


def translate_read_error(exc: OSError, path: str | Path, what: str, damaged_fix: str = REFETCH_FIX) -> DsecmodError:
    """The DsecmodError for an OSError from reading `path` (`what` names the file): a missing Blosc filter with how to
    install it, else a truncated or corrupt file and `damaged_fix` (fetch it again, or make it again)."""
    message = str(exc).lower()
    damaged = "filter returned failure" in message  # the filter is there: the bytes it was given are not
    if not damaged and ("filter" in message or "plugin" in message):
        return DsecmodError(
            f"{what} needs the Blosc HDF5 filter (id {BLOSC_FILTER_ID}), which is not available"
            + (f" ({HDF5PLUGIN_ERROR})" if HDF5PLUGIN_ERROR else ""),
            path,
            INSTALL_PLUGIN_FIX,
        )
    return DsecmodError(
        f"{what} could not be read ({_first_line(exc)}); the file is probably truncated or corrupt",
        path,
        damaged_fix,
    )


def _first_line(exc: BaseException) -> str:
    return str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
