"""index.json, the manifest of an export: per split its shards (samples, bytes, sha256), the config hash, the
taxonomy, the source sequences and the sample layout. Written last, so its presence means the export finished;
`load_manifest` and `verify_shards` turn a bad manifest or a damaged shard into an error naming the file."""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from dsecmod.errors import DsecmodError
from dsecmod.files import read_input_bytes, write_bytes_atomic

MANIFEST = "index.json"
FORMAT = "dsecmod-shards"
FORMAT_VERSION = 1
REQUIRED = ("format", "format_version", "config_hash", "run_key", "config", "sample", "taxonomy", "sources", "splits")
EXPORT_FIX = "export again: dsecmod export shards CONVERTED_ROOT --out DIR (a finished export writes index.json last)"


@dataclass(frozen=True)
class ShardEntry:
    """One shard as the manifest lists it."""

    split: str
    path: Path
    samples: int
    bytes: int
    sha256: str


def write_manifest(out: Path, manifest: dict[str, Any]) -> None:
    write_bytes_atomic(out / MANIFEST, (json.dumps(manifest, indent=1, sort_keys=True) + "\n").encode())


def load_manifest(out: str | Path) -> dict[str, Any]:
    """The manifest of export folder `out`, checked for its keys and format version."""
    path = Path(out) / MANIFEST
    try:
        manifest = json.loads(read_input_bytes(path, EXPORT_FIX))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise DsecmodError(f"manifest is not valid JSON ({exc})", path, EXPORT_FIX) from None
    if not isinstance(manifest, dict) or any(k not in manifest for k in REQUIRED):
        keys = sorted(manifest) if isinstance(manifest, dict) else type(manifest).__name__
        raise DsecmodError(f"manifest holds {keys}, expected the keys {', '.join(REQUIRED)}", path, EXPORT_FIX)
    if manifest["format"] != FORMAT or manifest["format_version"] != FORMAT_VERSION:
        raise DsecmodError(f"manifest is {manifest['format']} version {manifest['format_version']}, this dsecmod "
                           f"reads {FORMAT} version {FORMAT_VERSION}", path, EXPORT_FIX)
    return manifest


def shard_entries(out: str | Path, manifest: dict[str, Any]) -> list[ShardEntry]:
    """Every shard the manifest lists, in split and shard order."""
    try:
        return [ShardEntry(split, Path(out) / str(s["name"]), int(s["samples"]), int(s["bytes"]), str(s["sha256"]))
                for split, part in manifest["splits"].items() for s in part["shards"]]
    except (TypeError, KeyError, ValueError, AttributeError) as exc:
        raise DsecmodError(f"manifest's splits are malformed ({type(exc).__name__}: {exc})", Path(out) / MANIFEST,
                           EXPORT_FIX) from None


def file_sha256(path: Path) -> str:
    sha = hashlib.sha256()
    with path.open("rb") as f:
        while chunk := f.read(1 << 22):
            sha.update(chunk)
    return sha.hexdigest()


def check_shard(entry: ShardEntry, full: bool = True) -> None:
    """The shard exists with the manifest's size and (when `full`) sha256; else an error naming it."""
    if not entry.path.is_file():
        raise DsecmodError("shard listed in index.json is missing", entry.path, EXPORT_FIX)
    size = entry.path.stat().st_size
    if size != entry.bytes:
        raise DsecmodError(f"shard is {size} bytes, index.json says {entry.bytes} (truncated or replaced)",
                           entry.path, EXPORT_FIX)
    if full and file_sha256(entry.path) != entry.sha256:
        raise DsecmodError("shard's sha256 differs from index.json's (damaged or replaced)", entry.path, EXPORT_FIX)


def verify_shards(out: str | Path, full: bool = True) -> dict[str, Any]:
    """Load the manifest and check every shard it lists; returns the manifest."""
    manifest = load_manifest(out)
    for entry in shard_entries(out, manifest):
        check_shard(entry, full)
    return manifest
