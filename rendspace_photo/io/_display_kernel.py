"""The compiled pass of :func:`rendspace_photo.io.display_codes.encode_into` (numba), in its own
module so that small images, encoded in numpy, never import numba."""
from __future__ import annotations

import numba as nb
import numpy as np

__all__ = ["codes_kernel"]


@nb.njit(parallel=True, cache=True)
def codes_kernel(img, M, lut, edges, out, counts):  # pragma: no cover (compiled)
    P = img.shape[0]
    chunks = counts.shape[0]
    step = (P + chunks - 1) // chunks
    top = np.float32(lut.shape[0] - 1)
    for k in nb.prange(chunks):
        over = 0
        under = 0
        bad = 0
        for p in range(k * step, min(P, (k + 1) * step)):
            r = img[p, 0]
            g = img[p, 1]
            b = img[p, 2]
            hi = False
            lo = False
            nf = False
            for c in range(3):
                v = M[c, 0] * r + M[c, 1] * g + M[c, 2] * b
                if not (v == v) or v == np.inf or v == -np.inf:
                    nf = True
                    v = np.float32(0.0)
                elif v > 1.0:
                    hi = True
                    v = np.float32(1.0)
                elif v < 0.0:
                    lo = True
                    v = np.float32(0.0)
                q = np.int64(lut[int(v * top + np.float32(0.5))])
                while v < edges[q]:
                    q -= 1
                while v >= edges[q + 1]:
                    q += 1
                out[p, c] = q
            if out.shape[1] == 4:
                out[p, 3] = 255
            over += hi
            under += lo
            bad += nf
        counts[k, 0] = over
        counts[k, 1] = under
        counts[k, 2] = bad
