"""Solve a compressed least-squares problem with constraints, honestly about its conditioning.

Every problem ``min ‖A x − t‖²`` is first *column-scaled*: ``D = √diag(G)``, so each light's
column has unit norm and the condition number measures the geometry of the basis, not the
brightness of its lights. Columns with ``D ≈ 0`` (dead lights) are dropped (weight 0, reported).

The scaled problem is turned into an equivalent small one ``min ‖R y − q‖`` with ``y = D x``:

* Gram path (fast, from the cached Gram): the eigen-decomposition ``Gₛ = V Λ Vᵀ`` gives
  ``R = Λ^{1/2} Vᵀ``, ``q = Λ^{-1/2} Vᵀ bₛ`` over the eigenvalues above the rank tolerance;
* QR path (stable, one more pass): ``R`` and ``q`` of a streaming QR (see
  :func:`rendspace_photo.inverse.normal.qr_pass`), used when ``κ(Aₛ) = √(λmax/λmin)`` exceeds
  :data:`GRAM_CONDITION_LIMIT` *and* the rank cut is too fine for the Gram
  (:func:`gram_cut_is_safe`): the Gram squares the condition number, so its eigenvalues resolve
  singular values down to ``√GRAM_EIG_RTOL ≈ 10⁻⁶`` of the largest only. When the cut is coarser
  — every half-stored space, whose cut is the storage's rounding ``2⁻¹⁰`` — the eigenvalues kept
  (``λ > λmax·rtol²``, ≥ 10⁻⁸·λmax) carry at least :data:`GRAM_SAFE_DIGITS` digits, the
  directions cut are rounding of the data either way, and the truncated eigen-solve from the
  (stored) Gram is the truncated least-squares solution the QR path would give, without its pass
  over the pixels (docs/maths.md, "Near-duplicate lights from the Gram").

Constraints then act on the small problem, which has the same minimiser and the same residual
up to a constant: unconstrained (minimum-norm ``lstsq`` with a rank tolerance, so near-duplicate
lights share weight instead of cancelling), non-negative (``scipy.optimize.nnls``), bounded
(``scipy.optimize.lsq_linear``, BVLS), and ridge ``λ‖x‖²`` by stacking ``√λ D⁻¹`` rows.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from ..gram import RANK_RTOL  # shared with `info` (rendspace_photo.analysis)

__all__ = ["Constraints", "Solution", "solve_problem", "gram_cut_is_safe", "GRAM_CONDITION_LIMIT",
           "GRAM_EIG_RTOL", "GRAM_SAFE_DIGITS", "RANK_RTOL", "DEAD_RTOL"]

#: Above this condition number of the scaled design the Gram path is replaced by the QR path,
#: unless the rank cut is coarse enough for the Gram (:func:`gram_cut_is_safe`).
GRAM_CONDITION_LIMIT = 1e5
#: Bound on the error of the scaled Gram's eigenvalues relative to the largest: the float64
#: accumulation over pixel chunks (≤ 2,000 chunk sums added in order at 24 MP with 16,384-pixel
#: chunks, each a BLAS dot product of ≤ 16,384 terms: ≲ (2,000 + √16,384)·2⁻⁵³ ≈ 2.4·10⁻¹³) and
#: ``eigh``'s backward error (≲ k·2⁻⁵³, 5·10⁻¹⁴ at k = 450), rounded up.
GRAM_EIG_RTOL = 1e-12
#: The smallest eigenvalue kept by the rank cut, ``λmax·rtol²``, must exceed the eigenvalues'
#: error by this factor (four correct digits) for the Gram path to replace the QR pass.
GRAM_SAFE_DIGITS = 1e4
#: A column whose norm is below this fraction of the largest column norm is a dead light.
DEAD_RTOL = 1e-7


@dataclass(frozen=True)
class Constraints:
    """Constraints on the weights.

    Parameters
    ----------
    nonneg : bool
        Every weight ≥ 0.
    bounds : (float, float), optional
        Box ``lo ≤ x ≤ hi`` on every weight (``lo ≤ hi``); combines with ``nonneg`` as
        ``max(lo, 0)``.
    ridge : float
        Ridge parameter relative to the Gram's scale: the penalty is ``λ · mean(diag G) · ‖x‖²``.
    """

    nonneg: bool = False
    bounds: tuple[float, float] | None = None
    ridge: float = 0.0

    def __post_init__(self):
        if self.bounds is not None:
            lo, hi = (float(v) for v in self.bounds)
            if np.isnan(lo) or np.isnan(hi):
                raise InputError("bounds must be numbers")
            if lo > hi:
                raise InputError(f"bounds must satisfy LO ≤ HI, got {lo:g} > {hi:g}")
            if lo == np.inf or hi == -np.inf:
                raise InputError(f"bounds {lo:g},{hi:g} leave no finite weight")
            object.__setattr__(self, "bounds", (lo, hi))
        r = float(self.ridge)
        if not np.isfinite(r) or r < 0:
            raise InputError(f"ridge must be a finite number ≥ 0, got {self.ridge!r}")
        object.__setattr__(self, "ridge", r)

    @property
    def box(self) -> tuple[float, float]:
        lo, hi = self.bounds if self.bounds is not None else (-np.inf, np.inf)
        if self.nonneg:
            lo = max(lo, 0.0)
            hi = max(hi, 0.0)
        return lo, hi

    def to_json(self) -> dict:
        return {"nonneg": self.nonneg, "bounds": None if self.bounds is None else list(self.bounds),
                "ridge": self.ridge}


@dataclass
class Solution:
    """Weights of one sub-problem and what the solve found out."""

    x: np.ndarray                 # (k, r) unscaled weights
    rank: int
    condition: float              # of the scaled design, live columns
    path: str                     # 'gram' or 'qr'
    dead: np.ndarray              # (k,) bool
    ridge_abs: float = 0.0
    warnings: list = field(default_factory=list)


def gram_cut_is_safe(rank_rtol: float) -> bool:
    """True when the Gram's eigenvalues resolve every singular value a rank cut at
    ``rank_rtol`` keeps (``rtol² ≥ GRAM_SAFE_DIGITS · GRAM_EIG_RTOL``, i.e. ``rtol ≥ 10⁻⁴``):
    then an ill-conditioned problem is solved from the Gram, truncated, with no QR pass. Half
    storage (``rtol = 2⁻¹⁰``) is; float32 storage (``2⁻²³``) is not."""
    return float(rank_rtol) ** 2 >= GRAM_SAFE_DIGITS * GRAM_EIG_RTOL


def _spectrum(Gs):
    lam, V = np.linalg.eigh(Gs)
    lam = np.clip(lam, 0.0, None)
    return lam, V


def _small_from_gram(Gs, bs, lam, V, rtol=RANK_RTOL):
    keep = lam > lam.max() * rtol ** 2
    L = np.sqrt(lam[keep])
    R = (L[:, None] * V[:, keep].T)
    q = (V[:, keep].T @ bs) / L[:, None]
    return R, q


def _solve_small(R, q, box, ridge_rows, rtol=RANK_RTOL):
    """min ‖R y − q‖² (+ ridge) subject to a box, per right-hand side column."""
    k = R.shape[1]
    if ridge_rows is not None:
        R = np.vstack([R, ridge_rows])
        q = np.vstack([q, np.zeros((ridge_rows.shape[0], q.shape[1]))])
    lo, hi = box
    out = np.zeros((k, q.shape[1]))
    for j in range(q.shape[1]):
        if np.all(lo == hi):  # a box of one point (LO = HI, or nonneg with HI ≤ 0)
            y = np.asarray(lo, dtype=np.float64).copy()
        elif np.isneginf(lo).all() and np.isposinf(hi).all():
            y, *_ = np.linalg.lstsq(R, q[:, j], rcond=rtol)
        elif np.all(lo == 0) and np.isposinf(hi).all():
            from scipy.optimize import nnls   # only here: scipy.optimize takes ~0.3 s to import

            y, _ = nnls(R, q[:, j], maxiter=50 * k)
        else:
            from scipy.optimize import lsq_linear

            y = lsq_linear(R, q[:, j], bounds=(lo, hi), method="bvls", tol=1e-12).x
        out[:, j] = y
    return out


def solve_problem(prob, constraints: Constraints, *, qr_factory=None, names=None,
                  rank_rtol: float = RANK_RTOL) -> Solution:
    """Solve one compressed problem (see module docstring).

    Parameters
    ----------
    prob : Problem
        From :func:`~rendspace_photo.inverse.normal.gram_pass`.
    constraints : Constraints
    qr_factory : callable, optional
        ``qr_factory(scale)`` returns the QR-path Problem for column scales ``scale`` (one more
        pass over the data); called only when the Gram path is too ill-conditioned.
    names : sequence of str, optional
        Column names for warnings.
    rank_rtol : float, optional
        Relative rank tolerance on the scaled design's singular values (default
        :data:`RANK_RTOL`; :func:`~rendspace_photo.inverse.fit` raises it to the basis storage's
        machine epsilon, below which a difference between lights is rounding).
    """
    G, b = prob.G, prob.b
    k = G.shape[0]
    names = list(names) if names is not None else [str(i) for i in range(k)]
    diag = np.clip(np.diag(G), 0.0, None)
    dnorm = np.sqrt(diag)
    dead = dnorm <= DEAD_RTOL * (dnorm.max() if dnorm.size else 0.0)
    if dnorm.max() == 0:
        dead[:] = True
    warnings = []
    if dead.any():
        warnings.append(f"dead (all ~0, weight set to 0): {', '.join(np.array(names)[dead])}")
    live = ~dead
    x = np.zeros((k, b.shape[1]))
    if not live.any():
        return Solution(x=x, rank=0, condition=float("inf"), path="gram", dead=dead,
                        warnings=warnings)
    d = dnorm[live]
    Gs = G[np.ix_(live, live)] / np.outer(d, d)
    bs = b[live] / d[:, None]
    lam, V = _spectrum(Gs)
    lam_max = lam.max()
    cond = float(np.sqrt(lam_max / lam.min())) if lam.min() > 0 else float("inf")
    path = "gram"
    if cond > GRAM_CONDITION_LIMIT and qr_factory is not None and not gram_cut_is_safe(rank_rtol):
        scale = np.ones(k)
        scale[live] = d
        qprob = qr_factory(scale)
        # selecting the live columns of R is selecting them in A (R is an orthogonal image of A)
        R, qv = qprob.R[:, live], qprob.q
        sv = np.linalg.svd(R, compute_uv=False)
        cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else float("inf")
        rank = int(np.count_nonzero(sv > sv[0] * rank_rtol))
        if rank < int(live.sum()):  # exact duplicates: inf as `rendspace info` says, not the
            cond = float("inf")     # 1e15 that rounding leaves in the smallest singular value
        small_R, small_q = R, qv
        path = "qr"
    else:
        rank = int(np.count_nonzero(lam > lam_max * rank_rtol ** 2))
        if cond > GRAM_CONDITION_LIMIT and rank < int(live.sum()):
            cond = float("inf")   # below what the Gram resolves: as the QR path says it
        small_R, small_q = _small_from_gram(Gs, bs, lam, V, rank_rtol)
    if rank < int(live.sum()):
        warnings.append(f"rank {rank} < {int(live.sum())} live lights: near-duplicate lights share "
                        "weight (minimum-norm solution)")
    ridge_abs = constraints.ridge * float(np.mean(diag[live]))
    ridge_rows = None
    if ridge_abs > 0:
        ridge_rows = np.diag(np.sqrt(ridge_abs) / d)
    lo, hi = constraints.box
    box = (np.full(d.size, lo) * d, np.full(d.size, hi) * d)  # bounds on y = D x
    y = _solve_small(small_R, small_q, box, ridge_rows, rank_rtol)
    x[live] = y / d[:, None]
    return Solution(x=x, rank=rank, condition=cond, path=path, dead=dead, ridge_abs=ridge_abs,
                    warnings=warnings)
