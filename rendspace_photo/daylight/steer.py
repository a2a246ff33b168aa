"""Steerable daylight of any order K (paper eq. 8–12, generalised).

A sky whose sun-dependent factor is a polynomial of degree ≤ K in ``u·s`` gives images that are
polynomials of degree ≤ K in the sun direction ``s``; on the unit sphere those form a space of
dimension ``(K+1)²`` (real spherical harmonics up to degree K). With captures ``I(s_n)`` at
known sun directions, the image for any ``s`` is (paper eq. 11–12)

.. math::

    I(s) = L_1(s) \\sum_n \\alpha_n(s)\\, \\frac{I(s_n)}{L_1(s_n)}, \\qquad
    \\alpha(s) = v(s)^\\mathsf{T} M^{\\#}

where row ``n`` of the design matrix ``M`` is the basis vector ``v(s_n)`` and ``M^#`` its
pseudo-inverse. Two bases are offered: ``monomial`` — the paper's ``1, s_x, s_y, s_z, s_x², …``
(all monomials of degree ≤ K, linearly dependent on the sphere: rank ``(K+1)²``, hence the
paper's ``M₉^#``) — and ``sh``, real spherical harmonics (orthonormal on the sphere, better
conditioned). Both span the same space and give the same ``α`` to rounding.

The pseudo-inverse is an SVD with a relative rank tolerance; with more captures than
dimensions it is the least-squares regression. Capture sets that do not span the space — all
from one day lie on a cone about the celestial pole, rank 5 at order 2 — are reported, and for
a requested direction :meth:`SteeringDesign.outside_span` says how far ``v(s)`` lies outside
the row space of ``M`` (0: steerable from these captures; 1: not at all).
"""
from __future__ import annotations

from dataclasses import dataclass
from math import comb

import numpy as np

from ..errors import InputError

__all__ = ["BASES", "basis_size", "basis_functions", "SteeringDesign", "design",
           "RANK_RTOL", "DUPLICATE_ANGLE_DEG"]

BASES = ("sh", "monomial")
#: Singular values of the design below this fraction of the largest count as zero. Directions
#: of one day lie on a cone only approximately — declination drifts and refraction lifts the
#: low sun — so the "missing" singular values are small but not zero: measured for Paris on
#: 2026-06-21 (14 hourly captures, order 2), 1.3e-4 of the largest with refraction and 2e-7
#: without. Steering along them would amplify noise by 10⁴–10⁷; they are treated as absent.
RANK_RTOL = 1e-3
#: Captures closer than this [°] are duplicates.
DUPLICATE_ANGLE_DEG = 1e-3


def basis_size(order: int, basis: str) -> int:
    """Number of basis functions: ``(K+1)²`` for ``sh``, ``C(K+3, 3)`` monomials."""
    if basis == "sh":
        return (order + 1) ** 2
    if basis == "monomial":
        return comb(order + 3, 3)
    raise InputError(f"unknown steering basis {basis!r}; valid: {', '.join(BASES)}")


def _monomial_exponents(order: int):
    return [(i, j, k) for deg in range(order + 1) for i in range(deg, -1, -1)
            for j in range(deg - i, -1, -1) for k in [deg - i - j]]


def basis_functions(s, *, order: int, basis: str = "sh") -> np.ndarray:
    """Basis vectors ``v(s)``.

    Parameters
    ----------
    s : (..., 3) array_like
        Unit sun directions (normalised here).
    order : int
        K ≥ 0.
    basis : {'sh', 'monomial'}

    Returns
    -------
    (..., n_basis) ndarray of float64
        ``sh``: real spherical harmonics ``Y_l^m``, l ≤ K, ordered (l, m = −l … l);
        ``monomial``: ``s_x^i s_y^j s_z^k``, i + j + k ≤ K, by degree (order 2 is the paper's
        ``1, s_x, s_y, s_z, s_x², s_x s_y, s_x s_z, s_y², s_y s_z, s_z²``).
    """
    if isinstance(order, bool) or int(order) != order or order < 0:
        raise InputError(f"steering order must be an integer ≥ 0, got {order!r}")
    order = int(order)
    basis_size(order, basis)
    d = np.asarray(s, dtype=np.float64)
    d = d / np.linalg.norm(d, axis=-1, keepdims=True)
    if basis == "monomial":
        return np.stack([d[..., 0] ** i * d[..., 1] ** j * d[..., 2] ** k
                         for i, j, k in _monomial_exponents(order)], axis=-1)
    from scipy.special import sph_harm_y

    theta = np.arccos(np.clip(d[..., 2], -1.0, 1.0))
    phi = np.arctan2(d[..., 1], d[..., 0])
    cols = []
    for lev in range(order + 1):
        for m in range(-lev, lev + 1):
            y = sph_harm_y(lev, abs(m), theta, phi)
            if m > 0:
                cols.append(np.sqrt(2.0) * (-1) ** m * y.real)
            elif m < 0:
                cols.append(np.sqrt(2.0) * (-1) ** m * y.imag)
            else:
                cols.append(y.real)
    return np.stack(cols, axis=-1)


@dataclass(frozen=True)
class SteeringDesign:
    """Design matrix of a capture set and its pseudo-inverse (paper eq. 12, ``M^#``)."""

    directions: np.ndarray   # (n, 3) capture sun directions
    order: int
    basis: str
    M: np.ndarray            # (n, n_basis)
    pinv: np.ndarray         # (n_basis, n)
    rank: int
    condition: float         # σ_max / σ_min of the SH design over the retained singular values
    needed: int              # (K+1)², the dimension of the polynomial space
    row_space: np.ndarray    # (rank, n_basis) orthonormal rows

    @property
    def full_rank(self) -> bool:
        return self.rank >= self.needed

    def alpha(self, s) -> np.ndarray:
        """Interpolation weights ``α(s) = v(s)ᵀ M^#``, shape (..., n) (paper eq. 12)."""
        return basis_functions(s, order=self.order, basis=self.basis) @ self.pinv

    def outside_span(self, s) -> np.ndarray:
        """Relative norm of ``v(s)`` outside the row space of ``M``: 0 steerable, 1 not at all."""
        v = basis_functions(s, order=self.order, basis=self.basis)
        inside = (v @ self.row_space.T) @ self.row_space
        return np.linalg.norm(v - inside, axis=-1) / np.linalg.norm(v, axis=-1)

    def to_json(self) -> dict:
        return {"order": self.order, "basis": self.basis, "captures": int(len(self.M)),
                "rank": self.rank, "needed": self.needed, "condition": self.condition}


def design(directions, *, order: int, basis: str = "sh", rtol: float = RANK_RTOL,
           rank: int | None = None) -> SteeringDesign:
    """Design matrix and pseudo-inverse of capture directions for steering of order ``order``.

    ``rank`` keeps that many singular directions instead of those above ``rtol`` (the rank by
    noise of :func:`.noise.noise_rank`); it is capped by the directions above 1e-12.

    Raises
    ------
    InputError
        Fewer captures than the ``(K+1)²`` dimensions the order needs, duplicate directions, or
        directions that are all (anti)parallel.
    """
    d = np.asarray(directions, dtype=np.float64)
    if d.ndim != 2 or d.shape[1] != 3 or not np.all(np.isfinite(d)):
        raise InputError("capture directions must be a finite (n, 3) array")
    norms = np.linalg.norm(d, axis=1)
    if np.any(norms == 0):
        raise InputError("a capture direction is the zero vector")
    d = d / norms[:, None]
    M = basis_functions(d, order=order, basis=basis)   # refuses an order that is no integer ≥ 0
    needed = (int(order) + 1) ** 2                       # an integral float (2.0) is that order
    if len(d) < needed:
        raise InputError(f"order {order} steering needs at least {needed} captures, got {len(d)}")
    cosang = np.clip(d @ d.T, -1.0, 1.0)
    iu = np.triu_indices(len(d), 1)
    close = np.degrees(np.arccos(cosang[iu])) < DUPLICATE_ANGLE_DEG
    if np.any(close):
        i, j = iu[0][close][0], iu[1][close][0]
        raise InputError(f"captures {i} and {j} have the same sun direction")
    if np.linalg.matrix_rank(d, tol=1e-9) < 2:
        raise InputError("all capture directions are (anti)parallel: they span no sky")
    # the rank is decided in the orthonormal SH basis (monomials on the sphere are dependent and
    # badly scaled, so their singular values say little); both bases then keep that many
    S_sh = np.linalg.svd(M if basis == "sh" else basis_functions(d, order=order, basis="sh"),
                         compute_uv=False)
    if rank is None:
        rank = int(np.count_nonzero(S_sh > S_sh[0] * rtol))
    else:
        rank = max(1, min(int(rank), int(np.count_nonzero(S_sh > S_sh[0] * 1e-12))))
    U, S, Vt = np.linalg.svd(M, full_matrices=False)
    keep = np.arange(S.size) < rank
    pinv = (Vt[keep].T / S[keep]) @ U[:, keep].T
    cond = float(S_sh[0] / S_sh[rank - 1])
    return SteeringDesign(directions=d, order=int(order), basis=basis, M=M, pinv=pinv, rank=rank,
                          condition=cond, needed=needed, row_space=Vt[keep])
