"""The Gram matrix kept with a rendering space: computed once, stored in the space file.

The *cross-band* Gram ``F[(n, c), (m, d)] = Σ_p B_n[p, c] B_m[p, d]`` (float64, index
``n·C + c``) holds the Gram matrices of every fit mode without a mask:

* ``matrix``: ``F`` itself;  * ``rgb``: ``F[c::C, c::C]`` per band ``c``;
* ``scalar``: ``Σ_c F[c::C, c::C]``.

:func:`rendspace_photo.io.store.save_space` stores ``F`` (of the values as stored, half or
float) in the header; :func:`~rendspace_photo.io.store.load_space` checks its diagonal against
the per-band energies of the pixels it read (a file edited by another tool is caught) and hands
it to :func:`rendspace_photo.inverse.fit`, so a fit costs one pass over the basis instead of two.
"""
from __future__ import annotations

import base64

import numba as nb
import numpy as np

__all__ = ["cross_gram", "grams_from_cross", "band_energy", "encode_gram", "decode_gram",
           "MAX_STORED_UNKNOWNS", "attach_gram"]

#: Largest ``N·C`` whose cross Gram is stored in the header (192² float64 ≈ 300 kB).
MAX_STORED_UNKNOWNS = 192


def cross_gram(images) -> np.ndarray:
    """``F`` of a basis, one chunked float64 pass."""
    from .normal import gram_pass

    return gram_pass("matrix", images, None)[0].G


def grams_from_cross(F: np.ndarray, C: int) -> dict:
    """Per-mode lists of Gram matrices, as :func:`~rendspace_photo.inverse.normal.gram_pass`
    returns them (``G`` of each sub-problem)."""
    per_band = [np.ascontiguousarray(F[c::C, c::C]) for c in range(C)]
    return {"matrix": [F.copy()], "rgb": per_band, "scalar": [np.sum(per_band, axis=0)]}


@nb.njit(parallel=True, cache=True)
def _energy(B, C):
    N, L = B.shape
    out = np.zeros((N, C))
    for n in nb.prange(N):
        row = B[n]
        for j in range(L):
            v = np.float64(row[j])
            out[n, j % C] += v * v
    return out


def band_energy(images) -> np.ndarray:
    """``Σ_p B_n[p, c]²`` per light and band, float64, shape (N, C) — the diagonal of ``F``."""
    imgs = np.asarray(images)
    flat = imgs.reshape(imgs.shape[0], -1)
    if flat.dtype == np.float16:  # numba has no float16 arithmetic: convert a light at a time
        return np.stack([_energy(flat[n:n + 1].astype(np.float32), imgs.shape[-1])[0]
                         for n in range(flat.shape[0])])
    return _energy(flat, imgs.shape[-1])


def encode_gram(F: np.ndarray) -> dict:
    """JSON-able form of ``F`` (little-endian float64, base64)."""
    return {"layout": "n*C+c", "shape": list(F.shape),
            "float64_le_base64": base64.b64encode(np.ascontiguousarray(F, "<f8").tobytes())
            .decode("ascii")}


def decode_gram(obj, k: int) -> np.ndarray | None:
    """``F`` from :func:`encode_gram`'s form, or None if it is malformed or of the wrong size."""
    try:
        if obj.get("layout") != "n*C+c" or list(obj["shape"]) != [k, k]:
            return None
        F = np.frombuffer(base64.b64decode(obj["float64_le_base64"]), "<f8").reshape(k, k)
    except (AttributeError, KeyError, TypeError, ValueError):
        return None
    return F.astype(np.float64) if np.all(np.isfinite(F)) else None


def attach_gram(space, F: np.ndarray, *, rtol: float = 1e-9) -> bool:
    """Keep ``F`` with ``space`` for later fits if its diagonal matches the pixels."""
    C = space.n_bands
    e = band_energy(space.images).reshape(-1)
    d = np.diag(F)
    if not np.allclose(d, e, rtol=rtol, atol=rtol * max(float(e.max(initial=0.0)), 1e-300)):
        return False
    space.derived["gram"] = grams_from_cross(np.asarray(F), C)
    return True
