"""`tar_members` against `tarfile` on what export writes and on what other tools write (GNU long names, pax
headers, directories), and its errors for cut and damaged archives."""

from __future__ import annotations

import io
import tarfile
from pathlib import Path

import pytest

from dsecmod.errors import DsecmodError
from dsecmod.shardformat.reader import iter_frames
from dsecmod.shardformat.tar import BLOCK, tar_members

LONG = "sequence_with_a_rather_long_name_" * 4 + "/000001.rgb.png"  # 150 characters: past ustar's 100


def archive(fmt: int, members: list[tuple[str, bytes | None]]) -> bytes:
    """A tar in format `fmt` of files (None: a directory), as tarfile writes it."""
    out = io.BytesIO()
    with tarfile.open(fileobj=out, mode="w", format=fmt) as tar:
        for name, data in members:
            info = tarfile.TarInfo(name)
            if data is None:
                info.type = tarfile.DIRTYPE
                tar.addfile(info)
            else:
                info.size = len(data)
                tar.addfile(info, io.BytesIO(data))
    return out.getvalue()


def members_by_tarfile(data: bytes) -> list[tuple[str, int, int]]:
    with tarfile.open(fileobj=io.BytesIO(data)) as tar:
        return [(m.name, m.offset_data, m.size) for m in tar if m.isfile()]


MEMBERS = [
    ("seq", None),
    ("seq/000000.meta.json", b"{}"),
    (LONG, b"x" * 1000),
    ("seq/000001.events.npy", b""),
    ("seq/ünïcode.json", b"[1]"),
    ("seq/000002.big", bytes(3 * BLOCK + 1)),
]


@pytest.mark.parametrize("fmt", [tarfile.GNU_FORMAT, tarfile.PAX_FORMAT])
def test_members_as_tarfile_reads_them(fmt: int) -> None:
    data = archive(fmt, MEMBERS)
    found = list(tar_members(data))
    assert found == members_by_tarfile(data)
    assert [name for name, _, _ in found] == [n for n, d in MEMBERS if d is not None]
    assert [data[start : start + size] for _, start, size in found] == [d for _, d in MEMBERS if d is not None]


def test_ustar_prefix_names() -> None:
    name = "a" * 120 + "/b.json"  # fits ustar's prefix + name fields
    data = archive(tarfile.USTAR_FORMAT, [(name, b"1")])
    assert list(tar_members(data)) == members_by_tarfile(data) == [(name, BLOCK, 1)]


def test_cut_and_damaged_archives(tmp_path: Path) -> None:
    data = archive(tarfile.USTAR_FORMAT, [("k.a", b"1" * 700), ("k.b", b"2")])
    with pytest.raises(EOFError, match="past the end of the file"):
        list(tar_members(data[: BLOCK + 100]))
    with pytest.raises(EOFError, match="without the end-of-archive blocks"):
        list(tar_members(data[: 3 * BLOCK]))  # cut right after the first member
    with pytest.raises(EOFError, match="without the end-of-archive blocks"):
        list(tar_members(data[: 5 * BLOCK]))  # one zero block only
    damaged = bytearray(data)
    damaged[3 * BLOCK + 10] ^= 1  # the second header's name
    with pytest.raises(ValueError, match=f"bad header checksum at byte {3 * BLOCK}"):
        list(tar_members(bytes(damaged)))
    path = tmp_path / "damaged.tar"
    path.write_bytes(bytes(damaged))
    with pytest.raises(DsecmodError, match="damaged.tar: shard is damaged or truncated .*bad header checksum"):
        list(iter_frames(path))
    path.write_bytes(b"")
    with pytest.raises(DsecmodError, match="shard is damaged or truncated"):
        list(iter_frames(path))
