"""The one timing helper of the benchmarks: shortest wall time of repeated calls (each bench imports it), and the
`Row` every bench's `main` returns for `run_all.py`'s table."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TypeVar

T = TypeVar("T")


def best(f: Callable[[], T], repeats: int = 5) -> tuple[float, T]:
    """Shortest wall time of `repeats` calls of `f`, and the last result."""
    times = []
    out: T
    for _ in range(repeats):
        a = time.perf_counter()
        out = f()
        times.append(time.perf_counter() - a)
    return min(times), out


@dataclass(frozen=True)
class Row:
    """One comparison a bench made: `ours` against `baseline`, both in `unit` (seconds unless said), lower is better.

    The target, where docs/benchmarks.md states one, is `max_ratio` (ours / baseline at most this: a "2x faster"
    target is 0.5) or `max_ours` (ours at most this, in `unit`)."""

    bench: str
    what: str  # "ours vs baseline"
    baseline: float
    ours: float
    max_ratio: float | None = None
    max_ours: float | None = None
    unit: str = "s"

    @property
    def ratio(self) -> float:
        return self.ours / self.baseline if self.baseline else float("inf")

    @property
    def target(self) -> str:
        if self.max_ratio is not None:
            return f"<= {self.max_ratio:.3g}x"
        if self.max_ours is not None:
            return f"<= {self.max_ours:.3g} {self.unit}"
        return ""

    @property
    def verdict(self) -> str:
        if self.max_ratio is not None:
            return "pass" if self.ratio <= self.max_ratio else "FAIL"
        if self.max_ours is not None:
            return "pass" if self.ours <= self.max_ours else "FAIL"
        return ""


def _value(v: float, unit: str) -> str:
    if unit != "s":
        return f"{v:.4g} {unit}"
    return f"{v * 1e3:.3g} ms" if v < 1 else f"{v:.3g} s"


def table(rows: list[Row]) -> str:
    """The rows as one Markdown table (ratio = ours / baseline: below 1 is ours faster or smaller)."""
    lines = [
        "| benchmark | ours vs baseline | baseline | ours | ratio | target | result |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r.bench} | {r.what} | {_value(r.baseline, r.unit)} | {_value(r.ours, r.unit)} | {r.ratio:.3g}x "
            f"| {r.target} | {r.verdict} |"
        )
    return "\n".join(lines)
