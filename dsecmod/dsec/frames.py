"""DSEC's frame timing: `images/timestamps.txt` and the left camera's `exposure_timestamps.txt`.

`timestamps.txt` holds one int64 microsecond value per line, no header (the mean of the left and right
mid-exposure times). `exposure_timestamps.txt` holds the header `# exposure_start_timestamp_us,
exposure_end_timestamp_us`, then one `start, end` row per frame and no final newline. Both are parsed with numpy's
C reader; a Python pass over the lines runs only to name the line of an error. The writers reproduce DSEC's files
byte for byte.
"""

from __future__ import annotations

import io
import re
from dataclasses import dataclass
from pathlib import Path
from typing import NoReturn

import numpy as np
from numpy.typing import NDArray

from dsecmod.errors import DsecmodError
from dsecmod.files import read_input_bytes, write_bytes_atomic

EXPOSURE_HEADER = "# exposure_start_timestamp_us, exposure_end_timestamp_us"

TIMESTAMPS_FIX = (
    "use the unmodified images/timestamps.txt (or <seq>_image_timestamps.txt) from the DSEC download of this sequence"
)
EXPOSURE_FIX = (
    "use the unmodified images/left/exposure_timestamps.txt (or <seq>_image_exposure_timestamps_left.txt) "
    "from the DSEC download of this sequence"
)

_INTEGER = re.compile(rb"\s*[+-]?[0-9]+\s*")
_BLANK_LINE = re.compile(rb"^[ \t\r\f\v]*$", re.MULTILINE)
_INT64_MIN, _INT64_MAX = int(np.iinfo(np.int64).min), int(np.iinfo(np.int64).max)


@dataclass(frozen=True, eq=False)
class FrameTiming:
    """Per-frame times of one sequence in absolute microseconds (the clock of events and labels).

    timestamps_us: the frame time DSEC assigns each image; exposure_start_us, exposure_end_us: the left
    camera's exposure. eq=False: ndarray fields have no truth value.
    """

    timestamps_us: NDArray[np.int64]
    exposure_start_us: NDArray[np.int64]
    exposure_end_us: NDArray[np.int64]

    def __post_init__(self) -> None:
        for name in ("timestamps_us", "exposure_start_us", "exposure_end_us"):
            if np.ndim(getattr(self, name)) != 1:
                raise ValueError(f"{name} must be one-dimensional, has shape {np.shape(getattr(self, name))}")
        n = len(self.timestamps_us)
        if not (len(self.exposure_start_us) == len(self.exposure_end_us) == n):
            raise ValueError(
                f"frame timing arrays differ in length: timestamps={n} exposure_start={len(self.exposure_start_us)} "
                f"exposure_end={len(self.exposure_end_us)}"
            )

    @property
    def n_frames(self) -> int:
        return len(self.timestamps_us)

    @property
    def exposure_us(self) -> NDArray[np.int64]:
        """Exposure duration of each frame (0.8 to 2.6 ms by day, near 15 ms at night)."""
        return self.exposure_end_us - self.exposure_start_us

    @property
    def interval_us(self) -> np.ndarray:
        """Spacing of consecutive frames (~50 ms at DSEC's 20 Hz), n_frames - 1 values."""
        return np.diff(self.timestamps_us)


def read_timestamps(path: str | Path) -> np.ndarray:
    """Frame timestamps (int64 us, strictly increasing) from a DSEC `timestamps.txt`."""
    table = _Table.read(Path(path), TIMESTAMPS_FIX, header_allowed=False)
    values = table.integers(n_columns=1)[:, 0]
    table.check_increasing(values, "timestamp")
    return values


def read_exposure_timestamps(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """(exposure_start_us, exposure_end_us), int64, from a DSEC `exposure_timestamps.txt`; the header is optional."""
    table = _Table.read(Path(path), EXPOSURE_FIX, header_allowed=True)
    values = table.integers(n_columns=2)
    start, end = values[:, 0], values[:, 1]
    table.check_increasing(start, "exposure start")
    backwards = np.flatnonzero(end < start)
    if backwards.size:
        i = int(backwards[0])
        table.error(f"line {table.line_of(i)}: exposure ends at {end[i]} us, before it starts at {start[i]} us")
    return start, end


def read_frame_timing(timestamps_path: str | Path, exposure_path: str | Path) -> FrameTiming:
    """Frame timestamps and left exposure of one sequence; the two files must describe the same frames."""
    timestamps = read_timestamps(timestamps_path)
    start, end = read_exposure_timestamps(exposure_path)
    if len(timestamps) != len(start):
        raise DsecmodError(
            f"holds {len(timestamps)} frame timestamps but {Path(exposure_path)} holds {len(start)} exposure rows",
            timestamps_path,
            "use the timestamps and the exposure file of the same sequence, both unmodified from the DSEC download",
        )
    return FrameTiming(timestamps_us=timestamps, exposure_start_us=start, exposure_end_us=end)


def write_timestamps(path: str | Path, ts: np.ndarray) -> None:
    """Write `ts` as DSEC's `timestamps.txt`: one integer per line, final newline; atomically."""
    values = _integers(ts, "ts")
    write_bytes_atomic(Path(path), "".join(f"{v}\n" for v in values.tolist()).encode("ascii"))


def write_exposure_timestamps(path: str | Path, start: np.ndarray, end: np.ndarray) -> None:
    """Write DSEC's `exposure_timestamps.txt`: the header, `start, end` rows, no final newline; atomically."""
    start_values, end_values = _integers(start, "start"), _integers(end, "end")
    if len(start_values) != len(end_values):
        raise ValueError(f"start has {len(start_values)} values but end has {len(end_values)}")
    rows = (f"{s}, {e}" for s, e in zip(start_values.tolist(), end_values.tolist()))
    write_bytes_atomic(Path(path), "\n".join([EXPOSURE_HEADER, *rows]).encode("ascii"))


@dataclass(frozen=True)
class _Table:
    """The data lines of one text file (header removed), kept so that an error can name its file and line."""

    path: Path
    fix: str
    body: bytes
    first_line: int

    @classmethod
    def read(cls, path: Path, fix: str, header_allowed: bool) -> _Table:
        data = read_input_bytes(path, fix)
        head, _, rest = data.partition(b"\n")
        has_header = header_allowed and head.lstrip().startswith(b"#")
        # The final newline and blank lines at the end are optional; stripping them leaves one row per line.
        table = cls(path, fix, rest.rstrip(), 2) if has_header else cls(path, fix, data.rstrip(), 1)
        if not table.body:
            table.error("file holds no frames (empty or truncated)")
        blank = _BLANK_LINE.search(table.body)
        if blank:
            row = table.body.count(b"\n", 0, blank.start())
            table.error(f"line {table.line_of(row)} is blank (blank lines may only end the file)")
        return table

    def error(self, problem: str) -> NoReturn:
        raise DsecmodError(problem, self.path, self.fix)

    def integers(self, n_columns: int) -> np.ndarray:
        """The (n, n_columns) int64 table, parsed by numpy's C reader."""
        delimiter = "," if n_columns > 1 else None
        try:
            table = np.loadtxt(io.BytesIO(self.body), dtype=np.int64, delimiter=delimiter, comments=None, ndmin=2)
        except (ValueError, OverflowError) as exc:
            self._raise_bad_line(n_columns, reason=str(exc))
        if table.shape[1] != n_columns:
            self._raise_bad_line(n_columns, reason=f"{table.shape[1]} columns")
        return table

    def _raise_bad_line(self, n_columns: int, reason: str) -> NoReturn:
        """Name the first line numpy rejected: a wrong number of values or a value that is not an integer."""
        expected = "one integer" if n_columns == 1 else f"{n_columns} comma-separated integers"
        for number, line in enumerate(self.body.splitlines(), start=self.first_line):
            fields = line.split(b",") if n_columns > 1 else line.split()
            if len(fields) != n_columns:
                self.error(f"line {number} has {len(fields)} value(s), expected {expected}")
            for field in fields:
                shown = field.strip().decode("utf-8", "replace")
                if not _INTEGER.fullmatch(field):
                    self.error(f"line {number}: {shown!r} is not an integer")
                if not _INT64_MIN <= int(field) <= _INT64_MAX:
                    self.error(f"line {number}: {shown} does not fit in int64")
        self.error(f"cannot parse the file ({reason}); expected {expected} per line")

    def line_of(self, index: int) -> int:
        """1-based file line of the `index`-th data row."""
        return self.first_line + index

    def check_increasing(self, values: np.ndarray, what: str) -> None:
        bad = np.flatnonzero(np.diff(values) <= 0)
        if bad.size:
            i = int(bad[0]) + 1
            self.error(
                f"line {self.line_of(i)}: {what} {values[i]} us is not after the previous {values[i - 1]} us "
                "(times must be strictly increasing)"
            )


def _integers(a: np.ndarray, name: str) -> np.ndarray:
    a = np.asarray(a)
    if a.ndim != 1 or a.dtype.kind not in "iu":
        raise ValueError(f"{name} must be a one-dimensional integer array, got {a.dtype} with shape {a.shape}")
    return a.astype(np.int64, copy=False)
