"""Choosing captures: well-spread directions, Lebesgue constants, and the exchange search.

The planner (:mod:`.plan`) minimises ``max_t Λ(t)``, the Lebesgue constant of the steering over
the target suns, by exchanges from a start set: each pass replaces one capture at a time by the
candidate that lowers the maximum most. Swaps are screened with a rank-two update of the
current set's inverse on the worst targets first and confirmed by the exact evaluation
(:func:`_best_exchange_exact`), which picked the same sets at orders 2, 4, 6 and 8.
"""
from __future__ import annotations

import numpy as np

from ..errors import InputError, param
from .steer import RANK_RTOL, basis_functions

__all__ = ["select_captures", "uniform_in_time"]

_MAX_PASSES = 8
_PRUNE_TARGETS = 16       # worst targets on which exchanges are screened first
_CHUNK = 1 << 21          # elements of the largest temporary of the Lebesgue evaluations


def _spread(directions, n: int, start: int = 0) -> np.ndarray:
    """Indices of ``n`` well-spread directions (greedy farthest-point sampling)."""
    D = np.asarray(directions, dtype=np.float64)
    if len(D) <= n:
        return np.arange(len(D))
    idx = [start]
    dist = 1.0 - D @ D[start]
    for _ in range(n - 1):
        j = int(np.argmax(dist))
        idx.append(j)
        dist = np.minimum(dist, 1.0 - D @ D[j])
    return np.array(idx)


def _target_frame(targets, order, rtol=RANK_RTOL):
    """Orthonormal basis (n_basis, r) of the span of the targets' SH vectors."""
    V = basis_functions(targets, order=order, basis="sh")
    _, S, Vt = np.linalg.svd(V, full_matrices=False)
    r = int(np.count_nonzero(S > S[0] * rtol))
    return Vt[:r].T


def _lebesgue_many(Xsets, XtT):
    """max_t Σ|α(t)| for a batch of capture sets Xsets (B, n, r) in target coordinates.

    ``XtT`` (r, T) holds the targets as columns. A set spans the target subspace when its
    condition number is below ``1 / RANK_RTOL`` (the rank rule of :func:`.steer.design`); then
    ``α(t)ᵀ = X (XᵀX)⁻¹ x_t`` — the pseudo-inverse, from the normal equations: their condition
    is at most ``RANK_RTOL⁻²`` = 10⁶, so float64 keeps about 10 digits (the exchange picks the
    same sets as with ``pinv``), and a batched eigvalsh + solve is about 4× faster than ``pinv``
    and a second batched SVD. A set that does not span gets ``inf``.
    """
    XT = np.swapaxes(Xsets, 1, 2)                            # (B, r, n)
    G = XT @ Xsets                                           # (B, r, r) Gram matrices
    ev = np.linalg.eigvalsh(G)                               # ascending: σ² of the set
    ok = ev[:, 0] >= RANK_RTOL ** 2 * ev[:, -1]
    G[~ok] = np.eye(G.shape[1])                              # placeholders, reported as inf
    A = np.swapaxes(np.linalg.solve(G, XT), 1, 2) @ XtT      # (B, n, T): α_n(t)
    lam = np.abs(A[:, 0])
    for k in range(1, A.shape[1]):                           # Σ_n |α_n(t)| without a temporary
        lam += np.abs(A[:, k])
    lam = lam.max(axis=1)
    lam[~ok] = np.inf
    return lam


def select_captures(candidates, targets, *, count: int, order: int = 2, starts=(),
                    max_passes: int = _MAX_PASSES, fast: bool = True,
                    report=None) -> np.ndarray:
    """Indices of ``count`` candidates that steer best to ``targets`` (minimax Lebesgue).

    Parameters
    ----------
    candidates : (C, 3) array_like
        Sun directions that can be captured.
    targets : (T, 3) array_like
        Sun directions to steer to.
    count : int
        Captures to choose, ≥ (K+1)² (what :func:`.steer.design` needs).
    order : int
        Steering order K.
    starts : sequence of (count,) index arrays, optional
        Further starting sets for the exchange besides the greedy D-optimal one (the best
        result is kept).
    max_passes : int
        Exchange passes per start at most.
    fast : bool
        Screen the exchanges by rank-two updates of the current set's inverse (the same
        exchanges; see :func:`_best_exchange`); ``False`` evaluates every exchange by a batched
        pseudo-inverse (slow at high order; kept to measure against).
    report : callable, optional
        ``report(done, total, max_lebesgue)`` after each exchange pass; ``total`` is
        ``(1 + len(starts)) * max_passes``.

    Returns
    -------
    (count,) ndarray of int
    """
    C = np.asarray(candidates, dtype=np.float64)
    Tg = np.asarray(targets, dtype=np.float64)
    needed = (order + 1) ** 2
    if count < needed:
        raise InputError(f"order {order} needs at least {needed} captures; {param('count')} is "
                         f"{count}")
    if count > len(C):
        raise InputError(f"{param('count')} {count} is more than the {len(C)} candidate times")
    Q = _target_frame(Tg, order)
    Xc = basis_functions(C, order=order, basis="sh") @ Q         # (C, r)
    XtT = np.ascontiguousarray((basis_functions(Tg, order=order, basis="sh") @ Q).T)
    r = Q.shape[1]
    # greedy D-optimal start: maximise det(ε I + Σ x xᵀ) one rank-one update at a time
    S = []
    Minv = np.eye(r) / 1e-6
    taken = np.zeros(len(C), bool)
    for _ in range(count):
        gain = np.einsum("ci,ij,cj->c", Xc, Minv, Xc)
        gain[taken] = -np.inf
        j = int(np.argmax(gain))
        S.append(j)
        taken[j] = True
        x = Minv @ Xc[j]
        Minv = Minv - np.outer(x, x) / (1.0 + Xc[j] @ x)
    all_starts = [S] + [list(map(int, s)) for s in starts]
    total = len(all_starts) * max_passes
    result, result_lam = None, np.inf
    for n, start in enumerate(all_starts):
        def tick(p, lam, n=n, before=result_lam):
            if report is not None:
                report(n * max_passes + p, total, min(lam, before))
        S, lam = _exchange(Xc, XtT, list(start), max_passes, fast=fast, tick=tick)
        if lam < result_lam:
            result, result_lam = S, lam
    return np.array(result)


def _exchange(Xc, XtT, S, max_passes, *, fast=True, tick=None):
    """Exchange passes from the set ``S``: (improved set, its max Lebesgue)."""
    count = len(S)
    taken = np.zeros(len(Xc), bool)
    taken[S] = True
    best = float(_lebesgue_many(Xc[S][None], XtT)[0])
    free = np.flatnonzero(~taken)
    if not np.isfinite(best) and _short_by_two(Xc[S]):
        if tick is not None:
            tick(max_passes, best)
        return S, best
    for p in range(max_passes):
        improved = False
        for i in range(count):
            k, lam = (_best_exchange(Xc, XtT, S, i, free, best) if fast and np.isfinite(best)
                      else _best_exchange_exact(Xc, XtT, S, i, free))
            if lam < best * (1 - 1e-9):
                old = S[i]
                S[i] = int(free[k])
                free[k] = old
                best = float(lam)
                improved = True
        if tick is not None:
            tick(p + 1 if improved else max_passes, best)
        if not improved:
            break
    return S, best


def _short_by_two(X) -> bool:
    """Whether no single exchange can make the set ``X`` (n, r) span by the rank rule.

    Replacing one row changes ``XᵀX`` by ``− x_i x_iᵀ + x_c x_cᵀ``; by eigenvalue interlacing
    the new eigenvalues satisfy ``λ'₁ ≤ λ₂`` and ``λ'_r ≥ λ_{r−1}``, so the new set fails the
    rule ``λ'₁ ≥ RANK_RTOL² λ'_r`` whenever ``λ₂ < RANK_RTOL² λ_{r−1}``: the exchange pass
    would find nothing (the uniform-in-time start at high order, e.g.)."""
    ev = np.linalg.eigvalsh(X.T @ X)
    return len(ev) >= 3 and ev[1] < RANK_RTOL ** 2 * ev[-2]


def _best_exchange_exact(Xc, XtT, S, i, free):
    """(k, max Λ) of the best replacement ``free[k]`` of capture ``i``: every replacement by a
    batched pseudo-inverse (:func:`_lebesgue_many`)."""
    base = Xc[S]
    step = max(1, _CHUNK // (len(S) * max(XtT.shape)))
    lam = np.empty(len(free))
    for lo in range(0, len(free), step):
        part = free[lo:lo + step]
        sets = np.repeat(base[None], len(part), axis=0)
        sets[:, i] = Xc[part]
        lam[lo:lo + step] = _lebesgue_many(sets, XtT)
    k = int(np.argmin(lam))
    return k, float(lam[k])


def _best_exchange(Xc, XtT, S, i, free, best):
    """(k, max Λ) of the best replacement ``free[k]`` of capture ``i`` when one lowers
    ``max_t Λ(t)`` below ``best``; else ``(-1, inf)``.

    With ``W = (XᵀX)⁻¹`` of the current set (it spans: ``best`` is finite), replacing row
    ``x_i`` by ``x_c`` is the rank-two update ``XᵀX + x_c x_cᵀ − x_i x_iᵀ``; Woodbury's identity
    gives every new ``α_n(t)`` from ``W``, the current ``α`` and a 2×2 inverse per candidate —
    O(n) per (candidate, target) instead of a pseudo-inverse per candidate. A candidate's
    ``max_t Λ(t)`` is at least its maximum over the :data:`_PRUNE_TARGETS` targets that are
    worst for the current set, so candidates not below ``best`` there are dropped; the rest are
    evaluated at every target in ascending order of that bound, stopping when the bound
    exceeds the best value found (branch and bound: the minimum is exact). The winner is
    re-evaluated by :func:`_lebesgue_many` (which also applies the rank rule); if the two
    disagree (a nearly singular update) this position falls back to
    :func:`_best_exchange_exact`.
    """
    X = Xc[S]                                            # (n, r)
    n = len(S)
    W = np.linalg.inv(X.T @ X)
    XW = X @ W
    P = XW @ XtT                                         # (n, T): α of the current set
    F = Xc[free]                                         # (C, r)
    FW = F @ W
    g = np.einsum("cr,cr->c", FW, F)                     # x_cᵀ W x_c
    e = FW @ X[i]                                        # x_cᵀ W x_i
    h = float(XW[i] @ X[i])                              # x_iᵀ W x_i
    E = XW @ F.T                                         # (n, C): x_nᵀ W x_c
    hc = XW @ X[i]                                       # (n,): x_nᵀ W x_i
    P0, E0, hc0 = P.copy(), E.copy(), hc.copy()
    P0[i], E0[i], hc0[i] = 0.0, 0.0, 0.0                 # row i is replaced, not updated
    det = (1.0 + g) * (h - 1.0) - e * e

    def lam(cidx, tidx):
        out = np.empty(len(cidx))
        step = max(1, _CHUNK // (n * len(tidx)))
        for lo in range(0, len(cidx), step):
            c = cidx[lo:lo + step]
            R = FW[c] @ XtT[:, tidx]                     # (c, t): x_cᵀ W x_t
            pi = P[i, tidx][None]                        # x_iᵀ W x_t
            with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
                A = ((h - 1.0) * R - e[c, None] * pi) / det[c, None]
                B = ((1.0 + g[c, None]) * pi - e[c, None] * R) / det[c, None]
                new = np.abs(R - g[c, None] * A - e[c, None] * B)          # the new capture
                rest = np.abs(P0[:, None, tidx] - E0[:, c, None] * A[None]
                              - hc0[:, None, None] * B[None]).sum(axis=0)
                v = (new + rest).max(axis=1)
            out[lo:lo + step] = np.where(np.isfinite(v), v, np.inf)
        return out

    limit = best * (1 - 1e-9)
    cur = np.abs(P).sum(axis=0)                          # Λ(t) of the current set
    worst = np.argsort(cur)[-_PRUNE_TARGETS:]
    bound = lam(np.arange(len(free)), worst)
    order = np.argsort(bound, kind="stable")
    order = order[bound[order] < limit]
    allt = np.arange(XtT.shape[1])
    k_best, lam_best = -1, limit
    block = 32
    for lo in range(0, len(order), block):
        c = order[lo:lo + block]
        if bound[c[0]] >= lam_best:
            break
        v = lam(c, allt)
        j = int(np.argmin(v))
        if v[j] < lam_best:
            k_best, lam_best = int(c[j]), float(v[j])
    if k_best < 0:
        return -1, np.inf
    sets = X.copy()[None]
    sets[0, i] = Xc[free[k_best]]
    exact = float(_lebesgue_many(sets, XtT)[0])
    if abs(exact - lam_best) <= 1e-6 * lam_best:
        return k_best, exact
    return _best_exchange_exact(Xc, XtT, S, i, free)


def uniform_in_time(n_candidates: int, count: int) -> np.ndarray:
    """Indices of ``count`` candidates spread evenly over the ``n_candidates`` daylight times."""
    if count > n_candidates:
        raise InputError(f"{param('count')} {count} is more than the {n_candidates} candidate "
                         "times")
    return np.unique(np.linspace(0, n_candidates - 1, count).round().astype(int))
