"""Matrix products of the synthetic street without BLAS, so a seed gives the same street on every CPU.

BLAS kernels are chosen per CPU and differ in their last bits (OpenBLAS's SkylakeX and Haswell kernels gave two
different events.h5 for one seed: a last-bit change of a pixel's intensity moves a threshold crossing). Here each
product is elementwise multiplies and adds in a fixed order, which IEEE arithmetic rounds the same everywhere. The
matrices are small (3x3, 4x4, an N x 3 point list, an RGB image against 3 weights), so the loops cost nothing.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import cast

import numpy as np


def matmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """`a @ b` for a 1-D or 2-D `b` (and any leading axes of `a`), summed over the shared axis in index order."""
    a, b = np.asarray(a), np.asarray(b)
    terms: Iterator[np.ndarray]
    if a.ndim == 1 and b.ndim == 2:  # vector @ matrix: row k of b weighted by a[k]
        terms = (a[k] * b[k] for k in range(b.shape[0]))
    elif b.ndim == 1:  # (..., K) @ (K,): the last axis of a weighted by b
        terms = (a[..., k] * b[k] for k in range(b.shape[0]))
    else:  # (..., M, K) @ (K, N)
        terms = (a[..., :, k, None] * b[k] for k in range(b.shape[0]))
    total = next(terms)
    for term in terms:
        total = total + term
    return cast(np.ndarray, total)
