"""Fault cases of the JSON reports (`labels check --json`, `labels stats --json`, `eval --json`): a file in the
way that dsecmod did not write is never replaced; an earlier report of the same command is."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import pytest

REPORTS = {  # command -> argv writing its report to {json}
    "labels check": [
        "labels",
        "check",
        "{ws}/converted/tiny/labels.csv",
        "--converted",
        "{ws}/converted/tiny",
        "--json",
        "{json}",
    ],
    "labels stats": ["labels", "stats", "{ws}/converted", "--split-file", "synthetic", "--json", "{json}"],
    "eval": ["eval", "--pred", "{ws}/pred.csv", "--gt", "{ws}/converted", "--json", "{json}"],
}


@pytest.mark.parametrize(
    "command", [pytest.param(c, marks=pytest.mark.fault("data-loss", c.split()[0])) for c in REPORTS]
)
@pytest.mark.parametrize("in_the_way", ["user text", "other report"])
def test_a_report_replaces_only_its_own_kind(
    workspace: Path,
    cli: Callable[..., object],
    user_error: Callable[..., str],
    detections_of: Callable[..., Path],
    command: str,
    in_the_way: str,
) -> None:
    report = workspace / "report.json"
    detections_of(workspace / "converted" / "tiny", workspace / "pred.csv")
    other = next(c for c in REPORTS if c != command)
    mine = "my notes\n" if in_the_way == "user text" else json.dumps({"report": f"dsecmod {other}"})
    report.write_text(mine)

    def argv() -> list[str]:
        return [a.format(ws=workspace, json=report) for a in REPORTS[command]]

    user_error(cli(*argv()), report, "another path")
    assert report.read_text() == mine
    report.unlink()
    first = cli(*argv())
    assert first.code in (0, 1) and not first.traceback and report.is_file(), first.stderr  # check: 1 on errors
    assert json.loads(report.read_text())["report"] == f"dsecmod {command}"
    again = cli(*argv())  # a rerun replaces its own earlier report
    assert again.code == first.code and json.loads(report.read_text())["report"] == f"dsecmod {command}"
