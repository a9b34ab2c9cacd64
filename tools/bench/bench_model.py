"""CPU inference speed of the small reference model (ResNet-18 both streams, 288x288, K = 3) against the RGB-only
variant (the baseline ratio), torch.set_num_threads(2), eval mode, no autograd, batch 1, random inputs.

Each model also runs prepared for inference (BatchNorm folded into the convolutions, channels-last memory:
dsecmod.model.inference.prepare_for_inference). Two figures per model: a clip forward (K frames through the backbone, then the heads: one K-frame tubelet set) and
streaming (MOC's online mode: the backbone runs once per new frame, the heads on the cached K frames' features),
whose rate is the frames/s a video is processed at.

    python tools/bench/bench_model.py [--models rgb-only renet] [--repeats 5] [--threads 2]
"""

from __future__ import annotations

import argparse
from collections.abc import Callable

import torch
from timing import Row, best

from dsecmod.model.config import ModelConfig, load_model_config
from dsecmod.model.inference import prepare_for_inference
from dsecmod.model.network import MocNet
from dsecmod.model.registry import MODELS, build_model


def inputs(config: ModelConfig) -> tuple[torch.Tensor, torch.Tensor]:
    h, w = config.input_size
    return torch.randn(1, config.K, 3, h, w), torch.rand(1, config.K, config.windows, config.event_channels, h, w)


def clip_forward(model: MocNet, rgb: torch.Tensor, events: torch.Tensor) -> Callable[[], object]:
    return lambda: model(rgb, events)


def stream_step(model: MocNet, rgb: torch.Tensor, events: torch.Tensor) -> Callable[[], object]:
    """One streaming step: the newest frame's features, then the heads on the cached K frames' features."""
    c = model.config

    def frame() -> torch.Tensor:
        return model.frame_features(rgb[:, 0] if c.uses_rgb else None, events[:, 0] if c.uses_events else None)

    cached = frame()[:, None].expand(1, c.K - 1, -1, -1, -1)
    return lambda: model.heads(torch.cat([cached, frame()[:, None]], dim=1))


def main(argv: list[str] | None = None) -> list[Row]:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--models", nargs="+", default=["rgb-only", "renet"], choices=list(MODELS))
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    config = load_model_config("small")
    print(
        f"{config.input_size[1]}x{config.input_size[0]}, K = {config.K}, ResNet-{config.rgb_depth} RGB / "
        f"ResNet-{config.event_depth} events, {args.threads} threads, batch 1, "
        f"best of {args.repeats} alternating rounds"
    )
    models = {}
    for name in args.models:
        models[name] = build_model(name, config).eval()
        models[f"{name} (prepared)"] = prepare_for_inference(models[name])
    rgb, events = inputs(config)
    seconds: dict[tuple[str, str], float] = {}
    with torch.inference_mode():
        steps = {
            (name, kind): make(model, rgb, events)
            for name, model in models.items()
            for kind, make in (("clip", clip_forward), ("stream", stream_step))
        }
        for step in steps.values():
            step()  # warm-up: allocator and kernel selection
        for _ in range(args.repeats):  # rounds alternate the models, so a busy moment hits all of them
            for key, step in steps.items():
                seconds[key] = min(seconds.get(key, float("inf")), best(step, 1)[0])
    for name, model in models.items():
        params = sum(p.numel() for p in model.parameters()) / 1e6
        clip, stream = seconds[name, "clip"], seconds[name, "stream"]
        print(
            f"{name:33s} {params:6.2f} M params  clip {clip * 1e3:5.0f} ms ({1 / clip:5.2f} clips/s)  "
            f"streaming {1 / stream:5.2f} frames/s"
        )
    base = args.models[0]
    rows = []
    for name in list(models)[1:]:
        print(
            f"{name} / {base}: clip time x{seconds[name, 'clip'] / seconds[base, 'clip']:.2f}, "
            f"streaming time x{seconds[name, 'stream'] / seconds[base, 'stream']:.2f}"
        )
        rows.append(Row("model", f"{name} vs {base}, a clip forward", seconds[base, "clip"], seconds[name, "clip"]))
    return rows


if __name__ == "__main__":
    main()
