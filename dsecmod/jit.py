"""numba's compiler for dsecmod's kernels: cached on disk where numba finds a writable cache folder (beside the
module, NUMBA_CACHE_DIR or the user's cache), compiled once per process where none is writable (a read-only
install and no writable $HOME), instead of failing at import."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar, cast

import numba

Kernel = TypeVar("Kernel", bound=Callable[..., Any])


def njit(fastmath: bool = False) -> Callable[[Kernel], Kernel]:
    """`numba.njit(cache=True, nogil=True, fastmath=...)`, without the cache when numba has nowhere to keep it."""

    def compile_kernel(func: Kernel) -> Kernel:
        try:
            kernel = numba.njit(func, cache=True, nogil=True, fastmath=fastmath)
        except RuntimeError as exc:  # numba: "cannot cache function ...: no locator available for file ..."
            if "no locator available" not in str(exc):
                raise
            kernel = numba.njit(func, cache=False, nogil=True, fastmath=fastmath)
        return cast(Kernel, kernel)  # the dispatcher is called as the function it compiles

    return compile_kernel
