"""What a basis holds: energy per light, dead lights, near-duplicates, rank and conditioning.

The Gram matrix ``G_ij = I_i · I_j`` (paper §7: the sum over all pixels and bands of the
pointwise product; :func:`rendspace_photo.gram.gram_matrix`) is accumulated in float64 in one
chunked pass. Scaling it to unit diagonal gives the matrix of cosines between lights; its
eigenvalues give the rank (singular values below the storage's machine epsilon, relative,
count as zero — the tolerance ``rendspace fit`` uses, :data:`rendspace_photo.gram.RANK_RTOL`)
and the condition number of the column-scaled basis, ``κ = sqrt(λ_max / λ_min)`` — the
numbers that say how well a fit against this basis is posed (``docs/match-reference.md``,
numerics) and whether two lights are the same light twice.
"""
from __future__ import annotations

import numpy as np

from .blocks import light_stats
from .cluster import scheduled
from .gram import RANK_RTOL, gram_matches, gram_matrix

__all__ = ["gram_matrix", "gram_matches", "basis_stats", "space_report", "DEAD_TOLERANCE",
           "DUPLICATE_COSINE"]

#: A light whose largest |value| is at most this fraction of the basis maximum is dead.
DEAD_TOLERANCE = 1e-7
#: Two lights whose images have cosine similarity at least this are near-duplicates.
DUPLICATE_COSINE = 0.999


def basis_stats(space, *, gram: bool = False) -> dict:
    """:func:`rendspace_photo.blocks.light_stats` of a space, computed once and kept in
    ``space.derived['stats']`` (the basis is read-only); with ``gram``, the lights' Gram
    matrix from the same pass when the statistics are not yet known."""
    st = space.derived.get("stats")
    if st is None:
        st = space.derived["stats"] = light_stats(space.basis, gram=gram)
    return st


def _gram_needed(space) -> bool:
    """Whether :func:`space_report` will have to sum the Gram from the pixels: no verified one
    is cached and the file stores none (a stored one is checked against the statistics)."""
    return not space.derived.get("gram", {}).get("scalar") and \
        space.derived.get("gram_stored") is None


def _scalar_gram(space, st) -> np.ndarray:
    """The lights' Gram matrix: cached, from a stored cross-band Gram that matches the pixels,
    or one streamed pass."""
    cached = space.derived.get("gram", {}).get("scalar")   # verified against the pixels
    if cached:
        return np.array(cached[0])
    F = space.derived.get("gram_stored")                  # read lazily, not yet verified
    if F is not None and gram_matches(F, st["energy"]):
        C = space.n_bands
        return np.sum([F[c::C, c::C] for c in range(C)], axis=0)
    if "gram" in st:                                      # summed in the statistics' pass
        return np.array(st["gram"])
    return gram_matrix(space.basis)


def _spectrum(G: np.ndarray, live: np.ndarray, rtol: float):
    idx = np.flatnonzero(live)
    if idx.size == 0:
        return 0, float("inf"), np.zeros((0, 0))
    d = np.sqrt(np.diag(G)[idx])
    Cos = G[np.ix_(idx, idx)] / np.outer(d, d)
    lam = np.clip(np.linalg.eigvalsh(Cos), 0.0, None)
    tol = lam.max() * rtol ** 2  # eigenvalues of the Gram are squared singular values
    rank = int(np.count_nonzero(lam > tol))
    cond = float(np.sqrt(lam.max() / lam.min())) if lam.min() > 0 else float("inf")
    return rank, cond, Cos


@scheduled
def space_report(space, *, dead_tolerance: float = DEAD_TOLERANCE,
                 duplicate_cosine: float = DUPLICATE_COSINE) -> dict:
    """Summary of a rendering space for ``rendspace info``.

    Returns
    -------
    dict
        ``lights`` (per light: name, kind, mean per band, max, energy share), ``dead`` (names),
        ``near_duplicates`` (pairs with their cosine), ``rank``, ``condition`` (of the
        column-scaled basis without dead lights; inf when rank-deficient), and size facts; for a
        compressed space ``compressed``: its rank and error per tile and overall, and the
        storage against the full basis (:func:`rendspace_photo.io.compressed.compressed_report`).

    Notes
    -----
    ``scheduler=`` (``'threads'``, ``'processes'``, an address; :mod:`rendspace_photo.cluster`)
    runs the statistics and Gram passes on Dask: sums equal to float64 rounding, maxima exactly.
    """
    N = space.n_lights
    st = basis_stats(space, gram=_gram_needed(space))   # one streamed pass: maxima, means,
    # energies, and the Gram when the space has none
    G = _scalar_gram(space, st)
    maxabs = st["max"]
    means = st["sum"] / st["pixels"]
    top = maxabs.max() if N else 0.0
    dead = maxabs <= dead_tolerance * top if top > 0 else np.ones(N, bool)
    live = ~dead
    # the same tolerance as the fit: a singular value below the storage's epsilon is rounding
    rank, cond, Cos = _spectrum(G, live, max(RANK_RTOL, float(np.finfo(space.basis.dtype).eps)))
    idx = np.flatnonzero(live)
    dups = []
    for a in range(len(idx)):
        for b in range(a + 1, len(idx)):
            c = float(Cos[a, b])
            if c >= duplicate_cosine:
                dups.append({"a": space.names[idx[a]], "b": space.names[idx[b]], "cosine": c})
    sums = np.array([float(m.sum()) for m in means])
    total = float(np.abs(sums).sum()) or 1.0
    lights = []
    for n in range(N):
        lights.append({
            "name": space.names[n], "kind": space.kinds[n],
            "mean": [float(x) for x in means[n]], "max": float(maxabs[n]),
            "energy_share": float(abs(sums[n]) / total), "dead": bool(dead[n]),
        })
    H, W = space.shape
    out = {
        "n_lights": N, "width": W, "height": H, "bands": list(space.bands),
        "colour_space": space.colour_space, "linear": True, "storage": space.storage,
        "lights": lights,
        "dead": [space.names[n] for n in range(N) if dead[n]],
        "near_duplicates": dups,
        "rank": rank, "condition": cond,
        "provenance": space.provenance,
    }
    if space.compressed is not None:   # rank and error per tile, storage (io/compressed.py)
        out["compressed"] = space.compressed.report()
    return out
