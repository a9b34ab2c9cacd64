"""CPU inference speed of the small reference model (ResNet-18 both streams, 288x288, K = 3) against the RGB-only
variant (the baseline ratio), torch.set_num_threads(2), eval mode, no autograd, batch 1, random inputs.

Two figures per model: a clip forward (K frames through the backbone, then the heads: one K-frame tubelet set) and
streaming (MOC's online mode: the backbone runs once per new frame, the heads on the cached K frames' features),
whose rate is the frames/s a video is processed at.

    python tools/bench/bench_model.py [--models rgb-only renet] [--repeats 3] [--threads 2]
"""

from __future__ import annotations

import argparse

import torch
from timing import best

from dsecmod.model.config import load_model_config
from dsecmod.model.network import MocNet
from dsecmod.model.registry import MODELS, build_model


def clip_and_stream_seconds(model: MocNet, repeats: int) -> tuple[float, float]:
    """Best wall time of one clip forward and of one streaming step (one frame's features + the heads)."""
    c = model.config
    h, w = c.input_size
    rgb = torch.randn(1, c.K, 3, h, w)
    events = torch.rand(1, c.K, c.windows, c.event_channels, h, w)
    with torch.inference_mode():
        model(rgb, events)  # warm-up: allocator and kernel selection
        clip, _ = best(lambda: model(rgb, events), repeats)
        cached = model.frame_features(rgb[:, 0] if c.uses_rgb else None, events[:, 0] if c.uses_events else None)
        window = cached[:, None].expand(1, c.K, *cached.shape[1:])

        def stream_step() -> dict[str, torch.Tensor]:
            new = model.frame_features(rgb[:, 0] if c.uses_rgb else None, events[:, 0] if c.uses_events else None)
            return model.heads(torch.cat([window[:, 1:], new[:, None]], dim=1))

        stream, _ = best(stream_step, repeats)
    return clip, stream


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--models", nargs="+", default=["rgb-only", "renet"], choices=list(MODELS))
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    config = load_model_config("small")
    print(f"{config.input_size[1]}x{config.input_size[0]}, K = {config.K}, ResNet-{config.rgb_depth} RGB / "
          f"ResNet-{config.event_depth} events, {args.threads} threads, batch 1, best of {args.repeats}")
    results = {}
    for name in args.models:
        model = build_model(name, config).eval()
        params = sum(p.numel() for p in model.parameters()) / 1e6
        clip, stream = clip_and_stream_seconds(model, args.repeats)
        results[name] = (clip, stream)
        print(f"{name:22s} {params:6.2f} M params  clip forward {clip * 1e3:7.0f} ms ({1 / clip:5.2f} clips/s)  "
              f"streaming {1 / stream:5.2f} frames/s")
    baseline = results[args.models[0]]
    for name, (clip, stream) in list(results.items())[1:]:
        print(f"{name} / {args.models[0]}: clip time x{clip / baseline[0]:.2f}, streaming time x{stream / baseline[1]:.2f}")


if __name__ == "__main__":
    main()
