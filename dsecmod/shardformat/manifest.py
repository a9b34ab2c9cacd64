"""index.json, the manifest of an export, and its one schema (`Manifest`): per split its shards (samples, bytes,
sha256), the config hash, the taxonomy, the source sequences and the sample layout. Written last by `export shards`,
so its presence means the export finished; read by the torch datasets, `export verify` and the baselines.
`load_manifest` and `verify_shards` turn a bad manifest or a damaged shard into an error naming the file."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

from dsecmod.errors import DsecmodError
from dsecmod.files import read_input_bytes, write_bytes_atomic
from dsecmod.protocol import file_sha256
from dsecmod.records import RecordError, record_from_data

MANIFEST = "index.json"
FORMAT = "dsecmod-shards"
FORMAT_VERSION = 2  # 2: each frame stored once, clips assembled when read
EXPORT_FIX = "export again: dsecmod export shards CONVERTED_ROOT --out DIR (a finished export writes index.json last)"


@dataclass(frozen=True)
class ShardRecord:
    """One shard as the manifest lists it (and as writing it reported)."""

    name: str
    samples: int  # clips (what a dataset yields)
    frames: int  # frame samples (what the tar holds)
    bytes: int
    sha256: str


@dataclass(frozen=True)
class SplitRecord:
    """One part of the split: its samples and shards, in order."""

    samples: int
    pattern: str  # the shards' brace pattern, e.g. train-{000000..000003}.tar
    shards: tuple[ShardRecord, ...]


@dataclass(frozen=True)
class SourceRecord:
    """One exported sequence: its part, the conversion it came from and its labels."""

    split: str
    illumination: str | None
    frames: int
    first_frame: int
    samples: int
    convert_run_key: str
    labels_sha256: str


@dataclass(frozen=True)
class TaxonomyRecord:
    """The export's taxonomy: its name and classes."""

    name: str
    classes: tuple[str, ...]  # class ids are positions here


@dataclass(frozen=True)
class Manifest:
    """index.json (docs/export.md), besides its `format` and `format_version`."""

    dsecmod: str  # the version that exported
    config_hash: str
    run_key: str  # config hash + each source's conversion run key, labels sha256 and part
    config: dict[str, Any]  # the export options (ShardOptions, windows filled in)
    sample: dict[str, Any]  # the sample layout, for readers without dsecmod
    taxonomy: TaxonomyRecord
    sources: dict[str, SourceRecord]
    unlabelled: tuple[str, ...]
    splits: dict[str, SplitRecord]


REQUIRED = ("format", "format_version", *(f.name for f in fields(Manifest)))


@dataclass(frozen=True)
class ShardEntry:
    """One shard as the manifest lists it, with its path in the export folder."""

    split: str
    path: Path
    samples: int
    bytes: int
    sha256: str


def write_manifest(out: Path, manifest: Manifest) -> None:
    """Write `out`/index.json atomically: the format, its version and the manifest, indented, keys sorted."""
    content = {"format": FORMAT, "format_version": FORMAT_VERSION, **asdict(manifest)}
    write_bytes_atomic(out / MANIFEST, (json.dumps(content, indent=1, sort_keys=True) + "\n").encode())


def load_manifest(out: str | Path) -> Manifest:
    """The manifest of export folder `out`, checked for its keys, format version and value types."""
    path = Path(out) / MANIFEST
    try:
        data = json.loads(read_input_bytes(path, EXPORT_FIX))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise DsecmodError(f"manifest is not valid JSON ({exc})", path, EXPORT_FIX) from None
    if not isinstance(data, dict) or any(k not in data for k in REQUIRED):
        keys = sorted(data) if isinstance(data, dict) else type(data).__name__
        raise DsecmodError(f"manifest holds {keys}, expected the keys {', '.join(REQUIRED)}", path, EXPORT_FIX)
    if data["format"] != FORMAT or data["format_version"] != FORMAT_VERSION:
        raise DsecmodError(
            f"manifest is {data['format']} version {data['format_version']}, this dsecmod "
            f"reads {FORMAT} version {FORMAT_VERSION}",
            path,
            EXPORT_FIX,
        )
    try:
        return record_from_data(Manifest, {k: data[k] for k in REQUIRED[2:]})
    except RecordError as exc:
        raise DsecmodError(f"manifest is malformed: {exc}", path, EXPORT_FIX) from None


def shard_entries(out: str | Path, manifest: Manifest) -> list[ShardEntry]:
    """Every shard the manifest lists, in split and shard order."""
    return [
        ShardEntry(split, Path(out) / s.name, s.samples, s.bytes, s.sha256)
        for split, part in manifest.splits.items()
        for s in part.shards
    ]


def check_shard(entry: ShardEntry, full: bool = True) -> None:
    """The shard exists with the manifest's size and (when `full`) sha256; else an error naming it."""
    if not entry.path.is_file():
        raise DsecmodError("shard listed in index.json is missing", entry.path, EXPORT_FIX)
    size = entry.path.stat().st_size
    if size != entry.bytes:
        raise DsecmodError(
            f"shard is {size} bytes, index.json says {entry.bytes} (truncated or replaced)", entry.path, EXPORT_FIX
        )
    if full and file_sha256(entry.path) != entry.sha256:
        raise DsecmodError("shard's sha256 differs from index.json's (damaged or replaced)", entry.path, EXPORT_FIX)


def verify_shards(out: str | Path, full: bool = True) -> Manifest:
    """Load the manifest and check every shard it lists; returns the manifest."""
    manifest = load_manifest(out)
    for entry in shard_entries(out, manifest):
        check_shard(entry, full)
    return manifest
