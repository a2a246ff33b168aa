"""Series of the sky indicatrix ``L3(u·s)`` and zonal-harmonic basis illuminants (paper §6.5).

The paper expands the indicatrix of the clear sky (eq. 10),
``L3(θ) = 0.91 + 10 e^{−3θ} + 0.45 cos²θ`` with ``θ = arccos(u·s)``, in a Fourier series in θ

.. math::  L_3(\\theta) \\approx \\sum_{k=0}^{K} a_k \\cos k\\theta

and prints ``2.204, 1.925, 1.709, 1.077, 0.779, 0.577, 0.44`` for k = 0 … 6. Computed:

* ``kind='fourier'`` — the cosine series on ``θ ∈ [0, π]`` (the Fourier series of the even,
  2π-periodic extension): ``a_0 = (1/π)∫ L3 dθ``, ``a_k = (2/π)∫ L3 cos kθ dθ``. Exact
  quadrature gives 2.1959, 1.9100, 1.6940, 1.0611, 0.7639, 0.5618, 0.4244. With
  ``samples=32`` the integrals are trapezoid sums over 32 intervals of [0, π] (a 64-point FFT of
  the even extension) and give 2.2036, 1.9253, 1.7093, 1.0765, 0.7793, 0.5773, 0.4400 — the
  paper's printed values, every one to its printed precision. The paper's numbers are a coarse
  discrete transform: the sharp peak ``10 e^{−3θ}`` at θ = 0 makes the trapezoid sum about 0.015
  high (0.008 for ``a_0``). No other interval count from 8 to 80 reproduces all seven.
* ``kind='legendre'`` — the projection on Legendre polynomials of ``x = u·s``,
  ``c_l = (2l+1)/2 ∫_{−1}^{1} L3(x) P_l(x) dx``: the best polynomial of degree ≤ K in the L2
  sense on the sphere of directions (zonal harmonics). Truncated at order K it is a better
  approximation of the sky than the truncated Fourier series (relative L2 error on the sphere
  0.47 / 0.31 / 0.22 / 0.16 at K = 1 … 4 against 0.62 / 0.42 / 0.31 / 0.23,
  :func:`l3_truncation_error`).

A truncated cosine series of order K is a polynomial of degree K in ``cos θ`` (``cos kθ =
T_k(cos θ)``); :func:`series_polynomial` converts either series to power-series coefficients
(order 2 of the paper's Fourier series: 0.495 + 1.925 cos θ + 3.418 cos²θ).

For photographs, which are taken under the true sky, the coefficients drop out of eq. 11–12
(:mod:`.steer` interpolates in the space of polynomials of degree ≤ K in the sun direction).
They matter for bases *rendered* under chosen basis illuminants: with the addition theorem
``P_l(u·s) = 4π/(2l+1) Σ_m Y_lm(u) Y_lm(s)``, the sky is

.. math::

    L(u; s) \\approx \\sum_{l \\le K} \\sum_m w_{lm}(s)\\, [L_2(u)\\, Y_{lm}(u)], \\qquad
    w_{lm}(s) = L_1(s)\\, c_l\\, \\frac{4\\pi}{2l+1}\\, Y_{lm}(s)

:func:`zonal_illuminants` gives the ``(K+1)²`` basis illuminants ``L2(u) Y_lm(u)`` to render
(they take negative values: a renderer can, a sky cannot) and :func:`zonal_weights` the weights
``w_lm(s)`` of a sky for a sun direction; a sky whose indicatrix is a polynomial of degree ≤ K
is reproduced exactly.
"""
from __future__ import annotations

import numpy as np

from ..directions import unit_vectors
from ..errors import InputError
from .sky import get_sky
from .steer import basis_functions

__all__ = ["SERIES_KINDS", "PAPER_FOURIER_L3", "PAPER_FOURIER_SAMPLES", "l3_series",
           "series_polynomial", "l3_truncation_error", "zonal_illuminants", "zonal_weights"]

SERIES_KINDS = ("fourier", "legendre")
#: The paper's printed Fourier coefficients of the clear-sky L3, k = 0 … 6 (§6.5).
PAPER_FOURIER_L3 = (2.204, 1.925, 1.709, 1.077, 0.779, 0.577, 0.44)
#: Trapezoid intervals on [0, π] (a 64-point FFT of the even extension) that reproduce them.
PAPER_FOURIER_SAMPLES = 32
_QUAD_NODES = 400   # Gauss–Legendre nodes in θ: the integrands are smooth in θ (not in cos θ)


def _sky(sky):
    """A sky model from a name, or any object with ``indicatrix``/``gradation``/``l1``."""
    return get_sky(sky) if isinstance(sky, str) else sky


def _order(order) -> int:
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or order < 0:
        raise InputError(f"series order must be an integer ≥ 0, got {order!r}")
    return int(order)


def _theta_nodes():
    x, w = np.polynomial.legendre.leggauss(_QUAD_NODES)
    return 0.5 * np.pi * (x + 1.0), 0.5 * np.pi * w


def l3_series(sky, order: int, *, kind: str = "fourier", samples: int | None = None) -> np.ndarray:
    """Coefficients of the indicatrix ``L3`` of ``sky`` in a series of order ``order``.

    Parameters
    ----------
    sky : str or SkyModel
        ``'clear'`` (paper eq. 10), any :func:`~.sky.get_sky` name, or an object with an
        ``indicatrix(cos_chi)`` method.
    order : int
        K ≥ 0; K + 1 coefficients are returned.
    kind : {'fourier', 'legendre'}
        ``fourier``: ``L3(θ) ≈ Σ a_k cos kθ`` on θ ∈ [0, π]; ``legendre``:
        ``L3(x) ≈ Σ c_l P_l(x)``, x = cos θ.
    samples : int, optional
        ``fourier`` only: trapezoid sums over this many intervals of [0, π] instead of exact
        quadrature (32 reproduces the paper's printed values).

    Returns
    -------
    (K+1,) ndarray of float64
    """
    K = _order(order)
    model = _sky(sky)
    if kind not in SERIES_KINDS:
        raise InputError(f"unknown series kind {kind!r}; valid: {', '.join(SERIES_KINDS)}")
    k = np.arange(K + 1)
    if samples is not None:
        if kind != "fourier":
            raise InputError("samples goes with kind='fourier'")
        if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or samples < 1:
            raise InputError(f"samples must be an integer ≥ 1, got {samples!r}")
        theta = np.linspace(0.0, np.pi, int(samples) + 1)
        w = np.full(theta.size, np.pi / samples)
        w[[0, -1]] *= 0.5
    else:
        theta, w = _theta_nodes()
    f = model.indicatrix(np.cos(theta))
    if kind == "fourier":
        a = (np.cos(np.outer(k, theta)) * (w * f)).sum(axis=1) * (2.0 / np.pi)
        a[0] *= 0.5
        return a
    P = np.polynomial.legendre.legvander(np.cos(theta), K).T          # (K+1, nodes)
    return (P * (w * f * np.sin(theta))).sum(axis=1) * (2 * k + 1) / 2.0


def series_polynomial(coeffs, *, kind: str = "fourier") -> np.ndarray:
    """Power-series coefficients ``p_j`` of ``Σ p_j cos^j θ`` of a truncated series.

    ``cos kθ = T_k(cos θ)`` (Chebyshev), so a Fourier series of order K is a polynomial of degree
    K in ``cos θ``; a Legendre series is converted with ``leg2poly``.
    """
    c = np.asarray(coeffs, dtype=np.float64)
    if kind == "fourier":
        return np.polynomial.chebyshev.cheb2poly(c)
    if kind == "legendre":
        return np.polynomial.legendre.leg2poly(c)
    raise InputError(f"unknown series kind {kind!r}; valid: {', '.join(SERIES_KINDS)}")


def l3_truncation_error(sky, order: int, *, kind: str = "legendre", coeffs=None) -> float:
    """Relative L2 error on the sphere of directions of the order-K series of ``L3``.

    ``‖L3 − L3_K‖ / ‖L3‖`` with the norm over all directions ``u`` (uniform in ``x = u·s`` on
    [−1, 1]); ``coeffs`` overrides the computed coefficients (e.g. the paper's printed ones).
    """
    model = _sky(sky)
    c = l3_series(model, order, kind=kind) if coeffs is None else np.asarray(coeffs, float)
    theta, w = _theta_nodes()
    x = np.cos(theta)
    f = model.indicatrix(x)
    if kind == "fourier":
        approx = np.polynomial.chebyshev.chebval(x, c)
    elif kind == "legendre":
        approx = np.polynomial.legendre.legval(x, c)
    else:
        raise InputError(f"unknown series kind {kind!r}; valid: {', '.join(SERIES_KINDS)}")
    ws = w * np.sin(theta)
    return float(np.sqrt(np.sum(ws * (f - approx) ** 2) / np.sum(ws * f ** 2)))


def zonal_illuminants(u, *, order: int, sky="clear") -> np.ndarray:
    """Basis illuminants ``L2(u) Y_lm(u)`` (..., (K+1)²) to render, SH ordered as :mod:`.steer`.

    Parameters
    ----------
    u : (..., 3) array_like
        Sky directions (normalised here); 0 below the horizon (``L2 = 0`` there).
    order : int
    sky : str or SkyModel
        Whose gradation ``L2`` the illuminants carry.
    """
    K = _order(order)
    model = _sky(sky)
    d = np.asarray(u, dtype=np.float64)
    d = d / np.linalg.norm(d, axis=-1, keepdims=True)
    return model.gradation(d[..., 2])[..., None] * basis_functions(d, order=K, basis="sh")


def zonal_weights(sky, order: int, directions) -> np.ndarray:
    """Weights ``w_lm(s)`` of the basis illuminants of :func:`zonal_illuminants` for sun(s) ``s``.

    .. math::  w_{lm}(s) = L_1(s)\\, c_l\\, \\frac{4\\pi}{2l+1}\\, Y_{lm}(s)

    with ``c_l`` the Legendre coefficients of the sky's ``L3`` (:func:`l3_series`). The weighted
    sum of the illuminants is ``L1(s) L2(u) Σ_l c_l P_l(u·s)``, the sky itself when ``L3`` is a
    polynomial of degree ≤ K.

    Parameters
    ----------
    sky : str or SkyModel
    order : int
    directions : (..., 3) array_like
        Sun directions (normalised here).

    Returns
    -------
    (..., (K+1)²) ndarray of float64
    """
    K = _order(order)
    model = _sky(sky)
    s = unit_vectors(directions, what="sun directions")
    c = l3_series(model, K, kind="legendre")
    deg = np.concatenate([np.full(2 * lev + 1, lev) for lev in range(K + 1)])
    scale = c[deg] * 4.0 * np.pi / (2 * deg + 1)
    return np.asarray(model.l1(s))[..., None] * scale * basis_functions(s, order=K, basis="sh")
