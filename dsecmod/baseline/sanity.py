"""`dsecmod baseline sanity OUT`: the sanity baselines end to end on synthetic data.

OUT/raw: synthetic day and night sequences for train (`*_train`) and test (`*_test`; the `synthetic` split
sorts them by name); OUT/converted; OUT/shards (K = 3, stride 1); OUT/runs/<model> trained for a bounded time,
OUT/runs/untrained (RENet with its initial weights) beside them, and an oracle (the test clips' own targets decoded
through the same path: the ceiling of the decoder, box mapping and metrics); every run scored on the test part,
overall and per illumination. The table goes to the terminal, OUT/sanity.md and OUT/sanity.json. Every stage resumes: a rerun
skips what is done.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch

from dsecmod.baseline.predict import predict, predict_tubelets
from dsecmod.baseline.train import RunSettings, run_configs, train
from dsecmod.cli import main as dsecmod
from dsecmod.converted import find_converted
from dsecmod.errors import DsecmodError
from dsecmod.evaluation.evaluate import evaluate
from dsecmod.evaluation.predictions import read_predictions
from dsecmod.executor import run_tasks
from dsecmod.files import write_bytes_atomic
from dsecmod.labels.collection import LabelSet
from dsecmod.model.checkpoint import save_checkpoint
from dsecmod.model.registry import build_model, variant_config
from dsecmod.synth.generate import SynthConfig, synthesize
from dsecmod.torch.shards import ShardDataset

SPLIT = "synthetic"
TRAIN_SEQUENCES = 3  # per illumination: distinct streets, traffic and textures (seeds)
SEQUENCES = (  # name, illumination, seed, part
    *((f"synth_{light}_{i}_train", light, 100 + 2 * i + j, "train") for i in range(TRAIN_SEQUENCES)
      for j, light in enumerate(("day", "night"))),
    ("synth_day_test", "day", 200, "test"), ("synth_night_test", "night", 201, "test"),
)
UNTRAINED = "untrained"
ORACLE = "oracle (targets decoded)"


@dataclass(frozen=True)
class SanityConfig:
    models: tuple[str, ...] = ("renet", "rgb-only")
    config: str = "sanity"
    minutes: float = 25.0  # a cap: the config's schedule (the same steps for every model) usually ends first
    max_steps: int | None = None
    train_seconds: float = 10.0
    test_seconds: float = 8.0
    workers: int = 2


def _run(argv: list[str]) -> None:
    print("$ dsecmod " + " ".join(argv), flush=True)
    if dsecmod(argv) != 0:
        raise DsecmodError(f"`dsecmod {' '.join(argv)}` failed", fix="see its message above")


def prepare_data(out: Path, config: SanityConfig) -> Path:
    """Synthesise (the sequences in parallel), convert and export (each stage skipped or resumed when already
    done); the shards folder."""
    missing = [(out / "raw", name, SynthConfig(seconds=config.train_seconds if part == "train" else
                                               config.test_seconds, seed=seed, illumination=illumination))
               for name, illumination, seed, part in SEQUENCES if not (out / "raw" / name).is_dir()]
    for (_, name, _), _ in run_tasks(_synthesize, missing, workers=config.workers):
        print(f"synthesised {out / 'raw' / name}", flush=True)
    _run(["convert", *(str(out / "raw" / s[0]) for s in SEQUENCES), "--out", str(out / "converted"),
          "--workers", str(config.workers), "--quiet"])
    _run(["export", "shards", str(out / "converted"), "--out", str(out / "shards"), "--split", SPLIT, "--quiet"])
    return out / "shards"


def _synthesize(out: Path, name: str, config: SynthConfig) -> None:
    synthesize(out, name, config, progress=False)


def untrained_run(out: Path, model: str, config: str) -> Path:
    """A run folder whose checkpoint is `model` with its initial weights (seed 0): the floor to beat."""
    run = out / "runs" / UNTRAINED
    if not (run / "checkpoint.pt").is_file():
        torch.manual_seed(0)
        model_cfg, _ = run_configs(config)
        run.mkdir(parents=True, exist_ok=True)
        save_checkpoint(run / "checkpoint.pt", build_model(model, variant_config(model, model_cfg)), step=0)
    return run


def score(run: Path, shards: Path, converted: Path) -> dict:
    """The run's F-mAP@0.5 and V-mAP@0.2/0.5 on the test part, overall and per illumination (fractions)."""
    report = predict(run, shards, run / "pred_test.csv", progress=False)
    return score_tubelets(read_predictions(report.tubelets_path), converted)


def score_tubelets(tubelets: np.ndarray, converted: Path) -> dict:
    sequences = [s for s in find_converted(converted) if s.name.endswith("_test")]
    sets = {s.name: LabelSet(s.name, *s.labels()) for s in sequences}
    return evaluate(tubelets, sets, class_agnostic=True,
                    illumination={s.name: s.illumination for s in sequences}).to_json()


def run_sanity(out: Path, config: SanityConfig) -> dict:
    started = time.perf_counter()
    shards = prepare_data(out, config)
    steps: dict[str, int] = {UNTRAINED: 0}
    for model in config.models:
        print(f"training {model} ({config.config}) for at most {config.minutes:g} min", flush=True)
        report = train(RunSettings(model, config.config, str(shards.resolve())), out / "runs" / model,
                       max_steps=config.max_steps, minutes=config.minutes)
        steps[model] = report.steps
        print(f"  {report.steps} steps in {report.seconds:.0f} s, loss {report.first_loss:.3f} -> "
              f"{report.last_loss:.3f}", flush=True)
    untrained_run(out, config.models[0], config.config)
    scores = {name: score(out / "runs" / name, shards, out / "converted") for name in (*config.models, UNTRAINED)}
    model_cfg, _ = run_configs(config.config)
    scores[ORACLE] = score_tubelets(predict_tubelets(model_cfg, ShardDataset(shards, "test").clips(), progress=False)[0],
                                    out / "converted")
    steps[ORACLE] = 0
    table = sanity_table(scores, steps)
    print(table)
    summary = {"config": asdict(config), "steps": steps, "scores": scores,
               "seconds": round(time.perf_counter() - started, 1)}
    write_bytes_atomic(out / "sanity.json", (json.dumps(summary, indent=2) + "\n").encode())
    write_bytes_atomic(out / "sanity.md", (table + "\n").encode())
    return summary


def sanity_table(scores: dict[str, dict], steps: dict[str, int]) -> str:
    """Markdown: per run, steps and the paper's three numbers overall, then F-mAP@0.5 by illumination (percent)."""
    def pct(value: float | None) -> str:
        return "-" if value is None else f"{100 * value:.2f}"

    lines = ["| model | steps | F-mAP@0.5 | V-mAP@0.2 | V-mAP@0.5 | F-mAP@0.5 day | F-mAP@0.5 night |",
             "|---|---|---|---|---|---|---|"]
    for name, s in scores.items():
        by = s.get("per_illumination", {})
        lines.append(f"| {name} | {steps.get(name, 0)} | {pct(s['frame_map@0.5'])} | {pct(s['video_map@0.2'])} | "
                     f"{pct(s['video_map@0.5'])} | {pct(by.get('day', {}).get('frame_map@0.5'))} | "
                     f"{pct(by.get('night', {}).get('frame_map@0.5'))} |")
    return "\n".join(lines)
