"""`dsecmod synth`: write a synthetic DSEC sequence with ground-truth labels."""

from __future__ import annotations

import argparse
import time

from dsecmod.protocol import ILLUMINATIONS

SUMMARY = "write a synthetic DSEC sequence with ground-truth labels"
DESCRIPTION = """\
Render a street with moving road users of every DSEC-MOD class through a DSEC calibration and write
OUT/NAME/ in DSEC's exact layout: events/left/events.h5 (Blosc-ZSTD), events/left/rectify_map.h5,
images/left/rectified/%06d.png (1440x1080), images/timestamps.txt, images/left/exposure_timestamps.txt,
calibration/cam_to_cam.yaml, plus labels.csv and labels.yaml (boxes in the rectified event frame).

example: dsecmod synth data --name night_00 --seconds 5 --illumination night --seed 3"""


def configure(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of `dsecmod synth`: OUT, the sequence name, duration, seed, illumination, ego drive,
    calibration, simulation rate and `--overwrite`."""
    parser.add_argument("out", help="folder to write the sequence into (created): OUT/NAME/")
    parser.add_argument("--name", default="synthetic_00_a", help="sequence name (default: %(default)s)")
    parser.add_argument("--seconds", type=float, default=10.0, help="duration in seconds (default: %(default)s)")
    parser.add_argument("--seed", type=int, default=0, help="random seed; same seed, same files (default: %(default)s)")
    parser.add_argument(
        "--illumination",
        choices=ILLUMINATIONS,
        default="day",
        help="light level: exposure, noise, lights (default: %(default)s)",
    )
    parser.add_argument(
        "--ego",
        choices=("auto", "straight", "stop", "curve", "stop+curve"),
        default="auto",
        help="the ego's drive: a stop (the world goes still) and an S-bend (the image rotates) "
        "test moving/static decisions; auto: seed mod 4 picks stop+curve, curve, stop, straight, "
        "each where the duration allows (stop >= 8 s, curve >= 5 s) (default: %(default)s)",
    )
    parser.add_argument("--calib", help="a real cam_to_cam.yaml to render through instead of the synthetic rig")
    parser.add_argument(
        "--sim-rate",
        type=float,
        default=500.0,
        help="event-camera samples per second; higher is finer and slower (default: %(default)s)",
    )
    parser.add_argument("--overwrite", action="store_true", help="replace OUT/NAME if it exists")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def main(args: argparse.Namespace) -> int:
    """Run `dsecmod synth`: write the synthetic sequence into OUT/NAME/ and print its figures (events, frames, boxes,
    tracks); exit status 0."""
    from dsecmod.dsec.calibration import read_calibration
    from dsecmod.synth.generate import SynthConfig, synthesize

    config = SynthConfig(
        seconds=args.seconds, seed=args.seed, illumination=args.illumination, sim_rate_hz=args.sim_rate, ego=args.ego
    )
    calibration = read_calibration(args.calib) if args.calib else None
    start = time.perf_counter()
    result = synthesize(args.out, args.name, config, calibration, overwrite=args.overwrite, progress=not args.quiet)
    elapsed = time.perf_counter() - start
    print(f"wrote {result.path}")
    print(
        f"  {result.n_events:,} events ({result.n_events / config.seconds / 1e6:.2f} M/s), "
        f"{result.n_frames} frames, {result.n_boxes} boxes of {result.n_tracks} tracks, "
        f"{config.illumination}, seed {config.seed}, drive {config.manoeuvres}, in {elapsed:.1f} s"
    )
    return 0
