"""Fault cases of `dsecmod review` and `preview`: output paths."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest


@pytest.mark.fault("output-path", "review")
@pytest.mark.parametrize("where", ["folder", "under-file"])
def test_save_path_in_the_way(
    workspace: Path,
    cli: Callable[..., object],
    user_error: Callable[..., str],
    tree_digest: Callable[..., dict[str, str]],
    where: str,
) -> None:
    (workspace / "f").write_text("mine")
    save = workspace / "converted" if where == "folder" else workspace / "f" / "r.rrd"
    before = tree_digest(workspace)
    blamed = workspace / "converted" if where == "folder" else workspace / "f"
    user_error(cli("review", workspace / "converted" / "tiny", "--save", save, "--quiet"), blamed)
    assert tree_digest(workspace) == before


@pytest.mark.fault("output-path", "preview")
def test_preview_out_is_a_file(workspace: Path, cli: Callable[..., object], user_error: Callable[..., str]) -> None:
    (workspace / "f").write_text("mine")
    user_error(cli("preview", workspace / "converted" / "tiny", "--out", workspace / "f", "--quiet"), workspace / "f")
    assert (workspace / "f").read_text() == "mine"
