"""Fault cases of `dsecmod eval` and `baseline`: output paths."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest


@pytest.mark.fault("output-path", "eval")
def test_json_under_a_file(workspace: Path, cli: Callable[..., object], user_error: Callable[..., str]) -> None:
    (workspace / "f").write_text("mine")
    labels = workspace / "converted" / "tiny" / "labels.csv"
    user_error(
        cli("eval", "--pred", labels, "--gt", workspace / "converted", "--json", workspace / "f" / "e.json"),
        workspace / "f",
    )
    assert (workspace / "f").read_text() == "mine"


@pytest.mark.fault("output-path", "baseline")
def test_train_out_is_a_file(workspace: Path, cli: Callable[..., object], user_error: Callable[..., str]) -> None:
    (workspace / "f").write_text("mine")
    user_error(
        cli("baseline", "train", "--shards", workspace, "--model", "renet", "--out", workspace / "f"), workspace / "f"
    )
    assert (workspace / "f").read_text() == "mine"


@pytest.mark.fault("silent", "eval")
@pytest.mark.parametrize(("sequence", "frame", "says"), [("elsewhere", 1, "elsewhere"), ("tiny", 999, "999")])
def test_predictions_that_match_nothing_are_an_error(
    workspace: Path, cli: Callable[..., object], user_error: Callable[..., str], sequence: str, frame: int, says: str
) -> None:
    """A table of zeros with exit 0 would be read as a score: predictions of no ground-truth sequence, or past a
    sequence's last frame (the 0-/1-based slip), are refused unless --allow-unmatched."""
    pred = workspace / "pred.csv"
    pred.write_text(f"sequence,frame,x1,y1,x2,y2,score,class\n{sequence},{frame},10,10,50,50,0.9,car\n")
    user_error(cli("eval", "--pred", pred, "--gt", workspace / "converted"), says, "--allow-unmatched")
    assert cli("eval", "--pred", pred, "--gt", workspace / "converted", "--allow-unmatched").code == 0
