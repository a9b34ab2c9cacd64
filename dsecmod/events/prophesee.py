"""Read Prophesee EVT 2.0 `.raw` recordings, the format of DSEC's sensor family (Gen3, 640x480).

Real Gen3 recordings are the reference the synthetic event streams are compared against; this small vectorised
decoder reads them without the Metavision SDK.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from dsecmod.errors import DsecmodError
from dsecmod.events.record import Events

DEFAULT_SENSOR_SIZE: tuple[int, int] = (640, 480)
"""(width, height) of a Gen3 sensor, used when the header names no geometry."""

_CD_OFF = 0x0
_CD_ON = 0x1
_EVT_TIME_HIGH = 0x8
_FIX = "pass a Prophesee EVT 2.0 .raw file as Metavision records it (ASCII '%' header, then 32-bit words)"


def read_evt2(path: str | Path) -> tuple[Events, tuple[int, int]]:
    """Decode an EVT 2.0 file into `Events` and the sensor's (width, height).

    A header without an 'evt' or 'format' line is taken to be EVT 2.0, as the caller asked. CD events before
    the first EVT_TIME_HIGH word have no full timestamp and are dropped; trigger, OTHERS and CONTINUED words are
    ignored.
    """
    path = Path(path)
    if not path.is_file():
        raise DsecmodError("no such EVT 2.0 file", path, "check the path of the .raw recording")
    data = path.read_bytes()
    header_end, sensor_size = _parse_header(data, path)
    payload = memoryview(data)[header_end:]
    if len(payload) % 4:
        raise DsecmodError(
            f"event data is {len(payload)} bytes, not a whole number of 32-bit words (truncated file?)", path, _FIX
        )
    return _decode_words(np.frombuffer(payload, dtype="<u4")), sensor_size


def _parse_header(data: bytes, path: Path) -> tuple[int, tuple[int, int]]:
    """Return where the '%' header ends and the sensor size it declares; reject files that are not EVT 2.0.

    The header ends at '% end', at the first line not starting with '%', or at a '%' line that is not printable
    ASCII: that is a data word whose low byte happens to be 0x25.
    """
    if not data.startswith(b"%"):
        raise DsecmodError("no '%' header line, so this is not a Prophesee .raw file", path, _FIX)
    pos = 0
    width, height = DEFAULT_SENSOR_SIZE
    while data.startswith(b"%", pos):
        newline = data.find(b"\n", pos)
        end = len(data) if newline < 0 else newline + 1
        raw = data[pos:end].rstrip(b"\r\n")
        if not (raw.isascii() and raw.decode("ascii").isprintable()):
            break
        pos = end
        key, _, value = raw.decode("ascii")[1:].strip().partition(" ")
        value = value.strip()
        if key == "end":
            break
        if key == "evt" and value not in ("2", "2.0"):
            raise DsecmodError(f"header says 'evt {value}', not EVT 2.0", path, _FIX)
        if key == "format":
            name, *fields = value.split(";")
            if name.strip().upper() != "EVT2":
                raise DsecmodError(f"header says format {name.strip()}, not EVT2", path, _FIX)
            options = {k.strip(): v.strip() for k, _, v in (field.partition("=") for field in fields)}
            width = _header_int(options.get("width", str(width)), path)
            height = _header_int(options.get("height", str(height)), path)
        if key == "geometry":
            match = re.fullmatch(r"(\d+)x(\d+)", value)
            if match is None:
                raise DsecmodError(f"header geometry '{value}' is not WIDTHxHEIGHT", path, _FIX)
            width, height = int(match[1]), int(match[2])
    return pos, (width, height)


def _header_int(text: str, path: Path) -> int:
    """Parse a sensor dimension from the format line, as a user error when it is not a whole number."""
    if not text.isdigit():
        raise DsecmodError(f"header format line gives sensor size '{text}', not a whole number", path, _FIX)
    return int(text)


def _decode_words(words: np.ndarray) -> Events:
    """Turn EVT 2.0 words into events: each CD word takes the most recent TIME_HIGH word before it."""
    kind = words >> 28
    index = np.arange(len(words), dtype=np.int64)
    last_time_high = np.maximum.accumulate(np.where(kind == _EVT_TIME_HIGH, index, -1))
    cd = ((kind == _CD_OFF) | (kind == _CD_ON)) & (last_time_high >= 0)
    cd_words = words[cd]
    time_high = (words[last_time_high[cd]] & 0x0FFFFFFF).astype(np.int64)
    return Events(
        x=((cd_words >> 11) & 0x7FF).astype(np.uint16),
        y=(cd_words & 0x7FF).astype(np.uint16),
        p=(cd_words >> 28).astype(np.uint8),
        t=(time_high << 6) | ((cd_words >> 22) & 0x3F).astype(np.int64),
    )
