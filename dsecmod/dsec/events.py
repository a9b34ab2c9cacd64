"""DSEC `events.h5`: windowed reading that touches only the bytes a window needs, and an exact writer.

Layout (see docs/dsec-format.md): `events/{x,y,p,t}` (uint16, uint16, uint8, uint32 microseconds relative to
`t_offset`), `ms_to_idx` (uint64, `ms_to_idx[m]` = index of the first event with `t >= 1000*m`, length
`floor(t_last/1000) + 1`) and `t_offset` (int64, shape () or (1,), absent in old files = 0).
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path
from types import TracebackType
from typing import TypedDict, Unpack

import h5py
import numpy as np

from dsecmod.dsec.h5 import DEFAULT_CHUNK_CACHE_BYTES, blosc_zstd, open_h5, reading
from dsecmod.errors import DsecmodError
from dsecmod.events.record import Events
from dsecmod.jit import njit

EVENT_FIELDS = ("x", "y", "p", "t")
EVENT_DTYPES = {"x": np.uint16, "y": np.uint16, "p": np.uint8, "t": np.uint32}
DEFAULT_CHUNK_EVENTS = 65_536
REDOWNLOAD_FIX = "the file is damaged or was not written by a DSEC tool; download or regenerate it"


class EventStream:
    """Read-only view of one DSEC events.h5; nothing is read until a window or chunk asks for it.

    `window(t0_us, t1_us)` returns the events with absolute time in [t0, t1): `ms_to_idx` bounds the index range
    conservatively, a binary search on `t` inside that range refines it, and only that range is decoded. With a
    `sensor` (width, height) every window is checked to lie on it (a damaged chunk decodes to any coordinates, which
    would index lookup tables out of bounds): one vectorised max per window.
    """

    def __init__(
        self, path: str | Path, cache_bytes: int = DEFAULT_CHUNK_CACHE_BYTES, sensor: tuple[int, int] | None = None
    ) -> None:
        self.path = Path(path)
        self.sensor = sensor
        self._file = open_h5(self.path, "events file", cache_bytes)
        try:
            self._datasets = self._open_datasets()
            self.t_offset = _read_t_offset(self._file, self.path)
            self.n_events = len(self._datasets["t"])
            self._ms_to_idx_ds = self._file["ms_to_idx"]
        except BaseException:
            self._file.close()
            raise
        self._ms_to_idx: np.ndarray | None = None
        self._t_first: int | None = None
        self._t_last: int | None = None

    def _open_datasets(self) -> dict[str, h5py.Dataset]:
        for name in [f"events/{f}" for f in EVENT_FIELDS] + ["ms_to_idx"]:
            if name not in self._file or not isinstance(self._file[name], h5py.Dataset):
                raise DsecmodError(f"events file has no dataset '{name}'", self.path, REDOWNLOAD_FIX)
        datasets = {f: self._file[f"events/{f}"] for f in EVENT_FIELDS}
        lengths = {f: len(d) for f, d in datasets.items()}
        if len(set(lengths.values())) != 1:
            counts = ", ".join(f"{f}={n}" for f, n in lengths.items())
            raise DsecmodError(f"event count mismatch between datasets ({counts})", self.path, REDOWNLOAD_FIX)
        for f, d in datasets.items():
            if not np.issubdtype(d.dtype, np.integer):
                raise DsecmodError(
                    f"dataset events/{f} has dtype {d.dtype}, expected integers", self.path, REDOWNLOAD_FIX
                )
        return datasets

    # --- metadata, read without touching the events -------------------------------------------------------

    @property
    def t_first_us(self) -> int:
        """Absolute time of the first event (reads one element)."""
        if self._t_first is None:
            self._t_first = self._read_t_at(0)
        return self._t_first

    @property
    def t_last_us(self) -> int:
        """Absolute time of the last event (reads one element)."""
        if self._t_last is None:
            self._t_last = self._read_t_at(self.n_events - 1)
        return self._t_last

    @property
    def duration_us(self) -> int:
        return self.t_last_us - self.t_first_us if self.n_events else 0

    def _read_t_at(self, index: int) -> int:
        if not self.n_events:
            raise DsecmodError("events file holds no events", self.path, REDOWNLOAD_FIX)
        with reading(self.path, "events file"):
            return int(self._datasets["t"][index]) + self.t_offset

    @property
    def ms_to_idx(self) -> np.ndarray:
        """The millisecond index (int64 copy), loaded once and checked against the events' time span."""
        if self._ms_to_idx is None:
            with reading(self.path, "events file"):
                ms = self._ms_to_idx_ds[()].astype(np.int64)
            if self.n_events:
                expected = (self.t_last_us - self.t_offset) // 1000 + 1
                if len(ms) != expected:
                    raise DsecmodError(
                        f"ms_to_idx has {len(ms)} entries but the last event (t={self.t_last_us - self.t_offset} us) "
                        f"needs floor(t_last/1000)+1 = {expected}",
                        self.path,
                        REDOWNLOAD_FIX,
                    )
                if ms[0] != 0 or np.any(np.diff(ms) < 0) or ms[-1] > self.n_events:
                    raise DsecmodError(
                        "ms_to_idx is not a non-decreasing index starting at 0", self.path, REDOWNLOAD_FIX
                    )
            self._ms_to_idx = ms
        return self._ms_to_idx

    # --- reading --------------------------------------------------------------------------------------------

    def index_range(self, t0_us: int, t1_us: int) -> tuple[int, int]:
        """Exact index range [lo, hi) of the events with absolute time in [t0_us, t1_us): only the two `ms_to_idx`
        buckets at its ends are read."""
        if t1_us <= t0_us or not self.n_events:
            return 0, 0
        lo = self._first_at_or_after(int(t0_us) - self.t_offset)
        return lo, max(lo, self._first_at_or_after(int(t1_us) - self.t_offset))

    def _first_at_or_after(self, rel_us: int) -> int:
        """Index of the first event with relative t >= rel_us: `ms_to_idx` names the 1 ms bucket holding it, and a
        binary search inside that bucket alone finds it (a few thousand events, in chunks the window needs anyway)."""
        ms = self.ms_to_idx
        if rel_us <= 0:
            return 0
        m = rel_us // 1000
        if m >= len(ms):
            return self.n_events
        lo = int(ms[m])
        hi = int(ms[m + 1]) if m + 1 < len(ms) else self.n_events
        if hi <= lo:
            return lo
        with reading(self.path, "events file"):
            bucket = self._datasets["t"][lo:hi]
        return lo + int(np.searchsorted(bucket, rel_us, "left"))

    def _refine(self, t0_us: int, t1_us: int) -> tuple[int, int, np.ndarray]:
        """Exact index range and absolute int64 t of the events in [t0_us, t1_us) (t checked non-decreasing)."""
        lo, hi = self.index_range(t0_us, t1_us)
        if hi <= lo:
            return lo, lo, np.empty(0, np.int64)
        t = np.empty(hi - lo, np.int64)
        stored = self._datasets["t"]
        with reading(self.path, "events file"):
            if stored.dtype == np.uint32:  # DSEC's: decoded into the back half of t's own buffer, widened in place
                t_rel = t.view(np.uint32)[hi - lo :]
                stored.read_direct(t_rel, np.s_[lo:hi])
            else:
                t_rel = stored[lo:hi]
        if _absolute_times(t_rel, self.t_offset, t) >= 0:
            raise DsecmodError(
                f"event timestamps decrease between indices {lo} and {hi}; t must be non-decreasing",
                self.path,
                REDOWNLOAD_FIX,
            )
        return lo, hi, t

    def window(self, t0_us: int, t1_us: int) -> Events:
        """Events with absolute time in [t0_us, t1_us); t in the result is absolute int64."""
        lo, hi, t = self._refine(t0_us, t1_us)
        if hi <= lo:
            return Events.empty()
        with reading(self.path, "events file"):
            x = self._datasets["x"][lo:hi]
            y = self._datasets["y"][lo:hi]
            p = self._datasets["p"][lo:hi]
        if self.sensor is not None:
            self._check_on_sensor(x, y, lo, hi, self.sensor)
        return Events(x=x, y=y, p=p, t=t)

    def _check_on_sensor(self, x: np.ndarray, y: np.ndarray, lo: int, hi: int, sensor: tuple[int, int]) -> None:
        width, height = sensor
        x_max, y_max = int(x.max()), int(y.max())
        if x_max >= width or y_max >= height:
            raise DsecmodError(
                f"events {lo}..{hi} lie outside the {width}x{height} sensor (x up to {x_max}, y up to {y_max})",
                self.path,
                REDOWNLOAD_FIX,
            )

    def read_range(self, lo: int, hi: int) -> Events:
        """Events by index range [lo, hi), clipped to the file."""
        lo, hi = max(0, lo), min(self.n_events, hi)
        if hi <= lo:
            return Events.empty()
        with reading(self.path, "events file"):
            x, y, p, t = (self._datasets[f][lo:hi] for f in EVENT_FIELDS)
        return Events(x=x, y=y, p=p, t=t.astype(np.int64) + self.t_offset)

    def read_points_t(self, indices: np.ndarray) -> np.ndarray:
        """Relative t at sorted, unique event indices, in one point read (for spot checks)."""
        with reading(self.path, "events file"):
            t: np.ndarray = self._datasets["t"][np.asarray(indices, np.int64)].astype(np.int64)
        return t

    def iter_windows(
        self, duration_us: int, t_start_us: int | None = None, t_end_us: int | None = None
    ) -> Iterator[tuple[int, Events]]:
        """Consecutive windows [t, t + duration) from t_start (default: first event) to t_end (default: past the
        last event); yields (window start, events). Memory is bounded by one window."""
        if duration_us <= 0:
            raise ValueError("duration_us must be positive")
        if not self.n_events:
            return
        t = self.t_first_us if t_start_us is None else int(t_start_us)
        end = self.t_last_us + 1 if t_end_us is None else int(t_end_us)
        while t < end:
            yield t, self.window(t, min(t + duration_us, end))
            t += duration_us

    def iter_chunks(self, n_events: int = 10 * DEFAULT_CHUNK_EVENTS) -> Iterator[Events]:
        """The whole file in fixed-size chunks of `n_events` (the last one shorter), memory bounded by one chunk."""
        if n_events <= 0:
            raise ValueError("n_events must be positive")
        for lo in range(0, self.n_events, n_events):
            yield self.read_range(lo, lo + n_events)

    # --- lifetime -------------------------------------------------------------------------------------------

    def close(self) -> None:
        self._file.close()

    def __enter__(self) -> EventStream:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"EventStream({str(self.path)!r}, n_events={self.n_events}, t_offset={self.t_offset})"


@njit()
def _absolute_times(t_rel: np.ndarray, offset: int, out: np.ndarray) -> int:  # pragma: no cover - compiled
    """out = t_rel + offset as int64 and the order check in one pass (a window's t is read once and touched once):
    the index of the first decrease, or -1. t_rel may be the uint32 view of out's back half (`_refine`: no second
    array to allocate and fault in): element i is read before out[i] is written, and out[i] (bytes 8i..8i+7) ends
    before t_rel[i + 1] (bytes 4n + 4i + 4..) begins, so a forward pass never overwrites a value it has yet to read."""
    first_decrease = -1
    previous = t_rel[0] if len(t_rel) else 0
    for i in range(len(t_rel)):
        value = t_rel[i]
        if value < previous and first_decrease < 0:
            first_decrease = i
        previous = value
        out[i] = np.int64(value) + offset
    return first_decrease


def _read_t_offset(file: h5py.File, path: Path) -> int:
    if "t_offset" not in file:
        return 0
    value = np.asarray(file["t_offset"][()])
    if value.size != 1 or not np.issubdtype(value.dtype, np.integer):
        raise DsecmodError(
            f"t_offset has shape {value.shape} and dtype {value.dtype}, expected one integer", path, REDOWNLOAD_FIX
        )
    return int(value.reshape(()))


def ms_to_idx_for(t_rel: np.ndarray) -> np.ndarray:
    """DSEC's millisecond index for relative, non-decreasing timestamps: first index with t >= 1000*m."""
    if t_rel.size == 0:
        return np.zeros(0, np.uint64)
    bounds = np.arange(int(t_rel[-1]) // 1000 + 1, dtype=np.int64) * 1000
    return np.searchsorted(t_rel, bounds, "left").astype(np.uint64)


class EventWriter:
    """Streams events into a DSEC-format events.h5, atomically.

    Events are appended in time order (absolute int64 t); they go to `<path>.tmp`, which becomes `path` only when
    the writer closes without error, so an interrupted write never leaves a file that looks finished.
    """

    def __init__(
        self,
        path: str | Path,
        t_offset: int,
        chunk_events: int = DEFAULT_CHUNK_EVENTS,
        clevel: int = 1,
        t_offset_shape: tuple[int, ...] = (),
    ) -> None:
        self.path = Path(path)
        self.t_offset = int(t_offset)
        self._tmp = self.path.with_name(self.path.name + ".tmp")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = h5py.File(self._tmp, "w")
        compression = blosc_zstd(clevel)
        group = self._file.create_group("events")
        self._datasets = {
            f: group.create_dataset(f, shape=(0,), maxshape=(None,), dtype=dtype, chunks=(chunk_events,), **compression)
            for f, dtype in EVENT_DTYPES.items()
        }
        self._t_offset_shape = t_offset_shape
        self._buffer: list[Events] = []
        self._buffered = 0
        self._flush_at = 16 * chunk_events
        self._written = 0
        self._last_t = self.t_offset
        self._ms_parts: list[np.ndarray] = []
        self._next_ms = 0

    def append(self, events: Events) -> None:
        if not len(events):
            return
        t = events.t
        if t[0] < self._last_t or np.any(t[1:] < t[:-1]):
            raise ValueError("events must be appended in non-decreasing time order, at or after t_offset")
        if int(t[-1]) - self.t_offset >= 2**32:
            raise ValueError("relative timestamps overflow uint32 (more than 71 minutes after t_offset)")
        self._last_t = int(t[-1])
        self._buffer.append(events)
        self._buffered += len(events)
        if self._buffered >= self._flush_at:
            self._flush()

    def _flush(self) -> None:
        if not self._buffer:
            return
        batch = Events.concatenate(self._buffer)
        self._buffer, self._buffered = [], 0
        t_rel = batch.t - self.t_offset
        n = len(batch)
        lo, hi = self._written, self._written + n
        for f, ds in self._datasets.items():
            ds.resize((hi,))
            values = t_rel if f == "t" else getattr(batch, f)
            ds[lo:hi] = values.astype(EVENT_DTYPES[f], copy=False)
        last_ms = int(t_rel[-1]) // 1000
        if last_ms >= self._next_ms:
            bounds = np.arange(self._next_ms, last_ms + 1, dtype=np.int64) * 1000
            self._ms_parts.append(lo + np.searchsorted(t_rel, bounds, "left"))
            self._next_ms = last_ms + 1
        self._written = hi

    def close(self) -> None:
        self._flush()
        ms = np.concatenate(self._ms_parts) if self._ms_parts else np.zeros(0, np.int64)
        self._file.create_dataset("ms_to_idx", data=ms.astype(np.uint64))
        self._file.create_dataset("t_offset", data=np.full(self._t_offset_shape, self.t_offset, np.int64))
        self._file.close()
        os.replace(self._tmp, self.path)

    def abort(self) -> None:
        self._file.close()
        self._tmp.unlink(missing_ok=True)

    @property
    def n_written(self) -> int:
        return self._written + self._buffered

    def __enter__(self) -> EventWriter:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


class WriterOptions(TypedDict, total=False):
    """`EventWriter`'s optional keywords, which `write_events` passes through."""

    chunk_events: int
    clevel: int
    t_offset_shape: tuple[int, ...]


def write_events(path: str | Path, events: Events, t_offset: int, **writer_options: Unpack[WriterOptions]) -> None:
    """Write a whole `Events` record as a DSEC events.h5 (see `EventWriter` for the options)."""
    with EventWriter(path, t_offset, **writer_options) as writer:
        writer.append(events)
