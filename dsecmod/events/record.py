"""The `Events` record shared by every stage: four aligned numpy arrays."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Events:
    """Events as DSEC stores them, with absolute time.

    x, y: uint16 pixel column and row; p: uint8 polarity (1 = ON, 0 = OFF); t: int64 absolute microseconds,
    non-decreasing. The arrays are views where possible, never copied without need.
    """

    x: np.ndarray
    y: np.ndarray
    p: np.ndarray
    t: np.ndarray

    def __post_init__(self) -> None:
        n = len(self.t)
        if not (len(self.x) == len(self.y) == len(self.p) == n):
            raise ValueError(f"event arrays differ in length: x={len(self.x)} y={len(self.y)} p={len(self.p)} t={n}")

    def __len__(self) -> int:
        return len(self.t)

    @classmethod
    def empty(cls) -> Events:
        return cls(x=np.empty(0, np.uint16), y=np.empty(0, np.uint16), p=np.empty(0, np.uint8), t=np.empty(0, np.int64))

    @classmethod
    def concatenate(cls, parts: list[Events]) -> Events:
        if not parts:
            return cls.empty()
        return cls(
            x=np.concatenate([e.x for e in parts]),
            y=np.concatenate([e.y for e in parts]),
            p=np.concatenate([e.p for e in parts]),
            t=np.concatenate([e.t for e in parts]),
        )

    def __getitem__(self, index: slice | np.ndarray) -> Events:
        return Events(x=self.x[index], y=self.y[index], p=self.p[index], t=self.t[index])

    @property
    def duration_us(self) -> int:
        return int(self.t[-1] - self.t[0]) if len(self) else 0
