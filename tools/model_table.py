"""Regenerate the table of model variants in docs/model.md (between its model-table markers): every name of
dsecmod.model.registry.MODELS with its parameter count in the small reference config (ResNet-18 both streams),
with the paper's ResNet-101 RGB encoder, and the compute of one clip forward (288x288, K = 3).

    python tools/model_table.py
"""

from __future__ import annotations

import re
from dataclasses import replace
from pathlib import Path

import torch
from torch.utils.flop_counter import FlopCounterMode

from dsecmod.model.config import load_model_config
from dsecmod.model.network import MocNet
from dsecmod.model.registry import MODELS, build_model

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs/model.md"
BEGIN, END = "<!-- model-table:begin -->", "<!-- model-table:end -->"


def parameters(model: MocNet) -> float:
    return sum(p.numel() for p in model.parameters()) / 1e6


def clip_gflops(model: MocNet) -> float:
    """FLOPs (multiply-adds count 2) of one eval-mode clip forward at the config's size, batch 1."""
    c = model.config
    rgb = torch.zeros(1, c.K, 3, *c.input_size)
    events = torch.zeros(1, c.K, c.windows, c.event_channels, *c.input_size)
    counter = FlopCounterMode(display=False)
    with torch.inference_mode(), counter:
        model.eval()(rgb, events)
    return counter.get_total_flops() / 1e9


def table() -> str:
    small = load_model_config("small")
    rows = [
        "| model | paper row | streams | fusion stage | fusion module | E-TMA | CA | SA | params (M), ResNet-18/18 "
        "| params (M), ResNet-101/18 | GFLOPs a clip, ResNet-18/18 |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, v in MODELS.items():
        model = build_model(name, small)
        deep = parameters(build_model(name, replace(small, rgb_depth=101)))
        uses_events = model.config.uses_events
        etma = ("yes" if v.etma else "summed") if uses_events and v.fusion_stage != "input" else "-"
        attention = (
            ("yes" if v.channel_attention else "no", "yes" if v.spatial_attention else "no")
            if v.fusion_module == "bdc"
            else ("-", "-")
        )
        rows.append(
            f"| `{name}` | {v.paper} | {v.streams} | {v.fusion_stage} | {v.fusion_module} | {etma} | "
            f"{attention[0]} | {attention[1]} | {parameters(model):.2f} | {deep:.2f} | {clip_gflops(model):.1f} |"
        )
    return "\n".join(rows)


def main() -> None:
    text = DOC.read_text()
    pattern = re.compile(re.escape(BEGIN) + ".*?" + re.escape(END), re.S)
    if not pattern.search(text):
        raise SystemExit(f"{DOC} has no {BEGIN} ... {END} section")
    DOC.write_text(pattern.sub(lambda _: f"{BEGIN}\n{table()}\n{END}", text))
    print(f"wrote the model table of {DOC}")


if __name__ == "__main__":
    main()
