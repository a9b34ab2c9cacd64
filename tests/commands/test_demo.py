"""`dsecmod demo`: the quick-start doc's commands are the demo's steps, and the demo runs end to end."""

from __future__ import annotations

import json
import re
import shlex
from pathlib import Path

import pytest

from dsecmod.commands import main
from dsecmod.commands.demo import steps

ROOT = Path(__file__).resolve().parents[2]


def test_the_quick_start_lists_exactly_the_demo_steps() -> None:
    block = re.search(r"```bash\n(.*?)```", (ROOT / "docs" / "quickstart.md").read_text(), re.S)
    assert block is not None
    assert [shlex.split(line)[1:] for line in block.group(1).splitlines()] == steps("demo")


def test_the_demo_runs_end_to_end_and_says_where_to_look(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "demo"
    assert main(["demo", str(out), "--quick"]) == 0
    text = capsys.readouterr().out
    served = re.search(r"serving \S+ at (http://127\.0\.0\.1:\d+)", text)
    assert served, text[:300]
    plan = steps(str(out), quick=True, mirror_url=served[1])
    for i, argv in enumerate(plan, 1):  # every step announced as its command, in order
        assert f"[{i}/{len(plan)}] $ dsecmod {shlex.join(argv)}" in text
    assert f"rerun {out}/synth_night.rrd" in text and "F-mAP@0.5" in text
    for made in (
        "dsec/synth_day/download.json",
        "dsec/synth_night/events/left/events.h5",
        "synth_night.rrd",
        "synth_night_pred.rrd",
        "shards/index.json",
        "renet/DSEC-GT.pkl",
        "runs/renet/checkpoint.pt",
        "preview_night/synth_night.mp4",
    ):
        assert (out / made).is_file(), made
    assert json.loads((out / "eval_renet.json").read_text())["settings"]["nms"] == "soft"
    # a rerun keeps the sequences and skips what is done
    assert main(["demo", str(out), "--quick"]) == 0
    assert f"{out}/synth_day exists: kept" in capsys.readouterr().out
