"""`<seq>/download.json`: what `dsecmod download` fetched into a DSEC sequence folder, file by file (URL, size,
sha256, Last-Modified, where it was placed) and which files it wants, so that a rerun skips what is done and
`dsecmod info` (`Sequence.summary`) tells a complete download from a partial one. Written atomically after each
file; a folder holding one is the download's own to finish."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

from dsecmod.errors import DsecmodError
from dsecmod.files import write_bytes_atomic

MANIFEST = "download.json"
KIND = "dsecmod download"
COMPLETE, PLACING = "complete", "placing"  # a file's states: placed, or (a zip) being moved into place


@dataclass(frozen=True)
class FetchedFile:
    """One server file fetched: its URL, size in bytes, sha256, Last-Modified, state, and what it became in the sequence
    folder."""

    url: str
    size: int
    sha256: str
    last_modified: str | None
    state: str  # COMPLETE, or PLACING while a checked zip's members are being moved into place
    outputs: tuple[str, ...]  # what it became in the sequence folder (relative; the images as their folder)


@dataclass
class SequenceManifest:
    """A sequence's download.json: the sequence, its server part and base URL, the files the download wants and those
    fetched so far."""

    sequence: str
    part: str
    base_url: str
    wanted: tuple[str, ...]  # the server files the download fetches, <seq>_<suffix>
    files: dict[str, FetchedFile] = field(default_factory=dict)  # the fetched ones, by server file name

    @property
    def missing(self) -> list[str]:
        """Files of the sequence not yet complete."""
        return [name for name in self.wanted if name not in self.files or self.files[name].state != COMPLETE]

    @property
    def complete(self) -> bool:
        return not self.missing

    def save(self, folder: Path) -> None:
        document = {"report": KIND, **asdict(self), "complete": self.complete}
        write_bytes_atomic(folder / MANIFEST, json.dumps(document, indent=1, sort_keys=True).encode())


def load_manifest(folder: Path) -> SequenceManifest | None:
    """The manifest in a sequence folder; None when there is none. A damaged one is a DsecmodError."""
    path = folder / MANIFEST
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_text())
        if data.get("report") != KIND:
            raise ValueError("not a dsecmod download manifest")
        files = {
            name: FetchedFile(**{**entry, "outputs": tuple(entry["outputs"])}) for name, entry in data["files"].items()
        }
        return SequenceManifest(
            str(data["sequence"]),
            str(data["part"]),
            str(data["base_url"]),
            tuple(str(w) for w in data["wanted"]),
            files,
        )
    except (OSError, ValueError, TypeError, KeyError, AttributeError) as exc:
        raise DsecmodError(
            f"the download manifest is damaged ({exc})",
            path,
            "remove it and rerun dsecmod download (finished files are then checked again)",
        ) from None


def download_state(folder: Path) -> str | None:
    """For `dsecmod info`: how a download left the folder ('complete: 5 files from URL', 'partial: ...'), or None
    when it holds no download record."""
    try:
        manifest = load_manifest(folder)
    except DsecmodError:
        return "damaged record (see problems)"
    if manifest is None:
        return None
    done = len(manifest.wanted) - len(manifest.missing)
    state = "complete" if manifest.complete else "partial"
    return f"{state}: {done} of {len(manifest.wanted)} files from {manifest.base_url} ({MANIFEST})"


def download_problem(folder: Path) -> str | None:
    """For `dsecmod info`: what a partial download lacks, or None (complete, or not a download)."""
    try:
        manifest = load_manifest(folder)
    except DsecmodError as exc:
        return str(exc)
    if manifest is None or manifest.complete:
        return None
    return (
        f"{folder / MANIFEST}: the download is partial, {len(manifest.missing)} of {len(manifest.wanted)} files "
        f"missing ({', '.join(manifest.missing)}); rerun dsecmod download {manifest.sequence} --out "
        f"{folder.parent} to finish it"
    )
