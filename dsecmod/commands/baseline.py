"""`dsecmod baseline list | train | predict | eval | sanity`: the bundled models as sanity baselines."""

from __future__ import annotations

import argparse
from pathlib import Path

from dsecmod.commands.arguments import deprecated_alias, name_list
from dsecmod.commands.evaluate import EVAL_REPORT
from dsecmod.errors import DsecmodError
from dsecmod.files import output_file, output_folder, replaceable_report

SUMMARY = "train, predict and score the bundled RENet and its fusion alternatives"
DESCRIPTION = """\
The bundled models (docs/model.md) as sanity baselines: list them, train one on exported shards
(resumable run folders), write its predictions in the evaluation formats, score them, or run the whole
synthetic sanity check (docs/baselines.md).

example: dsecmod baseline train --shards shards --model renet --train-config cpu-fast --out runs/renet && \\
         dsecmod baseline eval runs/renet --data shards --gt converted --split-file synthetic"""


def configure(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of `dsecmod baseline`: its actions list, train, predict, eval and sanity, each with its own."""
    sub = parser.add_subparsers(dest="action", metavar="ACTION", required=True)
    sub.add_parser("list", help="the model names (the paper's Table I and ablations) with parameter counts")

    train = sub.add_parser(
        "train",
        help="train a model on exported shards (resumes a run folder)",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description=(
            "Train on the train split of an export (dsecmod export shards). RUN gets run.yaml,\n"
            "checkpoint.pt (every epoch and at the end), losses.csv and losses.png; rerunning the\n"
            "same command resumes.\n\n"
            "example: dsecmod baseline train --shards shards --model renet --train-config cpu-fast \\\n"
            "           --out runs/renet --max-steps 200"
        ),
    )
    train.add_argument("--shards", required=True, help="folder written by dsecmod export shards")
    train.add_argument("--model", required=True, help="a name of `dsecmod baseline list`")
    train_config = train.add_argument(
        "--train-config",
        default="paper",
        metavar="NAME|FILE",
        help="annotations/model/NAME (paper: the paper's schedule; cpu-fast: minutes on a CPU) or a "
        "YAML file with model:/train: sections (default: %(default)s)",
    )
    train.add_argument("--out", required=True, metavar="RUN", help="run folder")
    train.add_argument("--max-steps", type=int, help="stop after N optimiser steps (smoke runs)")
    train.add_argument("--minutes", type=float, help="stop after this much training time")
    train.add_argument("--device", choices=("cpu", "cuda"), default="cpu")
    deprecated_alias(train, "--config", train_config)
    loader_workers = train.add_argument(
        "--loader-workers", type=int, default=1, metavar="N", help="DataLoader worker processes (default: %(default)s)"
    )
    deprecated_alias(train, "--workers", loader_workers)
    train.add_argument("--seed", type=int, default=0)
    train.add_argument("--quiet", action="store_true")

    for name, summary in (
        ("predict", "predictions of a trained run: PRED.csv (per frame) + PRED.tubelets.csv"),
        ("eval", "predict, then score with dsecmod eval (F-mAP@0.5, V-mAP@0.2/0.5)"),
    ):
        p = sub.add_parser(name, help=summary)
        p.add_argument("run", metavar="RUN", help="a run folder (or a checkpoint.pt)")
        p.add_argument("--data", required=True, help="shards (their test split) or a converted root")
        p.add_argument("--part", default="test", help="split part to predict (default: %(default)s)")
        split = p.add_argument(
            "--split-file",
            default="dsec-mod",
            metavar="NAME|FILE",
            help="split of a converted root (annotations/splits/ name or YAML; default: %(default)s)",
        )
        deprecated_alias(p, "--split", split)
        p.add_argument("--device", choices=("cpu", "cuda"), default="cpu")
        p.add_argument(
            "--top",
            type=int,
            help="tubelets kept per clip, highest scores first (default: dsecmod.baseline.predict's TOP_PER_CLIP)",
        )
        p.add_argument("--quiet", action="store_true")
        if name == "predict":
            p.add_argument("--out", required=True, metavar="PRED.csv", help="per-frame detections CSV")
        else:
            p.add_argument("--gt", required=True, metavar="LABELS", help="ground truth (as dsecmod eval --gt)")
            p.add_argument("--json", metavar="OUT", help="also write the scores as JSON")

    sanity = sub.add_parser(
        "sanity",
        help="synthesise, convert, export, train RENet and RGB-only, score both",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description=(
            "The sanity baselines of docs/baselines.md, end to end in OUT: synthetic day and\n"
            "night sequences for train and test, converted, exported, then each model trained\n"
            "once per seed, an untrained one and an oracle beside them, all scored on the test part.\n\n"
            "example: dsecmod baseline sanity sanity"
        ),
    )
    sanity.add_argument("out", metavar="OUT")
    sanity.add_argument("--models", default="renet,rgb-only", help="comma-separated (default: %(default)s)")
    sanity_config = sanity.add_argument(
        "--train-config",
        default="sanity",
        metavar="NAME|FILE",
        help="model and training config, as baseline train's (default: %(default)s)",
    )
    deprecated_alias(sanity, "--config", sanity_config)
    sanity.add_argument(
        "--seeds",
        default="0,1,2",
        help="comma-separated training seeds; each model is trained once per seed and the table shows "
        "the mean and spread (default: %(default)s)",
    )
    sanity.add_argument(
        "--minutes",
        type=float,
        help="cap on each model's training time (off by default: the config's schedule, the same "
        "steps for every model, decides, so results do not depend on the machine's speed)",
    )
    sanity.add_argument("--max-steps", type=int, help="also stop each model after N steps")
    sanity.add_argument(
        "--train-seconds",
        type=float,
        default=10.0,
        help="length of each synthetic train sequence (default: %(default)s)",
    )
    sanity.add_argument(
        "--test-seconds", type=float, default=8.0, help="length of each synthetic test sequence (default: %(default)s)"
    )
    sanity.add_argument("--workers", type=int, default=2, help="conversion processes (default: %(default)s)")


def main(args: argparse.Namespace) -> int:
    """Run `dsecmod baseline ACTION`: list the models, train one, write a run's predictions, score them, or run the
    sanity baselines; exit status 0 (a user error is a DsecmodError, status 1)."""
    if args.action == "list":
        return _list()
    if args.action == "train":
        return _train(args)
    if args.action == "sanity":
        return _sanity(args)
    from dsecmod.baseline.predict import predict

    if args.action == "eval" and args.json:
        replaceable_report(args.json, EVAL_REPORT)
    out = (
        output_file(args.out, "--out predictions")
        if args.action == "predict"
        else _run_folder(args.run) / f"pred_{args.part}.csv"
    )
    report = predict(args.run, args.data, out, args.split_file, args.part, args.device, not args.quiet, args.top)
    print(
        f"{report.clips} clips -> {report.tubelets:,} tubelets ({report.tubelets_path}) and {report.detections:,} "
        f"per-frame detections ({report.detections_path}) in {report.seconds:.1f} s"
    )
    if args.action == "predict":
        return 0
    return _evaluate(report.tubelets_path, report.taxonomy == "moving", args.gt, args.part, args.split_file, args.json)


def _evaluate(tubelets: Path, agnostic: bool, gt: str, part: str, split: str, json_out: str | None) -> int:
    """Score a run's tubelets as `dsecmod eval --by illumination` does, class-agnostic when the model is (the
    release's one class)."""
    from dsecmod.commands.evaluate import report
    from dsecmod.evaluation.ground_truth import illumination_by_sequence, split_part
    from dsecmod.evaluation.predictions import read_predictions
    from dsecmod.evaluation.scoring import evaluate
    from dsecmod.labels.collection import load_label_sets

    sets = split_part(load_label_sets(gt), part, split, gt)
    predictions = read_predictions(tubelets)
    result = evaluate(predictions, sets, illumination=illumination_by_sequence(list(sets), gt), class_agnostic=agnostic)
    report(result, len(sets), "tubelets", len(predictions), tubelets, json_out)
    return 0


def _sanity(args: argparse.Namespace) -> int:
    from dsecmod.baseline.sanity import SanityConfig, run_sanity

    config = SanityConfig(
        models=name_list(args.models),
        config=args.train_config,
        seeds=_seeds(args.seeds),
        minutes=args.minutes,
        max_steps=args.max_steps,
        train_seconds=args.train_seconds,
        test_seconds=args.test_seconds,
        workers=args.workers,
    )
    run_sanity(Path(args.out), config, log=lambda line: print(line, flush=True))
    return 0


def _seeds(text: str) -> tuple[int, ...]:
    try:
        seeds = tuple(int(s) for s in text.split(",") if s.strip())
    except ValueError:
        raise DsecmodError(
            f"--seeds must be comma-separated integers, got '{text}'", fix="use e.g. --seeds 0,1,2"
        ) from None
    if not seeds:
        raise DsecmodError("--seeds names no seed", fix="use e.g. --seeds 0,1,2")
    return seeds


def _run_folder(run: str | Path) -> Path:
    run = Path(run)
    return run if run.is_dir() else run.parent


def _list() -> int:
    import torch

    from dsecmod.model.config import load_model_config
    from dsecmod.model.registry import MODELS, build_model

    small, fast = load_model_config("small"), load_model_config("cpu-fast")
    print(f"{'model':24} {'params small (M)':>16} {'params cpu-fast (M)':>19}  what")
    for name, variant in MODELS.items():
        with torch.device("meta"):  # shapes only: no memory and no random initialisation (70 % of a build's time)
            counts = [sum(p.numel() for p in build_model(name, c).parameters()) / 1e6 for c in (small, fast)]
        print(f"{name:24} {counts[0]:16.2f} {counts[1]:19.2f}  {variant.summary}")
    return 0


def _train(args: argparse.Namespace) -> int:
    from dsecmod.baseline.train import RunSettings, train

    if not Path(args.shards).is_dir():
        raise DsecmodError("shards folder not found", args.shards, "export them first: dsecmod export shards ...")
    output_folder(args.out, "run folder")
    report = train(
        RunSettings(args.model, args.train_config, str(Path(args.shards).resolve()), args.seed),
        args.out,
        max_steps=args.max_steps,
        minutes=args.minutes,
        device=args.device,
        workers=args.loader_workers,
        progress=not args.quiet,
    )
    print(
        f"{args.model}: {report.steps} steps ({report.epochs} epochs) in {report.seconds:.0f} s; loss "
        f"{report.first_loss:.3f} -> {report.last_loss:.3f} (mean of the last 20); checkpoint {report.checkpoint}; "
        f"losses in {Path(args.out) / 'losses.csv'} and losses.png; {report.memory_summary()}"
    )
    return 0
