"""Regenerate the preview picture of docs/review.md: a synthetic night sequence (the README demo's seed), converted,
checked, and drawn by `dsecmod preview` (RGB | the three windows, labels and findings on each).

    python tools/make_review_docs.py
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from dsecmod.commands import main as dsecmod
from dsecmod.dsec.images import read_rgb, write_rgb_png
from dsecmod.review.preview import TILE_SCALE

ROOT = Path(__file__).resolve().parents[1]
ROWS = 3


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        t = Path(tmp)
        assert (
            dsecmod(
                [
                    "synth",
                    str(t / "raw"),
                    "--name",
                    "synth_night",
                    "--seconds",
                    "3",
                    "--illumination",
                    "night",
                    "--seed",
                    "1",
                    "--quiet",
                ]
            )
            == 0
        )
        assert dsecmod(["convert", str(t / "raw/synth_night"), "--out", str(t / "conv"), "--quiet"]) == 0
        seq = t / "conv/synth_night"
        dsecmod(["labels", "check", str(seq), "--converted", str(seq), "--json", str(t / "report.json")])
        assert (
            dsecmod(
                [
                    "preview",
                    str(seq),
                    "--report",
                    str(t / "report.json"),
                    "--out",
                    str(t / "preview"),
                    "--every",
                    "12",
                    "--no-video",
                    "--quiet",
                ]
            )
            == 0
        )
        sheet = read_rgb(t / "preview/sheet_000.png")
        out = ROOT / "docs/images/preview_night.png"
        write_rgb_png(out, sheet[: ROWS * int(480 * TILE_SCALE)])
        print(f"wrote {out}")


if __name__ == "__main__":
    main()
