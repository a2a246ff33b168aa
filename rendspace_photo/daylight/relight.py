"""Daylight relighting from sun captures (paper eq. 11), with the partly cloudy blend (§6.7).

.. math::

    I(s) = L_1(s) \\sum_n \\alpha_n(s)\\, \\frac{I(s_n)}{L_1(s_n)}

The sun-dependent normalisation ``L1`` of the sky model is divided out of every capture before
interpolation and multiplied back for the requested sun: the daylight notes measured 8% image
error without it against 2% with it (order 2, 10 captures). Artificial lights of the same space
can be mixed in with ordinary module weights.

**Cloudiness** (paper §6.7). The paper blends two steering vectors, ``v(s, b) = (1 − b) v₀ +
b v₁(s)`` with its ``b`` the *brightness* (1 sunny, 0 cloudy), ``v₁(s)`` the clear-sky vector of
eq. 12 and ``v₀ = (β₁, 0, 0, β₂, 0, …, β₃)`` a fixed vector whose steered illuminant is the
overcast sky of eq. 5. Here ``cloudiness = 1 − b`` (0 clear, 1 overcast) and the weights are

.. math::

    w_n(s, c) = \\frac{(1 - c)\\, L_1(s)\\, \\alpha_n(s) + c\\, \\alpha^{ov}_n}{L_1(s_n)}

— linear in ``c``. Both endpoints are relative to their own zenith luminance (the CIE
convention of :mod:`.sky`: the overcast sky of eq. 5 is 1 at the zenith), so ``L1(s)`` of eq. 11
multiplies the clear part only. Read literally, §6.7 puts eq. 11's ``L1(s)`` in front of the blend;
then the overcast image would scale with ``L1(s)``, which runs from 0.32 (sun at the zenith) to
3.65 (sun on the horizon) — an overcast sky that brightens elevenfold at sunset. ``α^ov`` (the
paper's ``v₀ M^#``) is fitted rather than chosen: the least-squares combination, in the row space
of ``M^#``, of the captures' own normalised illuminants ``L2(u) L3(u·s_n)`` that best matches
``(1 + 2u_z)/3`` over the upper hemisphere (:func:`overcast_alpha`). The paper restricts ``v₀`` to
the zonal terms ``1, s_z, s_z²``; the full row space is basis-independent and measured better
(relative RMS image error of the steered overcast on the analytic scene: 4.7% against 5.5% at
order 2 with 10 captures, 1.7% against 2.5% at order 3 with 16).

**Methods.** ``method='paper'`` is eq. 11–12 as above; ``method='sky'`` matches the captured skies
to the target sky in spherical harmonics through a smooth-transport prior
(:mod:`.skymatch`, docs/maths.md): no ``L1`` division, no polynomial order, the cloudiness blend
applied to the target sky itself, and the sun's disc (``sun_irradiance``) in captures and target.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..directions import unit_vectors
from ..errors import InputError, param
from .patches import fibonacci_hemisphere
from .sky import get_sky
from .skymatch import SKY_DEGREE, SkySteering, sample_captures, sky_steering
from .steer import design

__all__ = ["DaylightWeights", "daylight_weights", "overcast_alpha", "check_cloudiness",
           "check_method", "sky_mismatch", "SPAN_WARNING", "OVERCAST_SKY", "METHODS",
           "SkyWeights", "sky_weights"]

#: Steering methods: sky-aware (:mod:`.skymatch`) and the paper's eq. 11–12.
METHODS = ("sky", "paper")

#: Warn when the requested sun's basis vector lies this far (relative) outside the captures' span.
SPAN_WARNING = 1e-2
#: The overcast end of the cloudiness blend (paper eq. 5).
OVERCAST_SKY = "overcast"
_HEMISPHERE_POINTS = 2048


@dataclass(frozen=True)
class DaylightWeights:
    """Steering weights of the sun captures of a space for one sun direction."""

    weights: dict          # light name → scalar weight (sun lights only)
    direction: tuple
    outside_span: float
    design: dict
    sky: str
    warnings: tuple
    cloudiness: float = 0.0
    method: str = "paper"


def check_cloudiness(value) -> float:
    """``value`` as a float in [0, 1] (0 clear, 1 overcast), or :class:`InputError`."""
    try:
        c = float(value) if not isinstance(value, (bool, str)) else float("nan")
    except (TypeError, ValueError):
        c = float("nan")
    if not 0.0 <= c <= 1.0:
        raise InputError(f"{param('cloudiness')} must be a number in [0, 1] (0 clear, "
                         f"1 overcast), got {value!r}")
    return c


def check_method(method) -> str:
    """``method`` if it is one of :data:`METHODS`, else :class:`InputError`."""
    if method not in METHODS:
        raise InputError(f"unknown steering method {method!r}; valid: {', '.join(METHODS)}")
    return method


def sky_mismatch(steering, alpha, target) -> np.ndarray:
    """Relative weighted SH residual ``‖W(ℓ − Aᵀα)‖ / ‖Wℓ‖`` of steered skies (T,).

    0: the captures' combination is the target sky to the expansion's degree; the sky method's
    counterpart of :meth:`.steer.SteeringDesign.outside_span`
    (:meth:`.skymatch.SkySteering.mismatch`).
    """
    return steering.mismatch(alpha, target)


def overcast_alpha(captures, dsg, *, sky="clear") -> np.ndarray:
    """Weights ``α^ov`` (n,) of the *normalised* captures ``I(s_n)/L1(s_n)`` for the overcast sky.

    Least squares over the upper hemisphere (uniform in solid angle, 2048 Fibonacci directions)
    of ``Σ_n α_n L2(u) L3(u·s_n) − (1 + 2u_z)/3``, with ``α`` in the row space of the design's
    pseudo-inverse (what any steering vector ``v M^#`` can reach).

    Parameters
    ----------
    captures : (n, 3) ndarray
        Capture sun directions.
    dsg : SteeringDesign
        Their design (:func:`.steer.design`).
    sky : str or SkyModel
        The captures' sky.
    """
    model = get_sky(sky) if isinstance(sky, str) else sky
    u = fibonacci_hemisphere(_HEMISPHERE_POINTS)
    caps = np.asarray(captures, dtype=np.float64)
    E = model.gradation(u[:, 2])[None, :] * model.indicatrix(caps @ u.T)       # (n, D)
    target = get_sky(OVERCAST_SKY).radiance(u, np.array([0.0, 0.0, 1.0]))
    _, S, Vt = np.linalg.svd(dsg.pinv, full_matrices=False)
    Q = Vt[: dsg.rank]                                                        # (r, n)
    y = np.linalg.lstsq((Q @ E).T, target, rcond=None)[0]
    return y @ Q


def daylight_weights(space, direction, *, sky: str = "clear", order: int = 2,
                     basis: str = "sh", cloudiness: float = 0.0, method: str = "paper",
                     degree: int = SKY_DEGREE, sun_irradiance: float = 0.0,
                     noise=None) -> DaylightWeights:
    """Weights of the ``sun`` lights of ``space`` that steer them to sun ``direction``.

    Parameters
    ----------
    space : RenderingSpace
        Its ``kind='sun'`` lights carry their capture directions.
    direction : (3,) array_like
        Requested sun direction (scene frame, towards the sun; normalised here).
    sky : str, optional
        Sky model whose ``L1`` normalises the captures (see :func:`~.sky.get_sky`).
    order, basis : optional
        Steering order K and basis (``sh`` or ``monomial``).
    cloudiness : float, optional
        In [0, 1]: 0 the captures' (clear) sky, 1 the overcast sky of eq. 5, linear blend of the
        steering weights in between (paper §6.7, module docstring).
    method : {'paper', 'sky'}, optional
        eq. 11–12 (``order``, ``basis``), or sky-aware steering (``degree``, ``sun_irradiance``,
        ``noise``; :mod:`.skymatch`).
    degree : int, optional
        ``sky`` only: SH degree of the skies' expansion.
    sun_irradiance : float, optional
        ``sky`` only: the sun's disc in the captures and the target (sky units × sr); with
        ``sky='sun'`` the captures are sun-only.
    noise : float or 'estimate', optional
        The captures' noise standard deviation per value (image units). ``sky``: by default
        estimated with the prior from the captures (``design['noise_rms']``; ``'estimate'`` is
        the same). ``paper``: the rank is then the one minimising the expected error at that
        noise (:func:`.noise.noise_rank`; ``'estimate'`` from the images,
        :func:`.noise.estimate_noise`) instead of the fixed :data:`.steer.RANK_RTOL`.

    Returns
    -------
    DaylightWeights
        ``weights`` is a look-file mapping for :func:`rendspace_photo.relight`.
    """
    c = check_cloudiness(cloudiness)
    check_method(method)
    idx = [i for i, k in enumerate(space.kinds) if k == "sun"]
    if not idx:
        raise InputError("the space has no sun captures (lights of kind 'sun' with a direction)")
    caps = np.array([space.lights[i].direction for i in idx], dtype=np.float64)
    s = unit_vectors(direction, single=True)
    if noise is not None and not isinstance(noise, str):
        if isinstance(noise, bool) or not (np.isfinite(noise) and noise >= 0):
            raise InputError(f"noise must be a finite number ≥ 0 or 'estimate', got {noise!r}")
    elif noise not in (None, "estimate"):
        raise InputError(f"noise must be a finite number ≥ 0 or 'estimate', got {noise!r}")
    if method == "sky":
        return _sky_weights(space, s, sky=sky, degree=degree, cloudiness=c,
                            sun_irradiance=sun_irradiance,
                            noise=None if noise == "estimate" else noise)
    if sun_irradiance:
        raise InputError("the sun's irradiance goes with method 'sky' (the paper's steering "
                         "normalises by the sky's L1 and has no sun disc)")
    model = get_sky(sky)
    by_noise = None
    if noise is not None:
        from .noise import estimate_noise, noise_rank

        sigma = (estimate_noise(space.images, idx) if noise == "estimate"
                 else float(noise))
        by_noise = noise_rank(caps, sample_captures(space.images, idx), order=order,
                              sigma=sigma, l1=model.l1(caps))
    d = design(caps, order=order, basis=basis,
               rank=None if by_noise is None else by_noise.rank)
    alpha = model.l1(s) * d.alpha(s)
    if c > 0:
        alpha = (1.0 - c) * alpha + c * overcast_alpha(caps, d, sky=model)
    w = alpha / model.l1(caps)
    out = float(d.outside_span(s))
    warnings = []
    if by_noise is not None and by_noise.rank < d.needed:
        warnings.append(f"rank {d.rank} of {d.needed} kept: at noise {by_noise.noise_rms:.3g} "
                        "the other directions would add more noise than signal")
    elif not d.full_rank:
        warnings.append(f"the {len(idx)} sun captures span rank {d.rank} of the {d.needed} "
                        f"dimensions order {order} needs (e.g. all from one day)")
    if out > SPAN_WARNING and c < 1:
        warnings.append(f"the requested sun lies {100 * out:.1f}% outside what the captures "
                        "span: the steered image is unreliable there")
    if s[2] <= 0:
        warnings.append("the requested sun is below the horizon")
    return DaylightWeights(weights={space.names[i]: float(w[k]) for k, i in enumerate(idx)},
                           direction=tuple(float(v) for v in s), outside_span=out,
                           design=d.to_json() | ({} if by_noise is None
                                                 else by_noise.to_json()),
                           sky=model.name, warnings=tuple(warnings), cloudiness=c)


@dataclass(frozen=True)
class SkyWeights:
    """Sky-aware steering of a space's sun captures to ``T`` suns (:func:`sky_weights`)."""

    idx: tuple                 # the sun captures' light indices (n,)
    alpha: np.ndarray          # (T, n) weights of the captures
    mismatch: np.ndarray       # (T,) weighted SH residual of the steered skies
    steering: SkySteering      # the captured skies' expansion, prior and factor
    warnings: tuple            # per sun: a tuple of warnings


def sky_weights(space, suns, *, sky="clear", degree: int = SKY_DEGREE, cloudiness=0.0,
                sun_irradiance: float = 0.0, noise=None) -> SkyWeights:
    """Sky-aware weights of the sun captures of ``space`` for every sun of ``suns``.

    The captured skies are expanded, the prior chosen and the posterior factorised once
    (:func:`.skymatch.sky_steering`, :attr:`~.skymatch.SkySteering.factor`); only the target
    skies' expansion is per sun, and all weights are one matrix product — the same numbers as
    :func:`daylight_weights` ``(method='sky')`` sun by sun, to rounding.

    Parameters
    ----------
    space : RenderingSpace
        Its ``kind='sun'`` lights carry their capture directions.
    suns : (T, 3) array_like
        Unit vectors towards the target suns (normalised here).
    sky, degree, sun_irradiance :
        As :func:`daylight_weights`.
    cloudiness : float or (T,) array_like
        Blend of the target sky with the overcast sky, one value or one per sun, in [0, 1].
    noise : float, optional
        The captures' noise per value (image units); default estimated with the prior.

    Returns
    -------
    SkyWeights
    """
    idx = [i for i, k in enumerate(space.kinds) if k == "sun"]
    if not idx:
        raise InputError("the space has no sun captures (lights of kind 'sun' with a direction)")
    caps = np.array([space.lights[i].direction for i in idx], dtype=np.float64)
    s = np.atleast_2d(unit_vectors(suns))
    c = np.broadcast_to(np.asarray(cloudiness, dtype=np.float64), (len(s),))
    st = sky_steering(caps, sample_captures(space.images, idx), sky=sky, degree=degree,
                      sun_irradiance=sun_irradiance, noise_rms=noise)
    target = st.targets(s, cloudiness=c)
    alpha = st.factor.alpha(target)
    out = st.mismatch(alpha, target)
    notes = []
    for t in range(len(s)):
        w = []
        if out[t] > SPAN_WARNING and c[t] < 1:
            w.append(f"the captured skies match the requested one only to {100 * out[t]:.1f}% "
                     "(weighted SH residual): the steered image is unreliable there")
        if s[t, 2] <= 0:
            w.append("the requested sun is below the horizon")
        notes.append(tuple(w))
    return SkyWeights(idx=tuple(idx), alpha=alpha, mismatch=out, steering=st,
                      warnings=tuple(notes))


def _sky_weights(space, s, *, sky, degree, cloudiness, sun_irradiance, noise):
    """``daylight_weights(method='sky')``: :func:`sky_weights` of one sun."""
    sw = sky_weights(space, s[None, :], sky=sky, degree=degree, cloudiness=cloudiness,
                     sun_irradiance=sun_irradiance, noise=noise)
    st = sw.steering
    return DaylightWeights(weights={space.names[i]: float(sw.alpha[0, k])
                                    for k, i in enumerate(sw.idx)},
                           direction=tuple(float(v) for v in s),
                           outside_span=float(sw.mismatch[0]), design=st.to_json(), sky=st.sky,
                           warnings=sw.warnings[0], cloudiness=cloudiness, method="sky")
