"""How well `dsecmod labels motion` decides moving / static, on synthetic streets with their ground truth.

Each sequence's labels are given with every box moving (as DSEC-Detection tracks come); the decisions are scored
against synth's truth per track (a track is moving when most of its boxes are) and per box, overall, per
illumination, per class and per hard case (from the synthetic street's plan: the lead vehicle, parked and standing
objects, oncoming and crossing traffic, far pedestrians, tracks seen while the ego stops or takes its S-bend).
The checker's figures follow: a track whose flag is flipped is flagged when the decision contradicts the flipped
flag; a track left as it is raises a false alarm when the decision contradicts its true flag. Uncertain decisions
count as wrong for accuracy and as not flagged for the checker. Time and peak memory of `labels motion` are
printed beside `dsecmod convert` of the same sequence.

    python tools/motion_accuracy.py RAW_DIR/day0 RAW_DIR/night1 ...   (folders written by `dsecmod synth`)
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from collections import defaultdict
from pathlib import Path

import numpy as np
import yaml

from dsecmod.dsec.sequence import Sequence
from dsecmod.labels.canonical import read_labels
from dsecmod.labels.motion import MotionConfig, estimate_motion
from dsecmod.synth.generate import SynthConfig, clock_offset_us, plan_street


def hard_cases(folder: Path, table: np.ndarray) -> dict[int, set[str]]:
    """Each track's hard cases, from the street plan of the sequence's synth.yaml (same seed, same plan)."""
    values = yaml.safe_load((folder / "synth.yaml").read_text())
    values.pop("dsecmod")
    config = SynthConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in values.items()})
    ego, _, _, _, users = plan_street(np.random.default_rng(config.seed), config, coarseness=10.0)
    t_offset = clock_offset_us(config.seed)  # synth's clock: t_us - t_offset is its time
    cases: dict[int, set[str]] = defaultdict(set)
    for user, _ in users:
        rows = table[table["track_id"] == user.track_id]
        if not len(rows):
            continue
        times = (rows["t_us"].astype(np.int64) - t_offset) / 1e6
        z = np.array([user.position(s, ego)[1] - ego.position(s)[2] for s in times])
        if user.follows_ego is not None:
            cases[user.track_id].add("lead vehicle")
        elif not user.moving:
            cases[user.track_id].add("parked car" if user.cls in ("car", "truck") else "standing pedestrian")
        elif user.vz < 0:
            cases[user.track_id].add("oncoming")
        elif user.vx != 0:
            cases[user.track_id].add("crossing")
        if user.moving and user.cls == "pedestrian" and np.median(z) > 25:
            cases[user.track_id].add("far pedestrian")
        if ego.stop_s and np.any((times > ego.stop_s[0] - 2) & (times < ego.stop_s[1] + 1)):
            cases[user.track_id].add("during ego stop")
        if ego.curve_z:
            zs = np.array([ego.position(s)[2] for s in times])
            if np.any((zs > ego.curve_z[0]) & (zs < ego.curve_z[1])):
                cases[user.track_id].add("during S-bend")
    return cases


def timed(command: list[str]) -> tuple[float, float]:
    """(seconds, peak resident MB) of a command, measured by GNU time."""
    done = subprocess.run(
        ["/usr/bin/time", "-f", "%e %M", *command],
        check=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    seconds, kilobytes = done.stderr.strip().splitlines()[-1].split()
    return float(seconds), float(kilobytes) / 1024


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("sequences", nargs="+", type=Path)
    parser.add_argument("--timing", action="store_true", help="also time labels motion and convert (child runs)")
    args = parser.parse_args()
    config = MotionConfig()
    groups: dict[str, list[tuple[bool, str]]] = defaultdict(list)
    box_groups: dict[str, list[bool]] = defaultdict(list)
    checker = {"flipped": 0, "flagged": 0, "kept": 0, "false alarms": 0}
    for folder in args.sequences:
        table, _ = read_labels(folder)
        light = yaml.safe_load((folder / "synth.yaml").read_text())["illumination"]
        given = table.copy()
        given["moving"] = 1
        result = estimate_motion(Sequence(folder), given, config)
        cases = hard_cases(folder, table)
        right = result.table["moving"] == table["moving"]
        box_groups["all"] += right.tolist()
        box_groups[light] += right.tolist()
        for track in result.tracks:
            rows = table["track_id"] == track.track_id
            truth = bool(table["moving"][rows].mean() >= 0.5)
            verdict = track.decision
            correct = verdict == ("moving" if truth else "static")
            for key in ("all", light, f"class {track.cls}", *sorted(cases.get(track.track_id, ()))):
                groups[key].append((truth, verdict))
            checker["flipped"] += 1
            checker["flagged"] += int(correct)  # flipped flag contradicts a correct decision
            checker["kept"] += 1
            checker["false alarms"] += int(verdict != "uncertain" and not correct)
        print(f"{folder.name} ({light}): {len(result.tracks)} tracks, box accuracy {right.mean():.3f}", flush=True)
    print(
        "\n| group | tracks | moving | static | TPR | TNR | balanced | uncertain | balanced (decided) | box accuracy |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for key, items in groups.items():
        truth = np.array([t for t, _ in items])
        verdict = np.array([v for _, v in items])
        tpr = np.mean(verdict[truth] == "moving") if truth.any() else float("nan")
        tnr = np.mean(verdict[~truth] == "static") if (~truth).any() else float("nan")
        balanced = np.nanmean([tpr, tnr])
        decided = verdict != "uncertain"
        d_tpr = np.mean(verdict[truth & decided] == "moving") if (truth & decided).any() else float("nan")
        d_tnr = np.mean(verdict[~truth & decided] == "static") if (~truth & decided).any() else float("nan")
        d_balanced = np.nanmean([d_tpr, d_tnr]) if decided.any() else float("nan")
        boxes = f"{np.mean(box_groups[key]):.3f}" if key in box_groups else ""
        print(
            f"| {key} | {len(items)} | {truth.sum()} | {(~truth).sum()} | {tpr:.2f} | {tnr:.2f} | {balanced:.2f} | "
            f"{np.sum(verdict == 'uncertain')} | {d_balanced:.2f} | {boxes} |"
        )
    print(
        f"\nchecker: {checker['flagged']} of {checker['flipped']} flipped tracks flagged "
        f"({checker['flagged'] / checker['flipped']:.0%}), {checker['false alarms']} false alarms on "
        f"{checker['kept']} unflipped ({checker['false alarms'] / checker['kept']:.0%})"
    )
    if args.timing:
        folder = args.sequences[0]
        with tempfile.TemporaryDirectory() as tmp:
            motion = timed(
                [
                    sys.executable,
                    "-m",
                    "dsecmod",
                    "labels",
                    "motion",
                    str(folder),
                    "--sequence",
                    str(folder),
                    "--out",
                    f"{tmp}/m",
                    "--quiet",
                ]
            )
            convert = timed([sys.executable, "-m", "dsecmod", "convert", str(folder), "--out", f"{tmp}/c", "--quiet"])
        print(
            f"\n{folder.name}: labels motion {motion[0]:.1f} s and {motion[1]:.0f} MB peak, convert "
            f"{convert[0]:.1f} s and {convert[1]:.0f} MB (time ratio {motion[0] / convert[0]:.2f})"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
