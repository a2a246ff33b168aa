"""Plan captures for sky-aware steering, and what a plan is expected to give under either method.

The sky-aware method (:mod:`.skymatch`) predicts the image under a target sky from the captures
through a prior on the scene's transport: the SH vectors of the skies, weighted by
``w_l = (1 + l)^{−p}``, ``a = W ℓ``, are what the transport sees. Under that prior the image
error of *any* weights ``α`` (T, n) applied to captures whose weighted skies are the rows of
``A`` (n, K) has the expectation, relative to the target image's,

.. math::

    e(t)^2 = \\frac{\\lVert b_t - A^\\mathsf{T} \\alpha_t \\rVert^2
             + \\lambda \\lVert \\alpha_t \\rVert^2}{\\lVert b_t \\rVert^2},
    \\qquad b_t = W \\ell_t, \\quad \\lambda = \\sigma^2 \\bar k

(``σ``: the captures' noise relative to their RMS, ``k̄`` the mean ``‖a_n‖²``): the first term
is the transport the captures miss, the second their noise carried through the weights. It is
scene-independent, so a planner can use it before any photograph exists. The sky method's own
weights minimise it, ``α_t = (A Aᵀ + λ)⁻¹ A b_t``, and give
``e(t)² = 1 − b_tᵀ Aᵀ (A Aᵀ + λ)⁻¹ A b_t / ‖b_t‖²`` (:func:`expected_errors`); the paper's
eq. 11 weights (``L1(t) α^{K}_n(t) / L1(s_n)``) are scored by the same formula, which makes the
two methods comparable on one scale (:func:`plan_comparison`). It is the prior's prediction of
the error ``bench dome`` measures against the truth; the bench's ``plan`` rows check it there.

Search (:func:`select_sky_captures`): minimax ``max_t e(t)`` over the targets by exchange
passes, as the paper's planner (:mod:`.exchange`), from the paper's plan (so the result is never
worse than it under the sky method, on the targets) and from a greedy start (each pick the
candidate that lowers the worst target most). One exchange — capture ``i`` out, candidate ``c``
in — is the rank-one update of the posterior of the set without ``i``:
``e'(t)² = e_{−i}(t)² − c_{−i}(t, c)² / (v_{−i}(c) + λ)`` with ``c_{−i}`` the posterior
covariance and ``v_{−i}`` the posterior variance given the others, so a whole pass over every
position and candidate is a few matrix products of (T + C) × n.
"""
from __future__ import annotations

import numpy as np

from ..errors import InputError
from .skymatch import DEFAULT_POWER, SKY_DEGREE, frequency_weights, sky_coefficients

__all__ = ["weighted_skies", "expected_errors", "sky_weights", "select_sky_captures",
           "plan_comparison", "PLAN_NOISE", "PLAN_POWER", "PLAN_ODD"]

#: The captures' noise assumed by the planner, relative to their RMS (0.5 %, the bench's level).
PLAN_NOISE = 0.005
#: The planner's prior before any photograph: ``p`` and the odd-degree share ``γ``.
PLAN_POWER = DEFAULT_POWER
PLAN_ODD = 1.0
_MAX_PASSES = 8
_CONFIRM = 4              # candidates per position confirmed by the exact criterion


def weighted_skies(suns, *, sky="clear", degree: int = SKY_DEGREE, power=None,
                   sun_irradiance: float = 0.0, odd=None) -> np.ndarray:
    """``a = W ℓ`` (T, (D+1)²): the skies of ``suns`` as the transport prior sees them.

    ``power`` and ``odd`` (the prior's ``p`` and odd-degree share ``γ``,
    :func:`.skymatch.frequency_weights`) default to :data:`PLAN_POWER` and :data:`PLAN_ODD`.
    """
    p = PLAN_POWER if power is None else float(power)
    g = PLAN_ODD if odd is None else float(odd)
    return (sky_coefficients(sky, suns, degree=degree, sun_irradiance=sun_irradiance)
            * frequency_weights(degree, p, g))


def _ridge(A, noise: float, ridge=None) -> float:
    if ridge is not None:
        if not (np.isfinite(ridge) and ridge >= 0):
            raise InputError(f"ridge must be a finite number ≥ 0, got {ridge!r}")
        return float(ridge)
    if not (np.isfinite(noise) and noise >= 0):
        raise InputError(f"noise must be a finite number ≥ 0, got {noise!r}")
    return float(noise) ** 2 * float(np.mean(np.einsum("ij,ij->i", A, A)))


def sky_weights(A, B, *, noise: float = PLAN_NOISE, ridge=None) -> np.ndarray:
    """The sky method's weights (T, n) for targets ``B`` (T, K) from captures ``A`` (n, K);
    ``ridge`` (absolute ``λ``) replaces ``noise² · mean ‖a_n‖²`` when given."""
    A = np.asarray(A, dtype=np.float64)
    lam = _ridge(A, noise, ridge)
    G = A @ A.T
    ev, V = np.linalg.eigh(G)
    inv = np.where(ev + lam > 1e-12 * max(ev.max(), 1e-300), 1.0 / (np.maximum(ev, 0.0) + lam),
                   0.0)
    return (((np.asarray(B, dtype=np.float64) @ A.T) @ V) * inv) @ V.T


def expected_errors(A, B, alpha=None, *, noise: float = PLAN_NOISE, ridge=None) -> np.ndarray:
    """Expected relative image error ``e(t)`` (T,) of weights ``alpha`` (module docstring).

    Parameters
    ----------
    A : (n, K) array_like
        Weighted skies of the captures (:func:`weighted_skies`).
    B : (T, K) array_like
        Weighted skies of the targets.
    alpha : (T, n) array_like, optional
        Weights of the captures per target; default the sky method's (:func:`sky_weights`).
    noise : float
        The captures' noise relative to their RMS: ``λ = noise² · mean ‖a_n‖²``.
    ridge : float, optional
        ``λ`` itself (the planner's, fixed over its candidates).
    """
    A = np.asarray(A, dtype=np.float64)
    B = np.atleast_2d(np.asarray(B, dtype=np.float64))
    lam = _ridge(A, noise, ridge)
    al = sky_weights(A, B, ridge=lam) if alpha is None else np.atleast_2d(alpha)
    if al.shape != (B.shape[0], A.shape[0]):
        raise InputError(f"weights must be ({B.shape[0]}, {A.shape[0]}), got {al.shape}")
    r = B - al @ A
    num = np.einsum("ij,ij->i", r, r) + lam * np.einsum("ij,ij->i", al, al)
    return np.sqrt(num / np.einsum("ij,ij->i", B, B))


def _posterior(K_SS, K_Sx, lam):
    """``(K_SS + λ)⁻¹ K_Sx`` by Cholesky (n small)."""
    if K_SS.shape[0] == 0:
        return np.zeros_like(K_Sx)
    L = np.linalg.cholesky(K_SS + lam * np.eye(len(K_SS)))
    return np.linalg.solve(L.T, np.linalg.solve(L, K_Sx))


def _better(a, b, rtol: float = 1e-12) -> bool:
    """(worst, mean) ``a`` lower than ``b``: the worst first, the mean on a tie."""
    if a[0] < b[0] * (1.0 - rtol):
        return True
    return a[0] <= b[0] * (1.0 + rtol) and a[1] < b[1] * (1.0 - rtol)


def select_sky_captures(candidates, targets, *, count: int, starts=(), noise: float = PLAN_NOISE,
                        max_passes: int = _MAX_PASSES, report=None) -> np.ndarray:
    """Indices of ``count`` rows of ``candidates`` that minimise ``max_t e(t)`` (sky method).

    Parameters
    ----------
    candidates : (C, K) array_like
        Weighted skies of the candidate captures (:func:`weighted_skies`).
    targets : (T, K) array_like
        Weighted skies of the targets.
    count : int
        Captures, 1 … C.
    starts : sequence of (count,) index arrays
        Starting sets besides the greedy one; the best result is kept, so it is never worse
        than any start on these targets.
    noise : float
        Relative capture noise of the criterion.
    max_passes : int
        Exchange passes per start at most.
    report : callable, optional
        ``report(done, total, worst)`` after each pass.

    Returns
    -------
    (count,) ndarray of int, sorted
        Its criterion is :func:`expected_errors` with ``ridge = noise² · mean ‖a_c‖²`` over
        the candidates (one ``λ`` for every set, so exchanges are compared on one scale).
    """
    Cd = np.asarray(candidates, dtype=np.float64)
    Tg = np.asarray(targets, dtype=np.float64)
    Tg = Tg / np.linalg.norm(Tg, axis=1, keepdims=True)           # relative errors
    n = int(count)
    if not 1 <= n <= len(Cd):
        raise InputError(f"count must be in 1 … {len(Cd)}, got {count!r}")
    lam = _ridge(Cd, noise)
    Kcc = Cd @ Cd.T                                                 # (C, C)
    Ktc = Tg @ Cd.T                                                 # (T, C)
    dcc = np.diag(Kcc)

    def worst(S):
        S = np.asarray(S)
        P = _posterior(Kcc[np.ix_(S, S)], Ktc[:, S].T, lam)
        v = 1.0 - np.einsum("ij,ji->i", Ktc[:, S], P)
        return float(np.sqrt(max(v.max(), 0.0))), float(np.mean(np.sqrt(np.maximum(v, 0))))

    def best_add(S):
        """For the set ``S``: the new worst-target variance for every candidate added (C,)."""
        S = np.asarray(S, dtype=np.int64)
        Pt = _posterior(Kcc[np.ix_(S, S)], Ktc[:, S].T, lam)       # (|S|, T)
        Pc = _posterior(Kcc[np.ix_(S, S)], Kcc[S], lam)             # (|S|, C)
        vt = 1.0 - np.einsum("ij,ji->i", Ktc[:, S], Pt)             # (T,)
        ctc = Ktc - Ktc[:, S] @ Pc                                  # (T, C)
        vc = dcc - np.einsum("ij,ji->i", Kcc[:, S], Pc) + lam       # (C,)
        new = vt[:, None] - ctc ** 2 / np.maximum(vc, 1e-300)[None, :]
        score = new.max(axis=0) + 1e-9 * new.mean(axis=0)           # ties: the mean
        score[S] = np.inf
        return score

    greedy: list[int] = []
    for _ in range(n):
        greedy.append(int(np.argmin(best_add(greedy))))
    results = []
    all_starts = [np.array(greedy)] + [np.asarray(s, dtype=np.int64) for s in starts]
    total = len(all_starts) * max_passes
    done = 0
    for S0 in all_starts:
        if len(S0) != n or len(np.unique(S0)) != n:
            raise InputError(f"a start set must hold {n} distinct candidates")
        S = list(S0)
        cur = worst(S)
        for _ in range(max_passes):
            improved = False
            for i in range(n):
                rest = S[:i] + S[i + 1:]
                score = best_add(rest)
                for c in np.argsort(score)[:_CONFIRM]:      # the screened best, confirmed
                    trial = rest[:i] + [int(c)] + rest[i:]
                    val = worst(trial)
                    if _better(val, cur):
                        S, cur, improved = trial, val, True
            done += 1
            if report is not None:
                report(done, total, cur[0])
            if not improved:
                break
        results.append((cur, sorted(S)))
    return np.array(min(results, key=lambda r: r[0])[1], dtype=np.int64)


def plan_comparison(plan_captures, paper_captures, targets, *, order: int, sky="clear",
                    degree: int = SKY_DEGREE, power=None, noise: float = PLAN_NOISE,
                    odd=None) -> dict:
    """Expected errors at ``targets`` of the sky plan (sky method) against the paper's plan
    under the paper's method and under the sky method (module docstring).

    Parameters
    ----------
    plan_captures, paper_captures : (n, 3) array_like
        Sun directions of the two plans.
    targets : (T, 3) array_like
        Target suns.
    order : int
        The paper's steering order.
    sky, degree, power, noise, odd :
        The prior (sky model of captures and targets, SH degree, ``p``, relative noise, the
        odd-degree share ``γ``; ``p`` and ``γ`` default to :data:`PLAN_POWER`, :data:`PLAN_ODD`).

    Returns
    -------
    dict
        ``sky_plan_sky_method``, ``paper_plan_sky_method``, ``paper_plan_paper_method``: each
        ``{"median", "worst"}`` of ``e(t)``; ``ratio_median`` and ``ratio_worst`` (the sky
        plan and method over the paper's plan and method); ``ratio_per_target_worst`` (the
        largest per-target ratio); and the prior (``sky``, ``degree``, ``power``, ``noise``).
    """
    from .sky import get_sky
    from .steer import design

    model = get_sky(sky) if isinstance(sky, str) else sky
    caps = np.asarray(plan_captures, dtype=np.float64)
    pap = np.asarray(paper_captures, dtype=np.float64)
    Tg = np.asarray(targets, dtype=np.float64)
    power = PLAN_POWER if power is None else float(power)
    odd = PLAN_ODD if odd is None else float(odd)
    B = weighted_skies(Tg, sky=model, degree=degree, power=power, odd=odd)
    A_sky = weighted_skies(caps, sky=model, degree=degree, power=power, odd=odd)
    A_pap = weighted_skies(pap, sky=model, degree=degree, power=power, odd=odd)
    d = design(pap, order=order)
    w_pap = (d.alpha(Tg) * np.asarray(model.l1(Tg))[:, None]
             / np.asarray(model.l1(pap))[None, :])                 # eq. 11 on the captures
    e_sky = expected_errors(A_sky, B, noise=noise)
    e_pap_sky = expected_errors(A_pap, B, noise=noise)
    e_pap = expected_errors(A_pap, B, w_pap, noise=noise)

    def stats(e):
        return {"median": float(np.median(e)), "worst": float(e.max())}

    return {"sky_plan_sky_method": stats(e_sky), "paper_plan_sky_method": stats(e_pap_sky),
            "paper_plan_paper_method": stats(e_pap),
            "ratio_median": float(np.median(e_sky) / np.median(e_pap)),
            "ratio_worst": float(e_sky.max() / e_pap.max()),
            "ratio_per_target_worst": float(np.max(e_sky / e_pap)),
            "sky": getattr(model, "name", "custom"), "degree": int(degree),
            "power": power, "odd": odd, "noise": float(noise)}
