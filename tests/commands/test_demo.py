"""`dsecmod demo`: the quick-start doc's commands are the demo's steps, and the demo runs end to end."""

from __future__ import annotations

import json
import re
import shlex
from pathlib import Path

import pytest

from dsecmod.commands import main
from dsecmod.commands.demo import outputs_fingerprint, step_outputs, steps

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
    # a rerun keeps the sequences and skips every step that is done
    assert main(["demo", str(out), "--quick"]) == 0
    text = capsys.readouterr().out
    assert f"{out}/synth_day exists: kept" in text and "$ dsecmod" not in text
    keys = [shlex.join(argv) for argv in steps(str(out), quick=True)]
    for i, key in enumerate(keys[2:], 3):
        assert f"[{i}/{len(plan)}] done before: dsecmod {key}" in text
    # an output removed since: its step runs again, and so does every step after it (here, the last)
    (out / "synth_night_pred.rrd").unlink()
    assert main(["demo", str(out), "--quick"]) == 0
    text = capsys.readouterr().out
    assert f"[{len(plan)}/{len(plan)}] $ dsecmod review" in text and text.count("$ dsecmod") == 1
    assert (out / "synth_night_pred.rrd").is_file()


def test_a_step_runs_again_when_an_earlier_one_changed_its_outputs(tmp_path: Path) -> None:
    """The journal's rule, on files: a finished step's fingerprint is its outputs' sizes and times; a changed
    output changes it, and a missing one differs from an empty one."""
    folder, file = tmp_path / "shards", tmp_path / "check.json"
    folder.mkdir()
    (folder / "a.tar").write_bytes(b"1")
    file.write_text("{}")
    argv = ["labels", "check", "x", "--json", str(file), "--out", str(folder)]
    assert step_outputs(argv) == [file, folder]
    assert step_outputs(["synth", str(tmp_path), "--name", "day", "--seconds", "1"]) == [tmp_path / "day"]
    first = outputs_fingerprint(step_outputs(argv))
    assert outputs_fingerprint(step_outputs(argv)) == first
    (folder / "a.tar").write_bytes(b"22")
    assert outputs_fingerprint(step_outputs(argv)) != first
    missing = outputs_fingerprint([tmp_path / "out.json"])
    (tmp_path / "out.json").touch()
    assert outputs_fingerprint([tmp_path / "out.json"]) != missing
