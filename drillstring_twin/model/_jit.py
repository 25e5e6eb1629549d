"""Optional numba compilation of the integration kernels.

The kernels are plain Python over numpy arrays; numba compiles them when it is installed
(cached on disk so that nodes start fast). ``DRILLSTRING_TWIN_NO_JIT=1`` (or numba's own
``NUMBA_DISABLE_JIT=1``) runs the very same code interpreted, for debugging.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any, TypeVar, cast

F = TypeVar("F", bound=Callable[..., Any])

_DISABLED = os.environ.get("DRILLSTRING_TWIN_NO_JIT", "") not in ("", "0")

try:
    if _DISABLED:
        raise ImportError("jit disabled by DRILLSTRING_TWIN_NO_JIT")
    import numba

    JIT_ENABLED = os.environ.get("NUMBA_DISABLE_JIT", "") in ("", "0")

    def jit(function: F) -> F:
        """Compile ``function`` in nopython mode with an on-disk cache."""
        return cast(F, numba.njit(cache=True, nogil=True)(function))

    def jit_parallel(function: F) -> F:
        """Compile ``function`` with ``prange`` loops run on all cores."""
        return cast(F, numba.njit(cache=True, nogil=True, parallel=True)(function))

    prange: Callable[..., range] = numba.prange

    @contextmanager
    def kernel_threads(count: int) -> Iterator[None]:
        """Within the block, run the parallel kernels launched from the calling thread on
        ``count`` threads (numba's thread count is per launching thread)."""
        previous = numba.get_num_threads()
        numba.set_num_threads(count)
        try:
            yield
        finally:
            numba.set_num_threads(previous)
except ImportError:
    JIT_ENABLED = False

    def jit(function: F) -> F:
        """No numba: run ``function`` as plain Python."""
        return function

    jit_parallel = jit
    prange = range

    @contextmanager
    def kernel_threads(count: int) -> Iterator[None]:
        """No numba: every kernel runs on the calling thread already."""
        yield
