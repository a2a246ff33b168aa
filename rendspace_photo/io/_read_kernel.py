"""The compiled de-interleave of :meth:`rendspace_photo.io.lazy.LazyBasis.read_rows` (numba), in
its own module so that small reads, copied in numpy, never import numba.

A decoded EXR chunk holds the file's channels interleaved per pixel, ``(rows, W, S)``; a block
is wanted light-major, ``(n, rows, W, C)``. numpy copies that at about 0.7 GB/s (each light's
``C`` values are a 6-byte run every ``2·S`` bytes: 13 ms per 32-row step of 16 lights × 2828 px,
measured), the compiled loop at memory speed, and it checks finiteness on the bits on the way
(an all-ones exponent: ``0x7C00`` for half, ``0x7F800000`` for float), writing +0 where a value
is NaN/Inf — what the numpy path does. The values are copied as their bit patterns: bit for bit.
``nogil``: the decoder threads run it side by side.
"""
from __future__ import annotations

import numba as nb

__all__ = ["deinterleave"]

_SIGS = [f"int64({t}[:, :, ::1], int64[:, ::1], {t}[:, :, :, :], {t})" for t in ("uint16",
                                                                                  "uint32")]


@nb.njit(_SIGS, nogil=True, cache=True)
def deinterleave(data, want, out, mask):  # pragma: no cover (compiled)
    """Copy ``data[y, x, want[i, c]]`` to ``out[i, y, x, c]``; with ``mask`` ≠ 0 a value whose
    ``mask`` bits are all set (NaN/Inf) is written as 0 and counted. Returns that count."""
    n, C = want.shape
    rows, W = data.shape[0], data.shape[1]
    bad = 0
    for y in range(rows):          # one decoded row stays in L2 cache while every light's is cut
        for i in range(n):
            dst = out[i, y]
            for c in range(C):
                k = want[i, c]
                if mask == 0:
                    for x in range(W):
                        dst[x, c] = data[y, x, k]
                else:
                    for x in range(W):
                        v = data[y, x, k]
                        if (v & mask) == mask:
                            v = 0
                            bad += 1
                        dst[x, c] = v
    return bad
