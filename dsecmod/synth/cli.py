"""`dsecmod synth`: argument handling and the closing summary."""

from __future__ import annotations

import argparse
import time

from dsecmod.dsec.calibration import read_calibration
from dsecmod.synth.generate import SynthConfig, synthesize


def main(args: argparse.Namespace) -> int:
    config = SynthConfig(seconds=args.seconds, seed=args.seed, illumination=args.illumination,
                         sim_rate_hz=args.sim_rate)
    calibration = read_calibration(args.calib) if args.calib else None
    start = time.perf_counter()
    result = synthesize(args.out, args.name, config, calibration, overwrite=args.overwrite, progress=not args.quiet)
    elapsed = time.perf_counter() - start
    print(f"wrote {result.path}")
    print(f"  {result.n_events:,} events ({result.n_events / config.seconds / 1e6:.2f} M/s), "
          f"{result.n_frames} frames, {result.n_boxes} boxes of {result.n_tracks} tracks, "
          f"{config.illumination}, seed {config.seed}, in {elapsed:.1f} s")
    return 0
