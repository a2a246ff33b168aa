"""A weather file's hours as relighting weights; a year of luminance statistics in bounded memory.

Every daylight hour of a :class:`~.weather.Weather` has its Perez sky (:mod:`.perez`, absolute:
cd m⁻² or W m⁻² sr⁻¹) and its sun's normal illuminance (irradiance). The space's weights for it:

* **sky-patch spaces** (``ingest --sky-patches``): the daylight coefficients of that sky,
  ``w_i = L̄_i + E_sun / Ω_i`` in the sun's patch (:func:`~.coefficients.sky_patch_weights`) —
  exact to the patch quadrature, in the sky's absolute units;
* **sun-capture spaces**: sky-aware steering (:mod:`.skymatch`): the captured skies (model
  ``sky``, relative to their zenith, with ``capture_sun_irradiance``) are matched to the Perez
  sky of the hour in spherical harmonics. The captures' sky is relative, the target absolute, so
  the frames are in the captures' image units per unit of the captured skies' zenith radiance;
  ``capture_zenith`` (the captured skies' zenith radiance in the target's units) brings them to
  the captures' own scale.

Hours without daylight (sun below the horizon, no irradiance) and hours where the model has no
valid sky (``b ≥ 0``) get zero weights and ``valid = False`` (their statistics are NaN).

Statistics. For a mask over the image, :func:`hourly_statistics` gives per hour the mean,
minimum and maximum luminance of ``Σ_n W_tn B_n``. Luminance is linear in the bands, so each
light's luminance image is formed once per pixel chunk and the ``T`` frames of a chunk are one
matrix product; chunks of pixels and blocks of hours bound the memory to
``(block_hours + N) × chunk_pixels`` values, whatever the number of hours.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError, RendspaceWarning
from .coefficients import DEFAULT_NODES, _patch_map, has_patch_lights, sky_patch_weights
from .skymatch import SKY_DEGREE, sample_captures, sky_coefficients, sky_steering
from .steer import basis_functions

__all__ = ["WeatherWeights", "weather_weights", "hourly_statistics", "HourlyStatistics",
           "BLOCK_HOURS", "CHUNK_PIXELS"]

#: Hours per block of the statistics (one (block, chunk) float32 product at a time).
BLOCK_HOURS = 256
#: Pixels per chunk of the statistics.
CHUNK_PIXELS = 1 << 14


@dataclass(frozen=True)
class WeatherWeights:
    """Weights of a space's lights for hours of a weather file."""

    rows: np.ndarray          # (T,) rows of the weather file (0-based)
    W: np.ndarray             # (T, N) float64, 0 for hours without a valid sky
    valid: np.ndarray         # (T,) bool
    method: str               # 'daylight coefficients' or 'sky'
    units: str                # the skies' units ('luminance' or 'radiance')
    skies: tuple              # PerezSky per hour (None where not valid)
    steering: dict            # the sky steering's design (sun-capture spaces), else {}


def _rows(weather, rows) -> np.ndarray:
    if rows is None:
        return np.arange(weather.hours)
    r = np.atleast_1d(np.asarray(rows))
    if r.ndim != 1 or not np.issubdtype(r.dtype, np.integer) or r.size == 0:
        raise InputError("rows must be a non-empty sequence of integers")
    if r.min() < 0 or r.max() >= weather.hours:
        raise InputError(f"rows must be in 0 … {weather.hours - 1}")
    return r.astype(np.int64)


def _skies(weather, rows, units):
    skies = []
    for r in rows:
        sky = None
        if weather.sun_up[r]:
            try:
                sky = weather.sky(int(r), units=units, warn=False)
            except InputError:
                sky = None
        skies.append(sky)
    return skies


def _warn_limits(weather, rows, skies) -> None:
    """One warning for the hours whose ε or Δ was limited, one for daylight hours without a sky."""
    import warnings

    limited = sum(1 for s in skies if s is not None and s.limited)
    lost = sum(1 for r, s in zip(rows, skies) if s is None and weather.sun_up[r])
    if limited:
        warnings.warn(f"{limited} of {len(skies)} hours: Perez ε or Δ outside the model's range, "
                      "limited to it (each sky's 'limited' says which)", RendspaceWarning,
                      stacklevel=3)
    if lost:
        warnings.warn(f"{lost} daylight hours have no valid Perez sky (b ≥ 0): weights 0, "
                      "valid False", RendspaceWarning, stacklevel=3)


def weather_weights(space, weather, rows=None, *, units: str = "luminance", sky="clear",
                    degree: int = SKY_DEGREE, capture_sun_irradiance: float = 0.0,
                    capture_zenith: float = 1.0, noise=None,
                    nodes: int = DEFAULT_NODES) -> WeatherWeights:
    """Weights ``W`` (T, N) of the lights of ``space`` for rows of ``weather`` (module docstring).

    Parameters
    ----------
    space : RenderingSpace
        Sky-patch lights (daylight coefficients) or ``sun`` captures (sky steering).
    weather : Weather
        :func:`~.weather.read_weather`.
    rows : sequence of int, optional
        Rows (0-based; ``hour_of_year − 1``); default every row.
    units : {'luminance', 'radiance'}
        The Perez skies' units (cd m⁻², sun in lx; or W m⁻² sr⁻¹, sun in W m⁻²).
    sky, degree, capture_sun_irradiance, noise : optional
        Sun captures only: their sky model, the SH degree, the sun's disc in the captures
        (relative units × sr) and their noise (:func:`~.skymatch.sky_steering`).
    capture_zenith : float
        Sun captures only: the captured skies' zenith radiance in ``units`` (> 0).
    nodes : int
        Sky patches only: quadrature nodes per patch axis.

    Returns
    -------
    WeatherWeights
    """
    r = _rows(weather, rows)
    if not (np.isfinite(capture_zenith) and capture_zenith > 0):
        raise InputError(f"capture zenith radiance must be a finite number > 0, got "
                         f"{capture_zenith!r}")
    skies = _skies(weather, r, units)
    valid = np.array([s is not None for s in skies])
    _warn_limits(weather, r, skies)
    W = np.zeros((len(r), space.n_lights))
    if has_patch_lights(space):
        sub, order = _patch_map(space)
        cols = np.array([space.index(n) for n in order])
        for t, s in enumerate(skies):
            if s is not None:
                W[t, cols] = sky_patch_weights(s, np.array(s.sun), subdivision=sub,
                                               nodes=nodes, sun_irradiance=s.sun_irradiance)
        return WeatherWeights(rows=r, W=W, valid=valid, method="daylight coefficients",
                              units=units, skies=tuple(skies), steering={})
    idx = np.array([i for i, k in enumerate(space.kinds) if k == "sun"], dtype=np.int64)
    if not idx.size:
        raise InputError("the space has neither sky-patch lights nor sun captures: a weather "
                         "file has nothing to weight")
    caps = np.array([space.lights[i].direction for i in idx], dtype=np.float64)
    st = sky_steering(caps, sample_captures(space.images, idx), sky=sky, degree=degree,
                      sun_irradiance=capture_sun_irradiance, noise_rms=noise)
    good = np.flatnonzero(valid)
    if good.size:
        # per hour only its Perez sky's expansion; the suns' discs E Y(s) for all hours in one
        # call, and the captures' factorisation once (st.factor)
        suns = np.array([skies[t].sun for t in good])
        e_sun = np.array([skies[t].sun_irradiance for t in good])
        target = np.concatenate([sky_coefficients(skies[t], suns[k], degree=st.degree)
                                 for k, t in enumerate(good)])
        target += e_sun[:, None] * basis_functions(suns, order=st.degree, basis="sh")
        W[np.ix_(good, idx)] = st.factor.alpha(target) / capture_zenith
    return WeatherWeights(rows=r, W=W, valid=valid, method="sky", units=units,
                          skies=tuple(skies), steering=st.to_json())


@dataclass(frozen=True)
class HourlyStatistics:
    """Per-hour luminance of the relit space over a mask (T,) each; NaN for invalid hours."""

    mean: np.ndarray
    minimum: np.ndarray
    maximum: np.ndarray
    pixels: int               # pixels in the mask


def _luminance_rows(space):
    """Band weights (C,) that give luminance: the colour space's Y row, or the band mean."""
    from ..colourspaces import is_rgb_space, luminance_weights

    C = space.images.shape[-1]
    if C == 3 and is_rgb_space(space.colour_space):
        return luminance_weights(space.colour_space).astype(np.float64)
    return np.full(C, 1.0 / C)


def hourly_statistics(space, W, *, mask=None, valid=None, block_hours: int = BLOCK_HOURS,
                      chunk_pixels: int = CHUNK_PIXELS) -> HourlyStatistics:
    """Mean, minimum and maximum luminance over ``mask`` of every frame ``Σ_n W_tn B_n``.

    Parameters
    ----------
    space : RenderingSpace
    W : (T, N) array_like
        Scalar weight of every light per hour (:func:`weather_weights`).
    mask : (H, W) array_like of bool, optional
        Pixels counted (default all).
    valid : (T,) array_like of bool, optional
        Hours to report; the others are NaN.
    block_hours, chunk_pixels : int
        Memory bounds (module docstring).

    Returns
    -------
    HourlyStatistics
        In the space's units × the weights' units (luminance Y of the colour space, or the band
        mean for non-RGB spaces).
    """
    W = np.asarray(W, dtype=np.float64)
    N = space.n_lights
    if W.ndim != 2 or W.shape[1] != N:
        raise InputError(f"weights must be (T, {N}), got shape {W.shape}")
    if not np.all(np.isfinite(W)):
        raise InputError("the weights hold non-finite values")
    H, Wd = space.shape
    m = np.ones((H, Wd), bool) if mask is None else np.asarray(mask)
    if m.shape != (H, Wd) or m.dtype != bool:
        raise InputError(f"mask must be a boolean (H, W) = ({H}, {Wd}) array, got "
                         f"{m.dtype} {m.shape}")
    pix = np.flatnonzero(m.reshape(-1))
    if pix.size == 0:
        raise InputError("the mask selects no pixel")
    for name, v in (("block_hours", block_hours), ("chunk_pixels", chunk_pixels)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
            raise InputError(f"{name} must be an integer ≥ 1, got {v!r}")
    T = W.shape[0]
    ok = np.ones(T, bool) if valid is None else np.asarray(valid, bool)
    if ok.shape != (T,):
        raise InputError(f"valid must be ({T},) booleans")
    y = _luminance_rows(space)
    flat = space.images.reshape(N, H * Wd, -1)
    total = np.zeros(T)
    lo = np.full(T, np.inf)
    hi = np.full(T, -np.inf)
    W32 = W.astype(np.float32)
    for p0 in range(0, pix.size, chunk_pixels):
        p = pix[p0:p0 + chunk_pixels]
        Y = np.empty((N, p.size), np.float32)
        for n in range(N):                                  # one light at a time: no copy
            Y[n] = flat[n, p].astype(np.float64) @ y
        buf = np.empty((min(block_hours, T), p.size), np.float32)
        for t0 in range(0, T, block_hours):
            sl = slice(t0, min(t0 + block_hours, T))
            V = buf[: sl.stop - t0]
            np.matmul(W32[sl], Y, out=V)                    # (block, chunk), one buffer
            total[sl] += V.sum(axis=1, dtype=np.float64)
            lo[sl] = np.minimum(lo[sl], V.min(axis=1))
            hi[sl] = np.maximum(hi[sl], V.max(axis=1))
        del buf, Y, V
    mean = total / pix.size
    if not (np.all(np.isfinite(mean[ok])) and np.all(np.isfinite(hi[ok]))):
        import warnings

        warnings.warn("hourly luminance statistics hold non-finite values (basis overflow?)",
                      RendspaceWarning, stacklevel=2)
    nan = np.where(ok, 1.0, np.nan)
    return HourlyStatistics(mean=mean * nan, minimum=lo * nan, maximum=hi * nan,
                            pixels=int(pix.size))
