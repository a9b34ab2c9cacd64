"""Matrix products of the synthetic street without BLAS, so a seed gives the same street on every CPU.

BLAS kernels are chosen per CPU and differ in their last bits (OpenBLAS's SkylakeX and Haswell kernels gave two
different events.h5 for one seed: a last-bit change of a pixel's intensity moves a threshold crossing). Here each
product is elementwise multiplies and adds in a fixed order, which IEEE arithmetic rounds the same everywhere. The
matrices are small (3x3, 4x4, an N x 3 point list, an RGB image against 3 weights), so the loops cost nothing.

Most products are of 3x3 poses and a few points, a quarter of a million in a 2 s street: those go through two small
compiled loops (the same multiplies and adds in the same order, so the same bits; numba contracts no multiply-add
without fastmath), at a quarter of numpy's per-call overhead.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import cast

import numpy as np

from dsecmod.jit import njit

SMALL_ELEMENTS = 64  # float64 operands up to this size go through the compiled loops


def matmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """`a @ b` for a 1-D or 2-D `b` (and any leading axes of `a`), summed over the shared axis in index order."""
    a, b = np.asarray(a), np.asarray(b)
    if a.dtype == b.dtype == np.float64 and a.ndim == 2 and a.size <= SMALL_ELEMENTS and b.size <= SMALL_ELEMENTS:
        if a.shape[1] != b.shape[0]:
            raise ValueError(f"matmul: shapes {a.shape} and {b.shape} do not share their inner axis")
        if b.ndim == 2:
            return _matrix_matrix(a, b)
        if b.ndim == 1:
            return _matrix_vector(a, b)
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


@njit()
def _matrix_matrix(a: np.ndarray, b: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    out = np.empty((a.shape[0], b.shape[1]))
    for i in range(a.shape[0]):
        for j in range(b.shape[1]):
            total = a[i, 0] * b[0, j]
            for k in range(1, a.shape[1]):
                total = total + a[i, k] * b[k, j]
            out[i, j] = total
    return out


@njit()
def _matrix_vector(a: np.ndarray, b: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    out = np.empty(a.shape[0])
    for i in range(a.shape[0]):
        total = a[i, 0] * b[0]
        for k in range(1, a.shape[1]):
            total = total + a[i, k] * b[k]
        out[i] = total
    return out
