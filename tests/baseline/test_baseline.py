"""`dsecmod baseline`: train from shards (resumable), predict in the evaluation formats, score, list."""

from __future__ import annotations

import csv
import re
from pathlib import Path

import numpy as np
import pytest

from dsecmod.commands import main
from dsecmod.evaluation.predictions import is_tubelets, read_predictions
from dsecmod.model.checkpoint import load_checkpoint
from dsecmod.model.registry import MODELS
from dsecmod.shardformat.manifest import load_manifest

TINY = """\
model: {width: 8, head_channels: 16, input_size: [64, 64]}
train: {lr: 1.0e-3, lr_steps: [50], epochs: 2, batch_size: 2, crop_size: [32, 64], zoom: [0.4, 0.6]}
"""


@pytest.fixture(scope="module")
def shards(converted_root: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("shards")
    assert (
        main(
            [
                "export",
                "shards",
                str(converted_root),
                "--out",
                str(out),
                "--split",
                "synthetic",
                "--stride",
                "2",
                "--quiet",
            ]
        )
        == 0
    )
    return out


@pytest.fixture(scope="module")
def config(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("config") / "tiny.yaml"
    path.write_text(TINY)
    return path


def losses(run: Path) -> list[dict]:
    with (run / "losses.csv").open(newline="") as f:
        return list(csv.DictReader(f))


def test_list_names_every_model(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["baseline", "list"]) == 0
    out = capsys.readouterr().out
    assert all(f"\n{name} " in out for name in MODELS)
    # the counts are taken on the meta device: they are those of a real model
    from dsecmod.model.config import load_model_config
    from dsecmod.model.registry import build_model

    real = sum(p.numel() for p in build_model("renet", load_model_config("cpu-fast")).parameters()) / 1e6
    assert re.search(rf"\nrenet +[0-9.]+ +{real:.2f} ", out), out


def test_train_resume_predict_eval(
    shards: Path, config: Path, converted_root: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = tmp_path / "run"
    train = [
        "baseline",
        "train",
        "--shards",
        str(shards),
        "--model",
        "renet",
        "--train-config",
        str(config),
        "--out",
        str(run),
        "--workers",
        "0",
        "--quiet",
    ]
    assert main([*train, "--max-steps", "3"]) == 0
    first = losses(run)
    assert [int(r["step"]) for r in first] == [1, 2, 3]
    assert (run / "losses.png").stat().st_size > 1000 and (run / "run.yaml").is_file()
    assert load_checkpoint(run / "checkpoint.pt").step == 3
    # the same command with a larger budget resumes from the checkpoint; the logged steps so far stay
    assert main([*train, "--max-steps", "5"]) == 0
    resumed = losses(run)
    assert [int(r["step"]) for r in resumed] == [1, 2, 3, 4, 5] and resumed[:3] == first
    assert load_checkpoint(run / "checkpoint.pt").step == 5
    # another model into the same run folder is refused
    other = [a if a != "renet" else "rgb-only" for a in train]
    assert main([*other, "--max-steps", "6"]) == 1
    assert "other settings" in capsys.readouterr().err

    pred = tmp_path / "pred.csv"
    assert main(["baseline", "predict", str(run), "--data", str(shards), "--out", str(pred), "--quiet"]) == 0
    tubelets = read_predictions(tmp_path / "pred.tubelets.csv")
    detections = read_predictions(pred)
    assert is_tubelets(tubelets) and not is_tubelets(detections)
    test_samples = load_manifest(shards).splits["test"].samples
    starts = {(s, f) for s, f in zip(tubelets["sequence"], tubelets["start_frame"])}
    assert len(starts) == test_samples  # every test clip gave its tubelets
    assert set(tubelets["sequence"]) == {"synth_night"} and set(tubelets["class"]) == {"Moving"}
    assert np.all(tubelets["boxes"][..., 2] <= 640) and np.all(detections["y2"] <= 480)

    capsys.readouterr()
    assert (
        main(
            [
                "baseline",
                "eval",
                str(run),
                "--data",
                str(shards),
                "--gt",
                str(converted_root),
                "--split",
                "synthetic",
                "--json",
                str(tmp_path / "eval.json"),
                "--quiet",
            ]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert "F-mAP@0.5" in out and "night" in out and (tmp_path / "eval.json").is_file()


def test_train_with_workers_runs_every_epoch(shards: Path, config: Path, tmp_path: Path) -> None:
    """One loader for the run, its persistent workers: the schedule's two epochs are two full passes."""
    run = tmp_path / "run"
    assert (
        main(
            [
                "baseline",
                "train",
                "--shards",
                str(shards),
                "--model",
                "rgb-only",
                "--train-config",
                str(config),
                "--out",
                str(run),
                "--workers",
                "2",
                "--quiet",
            ]
        )
        == 0
    )
    rows = losses(run)
    per_epoch = -(-load_manifest(shards).splits["train"].samples // 2)  # batch 2
    assert [int(r["step"]) for r in rows] == list(range(1, 2 * per_epoch + 1))
    assert [int(r["epoch"]) for r in rows] == [0] * per_epoch + [1] * per_epoch


def test_the_same_seed_gives_the_same_weights(
    shards: Path, config: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Training is deterministic on the CPU: the same seed (and workers) gives bit-identical weights and losses,
    shuffled and augmented data included; another seed does not. The peak memory is reported."""
    import torch

    def run(name: str, seed: int) -> dict:
        out = tmp_path / name
        assert (
            main(
                [
                    "baseline",
                    "train",
                    "--shards",
                    str(shards),
                    "--model",
                    "renet",
                    "--train-config",
                    str(config),
                    "--out",
                    str(out),
                    "--workers",
                    "1",
                    "--seed",
                    str(seed),
                    "--max-steps",
                    "4",
                    "--quiet",
                ]
            )
            == 0
        )
        assert "peak memory" in capsys.readouterr().out
        return {
            "weights": load_checkpoint(out / "checkpoint.pt").model.state_dict(),
            "losses": [{k: v for k, v in r.items() if k != "seconds"} for r in losses(out)],
        }

    first, again, other = run("a", 3), run("b", 3), run("c", 4)
    assert first["losses"] == again["losses"] != other["losses"]
    assert all(torch.equal(first["weights"][k], again["weights"][k]) for k in first["weights"])
    assert not all(torch.equal(first["weights"][k], other["weights"][k]) for k in first["weights"])


def test_bad_inputs(tmp_path: Path, config: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert (
        main(
            [
                "baseline",
                "train",
                "--shards",
                str(tmp_path / "none"),
                "--model",
                "renet",
                "--out",
                str(tmp_path / "run"),
            ]
        )
        == 1
    )
    assert "shards folder not found" in capsys.readouterr().err
    assert (
        main(
            [
                "baseline",
                "train",
                "--shards",
                str(tmp_path),
                "--model",
                "nonet",
                "--train-config",
                str(config),
                "--out",
                str(tmp_path / "run"),
            ]
        )
        == 1
    )
    assert "unknown model 'nonet'" in capsys.readouterr().err
    assert (
        main(
            [
                "baseline",
                "predict",
                str(tmp_path / "missing"),
                "--data",
                str(tmp_path),
                "--out",
                str(tmp_path / "p.csv"),
            ]
        )
        == 1
    )
    assert "checkpoint not found" in capsys.readouterr().err


def test_the_oracle_scores_near_one(shards: Path, converted_root: Path) -> None:
    """The test clips' own targets, decoded through predict's path, find the moving objects: the decoder, the box
    mapping back to 640x480 and the metrics agree with each other."""
    from dsecmod.baseline.predict import oracle_tubelets
    from dsecmod.baseline.train import run_configs
    from dsecmod.converted import ConvertedSequence
    from dsecmod.evaluation.scoring import evaluate
    from dsecmod.labels.canonical import read_labels_or_empty
    from dsecmod.labels.collection import LabelSet
    from dsecmod.torch.shards import ShardDataset

    config, _ = run_configs("cpu-fast")
    tubelets, clips = oracle_tubelets(config, ShardDataset(shards, "test").clips(), progress=False)
    assert clips == load_manifest(shards).splits["test"].samples
    night = ConvertedSequence.open(converted_root / "synth_night")
    sets = {"synth_night": LabelSet("synth_night", *read_labels_or_empty(night.folder))}
    result = evaluate(tubelets, sets, class_agnostic=True)
    assert result.to_json()["frame_map@0.5"] > 0.8  # stride-2 clips at 96x96 cover most moving boxes


def test_sanity_data_covers_both_illuminations_in_each_part(tmp_path: Path) -> None:
    """The sanity run's data stage: the eight sequences synthesised in parallel, converted and exported with the
    synthetic split (train: three day and three night streets; test: one of each); a rerun skips every stage."""
    from dsecmod.baseline.sanity import SEQUENCES, SanityConfig, prepare_data

    config = SanityConfig(train_seconds=0.3, test_seconds=0.3)
    shards = prepare_data(tmp_path, config)
    sources = load_manifest(shards).sources
    assert sorted(sources) == sorted(name for name, *_ in SEQUENCES)
    parts = {(s.split, s.illumination) for s in sources.values()}
    assert parts == {("train", "day"), ("train", "night"), ("test", "day"), ("test", "night")}
    assert sum(s.split == "train" for s in sources.values()) == 6
    stamp = (shards / "index.json").stat().st_mtime_ns
    assert prepare_data(tmp_path, config) == shards and (shards / "index.json").stat().st_mtime_ns == stamp
