"""`dsecmod demo OUT`: the main job end to end on synthetic data, each step announced as the command it runs.

The steps are exactly the commands of docs/quickstart.md (a test holds the two together): synthesise a day and a
night sequence, pack them as a local DSEC mirror (served by the demo while it runs) and download them from it as
from the DSEC server, summarise them, convert both with their synthetic labels, check their labels against their
events, build DSEC-MOD labels from DSEC-Detection-style tracks of the day (every box moving) by deciding motion
from the events, compare them with the truth, check and review them, count and export the labels, review the night
sequence (a rerun recording and contact sheets), export WebDataset shards and the RENet layout,
train the bundled RENet for a few steps, score it, and review its predictions beside the labels. A rerun resumes:
existing synthetic sequences are kept (same seed, same files), and a step is skipped when it finished before and
its outputs, and those of every step before it, are as that run left them (OUT/.demo.json, the demo's journal, holds
each finished step's outputs as sizes and modification times); the first step that runs again runs every step after
it as well.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import shlex
import time
from pathlib import Path

SUMMARY = "the main job end to end on synthetic data: synthesise, convert, check, review, export, train, score"
DESCRIPTION = """\
Run every stage once on two synthetic sequences (a 10 s day and a 5 s night street) into OUT, fetched with
`dsecmod download` from a local mirror that the demo serves, announcing each
step as the `dsecmod ...` command it is (docs/quickstart.md lists them to run by hand), and end with a summary of
what was made and where to look: the rerun recordings, the contact sheets, the shards, the scores.
--quick makes the sequences 1 s and the training 5 steps (a smoke test). A rerun skips every step that finished
before and whose outputs are unchanged since (OUT/.demo.json is its journal).

example: dsecmod demo demo && rerun demo/synth_night.rrd"""

SEQUENCES = (("synth_day", "day", 0, 10.0), ("synth_night", "night", 1, 5.0))  # name, illumination, seed, seconds
TRAIN_STEPS = 30
QUICK_SECONDS, QUICK_STEPS = 1.0, 5
MIRROR_URL = "http://127.0.0.1:8000"  # docs/quickstart.md's (`dsecmod mirror serve demo/mirror`); the demo serves
# its mirror on a free port itself
JOURNAL = ".demo.json"  # in OUT: each finished step's command and the fingerprint of its outputs
OUTPUT_FLAGS = ("--out", "--json", "--save")  # the flags whose value a step writes


def configure(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of `dsecmod demo`: OUT and `--quick` (1 s sequences and 5 training steps)."""
    parser.add_argument("out", metavar="OUT", help="folder for everything the demo makes (created)")
    parser.add_argument("--quick", action="store_true", help="1 s sequences and 5 training steps: a smoke test")


def steps(out: str, quick: bool = False, mirror_url: str = MIRROR_URL) -> list[list[str]]:
    """The demo as `dsecmod` argument lists, in order; `mirror_url` is where its mirror is served."""
    conv, dsec = f"{out}/converted", f"{out}/dsec"
    synth = [
        [
            "synth",
            out,
            "--name",
            name,
            "--seconds",
            f"{QUICK_SECONDS if quick else seconds:g}",
            "--illumination",
            light,
            "--seed",
            str(seed),
        ]
        for name, light, seed, seconds in SEQUENCES
    ]
    return [
        *synth,
        ["mirror", "pack", *(f"{out}/{name}" for name, *_ in SEQUENCES), "--out", f"{out}/mirror"],
        ["download", *(f"train/{name}" for name, *_ in SEQUENCES), "--out", dsec, "--base-url", mirror_url],
        *(["info", f"{dsec}/{name}"] for name, *_ in SEQUENCES),
        ["convert", *(f"{dsec}/{name}" for name, *_ in SEQUENCES), "--out", conv, "--labels", out, "--workers", "2"],
        *(
            ["labels", "check", f"{conv}/{name}", "--converted", f"{conv}/{name}", "--json", f"{out}/check_{name}.json"]
            for name, *_ in SEQUENCES
        ),
        # DSEC-MOD labels built from DSEC-Detection-style tracks (every box moving) by deciding motion from the events
        [
            "labels",
            "export",
            "--to",
            "dsec-det",
            f"{out}/synth_day",
            "--out",
            f"{out}/dsec_det/synth_day/tracks.npy",
            "--sequence",
            f"{dsec}/synth_day",
            "--overwrite",
        ],
        [
            "labels",
            "import",
            "--from",
            "dsec-det",
            f"{out}/dsec_det/synth_day/tracks.npy",
            "--sequence",
            f"{dsec}/synth_day",
            "--out",
            f"{out}/det_labels",
            "--overwrite",
        ],
        [
            "labels",
            "motion",
            f"{out}/det_labels",
            "--sequence",
            f"{dsec}/synth_day",
            "--out",
            f"{out}/mod_labels",
            "--json",
            f"{out}/motion_synth_day.json",
            "--overwrite",
        ],
        ["labels", "compare", f"{out}/mod_labels", f"{out}/synth_day", "--json", f"{out}/compare_synth_day.json"],
        [
            "labels",
            "check",
            f"{out}/mod_labels",
            "--sequence",
            f"{dsec}/synth_day",
            "--json",
            f"{out}/check_motion_synth_day.json",
        ],
        [
            "review",
            f"{conv}/synth_day",
            "--labels",
            f"{out}/mod_labels/synth_day/labels.csv",
            "--motion",
            f"{out}/motion_synth_day.json",
            "--report",
            f"{out}/check_motion_synth_day.json",
            "--save",
            f"{out}/synth_day_motion.rrd",
        ],
        ["labels", "stats", conv],
        ["labels", "export", "--to", "coco", f"{conv}/synth_day", "--out", f"{out}/synth_day_coco.json", "--overwrite"],
        [
            "review",
            f"{conv}/synth_night",
            "--report",
            f"{out}/check_synth_night.json",
            "--save",
            f"{out}/synth_night.rrd",
        ],
        [
            "preview",
            f"{conv}/synth_night",
            "--report",
            f"{out}/check_synth_night.json",
            "--out",
            f"{out}/preview_night",
            "--every",
            "10",
        ],
        [
            "export",
            "shards",
            conv,
            "--out",
            f"{out}/shards",
            "--split-file",
            "synthetic",
            "--stride",
            "5",
            "--shard-size",
            "64",
        ],
        ["export", "verify", f"{out}/shards"],
        ["export", "renet", conv, "--out", f"{out}/renet", "--split-file", "synthetic"],
        [
            "baseline",
            "train",
            "--shards",
            f"{out}/shards",
            "--model",
            "renet",
            "--train-config",
            "cpu-fast",
            "--out",
            f"{out}/runs/renet",
            "--max-steps",
            str(QUICK_STEPS if quick else TRAIN_STEPS),
        ],
        [
            "baseline",
            "eval",
            f"{out}/runs/renet",
            "--data",
            conv,
            "--split-file",
            "synthetic",
            "--gt",
            conv,
            "--json",
            f"{out}/eval_renet.json",
        ],
        [
            "review",
            f"{conv}/synth_night",
            "--pred",
            f"{out}/runs/renet/pred_test.csv",
            "--save",
            f"{out}/synth_night_pred.rrd",
        ],
    ]


def main(args: argparse.Namespace) -> int:
    """Run `dsecmod demo`: serve OUT/mirror locally and run each step's command in turn, announced as typed; exit
    status 0 with a summary at the end, else that of the first step that failed."""
    from dsecmod.commands import main as dsecmod
    from dsecmod.download.mirror import serving
    from dsecmod.files import output_folder

    out = str(args.out).rstrip("/") or "."
    _refuse_foreign(Path(out), steps(out, args.quick))
    output_folder(f"{out}/mirror", "mirror folder")
    started = time.perf_counter()
    keys = [shlex.join(argv) for argv in steps(out, args.quick)]  # the journal's: the mirror's fixed URL
    with serving(f"{out}/mirror") as server:  # the local mirror that the download step reads
        plan = steps(out, args.quick, server.url)
        print(
            f"dsecmod demo: serving {out}/mirror at {server.url} for the download step (as `dsecmod mirror serve "
            f"{out}/mirror` would; the quick start uses port 8000)",
            flush=True,
        )
        journal = _read_journal(Path(out))
        upstream_ran = False  # a step ran and changed its outputs: every later step runs again
        for i, (argv, key) in enumerate(zip(plan, keys), 1):
            outputs = step_outputs(argv)
            before = outputs_fingerprint(outputs)
            if argv[0] == "synth" and (outputs[0] / "synth.yaml").is_file():
                print(
                    f"\n[{i}/{len(plan)}] {outputs[0]} exists: kept (the same seed writes the same files)", flush=True
                )
            elif not upstream_ran and journal.get(key) == before:
                why = "its outputs are unchanged" if outputs else "it writes nothing and nothing it reads changed"
                print(f"\n[{i}/{len(plan)}] done before: dsecmod {key} ({why})", flush=True)
                continue
            else:
                print(f"\n[{i}/{len(plan)}] $ dsecmod {shlex.join(argv)}", flush=True)
                journal.pop(key, None)
                _write_journal(Path(out), journal)
                status = dsecmod(argv)
                if status != 0:
                    print(f"\ndsecmod demo: step {i} failed (exit {status}): dsecmod {shlex.join(argv)}")
                    return status
            after = outputs_fingerprint(outputs)
            upstream_ran |= after != journal.get(key)
            journal[key] = after
            _write_journal(Path(out), journal)
    # a later step may write beside an earlier one's outputs (eval's predictions in the training run's folder)
    _write_journal(Path(out), {key: outputs_fingerprint(step_outputs(argv)) for argv, key in zip(plan, keys)})
    print(_summary(Path(out), time.perf_counter() - started))
    return 0


def step_outputs(argv: list[str]) -> list[Path]:
    """What a step writes: the values of its `--out`, `--json` and `--save` flags, and a synth step's sequence."""
    if argv[0] == "synth":
        return [Path(argv[1]) / argv[argv.index("--name") + 1]]
    return [Path(value) for flag, value in zip(argv, argv[1:]) if flag in OUTPUT_FLAGS]


def outputs_fingerprint(paths: list[Path]) -> str:
    """The sha256 of every file's relative path, size and modification time under `paths` (files or folders; a
    missing one counts as missing): what tells a finished step's outputs from changed ones without reading them."""
    digest = hashlib.sha256()
    for path in paths:
        files = sorted(p for p in path.rglob("*") if p.is_file()) if path.is_dir() else [path]
        for file in files:
            stat = file.stat() if file.is_file() else None
            digest.update(f"{file}\0{stat and stat.st_size}\0{stat and stat.st_mtime_ns}\n".encode())
    return digest.hexdigest()


def _read_journal(out: Path) -> dict[str, str]:
    """The journal of the last run (command -> its outputs' fingerprint); none, or an unreadable one, is empty
    (every step runs: the journal is only a shortcut, and the demo writes it again)."""
    try:
        data = json.loads((out / JOURNAL).read_text())
    except (OSError, ValueError):
        return {}
    steps = data.get("steps") if isinstance(data, dict) else None
    if not isinstance(steps, dict):
        return {}
    return {str(k): str(v) for k, v in steps.items()}


def _write_journal(out: Path, journal: dict[str, str]) -> None:
    partial = out / f"{JOURNAL}.partial"
    partial.write_text(json.dumps({"steps": journal}, indent=1))
    os.replace(partial, out / JOURNAL)


def _refuse_foreign(out: Path, plan: list[list[str]]) -> None:
    """OUT must be a folder (created) holding only what the demo writes (a rerun resumes), so that no step
    replaces a user's files: anything else in it is one `DsecmodError` naming it."""
    from dsecmod.errors import DsecmodError
    from dsecmod.files import output_folder

    output_folder(out, "demo folder")
    ours = {
        Path(arg).relative_to(out).parts[0]
        for argv in plan
        for arg in argv
        if Path(arg).is_relative_to(out) and Path(arg) != out
    }
    foreign = sorted(p.name for p in out.iterdir() if p.name not in ours and not p.name.startswith("."))
    if foreign:
        raise DsecmodError(
            f"the demo folder holds files the demo does not write ({', '.join(foreign[:3])})",
            out,
            "choose a new or empty folder for the demo",
        )


def _summary(out: Path, seconds: float) -> str:
    scores = json.loads((out / "eval_renet.json").read_text())
    figures = ", ".join(
        f"{key.replace('_map', '-mAP').replace('frame', 'F').replace('video', 'V')} "
        f"{'n/a' if value is None else f'{100 * value:.2f}'}"
        for key, value in scores.items()
        if key.startswith(("frame_map@", "video_map@"))
    )
    return "\n".join(
        [
            f"\ndsecmod demo: done in {seconds / 60:.1f} min; everything is in {out}/",
            f"  raw DSEC sequences  {out}/synth_day, {out}/synth_night  (synthesised, with their labels.csv)",
            f"  local DSEC mirror   {out}/mirror/train/<seq>/<seq>_<file>  (dsecmod mirror serve {out}/mirror)",
            f"  downloaded          {out}/dsec/<seq>/  (dsecmod info reads them; download.json says what was fetched)",
            f"  converted           {out}/converted/<seq>/  (meta.yaml, frames.csv, rgb/, events.h5, labels)",
            f"  label checks        {out}/check_synth_day.json, {out}/check_synth_night.json",
            f"  moving from events  {out}/mod_labels/synth_day/labels.csv from DSEC-Detection-style tracks "
            f"({out}/det_labels): decisions {out}/motion_synth_day.json, against the truth {out}/compare_synth_day.json",
            f"                      rerun {out}/synth_day_motion.rrd  (boxes in their decision's colour)",
            f"  review in rerun     rerun {out}/synth_night.rrd  (labels and the checks' findings)",
            f"                      rerun {out}/synth_night_pred.rrd  (RENet's predictions beside the labels)",
            f"  contact sheets      {out}/preview_night/sheet_*.png, {out}/preview_night/synth_night.mp4",
            f"  training data       {out}/shards/ (WebDataset + index.json), {out}/renet/ (RENet's own layout)",
            f"  model               {out}/runs/renet/ (checkpoint.pt, losses.csv, losses.png)",
            f"  scores              {out}/eval_renet.json: {figures}",
            "                      (a smoke run of a few steps, not a result; docs/baselines.md has the baselines)",
        ]
    )
