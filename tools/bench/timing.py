"""The one timing helper of the benchmarks: shortest wall time of repeated calls (each bench imports it)."""

from __future__ import annotations

import time
from collections.abc import Callable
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
