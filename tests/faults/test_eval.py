"""Fault cases of `dsecmod eval` and `baseline`: output paths."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest


@pytest.mark.fault("output-path", "eval")
def test_json_under_a_file(workspace: Path, cli: Callable[..., object], user_error: Callable[..., str]) -> None:
    (workspace / "f").write_text("mine")
    labels = workspace / "converted" / "tiny" / "labels.csv"
    user_error(cli("eval", "--pred", labels, "--gt", workspace / "converted", "--json", workspace / "f" / "e.json"),
               workspace / "f")
    assert (workspace / "f").read_text() == "mine"


@pytest.mark.fault("output-path", "baseline")
def test_train_out_is_a_file(workspace: Path, cli: Callable[..., object], user_error: Callable[..., str]) -> None:
    (workspace / "f").write_text("mine")
    user_error(cli("baseline", "train", "--shards", workspace, "--model", "renet", "--out", workspace / "f"),
               workspace / "f")
    assert (workspace / "f").read_text() == "mine"
