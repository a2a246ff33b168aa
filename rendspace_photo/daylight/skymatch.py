"""Sky-aware steering: match the captured skies to the target sky through smooth transport.

A photograph is a linear functional of the sky, ``I = T[L]`` (``T``: the scene's light
transport, one image per sky direction). Expanding the sky in real spherical harmonics up to
degree ``D`` (:func:`sky_coefficients`, ``ℓ = ∫ L Y dω`` over the upper hemisphere, plus the
sun's disc ``E_sun Y(s)``), ``I ≈ Σ_lm t_lm ℓ_lm`` with image vectors ``t_lm``. Transport is
smooth (surfaces integrate the sky against a clamped cosine, occluders cut it), so ``t_lm``
shrinks with ``l``: taking them independent with ``E‖t_lm‖² ∝ w_l²``, ``w_l = (1 + l)^{−p}``
(times ``√γ`` for odd ``l ≥ 3``, which the clamped cosine of open Lambertian surfaces lacks),
the captures are a Gaussian process over skies with covariance ``σ_T² ℓ_mᵀ W² ℓ_n``. The image
under a target sky ``ℓ`` is then predicted from the captures ``I_n`` (noise of variance ``σ²``)
by the posterior mean (docs/maths.md, "Sky-aware steering")

.. math::

    \\hat I = \\sum_n \\alpha_n I_n, \\qquad (G + \\lambda \\mathbb 1)\\, \\alpha = b, \\qquad
    G_{mn} = \\ell_m^\\mathsf{T} W^2 \\ell_n, \\quad b_n = \\ell_n^\\mathsf{T} W^2 \\ell,
    \\quad \\lambda = \\sigma^2 / \\sigma_T^2 .

``α`` minimises the expected squared image error ``E‖I − Σ α_n I_n‖²`` under that prior; with
``λ = 0`` it reproduces every capture exactly (``b = G e_k``). The exponent ``p``, the odd share
``γ`` and ``λ`` are chosen by the marginal likelihood of the captures themselves
(:func:`select_prior`): the pixel vectors of the captures are ``n``-dimensional samples of
covariance ``σ_T² G + σ² 1``, so
``−½ P (log det Ĝ + n log(tr(Ĝ⁻¹ S)/(nP)))`` with ``S`` the captures' Gram matrix and ``σ_T²``
maximised out is compared over a grid of ``(p, γ, λ)``; the noise estimate is ``σ̂² = λ σ̂_T²``.

Unlike eq. 11–12 (:mod:`.relight`), nothing here needs the sky to be a low-order polynomial in
the sun direction, nor the captures to outnumber ``(K+1)²``: any sky model (or the cloudiness
blend, linear in the sky), any number of captures ≥ 1.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property, lru_cache

import numpy as np

from ..errors import InputError
from .sky import SkyModel, get_sky
from .steer import basis_functions

__all__ = ["sample_captures", "SKY_DEGREE", "POWERS", "RIDGES", "ODD_SHARES", "DEFAULT_POWER",
           "SkyPrior", "sky_coefficients", "frequency_weights", "select_prior", "sky_alpha",
           "SkySteering", "sky_steering", "SkyFactor", "sky_factor"]

#: SH degree of the sky expansion. Measured on the dome (clear sky, 54 held-out suns, p chosen
#: by likelihood), median error at D = 4 / 6 / 8: 1.36 / 1.35 / 1.35% (10 captures), 0.70 / 0.65 /
#: 0.65% (16), 0.59 / 0.36 / 0.35% (25); beyond 8 the weights ``(1+l)^-p`` leave little
#: (``10^-3`` of the l = 0 weight at p = 3).
SKY_DEGREE = 8
#: Grid of the frequency-weight exponent ``p`` in ``w_l = (1 + l)^-p`` (likelihood choice).
POWERS = (1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 5.0)
#: Grid of the relative ridge ``λ`` (``σ²/σ_T²`` with ``G`` scaled to trace n). The smallest is
#: float32 rounding: relative noise 2⁻²⁴ per value, squared, is 3.6e-15.
RIDGES = (3.6e-15, 1e-12, 1e-10, 1e-8, 1e-7, 1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 1e-1)
#: Grid of the odd-degree share ``γ`` (``w_l² ×= γ`` for odd ``l ≥ 3``; likelihood choice): 1 is
#: the plain power law, 0 transport without occlusion (the clamped cosine's spectrum).
ODD_SHARES = (1.0, 0.3, 0.1, 0.03, 0.01, 0.0)
#: ``p`` when no capture images are given (the likelihood's choice on the dome at 10–25 captures
#: is 2.5–3).
DEFAULT_POWER = 3.0
_NZ, _NPHI = 48, 96          # hemisphere quadrature: Gauss–Legendre in u_z × uniform azimuth
_GRAM_VALUES = 1 << 18       # pixel values sampled for the captures' Gram (likelihood only)
_SUN_GROUP = 512             # suns per quadrature group (512 × 4608 float64: 19 MB a matrix)


@lru_cache(maxsize=8)
def _quadrature(degree: int):
    """Directions (Q, 3), weights (Q,) [sr] and SH values (Q, (D+1)²) on the upper hemisphere."""
    x, wz = np.polynomial.legendre.leggauss(_NZ)
    z = 0.5 * (x + 1.0)
    phi = (np.arange(_NPHI) + 0.5) * (2.0 * np.pi / _NPHI)
    r = np.sqrt(1.0 - z ** 2)
    u = np.stack([np.outer(r, np.sin(phi)), np.outer(r, np.cos(phi)),
                  np.repeat(z[:, None], _NPHI, axis=1)], axis=-1).reshape(-1, 3)
    w = np.repeat(0.5 * wz[:, None] * (2.0 * np.pi / _NPHI), _NPHI, axis=1).reshape(-1)
    Y = basis_functions(u, order=degree, basis="sh")
    for a in (u, w, Y):
        a.flags.writeable = False
    return u, w, Y


def _degree(degree) -> int:
    if isinstance(degree, bool) or not isinstance(degree, (int, np.integer)) or degree < 0:
        raise InputError(f"sky degree must be an integer ≥ 0, got {degree!r}")
    return int(degree)


def _suns(suns) -> np.ndarray:
    s = np.atleast_2d(np.asarray(suns, dtype=np.float64))
    if s.ndim != 2 or s.shape[1] != 3 or not np.all(np.isfinite(s)):
        raise InputError("sun directions must be a finite (3,) or (n, 3) array")
    n = np.linalg.norm(s, axis=1, keepdims=True)
    if np.any(n == 0):
        raise InputError("a sun direction is the zero vector")
    return s / n


def sky_coefficients(sky, suns, *, degree: int = SKY_DEGREE, sun_irradiance: float = 0.0,
                     cloudiness=0.0) -> np.ndarray:
    """Real-SH coefficients ``ℓ_lm = ∫ L(u; s) Y_lm(u) dω`` of a sky, per sun direction.

    Parameters
    ----------
    sky : str, SkyModel or None
        Sky luminance (relative to the zenith, 0 below the horizon); ``None``: no sky, the sun's
        disc only (sun-only captures).
    suns : (3,) or (T, 3) array_like
        Sun directions (towards the sun; normalised here).
    degree : int, optional
        Highest SH degree D.
    sun_irradiance : float, optional
        Normal irradiance of the sun's disc in the sky's units × sr: adds ``E Y_lm(s)`` (the
        0.53° disc as a point, ``Y`` changes by < 10⁻³ across it at D ≤ 8) for suns above the
        horizon.
    cloudiness : float or (T,) array_like, optional
        Blend ``(1 − c) L_sky + c L_overcast`` (paper §6.7, eq. 5), the sun's disc dimmed by
        ``1 − c`` too.

    Returns
    -------
    (T, (D+1)²) ndarray of float64
        SH ordered as :func:`.steer.basis_functions` (l, m = −l … l).
    """
    D = _degree(degree)
    s = _suns(suns)
    if not (np.isfinite(sun_irradiance) and sun_irradiance >= 0):
        raise InputError(f"sun irradiance must be a finite number ≥ 0, got {sun_irradiance!r}")
    c = np.broadcast_to(np.asarray(cloudiness, dtype=np.float64), (len(s),))
    if not np.all((c >= 0) & (c <= 1)):
        raise InputError("cloudiness must be in [0, 1] (0 clear, 1 overcast)")
    if sky is None and np.any(c > 0):
        raise InputError("cloudiness needs a sky: sun-only captures have none to blend")
    u, w, Y = _quadrature(D)
    out = np.zeros((len(s), (D + 1) ** 2))
    if sky is not None:
        model = get_sky(sky) if isinstance(sky, str) else sky
        out += (1.0 - c)[:, None] * _project(model, s, u, w, Y)
        if np.any(c > 0):
            ov = (get_sky("overcast").radiance(u, np.array([0.0, 0.0, 1.0])) * w) @ Y
            out += c[:, None] * ov[None, :]
    if sun_irradiance > 0:
        ys = basis_functions(s, order=D, basis="sh") * (s[:, 2:3] > 0)
        out += (1.0 - c)[:, None] * sun_irradiance * ys
    return out


def _project(model, s, u, w, Y) -> np.ndarray:
    """``∫ L(u; s) Y(u) dω`` (T, nb) by the quadrature, in groups of suns.

    A :class:`~.sky.SkyModel` factors as ``L1(s) L2(u) L3(u·s)``: ``L2`` once, ``L3`` on the
    (group, Q) matrix of ``u·s``; any other object with ``radiance(u, s)`` is called per sun.
    """
    out = np.empty((len(s), Y.shape[1]))
    if not isinstance(model, SkyModel):
        for t, si in enumerate(s):
            out[t] = (model.radiance(u, si) * w) @ Y
        return out
    grad_w = model.gradation(u[:, 2]) * w                                   # (Q,)
    for g in range(0, len(s), _SUN_GROUP):
        sg = s[g:g + _SUN_GROUP]
        L3 = model.indicatrix(sg @ u.T)                                     # (G, Q)
        out[g:g + _SUN_GROUP] = np.asarray(model.l1(sg))[:, None] * ((L3 * grad_w) @ Y)
    return out


def frequency_weights(degree: int, power: float, odd: float = 1.0) -> np.ndarray:
    """The prior's transport spectrum ``w_l`` repeated over m, ((D+1)²,).

    ``w_l = (1 + l)^{-p}``, times ``√γ`` (``odd``) for the odd degrees ``l ≥ 3``: the clamped
    cosine of an unoccluded Lambertian surface has no such terms, so only occlusion puts
    variance there (docs/maths.md, "Sky-aware steering").
    """
    D = _degree(degree)
    if not (np.isfinite(power) and power >= 0):
        raise InputError(f"frequency-weight power must be a finite number ≥ 0, got {power!r}")
    if not (np.isfinite(odd) and 0 <= odd <= 1):
        raise InputError(f"odd-degree damping must be a number in [0, 1], got {odd!r}")
    deg = np.concatenate([np.full(2 * lev + 1, lev) for lev in range(D + 1)])
    damp = np.where((deg % 2 == 1) & (deg >= 3), np.sqrt(float(odd)), 1.0)
    return (1.0 + deg) ** (-float(power)) * damp


@dataclass(frozen=True)
class SkyPrior:
    """The chosen prior: ``w_l = (1+l)^-power`` (odd ``l ≥ 3`` times ``√odd``), relative ridge
    ``λ`` and what it implies."""

    power: float
    ridge: float            # λ relative to G scaled to trace n
    noise_rms: float        # σ̂ [image units]: √(λ σ̂_T²), the captures' noise the choice implies
    log_likelihood: float
    chosen: str             # 'likelihood' (from the images), 'given'
    odd: float = 1.0        # γ: the variance share of the odd degrees l ≥ 3

    def to_json(self) -> dict:
        return {"power": self.power, "odd": self.odd, "ridge": self.ridge,
                "noise_rms": self.noise_rms, "log_likelihood": self.log_likelihood,
                "chosen": self.chosen}


def _scaled_gram(coeffs, power, degree, odd=1.0):
    w2 = frequency_weights(degree, power, odd) ** 2
    G = (coeffs * w2) @ coeffs.T
    tr = float(np.trace(G))
    if not tr > 0:
        raise InputError("the captured skies are all zero (sun below the horizon, no sky?)")
    return G * (len(G) / tr), len(G) / tr, w2


def sample_captures(images, idx=None, *, values: int = _GRAM_VALUES) -> np.ndarray:
    """At most ``values`` evenly strided values of each capture, (n, ≤ values) float64.

    ``images`` is indexed one capture at a time (``images[i]`` for ``i`` in ``idx``, default
    all), so a space's basis is never copied whole.
    """
    idx = range(len(images)) if idx is None else idx
    rows = []
    for i in idx:
        flat = np.asarray(images[i]).reshape(-1)
        rows.append(flat[::max(1, flat.size // values)][:values].astype(np.float64))
    return np.stack(rows)


def _sample_gram(images) -> tuple[np.ndarray, int]:
    """Gram matrix (n, n) of the captures over at most ``_GRAM_VALUES`` evenly strided values."""
    flat = np.asarray(images).reshape(len(images), -1)
    step = max(1, flat.shape[1] // _GRAM_VALUES)
    x = flat[:, ::step].astype(np.float64)
    if not np.all(np.isfinite(x)):
        raise InputError("the sun captures hold non-finite values")
    return x @ x.T, x.shape[1]


def select_prior(coeffs, images=None, *, degree: int = SKY_DEGREE, powers=POWERS,
                 ridges=RIDGES, noise_rms=None, odds=ODD_SHARES) -> SkyPrior:
    """Choose ``p``, ``γ`` and ``λ`` by the captures' marginal likelihood (module docstring).

    Parameters
    ----------
    coeffs : (n, (D+1)²) ndarray
        SH coefficients of the captured skies (:func:`sky_coefficients`).
    images : (n, ...) array_like, optional
        The captures (any shape after the first axis). Without them ``p`` is
        :data:`DEFAULT_POWER` and ``λ`` the smallest of ``ridges`` (or from ``noise_rms``
        relative to the images' scale, which then must be given).
    noise_rms : float, optional
        Known noise standard deviation per value [image units]; fixes ``σ`` and leaves the
        likelihood only ``p`` and ``σ_T`` to choose (0: ``λ`` the smallest of ``ridges``).
    odds : sequence of float, optional
        Grid of the odd-degree share ``γ`` in [0, 1] (:func:`frequency_weights`); without images
        ``γ = 1``.

    Returns
    -------
    SkyPrior
    """
    A = np.asarray(coeffs, dtype=np.float64)
    powers, ridges, odds = tuple(powers), tuple(ridges), tuple(odds)
    if not powers or not ridges or not odds:
        raise InputError("the likelihood needs at least one power, one odd share and one ridge "
                         "to choose from")
    if noise_rms is not None and not (np.isfinite(noise_rms) and noise_rms >= 0):
        raise InputError(f"noise must be a finite number ≥ 0, got {noise_rms!r}")
    if images is None:
        if noise_rms:
            raise InputError("a given noise level needs the capture images to set its scale")
        return SkyPrior(power=DEFAULT_POWER, ridge=float(min(ridges)), noise_rms=float("nan"),
                        log_likelihood=float("nan"), chosen="default")
    S, P = _sample_gram(images)
    n = len(A)
    best = None
    for p, g in ((p, g) for p in powers for g in odds):
        G, _, _ = _scaled_gram(A, p, degree, g)
        ev, V = np.linalg.eigh(G)
        ev = np.maximum(ev, 0.0)
        q = np.maximum(np.einsum("ij,jk,ki->i", V.T, S, V), 0.0)    # diag(Vᵀ S V) ≥ 0
        if noise_rms is not None and noise_rms > 0:
            # σ fixed: profile σ_T² on a grid of λ (σ_T² = σ²/λ)
            cands = []
            for lam in ridges:
                st2 = float(noise_rms) ** 2 / lam
                var = st2 * (ev + lam)
                cands.append((-0.5 * (P * np.log(var).sum() + (q / var).sum()), lam, st2))
            ll, lam, st2 = max(cands)
        elif noise_rms is not None:
            # no noise: the float32 floor, σ_T² by likelihood
            lam = float(min(ridges))
            st2 = (q / (ev + lam)).sum() / (n * P)
            ll = -0.5 * P * (np.log(ev + lam).sum() + n * np.log(st2))
        else:
            ll, lam, st2 = max((-0.5 * P * (np.log(ev + lam).sum()
                                            + n * np.log((q / (ev + lam)).sum() / (n * P))),
                                lam, (q / (ev + lam)).sum() / (n * P)) for lam in ridges)
        if best is None or ll > best[0]:
            best = (ll, p, g, lam, st2)
    assert best is not None            # the grids are not empty (checked above)
    ll, p, g, lam, st2 = best
    return SkyPrior(power=float(p), ridge=float(lam), noise_rms=float(np.sqrt(lam * st2)),
                    log_likelihood=float(ll),
                    chosen="likelihood" if noise_rms is None else "likelihood, noise given",
                    odd=float(g))


@dataclass(frozen=True)
class SkyFactor:
    """The factorised posterior of a capture set: ``α(ℓ) = ℓᵀ R`` for any target sky ``ℓ``.

    ``R = W² Aᵀ V (Λ + λ)⁻¹ Vᵀ · scale`` ((D+1)², n) folds the frequency weights, the
    eigen-decomposition ``G = V Λ Vᵀ`` and the ridge into one matrix, so the weights of ``T``
    target skies are one (T, (D+1)²) × ((D+1)², n) product (:func:`sky_alpha`).
    """

    R: np.ndarray              # ((D+1)², n)
    w: np.ndarray              # ((D+1)²,) frequency weights w_l

    def alpha(self, target_coeffs) -> np.ndarray:
        """Weights (T, n) of the captures for target skies (T, (D+1)²)."""
        return np.atleast_2d(np.asarray(target_coeffs, dtype=np.float64)) @ self.R


def sky_factor(capture_coeffs, prior: SkyPrior, *, degree: int = SKY_DEGREE) -> SkyFactor:
    """Factorise ``(G + λ1)`` once for a capture set (:class:`SkyFactor`).

    ``G`` is singular when captured skies coincide in the expansion (overcast captures: every
    sky the same); the eigen-solve then returns the minimum-norm ``α`` (eigenvalues below
    ``10⁻¹²`` of the largest dropped).
    """
    A = np.asarray(capture_coeffs, dtype=np.float64)
    G, scale, w2 = _scaled_gram(A, prior.power, degree, prior.odd)
    ev, V = np.linalg.eigh(G)
    inv = np.where(ev > 1e-12 * ev.max(), 1.0 / (np.maximum(ev, 0.0) + prior.ridge), 0.0)
    R = ((w2[:, None] * A.T * scale) @ V * inv) @ V.T
    return SkyFactor(R=R, w=np.sqrt(w2))


def sky_alpha(capture_coeffs, target_coeffs, prior: SkyPrior, *,
              degree: int = SKY_DEGREE) -> np.ndarray:
    """Weights ``α`` (T, n) of the captures for target skies: ``(G + λ1) α = b``.

    One factorisation (:func:`sky_factor`) for all ``T`` targets.
    """
    return sky_factor(capture_coeffs, prior, degree=degree).alpha(target_coeffs)


@dataclass(frozen=True)
class SkySteering:
    """Sky-aware steering of a set of captures: their skies' expansion and the chosen prior."""

    directions: np.ndarray       # (n, 3)
    coeffs: np.ndarray           # (n, (D+1)²)
    degree: int
    prior: SkyPrior
    sky: str                     # its name; 'sun' for sun-only captures
    sun_irradiance: float
    model: object = None         # the SkyModel (None: sun only)

    @cached_property
    def factor(self) -> SkyFactor:
        """The capture set's factorised posterior, computed once (:func:`sky_factor`)."""
        return sky_factor(self.coeffs, self.prior, degree=self.degree)

    def targets(self, suns, *, cloudiness=0.0) -> np.ndarray:
        """SH coefficients (T, (D+1)²) of the target skies: the captures' sky (and sun disc) at
        ``suns``, blended with ``cloudiness`` of overcast (one value or one per sun)."""
        return sky_coefficients(self.model, suns, degree=self.degree,
                                sun_irradiance=self.sun_irradiance, cloudiness=cloudiness)

    def alpha(self, suns, *, cloudiness=0.0) -> np.ndarray:
        """Weights (T, n) of the captures for target sun(s) under the same sky (+ cloudiness)."""
        return self.factor.alpha(self.targets(suns, cloudiness=cloudiness))

    def mismatch(self, alpha, target) -> np.ndarray:
        """Relative weighted SH residual ``‖W(ℓ − Aᵀα)‖ / ‖Wℓ‖`` (T,) of steered skies.

        0: the captures' combination is the target sky to the expansion's degree; the sky
        method's counterpart of :meth:`.steer.SteeringDesign.outside_span`.
        """
        w = self.factor.w
        t = np.atleast_2d(target)
        r = (t - np.atleast_2d(alpha) @ self.coeffs) * w
        return np.linalg.norm(r, axis=1) / np.linalg.norm(t * w, axis=1)

    def to_json(self) -> dict:
        return {"method": "sky", "degree": self.degree, "captures": int(len(self.directions)),
                "sky": self.sky, "sun_irradiance": self.sun_irradiance, **self.prior.to_json()}


def sky_steering(directions, images=None, *, sky="clear", degree: int = SKY_DEGREE,
                 sun_irradiance: float = 0.0, noise_rms=None, power=None,
                 odd=None) -> SkySteering:
    """Prepare sky-aware steering of captures at ``directions`` under ``sky``.

    Parameters
    ----------
    directions : (n, 3) array_like
        Capture sun directions.
    images : (n, ...) array_like, optional
        The captures, for the likelihood choice of the prior (:func:`select_prior`).
    sky : str or SkyModel
        The captures' sky; ``'sun'``: sun-only captures (needs ``sun_irradiance > 0``).
    degree : int, optional
    sun_irradiance : float, optional
        The sun's disc in the captures (and targets), sky units × sr.
    noise_rms : float, optional
        Known noise per value; otherwise estimated with the prior.
    power : float, optional
        Fix ``p`` (``λ`` is still chosen when images are given).
    odd : float, optional
        Fix the odd-degree share ``γ`` (default: chosen with ``p``; 1 without images).
    """
    d = _suns(directions)
    name = sky if isinstance(sky, str) else getattr(sky, "name", "custom")
    if name == "sun" and not sun_irradiance > 0:
        raise InputError("sun-only captures need the sun's irradiance (sun_irradiance > 0)")
    model = None if name == "sun" else (get_sky(sky) if isinstance(sky, str) else sky)
    if images is not None and len(images) != len(d):
        raise InputError(f"{len(images)} capture images for {len(d)} directions")
    A = sky_coefficients(model, d, degree=degree, sun_irradiance=sun_irradiance)
    powers = POWERS if power is None else (float(power),)
    odds = ODD_SHARES if odd is None else (float(odd),)
    prior = select_prior(A, images, degree=degree, powers=powers, noise_rms=noise_rms,
                         odds=odds)
    if images is None and (power is not None or odd is not None):
        prior = SkyPrior(power=prior.power if power is None else float(power), ridge=prior.ridge,
                         noise_rms=prior.noise_rms, log_likelihood=prior.log_likelihood,
                         chosen="given", odd=1.0 if odd is None else float(odd))
    return SkySteering(directions=d, coeffs=A, degree=_degree(degree), prior=prior,
                       sky=getattr(model, "name", "sun") if model is not None else "sun",
                       sun_irradiance=float(sun_irradiance), model=model)
