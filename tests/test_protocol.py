"""protocol.py: the label file names, file hashes and run keys every stage writes. The bytes of a run key are on
disk in finished outputs, so they are pinned here."""

from __future__ import annotations

import hashlib
from pathlib import Path

from dsecmod.protocol import LABEL_FILES, config_hash, file_digest, file_sha256, run_key, short_hash


def test_file_hashes(tmp_path: Path) -> None:
    path = tmp_path / "f.bin"
    data = bytes(range(256)) * 5000
    path.write_bytes(data)
    assert file_sha256(path) == hashlib.sha256(data).hexdigest()
    digest = file_digest(path)
    digest.update(b"more")
    assert digest.hexdigest() == hashlib.sha256(data + b"more").hexdigest()


def test_short_hashes_and_run_keys() -> None:
    assert LABEL_FILES == ("labels.csv", "labels.yaml")
    assert short_hash("abc") == hashlib.sha256(b"abc").hexdigest()[:16] == "ba7816bf8f01cfea"
    assert config_hash({"b": 1, "a": [2]}) == short_hash('{"a": [2], "b": 1}')
    # the parts joined by '|', a tuple's items by ':' (as convert, shards and the RENet layout wrote them)
    assert run_key("cfg", "src", (0, 38, 39)) == short_hash("cfg|src|0:38:39")
    assert run_key("cfg", ("s", "key", ("a", "b"))) == short_hash("cfg|s:key:('a', 'b')")
    assert run_key() == short_hash("")
