"""numba's compiler for dsecmod's kernels: cached on disk where numba finds a writable cache folder (beside the
module, NUMBA_CACHE_DIR or the user's cache), compiled once per process where none is writable (a read-only
install and no writable $HOME), instead of failing at import."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar

import numba

Kernel = TypeVar("Kernel", bound=Callable[..., Any])


def njit(**options: bool) -> Callable[[Kernel], Kernel]:
    """`numba.njit(cache=True, nogil=True, **options)`, without the cache when numba has nowhere to keep it."""

    def compile_kernel(func: Kernel) -> Kernel:
        try:
            kernel: Kernel = numba.njit(cache=True, nogil=True, **options)(func)
        except RuntimeError as exc:  # numba: "cannot cache function ...: no locator available for file ..."
            if "no locator available" not in str(exc):
                raise
            kernel = numba.njit(cache=False, nogil=True, **options)(func)
        return kernel

    return compile_kernel
