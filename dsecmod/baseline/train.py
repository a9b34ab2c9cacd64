"""Training a bundled model from exported shards: `dsecmod baseline train`.

A run folder RUN/ holds `run.yaml` (model name, both configs, shards, seed), `checkpoint.pt` (written atomically
at the end of every epoch and when the run stops), `losses.csv` (one row per step) and `losses.png`. A rerun
with the same RUN resumes from its checkpoint (optimiser state included) at the start of the epoch it was in;
a rerun with other settings is an error rather than a silent mix.
"""

from __future__ import annotations

import csv
import io
import math
import os
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import yaml
from tqdm import tqdm

from dsecmod.errors import DsecmodError
from dsecmod.files import load_annotation, read_yaml_mapping, write_bytes_atomic
from dsecmod.model.checkpoint import load_checkpoint, save_checkpoint
from dsecmod.model.config import (
    ModelConfig,
    TrainConfig,
    config_from_dict,
    config_to_dict,
    load_model_config,
    load_train_config,
)
from dsecmod.model.registry import build_model, variant_config
from dsecmod.model.train import make_optimizer, make_scheduler, train_step
from dsecmod.torch.augment import AugmentConfig
from dsecmod.torch.collate import ModelInputs
from dsecmod.torch.loader import make_loader
from dsecmod.torch.shards import ShardDataset

LOSS_COLUMNS = ("step", "epoch", "lr", "hm", "mov", "wh", "loss", "seconds")


def run_configs(spec: str) -> tuple[ModelConfig, TrainConfig]:
    """The model and training configs of `spec`: a name of annotations/model/ (paper, cpu-fast, ...) or a YAML file
    with `model:` and `train:` sections (either may be left out: the small model, the paper's schedule)."""
    path = Path(spec)
    if not path.is_file():
        data = load_annotation("model", spec, "config")
        model = load_model_config(spec) if "model" in data else load_model_config()
        return model, (load_train_config(spec) if "train" in data else load_train_config())
    data = read_yaml_mapping(path, "run config", "give a YAML file with `model:` and `train:` sections")
    model = config_from_dict(ModelConfig, data.get("model") or {}, str(path), config_to_dict(load_model_config()))
    train = config_from_dict(
        TrainConfig, data.get("train") or {}, str(path), {**config_to_dict(load_train_config()), "name": path.stem}
    )
    return model, train


@dataclass(frozen=True)
class RunSettings:
    """What a run is: resuming needs the same."""

    model: str
    config: str
    shards: str
    seed: int = 0

    def to_yaml(self, model: ModelConfig, train: TrainConfig) -> str:
        return yaml.safe_dump(
            {
                "model_name": self.model,
                "config": self.config,
                "shards": self.shards,
                "seed": self.seed,
                "model": config_to_dict(model),
                "train": config_to_dict(train),
            },
            sort_keys=False,
        )


@dataclass(frozen=True)
class TrainReport:
    """What a training run did: optimiser steps, epochs, seconds, the first loss and the mean of the last 20, the
    checkpoint written and the peak memory."""

    steps: int
    epochs: int
    seconds: float
    first_loss: float
    last_loss: float
    checkpoint: Path
    peak_memory: dict[str, int]  # peak resident bytes: "main" and "workers" (the sum of their peaks)

    def memory_summary(self) -> str:
        gb = {k: v / 1e9 for k, v in self.peak_memory.items()}
        return (
            f"peak memory {gb['main'] + gb['workers']:.2f} GB: training process {gb['main']:.2f} GB, "
            f"DataLoader workers {gb['workers']:.2f} GB"
        )


def _peak_resident_bytes(pid: int) -> int:
    """VmHWM (the peak resident set) of a live process, 0 where /proc does not tell."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return 0
    line = next((x for x in status.splitlines() if x.startswith("VmHWM:")), None)
    return int(line.split()[1]) * 1024 if line else 0


def _descendants(pid: int) -> list[int]:
    """Every live descendant of `pid` (DataLoader workers and the forkserver they come from), from /proc."""
    parent_of: dict[int, int] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rpartition(")")[2].split()
        except OSError:
            continue
        parent_of[int(stat.parent.name)] = int(fields[1])
    out, frontier = [], [pid]
    while frontier:
        children = [c for c, p in parent_of.items() if p in frontier]
        out += children
        frontier = children
    return out


def peak_memory() -> dict[str, int]:
    """Peak resident bytes of this process and the sum over its live descendants (Linux /proc; elsewhere the
    process's own ru_maxrss and 0)."""
    main = _peak_resident_bytes(os.getpid())
    if not main:
        import resource

        return {"main": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024, "workers": 0}
    return {"main": main, "workers": sum(_peak_resident_bytes(p) for p in _descendants(os.getpid()))}


def train(
    settings: RunSettings,
    out: str | Path,
    *,
    max_steps: int | None = None,
    minutes: float | None = None,
    device: str = "cpu",
    workers: int = 1,
    progress: bool = True,
) -> TrainReport:
    """Train `settings.model` on the train split of `settings.shards` into RUN `out` until the schedule's epochs,
    `max_steps` steps or `minutes` minutes, whichever comes first."""
    if device == "cuda" and not torch.cuda.is_available():
        raise DsecmodError("--device cuda but no CUDA device is visible", fix="use --device cpu")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    model_cfg, train_cfg = run_configs(settings.config)
    model_cfg = variant_config(settings.model, model_cfg)
    _check_or_write_settings(out, settings, model_cfg, train_cfg)
    torch.manual_seed(settings.seed)
    torch.use_deterministic_algorithms(True, warn_only=True)  # same seed, same weights (tested on the CPU)
    model = build_model(settings.model, model_cfg).to(device)
    optimizer = make_optimizer(model, train_cfg)
    step = 0
    checkpoint = out / "checkpoint.pt"
    if checkpoint.is_file():
        saved = load_checkpoint(checkpoint, device)
        model.load_state_dict(saved.model.state_dict())
        if saved.optimizer_state is not None:
            optimizer.load_state_dict(saved.optimizer_state)
        step = saved.step
    inputs = ModelInputs(train_cfg.view_config(model_cfg), AugmentConfig(zoom=train_cfg.zoom))
    dataset = ShardDataset(
        settings.shards, "train", transform=inputs, shuffle=True, buffer=train_cfg.shuffle_buffer, seed=settings.seed
    )
    steps_per_epoch = max(1, math.ceil(sum(s.samples for s in dataset.shards) / train_cfg.batch_size))
    epoch = step // steps_per_epoch
    scheduler = make_scheduler(optimizer, train_cfg)
    with warnings.catch_warnings():  # fast-forwarding a resumed run's schedule, before any optimiser step
        warnings.simplefilter("ignore", UserWarning)
        for _ in range(epoch):
            scheduler.step()
    losses = _LossLog(out / "losses.csv", keep_until=step)
    started = time.perf_counter()
    deadline = started + minutes * 60 if minutes else math.inf
    total = min(train_cfg.epochs * steps_per_epoch, max_steps or math.inf)
    bar = tqdm(
        total=int(total),
        initial=min(step, int(total)),
        desc=f"train {settings.model}",
        unit="step",
        disable=not progress,
        mininterval=1.0,
    )
    stop = step >= total
    dataset.set_epoch(epoch)
    # one loader for the run: its persistent workers take each pass as the next epoch (ShardDataset); forkserver
    # workers start clean (a forked OpenCV thread pool of this process can deadlock a worker)
    loader = make_loader(
        dataset, train_cfg.batch_size, workers, multiprocessing_context="forkserver" if workers else None
    )
    while not stop and epoch < train_cfg.epochs:
        for batch in loader:
            row = train_step(model, {k: v.to(device) for k, v in batch.items()}, optimizer)
            step += 1
            losses.add(step, epoch, optimizer.param_groups[0]["lr"], row, time.perf_counter() - started)
            bar.update(1)
            bar.set_postfix(loss=f"{row['loss']:.3f}", refresh=False)
            if step >= total or time.perf_counter() > deadline:
                stop = True
                break
        if not stop:
            epoch += 1
            scheduler.step()
        save_checkpoint(checkpoint, model, step, optimizer)
        losses.flush()
    bar.close()
    memory = peak_memory()  # before the workers stop
    del loader
    save_checkpoint(checkpoint, model, step, optimizer)
    losses.flush()
    plot_losses(out / "losses.csv", out / "losses.png", settings.model)
    values = [r["loss"] for r in losses.rows]
    return TrainReport(
        step,
        epoch,
        time.perf_counter() - started,
        values[0] if values else math.nan,
        float(np.mean(values[-20:])) if values else math.nan,
        checkpoint,
        memory,
    )


def _check_or_write_settings(out: Path, settings: RunSettings, model: ModelConfig, train: TrainConfig) -> None:
    path = out / "run.yaml"
    text = settings.to_yaml(model, train)
    if path.is_file() and (out / "checkpoint.pt").is_file() and path.read_text() != text:
        raise DsecmodError(
            "this run folder holds a run with other settings (model, config, shards or seed)",
            path,
            "train into a new --out folder, or repeat the settings of run.yaml to resume",
        )
    write_bytes_atomic(path, text.encode())


class _LossLog:
    """losses.csv: rows kept in memory, the file rewritten atomically at each checkpoint (a resumed run keeps the
    rows up to its checkpoint's step)."""

    def __init__(self, path: Path, keep_until: int) -> None:
        self.path = path
        self.rows: list[dict[str, float]] = []  # step and epoch are ints
        if path.is_file() and keep_until:
            with path.open(newline="") as f:
                self.rows = [
                    {k: int(v) if k in ("step", "epoch") else float(v) for k, v in r.items()}
                    for r in csv.DictReader(f)
                    if int(r["step"]) <= keep_until
                ]

    def add(self, step: int, epoch: int, lr: float, losses: dict[str, float], seconds: float) -> None:
        self.rows.append({"step": step, "epoch": epoch, "lr": lr, **losses, "seconds": round(seconds, 2)})

    def flush(self) -> None:
        text = io.StringIO()
        writer = csv.DictWriter(text, LOSS_COLUMNS, lineterminator="\n")
        writer.writeheader()
        writer.writerows({k: r[k] for k in LOSS_COLUMNS} for r in self.rows)
        write_bytes_atomic(self.path, text.getvalue().encode())


def plot_losses(csv_path: Path, png: Path, title: str) -> None:
    """The loss parts per step (log scale) with a running mean."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with csv_path.open(newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        return
    step = np.array([float(r["step"]) for r in rows])
    fig, ax = plt.subplots(figsize=(7, 3.5), dpi=100)
    for name in ("loss", "hm", "mov", "wh"):
        value = np.array([float(r[name]) for r in rows])
        window = max(1, len(value) // 50)
        smooth = np.convolve(value, np.ones(window) / window, mode="valid")
        ax.plot(step[window - 1 :], smooth, label=name, linewidth=1.5 if name == "loss" else 1.0)
    ax.set_yscale("log")
    ax.set_xlabel("step")
    ax.set_title(f"{title}: training losses (running mean)")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    tmp = png.with_name(png.stem + ".tmp.png")
    fig.savefig(tmp)
    plt.close(fig)
    os.replace(tmp, png)
