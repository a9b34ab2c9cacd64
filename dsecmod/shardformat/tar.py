"""The members of a tar archive held in memory, read straight from its 512-byte headers: ustar (what `export
shards` writes), GNU long names and pax extended headers (what other tools write when a name is long). Reading a
shard's samples needs only each member's name, offset and size; `tarfile` builds a TarInfo through a buffered
file for each, about 3x the cost of this (~0.2 ms a sample of 8 members in the training loader)."""

from __future__ import annotations

from collections.abc import Iterator

BLOCK = 512
REGULAR = (b"0", b"\0", b"7")  # regular file, the pre-POSIX regular file, contiguous file
BLANK_CHECKSUM = 8 * ord(" ")  # the checksum counts its own 8-byte field as spaces


def tar_members(data: bytes | memoryview) -> Iterator[tuple[str, int, int]]:
    """(name, offset of its data, size) of each regular file, in archive order; other entries (directories,
    links) are skipped. A cut archive is an EOFError (also one cut at a member boundary: a whole archive ends in
    two zero blocks), a damaged header a ValueError; both name the byte."""
    offset, end = 0, len(data)
    long_name: str | None = None  # from a GNU 'L' or a pax 'x' header: the next member's
    pax_size: int | None = None
    while True:
        if offset + BLOCK > end:
            raise EOFError(f"the file ends at byte {end} without the end-of-archive blocks")
        header = bytes(data[offset : offset + BLOCK])
        if header.count(0) == BLOCK:
            if offset + 2 * BLOCK > end:
                raise EOFError(f"the file ends at byte {end} without the end-of-archive blocks")
            return
        if _number(header[148:156], offset) != sum(header) - sum(header[148:156]) + BLANK_CHECKSUM:
            raise ValueError(f"bad header checksum at byte {offset}")
        size = _number(header[124:136], offset) if pax_size is None else pax_size
        start, kind = offset + BLOCK, header[156:157]
        if start + size > end:
            raise EOFError(f"the member at byte {offset} ends at byte {start + size}, past the end of the file")
        if kind == b"L":
            long_name, pax_size = bytes(data[start : start + size]).rstrip(b"\0").decode(), None
        elif kind == b"x":
            long_name, pax_size = _pax(bytes(data[start : start + size]), offset)
        elif kind == b"g":  # global pax defaults: nothing a sample reader needs
            pass
        else:
            if kind in REGULAR:
                yield long_name or _ustar_name(header), start, size
            long_name = pax_size = None
        offset = start + -(-size // BLOCK) * BLOCK


def _number(field: bytes, offset: int) -> int:
    """An octal header field, or GNU's base-256 form (high bit set) for sizes past 8 GB."""
    if field[0] & 0x80:
        return int.from_bytes(field[1:], "big")
    try:
        return int(field.strip(b" \0") or b"0", 8)
    except ValueError:
        raise ValueError(f"bad number {field!r} in the header at byte {offset}") from None


def _ustar_name(header: bytes) -> str:
    name = header[:100].split(b"\0", 1)[0]
    if header[257:262] == b"ustar" and header[345] != 0:
        name = header[345:500].split(b"\0", 1)[0] + b"/" + name
    return name.decode()


def _pax(records: bytes, offset: int) -> tuple[str | None, int | None]:
    """`path` and `size` of a pax extended header ("<length> <key>=<value>\\n" records)."""
    found: dict[bytes, bytes] = {}
    at = 0
    while at < len(records):
        space = records.find(b" ", at)
        if space < 0:
            raise ValueError(f"bad pax header at byte {offset}")
        length = int(records[at:space])
        key, _, value = records[space + 1 : at + length - 1].partition(b"=")
        found[key] = value
        at += length
    size = found.get(b"size")
    return (found[b"path"].decode() if b"path" in found else None), (int(size) if size is not None else None)
