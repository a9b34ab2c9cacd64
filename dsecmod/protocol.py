"""The file protocol every stage shares: the names of the canonical label files, the illumination names of sequence
metadata, the sha256 of a file, the short hash of a config and the run key that marks a finished output.

A run key is how a rerun knows an output is its own: convert, the shards export and the RENet layout each write one
(meta.yaml's `run_key`, index.json's `run_key`, the layout's progress file) and redo an output whose key differs.
Every key is `run_key(parts...)`: the parts joined by '|', a part given as a tuple with its items joined by ':', and
the first 16 hex digits of the sha256 of that text. The bytes of these keys are on disk in finished outputs: a change
here redoes every one of them.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from collections.abc import Mapping

LABELS_CSV = "labels.csv"
"""The canonical label table of one sequence (docs/label-format.md); `labels/canonical.py` reads and writes it."""
LABELS_YAML = "labels.yaml"
"""Its metadata (`LabelsMeta`), beside it."""
LABEL_FILES = (LABELS_CSV, LABELS_YAML)

ILLUMINATIONS = ("day", "twilight", "night")
"""A sequence's illumination as meta.yaml, synth.yaml, meta.json and index.json write it (the lookup per sequence is
`dsec/illumination.py`); here, at the bottom, because the command line offers them without importing dsec/."""

SHORT_HASH_DIGITS = 16


def file_digest(path: str | Path) -> hashlib._Hash:
    """The sha256 object of the bytes of `path` (read in blocks), for a caller that goes on adding bytes."""
    with Path(path).open("rb") as file:
        return hashlib.file_digest(file, "sha256")


def file_sha256(path: str | Path) -> str:
    """The sha256 of the bytes of `path`, as hex."""
    return file_digest(path).hexdigest()


def short_hash(text: str) -> str:
    """The first 16 hex digits of the sha256 of `text` (UTF-8)."""
    return hashlib.sha256(text.encode()).hexdigest()[:SHORT_HASH_DIGITS]


def config_hash(config: Mapping[str, Any]) -> str:
    """The short hash of a config as JSON with sorted keys: equal configs, equal hashes."""
    return short_hash(json.dumps(config, sort_keys=True))


def run_key(*parts: object) -> str:
    """The run key of an output made from `parts` (config hashes, input fingerprints, frame ranges, ...): the parts
    joined by '|' (a tuple part as its items joined by ':'), short-hashed."""
    return short_hash("|".join(":".join(map(str, p)) if isinstance(p, tuple) else str(p) for p in parts))
