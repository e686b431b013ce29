"""The one way this package compiles its per-step arithmetic: `numba.njit`, cached on disk.

The kernels are compiled at their first call and cached beside their module (numba's
`cache=True`; where that folder is read-only, in the user's cache, `numba.config.CACHE_DIR`;
where no folder is writable, compiled in memory each run). `nogil`: a batch's threads may run
them beside MuJoCo's step.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TypeVar

import numba

F = TypeVar("F", bound=Callable)


def compiled(function: F) -> F:
    """numba.njit with its cache on disk where numba finds a writable folder for it (it
    raises RuntimeError at decoration where it finds none: then compiled in memory)."""
    try:
        return numba.njit(cache=True, nogil=True)(function)
    except RuntimeError:  # pragma: no cover (no writable cache folder)
        return numba.njit(nogil=True)(function)
