"""What the relight kernels share: their numba flags and the active-light list of a tile.

In a module of its own so that :mod:`.kernel` and :mod:`._rot3` (whose kernel lives next to the
LLVM IR it calls, see there) both take them without importing each other.
"""
from __future__ import annotations

import os

import numba as nb

__all__ = ["FASTMATH", "CACHE", "active_lights"]

#: Reassociation and contraction (FMA) only: inputs are finite (validated by RenderingSpace).
FASTMATH = {"reassoc", "contract", "nsz"}
#: Compiled kernels are cached on disk (``_numba_cache.py``); ``RENDSPACE_NO_JIT_CACHE=1``
#: turns that off (needed to inspect the generated assembly).
CACHE = os.environ.get("RENDSPACE_NO_JIT_CACHE") is None


@nb.njit(inline="always")
def active_lights(active, t, idx):
    """Write the lights active in tile ``t`` (``active[:, t]``) to ``idx``; return their count."""
    m = 0
    for n in range(active.shape[0]):
        if active[n, t]:
            idx[m] = n
            m += 1
    return m
