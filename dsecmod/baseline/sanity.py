"""`dsecmod baseline sanity OUT`: the sanity baselines end to end on synthetic data.

OUT/raw: synthetic day and night sequences for train (`*_train`) and test (`*_test`; the `synthetic` split
sorts them by name); OUT/converted; OUT/shards (K = 3, stride 1); OUT/runs/seed-<s>/<model> trained with the
config's schedule for each seed (initial weights, data order and augmentation; deterministic: the same seed gives
the same weights on the same machine), OUT/runs/untrained (RENet with its initial weights) beside them, and an
oracle (the test clips' own targets decoded through the same path: the ceiling of the decoder, box mapping and
metrics); every run scored on the test part, overall and per illumination. The table (mean and spread over the
seeds, then every seed) goes to the terminal, OUT/sanity.md and OUT/sanity.json. Every stage resumes: a rerun skips
what is done and scores again with the current evaluation.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from dsecmod.baseline.predict import oracle_tubelets, predict
from dsecmod.baseline.train import RunSettings, run_configs, train
from dsecmod.convert import ConvertConfig, convert
from dsecmod.converted import find_converted
from dsecmod.evaluation.predictions import read_predictions
from dsecmod.evaluation.scoring import evaluate
from dsecmod.executor import run_tasks
from dsecmod.export.shards import ShardOptions, export_shards
from dsecmod.files import write_bytes_atomic
from dsecmod.labels.canonical import LabelsMeta, read_labels_or_empty
from dsecmod.labels.collection import LabelSet
from dsecmod.model.checkpoint import save_checkpoint
from dsecmod.model.registry import build_model, variant_config
from dsecmod.synth.generate import SynthConfig, synthesize
from dsecmod.torch.shards import ShardDataset

SPLIT = "synthetic"
TRAIN_SEQUENCES = 3  # per illumination: distinct streets, traffic and textures (seeds)
SEQUENCES = (  # name, illumination, seed, part
    *(
        (f"synth_{light}_{i}_train", light, 100 + 2 * i + j, "train")
        for i in range(TRAIN_SEQUENCES)
        for j, light in enumerate(("day", "night"))
    ),
    ("synth_day_test", "day", 200, "test"),
    ("synth_night_test", "night", 201, "test"),
)
UNTRAINED = "untrained"
ORACLE = "oracle (targets decoded)"


@dataclass(frozen=True)
class SanityConfig:
    """What `dsecmod baseline sanity` runs: the models, their training config, the seeds, optional caps on training
    (minutes, steps), the synthetic sequences' lengths (seconds) and the conversion processes."""

    models: tuple[str, ...] = ("renet", "rgb-only")
    config: str = "sanity"
    seeds: tuple[int, ...] = (0, 1, 2)
    minutes: float | None = None  # an optional cap (results then depend on the machine's speed)
    max_steps: int | None = None
    train_seconds: float = 10.0
    test_seconds: float = 8.0
    workers: int = 2


def prepare_data(out: Path, config: SanityConfig, log: Callable[[str], None] = print) -> Path:
    """Synthesise (the sequences in parallel), convert and export (each stage skipped or resumed when already
    done); the shards folder."""
    missing = [
        (
            out / "raw",
            name,
            SynthConfig(
                seconds=config.train_seconds if part == "train" else config.test_seconds,
                seed=seed,
                illumination=illumination,
            ),
        )
        for name, illumination, seed, part in SEQUENCES
        if not (out / "raw" / name).is_dir()
    ]
    for (_, name, _), _ in run_tasks(_synthesize, missing, workers=config.workers):
        log(f"synthesised {out / 'raw' / name}")
    reports = convert(
        [out / "raw" / s[0] for s in SEQUENCES],
        out / "converted",
        ConvertConfig.load(None),
        workers=config.workers,
        progress=False,
    )
    log(f"converted {sum(r.frames for r in reports)} frames into {out / 'converted'}")
    export = export_shards(out / "converted", out / "shards", ShardOptions(split=SPLIT), progress=False)
    log(f"exported shards: {export.status}, {export.shards_written} written, {export.shards_kept} kept")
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


def score(run: Path, shards: Path, converted: Path) -> dict[str, Any]:
    """The run's F-mAP@0.5 and V-mAP@0.2/0.5 on the test part, overall and per illumination (fractions)."""
    report = predict(run, shards, run / "pred_test.csv", progress=False)
    return score_tubelets(read_predictions(report.tubelets_path), converted)


def score_tubelets(tubelets: np.ndarray, converted: Path) -> dict[str, Any]:
    """The scores (`evaluate(...).to_json()`: class-agnostic, overall and per illumination) of `tubelets` against the
    labels of the `*_test` sequences of the converted root."""
    sequences = [s for s in find_converted(converted) if s.name.endswith("_test")]
    sets = {}
    for s in sequences:
        table, meta = read_labels_or_empty(s.folder)
        sets[s.name] = LabelSet(s.name, table, meta or LabelsMeta(sequence=s.name, source=str(s.folder)))
    return evaluate(
        tubelets, sets, class_agnostic=True, illumination={s.name: s.illumination for s in sequences}
    ).to_json()


def run_folder(out: Path, seed: int, model: str) -> Path:
    """The run folder of `model` trained with `seed`: OUT/runs/seed-<seed>/<model>."""
    return out / "runs" / f"seed-{seed}" / model


def run_sanity(out: Path, config: SanityConfig, log: Callable[[str], None] = print) -> dict[str, Any]:
    """Every stage (see the module's docstring); `log` receives one line per step done."""
    started = time.perf_counter()
    shards = prepare_data(out, config, log)
    runs: dict[str, dict[str, Any]] = {}
    for seed in config.seeds:
        for model in config.models:
            log(f"training {model} ({config.config}), seed {seed}")
            report = train(
                RunSettings(model, config.config, str(shards.resolve()), seed),
                run_folder(out, seed, model),
                max_steps=config.max_steps,
                minutes=config.minutes,
                progress=False,
            )
            log(
                f"  {report.steps} steps in {report.seconds:.0f} s, loss {report.first_loss:.3f} -> "
                f"{report.last_loss:.3f}; {report.memory_summary()}"
            )
            runs[f"{model} seed {seed}"] = {
                "model": model,
                "seed": seed,
                "steps": report.steps,
                "train_seconds": round(report.seconds, 1),
                "peak_memory": report.peak_memory,
            }
    for run in runs.values():
        run["scores"] = score(run_folder(out, run["seed"], run["model"]), shards, out / "converted")
    untrained = untrained_run(out, config.models[0], config.config)
    references = {UNTRAINED: score(untrained, shards, out / "converted")}
    model_cfg, _ = run_configs(config.config)
    references[ORACLE] = score_tubelets(
        oracle_tubelets(model_cfg, ShardDataset(shards, "test").clips(), progress=False)[0], out / "converted"
    )
    table = sanity_table(runs, references, config.models)
    log(table)
    summary = {
        "config": asdict(config),
        "runs": runs,
        "references": references,
        "mean": seed_means(runs),
        "seconds": round(time.perf_counter() - started, 1),
    }
    write_bytes_atomic(out / "sanity.json", (json.dumps(summary, indent=2) + "\n").encode())
    write_bytes_atomic(out / "sanity.md", (table + "\n").encode())
    return summary


COLUMNS = (
    ("F-mAP@0.5", None, "frame_map@0.5"),
    ("V-mAP@0.2", None, "video_map@0.2"),
    ("V-mAP@0.5", None, "video_map@0.5"),
    ("F-mAP@0.5 day", "day", "frame_map@0.5"),
    ("F-mAP@0.5 night", "night", "frame_map@0.5"),
)


def _figure(scores: dict[str, Any], illumination: str | None, key: str) -> float | None:
    source = scores if illumination is None else scores.get("per_illumination", {}).get(illumination, {})
    value = source.get(key)
    return None if value is None else 100 * value


def seed_means(runs: dict[str, dict[str, Any]]) -> dict[str, dict[str, list[float]]]:
    """Per model and column: [mean, sample standard deviation, min, max] over the seeds (percent)."""
    out: dict[str, dict[str, list[float]]] = {}
    for model in dict.fromkeys(r["model"] for r in runs.values()):
        mine = [r["scores"] for r in runs.values() if r["model"] == model]
        out[model] = {}
        for title, light, key in COLUMNS:
            values = np.array([v for s in mine if (v := _figure(s, light, key)) is not None])
            if len(values):
                spread = float(values.std(ddof=1)) if len(values) > 1 else 0.0
                out[model][title] = [
                    round(float(values.mean()), 2),
                    round(spread, 2),
                    round(float(values.min()), 2),
                    round(float(values.max()), 2),
                ]
    return out


def sanity_table(
    runs: dict[str, dict[str, Any]], references: dict[str, dict[str, Any]], models: tuple[str, ...]
) -> str:
    """Markdown: per model the mean +- standard deviation over the seeds of the paper's three numbers and
    F-mAP@0.5 by illumination (percent), the references, then every seed's run."""

    def pct(value: float | None) -> str:
        return "-" if value is None else f"{value:.2f}"

    header = "| model | seeds | steps | " + " | ".join(t for t, _, _ in COLUMNS) + " |"
    rule = "|---" * (len(COLUMNS) + 3) + "|"
    means = seed_means(runs)
    lines = [header, rule]
    for model in models:
        mine = [r for r in runs.values() if r["model"] == model]
        cells = [f"{m[0]:.2f} ± {m[1]:.2f}" if (m := means[model].get(t)) else "-" for t, _, _ in COLUMNS]
        lines.append(f"| {model} | {len(mine)} | {mine[0]['steps'] if mine else 0} | " + " | ".join(cells) + " |")
    for name, scores in references.items():
        lines.append(
            f"| {name} | - | 0 | " + " | ".join(pct(_figure(scores, light, key)) for _, light, key in COLUMNS) + " |"
        )
    lines += ["", "Every seed:", "", header.replace("| seeds |", "| seed |"), rule]
    for run in runs.values():
        lines.append(
            f"| {run['model']} | {run['seed']} | {run['steps']} | "
            + " | ".join(pct(_figure(run["scores"], light, key)) for _, light, key in COLUMNS)
            + " |"
        )
    return "\n".join(lines)
