"""The shards of the torch tests: `converted_root` exported with the synthetic split (synth_day in train,
synth_night in test), small shards so that train has at least 4."""

from __future__ import annotations

from pathlib import Path

import pytest

from dsecmod.export.shards import ShardOptions, export_shards

OPTIONS = ShardOptions(split="synthetic", shard_bytes=3_000_000)


@pytest.fixture(scope="package")
def shards(converted_root: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("torch_shards")
    export_shards(converted_root, out, OPTIONS, progress=False)
    return out
