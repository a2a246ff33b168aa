"""The Perez all-weather sky luminance model (Perez, Seals & Michalsky 1993), as gendaylit uses it.

Relative luminance of a sky direction at zenith angle ``ζ`` and angle ``γ`` from the sun:

.. math::

    l_v(ζ, γ) = \\bigl(1 + a\\, e^{b / \\cos ζ}\\bigr)\\,
                \\bigl(1 + c\\, e^{d γ} + e \\cos^2 γ\\bigr)

— the CIE general-sky form of :mod:`.sky` with five weather-driven coefficients. They come from
two sky parameters of the measured direct-normal and diffuse-horizontal irradiances
``E_dn``, ``E_dh`` [W m⁻²] and the sun's zenith ``Z`` [rad] (Perez et al. 1990, eq. 1–2):

.. math::

    ε = \\frac{(E_{dh} + E_{dn}) / E_{dh} + κ Z^3}{1 + κ Z^3}, \\quad κ = 1.041, \\qquad
    Δ = \\frac{E_{dh}\\, m}{E_{0}\\, ε_0(n)},

the *sky clearness* ``ε`` (1 overcast … ≈ 12 very clear) and *sky brightness* ``Δ``, with ``m``
the relative air mass (Kasten 1966), ``E_0 = 1367`` W m⁻² and ``ε_0(n)`` the orbit's
eccentricity correction on day ``n`` (Spencer 1971). ``ε`` falls in one of eight bins
(:data:`EPSILON_BINS`); in bin ``k`` each coefficient is ``x = x₁ + x₂ Z + Δ (x₃ + x₄ Z)``
(Perez 1993 eq. 5–9), except ``c`` and ``d`` of the first (overcast) bin,
``c = exp((Δ (c₁ + c₂ Z))^{c₃}) − c₄`` and ``d = −exp(Δ (d₁ + d₂ Z)) + d₃ + Δ d₄``.

Absolute units. ``l_v`` is scaled so that the sky reproduces the measured diffuse horizontal
irradiance, ``∫ L cos ζ dω = E_dh`` (radiance, W m⁻² sr⁻¹), or illuminance, ``E_dh · K_dh``
(luminance, cd m⁻²) with Perez' diffuse efficacy ``K_dh(ε, Δ, Z, W)`` [lm W⁻¹] (Perez et al.
1990, table 4; ``W`` the precipitable water [cm], from the dew point ``T_d`` [°C] as
``W = exp(0.07 T_d − 0.075)``, Perez 1990 eq. 8). The sun's disc carries ``E_dn`` (or
``E_dn · K_dn``, the direct efficacy) as normal irradiance (illuminance). The integral is a
Gauss–Legendre rule in ``cos ζ`` × a uniform azimuth rule (:data:`NORM_NODES`; gendaylit sums
145 Tregenza directions instead, which puts its normalisation 0.3–1.8 % lower in the tests'
cases).

Validity. As gendaylit does, ``ε`` is limited to [1, 12.01) and ``Δ`` to [0.01, 0.6], and
``Δ ≥ 0.2`` is used in the bins 1.065 < ε < 2.8 ("correction du modèle de Perez"); a limited
value is recorded on the sky (``limited``) and warned about, never applied silently. A set of
coefficients with ``b ≥ 0`` (luminance growing without bound at the horizon; gendaylit prints
its "error sky") is refused.

Sky interface. :class:`PerezSky` has ``radiance(u, s)`` like :class:`~.sky.SkyModel` (``u``
(…, 3), 0 below the horizon), ``name`` and ``sun_dependent``, so daylight coefficients
(:func:`~.coefficients.sky_patch_weights`) and the sky steering's SH expansion
(:func:`~.skymatch.sky_coefficients`) take it. Unlike a CIE sky it is *absolute* and belongs to
one sun: ``s`` must be its own sun direction (``sky.sun``).

References
----------
Perez, R., Seals, R. & Michalsky, J. (1993). All-weather model for sky luminance distribution —
preliminary configuration and validation. *Solar Energy* 50(3), 235–245.
doi:10.1016/0038-092X(93)90017-I

Perez, R., Ineichen, P., Seals, R., Michalsky, J. & Stewart, R. (1990). Modeling daylight
availability and irradiance components from direct and global irradiance. *Solar Energy* 44(5),
271–289. doi:10.1016/0038-092X(90)90055-H

The coefficient table (:data:`PEREZ_COEFFICIENTS`), the efficacy tables, the air mass, the
eccentricity and the limits are those of Radiance's ``src/gen/gendaylit.c`` (version 2.6,
J. J. Delaunay, J. Wienold; github.com/NREL/Radiance), which the tests check value by value.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from ..errors import InputError, RendspaceWarning

__all__ = ["PEREZ_COEFFICIENTS", "EPSILON_BINS", "EPSILON_RANGE", "DELTA_RANGE",
           "SOLAR_CONSTANT", "SUN_HALF_ANGLE", "NORM_NODES", "UNITS", "eccentricity",
           "air_mass", "precipitable_water", "sky_clearness", "sky_brightness", "epsilon_bin",
           "perez_coefficients", "diffuse_efficacy", "direct_efficacy", "relative_luminance",
           "PerezSky", "perez_sky"]

#: gendaylit's ``coeff_perez``: (bin, coefficient a … e, x₁ … x₄), Perez et al. 1993 table 1.
PEREZ_COEFFICIENTS = np.array([
    1.3525, -0.2576, -0.2690, -1.4366, -0.7670, 0.0007, 1.2734, -0.1233, 2.8000, 0.6004,
    1.2375, 1.000, 1.8734, 0.6297, 0.9738, 0.2809, 0.0356, -0.1246, -0.5718, 0.9938,
    -1.2219, -0.7730, 1.4148, 1.1016, -0.2054, 0.0367, -3.9128, 0.9156, 6.9750, 0.1774,
    6.4477, -0.1239, -1.5798, -0.5081, -1.7812, 0.1080, 0.2624, 0.0672, -0.2190, -0.4285,
    -1.1000, -0.2515, 0.8952, 0.0156, 0.2782, -0.1812, -4.5000, 1.1766, 24.7219, -13.0812,
    -37.7000, 34.8438, -5.0000, 1.5218, 3.9229, -2.6204, -0.0156, 0.1597, 0.4199, -0.5562,
    -0.5484, -0.6654, -0.2672, 0.7117, 0.7234, -0.6219, -5.6812, 2.6297, 33.3389, -18.3000,
    -62.2500, 52.0781, -3.5000, 0.0016, 1.1477, 0.1062, 0.4659, -0.3296, -0.0876, -0.0329,
    -0.6000, -0.3566, -2.5000, 2.3250, 0.2937, 0.0496, -5.6812, 1.8415, 21.0000, -4.7656,
    -21.5906, 7.2492, -3.5000, -0.1554, 1.4062, 0.3988, 0.0032, 0.0766, -0.0656, -0.1294,
    -1.0156, -0.3670, 1.0078, 1.4051, 0.2875, -0.5328, -3.8500, 3.3750, 14.0000, -0.9999,
    -7.1406, 7.5469, -3.4000, -0.1078, -1.0750, 1.5702, -0.0672, 0.4016, 0.3017, -0.4844,
    -1.0000, 0.0211, 0.5025, -0.5119, -0.3000, 0.1922, 0.7023, -1.6317, 19.0000, -5.0000,
    1.2438, -1.9094, -4.0000, 0.0250, 0.3844, 0.2656, 1.0468, -0.3788, -2.4517, 1.4656,
    -1.0500, 0.0289, 0.4260, 0.3590, -0.3250, 0.1156, 0.7781, 0.0025, 31.0625, -14.5000,
    -46.1148, 55.3750, -7.2312, 0.4050, 13.3500, 0.6234, 1.5000, -0.6426, 1.8564, 0.5636,
]).reshape(8, 5, 4)
for _a in (PEREZ_COEFFICIENTS,):
    _a.flags.writeable = False

#: Lower edges of the eight sky-clearness bins and the upper limit (Perez et al. 1993).
EPSILON_BINS = (1.0, 1.065, 1.230, 1.500, 1.950, 2.800, 4.500, 6.200, 12.01)
#: ``ε`` limits of the model (gendaylit ``skyclearinf``, ``skyclearsup``).
EPSILON_RANGE = (1.0, 12.01)
#: ``Δ`` limits of the model (gendaylit ``skybriginf``, ``skybrigsup``).
DELTA_RANGE = (0.01, 0.6)
#: Solar constant [W m⁻²] (gendaylit).
SOLAR_CONSTANT = 1367.0
#: Half the sun's apparent diameter [°] (gendaylit).
SUN_HALF_ANGLE = 0.2665
#: Nodes of the normalisation integral: Gauss–Legendre in cos ζ × uniform azimuth.
NORM_NODES = (96, 192)
#: Units of a sky: radiance [W m⁻² sr⁻¹] (solar) or luminance [cd m⁻²].
UNITS = ("luminance", "radiance")
_KAPPA = 1.041
_DEW_POINT_DEFAULT = 10.97353115        # gendaylit's default T_d [°C]: W = 2 cm

# Perez et al. 1990 luminous efficacy, per ε bin: (a, b, c, d) [lm W⁻¹] (gendaylit.c)
_DIFFUSE_EFFICACY = np.array([
    (97.24, -0.46, 12.00, -8.91), (107.22, 1.15, 0.59, -3.95), (104.97, 2.96, -5.53, -8.77),
    (102.39, 5.59, -13.95, -13.90), (100.71, 5.94, -22.75, -23.74),
    (106.42, 3.83, -36.15, -28.83), (141.88, 1.90, -53.24, -14.03),
    (152.23, 0.35, -45.27, -7.98)])
_DIRECT_EFFICACY = np.array([
    (57.20, -4.55, -2.98, 117.12), (98.99, -3.46, -1.21, 12.38), (109.83, -4.90, -1.71, -8.81),
    (110.34, -5.84, -1.99, -4.56), (106.36, -3.97, -1.75, -6.16), (107.19, -1.25, -1.51, -26.73),
    (105.75, 0.77, -1.26, -34.44), (101.18, 1.58, -1.10, -8.29)])


def eccentricity(day_of_year) -> np.ndarray:
    """Orbit eccentricity correction ``(R₀/R)²`` of day ``n`` (Spencer 1971; gendaylit)."""
    g = 2.0 * np.pi * (np.asarray(day_of_year, dtype=np.float64) - 1.0) / 365.0
    return (1.00011 + 0.034221 * np.cos(g) + 0.00128 * np.sin(g) + 0.000719 * np.cos(2 * g)
            + 0.000077 * np.sin(2 * g))


def air_mass(zenith) -> np.ndarray:
    """Relative optical air mass at sun zenith ``zenith`` [°] (Kasten 1966; capped at 90°)."""
    z = np.minimum(np.asarray(zenith, dtype=np.float64), 90.0)
    return 1.0 / (np.cos(np.radians(z)) + 0.15 * (93.885 - z) ** -1.253)


def precipitable_water(dew_point) -> np.ndarray:
    """Atmospheric precipitable water [cm] from the dew point [°C] (Perez et al. 1990 eq. 8)."""
    return np.exp(0.07 * np.asarray(dew_point, dtype=np.float64) - 0.075)


def sky_clearness(direct_normal, diffuse_horizontal, zenith) -> np.ndarray:
    """Perez' sky clearness ``ε`` (module docstring) of ``E_dn``, ``E_dh`` [W m⁻²], zenith [°].

    ``E_dh = 0`` gives ``inf`` (a black sky; :func:`perez_sky` then limits it).
    """
    z3 = _KAPPA * np.radians(np.asarray(zenith, dtype=np.float64)) ** 3
    dn = np.asarray(direct_normal, dtype=np.float64)
    dh = np.asarray(diffuse_horizontal, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        return ((dh + dn) / dh + z3) / (1.0 + z3)


def sky_brightness(diffuse_horizontal, zenith, day_of_year) -> np.ndarray:
    """Perez' sky brightness ``Δ = E_dh m / (E₀ ε₀(n))`` (module docstring)."""
    return (np.asarray(diffuse_horizontal, dtype=np.float64) * air_mass(zenith)
            / (SOLAR_CONSTANT * eccentricity(day_of_year)))


def epsilon_bin(epsilon) -> np.ndarray:
    """Bin 0 … 7 of ``ε`` (:data:`EPSILON_BINS`, lower edges inclusive)."""
    e = np.asarray(epsilon, dtype=np.float64)
    return np.clip(np.searchsorted(np.asarray(EPSILON_BINS[1:-1]), e, side="right"), 0, 7)


def perez_coefficients(epsilon, delta, zenith) -> np.ndarray:
    """The coefficients ``a … e`` (…, 5) for ``ε``, ``Δ`` and sun zenith [°].

    ``ε`` and ``Δ`` are used as given (limit them first: :func:`perez_sky`), except that
    ``Δ ≥ 0.2`` is applied for 1.065 < ε < 2.8 as gendaylit does.
    """
    e = np.asarray(epsilon, dtype=np.float64)
    Z = np.radians(np.asarray(zenith, dtype=np.float64))
    D = np.asarray(delta, dtype=np.float64)
    D = np.where((e > 1.065) & (e < 2.8), np.maximum(D, 0.2), D)
    e, Z, D = np.broadcast_arrays(e, Z, D)
    x = PEREZ_COEFFICIENTS[epsilon_bin(e)]                          # (…, 5, 4)
    Zb, Db = Z[..., None], D[..., None]
    out = x[..., 0] + x[..., 1] * Zb + Db * (x[..., 2] + x[..., 3] * Zb)
    first = epsilon_bin(e) == 0
    if np.any(first):
        x0 = PEREZ_COEFFICIENTS[0]
        with np.errstate(invalid="ignore"):
            c = np.exp((D * (x0[2, 0] + x0[2, 1] * Z)) ** x0[2, 2]) - x0[2, 3]
        d = -np.exp(D * (x0[3, 0] + x0[3, 1] * Z)) + x0[3, 2] + D * x0[3, 3]
        out[..., 2] = np.where(first, c, out[..., 2])
        out[..., 3] = np.where(first, d, out[..., 3])
    return out


def _efficacy(table, epsilon, water, term, fourth) -> np.ndarray:
    k = table[epsilon_bin(epsilon)]
    return k[..., 0] + k[..., 1] * water + k[..., 2] * term + k[..., 3] * fourth


def diffuse_efficacy(epsilon, delta, zenith, water) -> np.ndarray:
    """Diffuse-horizontal luminous efficacy [lm W⁻¹] (Perez et al. 1990 table 4, eq. 7)."""
    return _efficacy(_DIFFUSE_EFFICACY, epsilon, np.asarray(water, dtype=np.float64),
                     np.cos(np.radians(np.asarray(zenith, dtype=np.float64))),
                     np.log(np.asarray(delta, dtype=np.float64)))


def direct_efficacy(epsilon, delta, zenith, water) -> np.ndarray:
    """Direct-normal luminous efficacy [lm W⁻¹] (Perez et al. 1990 table 4, eq. 6), ≥ 0."""
    z = np.radians(np.asarray(zenith, dtype=np.float64))
    k = _efficacy(_DIRECT_EFFICACY, epsilon, np.asarray(water, dtype=np.float64),
                  np.exp(5.73 * z - 5.0), np.asarray(delta, dtype=np.float64))
    return np.maximum(k, 0.0)


def relative_luminance(coefficients, cos_zeta, cos_gamma) -> np.ndarray:
    """``l_v`` of the module docstring for ``cos ζ`` and ``cos γ`` (0 where ``cos ζ ≤ 0``)."""
    a, b, c, d, e = np.moveaxis(np.asarray(coefficients, dtype=np.float64), -1, 0)
    cz = np.asarray(cos_zeta, dtype=np.float64)
    cg = np.clip(np.asarray(cos_gamma, dtype=np.float64), -1.0, 1.0)
    with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
        grad = 1.0 + a * np.exp(b / cz)
    grad = np.where(cz > 0, np.where(np.isfinite(grad), grad, 1.0), 0.0)
    return grad * (1.0 + c * np.exp(d * np.arccos(cg)) + e * cg ** 2)


@lru_cache(maxsize=2)
def _norm_quadrature(nz: int, nphi: int):
    """Directions (Q, 3) and weights ``cos ζ dω`` (Q,) on the upper hemisphere."""
    x, wz = np.polynomial.legendre.leggauss(nz)
    z = 0.5 * (x + 1.0)
    phi = (np.arange(nphi) + 0.5) * (2.0 * np.pi / nphi)
    r = np.sqrt(1.0 - z ** 2)
    u = np.stack([np.outer(r, np.sin(phi)), np.outer(r, np.cos(phi)),
                  np.repeat(z[:, None], nphi, axis=1)], axis=-1).reshape(-1, 3)
    w = (0.5 * wz * z)[:, None] * np.full(nphi, 2.0 * np.pi / nphi)
    u.flags.writeable = False
    w = w.reshape(-1)
    w.flags.writeable = False
    return u, w


@dataclass(frozen=True)
class PerezSky:
    """A Perez all-weather sky for one sun, in absolute units (module docstring).

    ``radiance(u, s)`` is ``scale · l_v``; ``sun_irradiance`` is the sun disc's normal
    irradiance (``units='radiance'``, W m⁻²) or illuminance (``'luminance'``, lx), the
    ``sun_irradiance`` of :func:`~.coefficients.sky_patch_weights` and
    :func:`~.skymatch.sky_coefficients`.
    """

    sun: tuple                   # (3,) unit vector towards the sun
    epsilon: float               # after the limits
    delta: float
    coefficients: tuple          # (a, b, c, d, e)
    scale: float                 # absolute units per unit l_v
    sun_irradiance: float
    diffuse_horizontal: float    # E_dh in the sky's units (W m⁻² or lx)
    units: str
    water: float                 # precipitable water [cm]
    limited: tuple = field(default=())   # which of 'epsilon', 'delta' were limited
    name: str = "perez"

    @property
    def sun_dependent(self) -> bool:
        return True

    @property
    def zenith(self) -> float:
        """Sun zenith angle [°]."""
        return float(np.degrees(np.arccos(np.clip(self.sun[2], -1.0, 1.0))))

    def relative(self, u) -> np.ndarray:
        """``l_v`` (…) of sky directions ``u`` (…, 3), unit vectors."""
        u = np.asarray(u, dtype=np.float64)
        return relative_luminance(np.array(self.coefficients), u[..., 2],
                                  u @ np.asarray(self.sun))

    def radiance(self, u, s=None) -> np.ndarray:
        """Absolute radiance (luminance) of directions ``u`` (…, 3); ``s`` must be ``sun``."""
        if s is not None:
            s = np.asarray(s, dtype=np.float64)
            s = s / np.linalg.norm(s)
            if s.shape != (3,) or float(np.abs(s - np.asarray(self.sun)).max()) > 1e-6:
                raise InputError(f"a Perez sky belongs to its sun {list(np.round(self.sun, 6))}"
                                 f", not {list(np.round(s, 6))}: make one per sun (perez_sky)")
        u = np.asarray(u, dtype=np.float64)
        u = u / np.linalg.norm(u, axis=-1, keepdims=True)
        return self.scale * self.relative(u)

    def to_json(self) -> dict:
        return {"model": "perez", "epsilon": self.epsilon, "delta": self.delta,
                "coefficients": list(self.coefficients), "scale": self.scale,
                "sun_irradiance": self.sun_irradiance,
                "diffuse_horizontal": self.diffuse_horizontal, "units": self.units,
                "precipitable_water": self.water, "limited": list(self.limited),
                "sun": list(self.sun), "zenith": self.zenith}


def _finite(value, what) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = float("nan")
    if not np.isfinite(v):
        raise InputError(f"{what} must be a finite number, got {value!r}")
    return v


def perez_sky(direct_normal, diffuse_horizontal, sun_direction, *, day_of_year,
              dew_point=None, water=None, units: str = "luminance",
              warn: bool = True) -> PerezSky:
    """The Perez sky of one hour from its irradiances.

    Parameters
    ----------
    direct_normal, diffuse_horizontal : float
        ``E_dn``, ``E_dh`` [W m⁻²], ≥ 0 (EPW fields 15 and 16).
    sun_direction : (3,) array_like
        Towards the sun, scene frame (x east, y north, z up), above the horizon.
    day_of_year : int or float
        1 … 366 (the eccentricity correction of ``Δ``).
    dew_point : float, optional
        [°C]; gives the precipitable water of the efficacies (gendaylit's default 10.97 °C,
        W = 2 cm, when neither this nor ``water`` is given).
    water : float, optional
        Precipitable water [cm] (instead of ``dew_point``).
    units : {'luminance', 'radiance'}
        cd m⁻² (sun in lx) through Perez' efficacies, or W m⁻² sr⁻¹ (sun in W m⁻²).
    warn : bool
        Warn (:class:`~rendspace_photo.errors.RendspaceWarning`) when ``ε`` or ``Δ`` is limited.

    Returns
    -------
    PerezSky

    Raises
    ------
    InputError
        Negative or non-finite irradiances, ``E_dn`` above the solar constant, a sun at or below
        the horizon, a bad day, both ``dew_point`` and ``water``, unknown ``units``, or
        coefficients with ``b ≥ 0`` (no valid sky).
    """
    dn = _finite(direct_normal, "direct normal irradiance")
    dh = _finite(diffuse_horizontal, "diffuse horizontal irradiance")
    if dn < 0 or dh < 0:
        raise InputError(f"irradiances must be ≥ 0 W/m², got direct normal {dn:g}, diffuse "
                         f"horizontal {dh:g}")
    if dn > SOLAR_CONSTANT:
        raise InputError(f"direct normal irradiance {dn:g} W/m² exceeds the solar constant "
                         f"({SOLAR_CONSTANT:g})")
    if units not in UNITS:
        raise InputError(f"unknown sky units {units!r}; valid: {', '.join(UNITS)}")
    n = _finite(day_of_year, "day of year")
    if not 1 <= n <= 366:
        raise InputError(f"day of year must be in 1 … 366, got {day_of_year!r}")
    if dew_point is not None and water is not None:
        raise InputError("give the dew point or the precipitable water, not both")
    w = (float(precipitable_water(_finite(dew_point, "dew point"))) if dew_point is not None
         else _finite(water, "precipitable water") if water is not None
         else float(precipitable_water(_DEW_POINT_DEFAULT)))
    s = np.asarray(sun_direction, dtype=np.float64)
    if s.shape != (3,) or not np.all(np.isfinite(s)) or not np.linalg.norm(s) > 0:
        raise InputError(f"sun direction must be a finite non-zero (3,) vector, got {s!r}")
    s = s / np.linalg.norm(s)
    if s[2] <= 0:
        raise InputError("the sun is at or below the horizon: the Perez sky is a daylight sky")
    zen = float(np.degrees(np.arccos(s[2])))
    eps = float(sky_clearness(dn, dh, zen)) if dh > 0 else np.inf
    dlt = float(sky_brightness(dh, zen, n))
    limited = []
    if not EPSILON_RANGE[0] <= eps < EPSILON_RANGE[1]:
        eps = min(max(eps, EPSILON_RANGE[0]), EPSILON_RANGE[1] - 0.001)
        limited.append("epsilon")
    if not DELTA_RANGE[0] <= dlt <= DELTA_RANGE[1]:
        dlt = min(max(dlt, DELTA_RANGE[0]), DELTA_RANGE[1])
        limited.append("delta")
    if limited and warn:
        warnings.warn(f"Perez sky: {' and '.join(limited)} outside the model's range "
                      f"(ε in [1, 12.01), Δ in [0.01, 0.6]) limited to it, as gendaylit does",
                      RendspaceWarning, stacklevel=2)
    coef = perez_coefficients(eps, dlt, zen)
    if not coef[1] < 0:
        raise InputError(f"Perez coefficient b = {coef[1]:.4g} ≥ 0 (ε {eps:.4g}, Δ {dlt:.4g},"
                         f" zenith {zen:.2f}°): no valid sky (gendaylit's error sky)")
    if units == "luminance":
        e_dh = dh * float(diffuse_efficacy(eps, dlt, zen, w))
        e_sun = dn * float(direct_efficacy(eps, dlt, zen, w))
    else:
        e_dh, e_sun = dh, dn
    u, wq = _norm_quadrature(*NORM_NODES)
    integral = float(relative_luminance(coef, u[:, 2], u @ s) @ wq)
    if not integral > 0:
        raise InputError(f"Perez sky of ε {eps:.4g}, Δ {dlt:.4g} integrates to "
                         f"{integral:.3g}: no valid sky")
    return PerezSky(sun=tuple(float(v) for v in s), epsilon=eps, delta=dlt,
                    coefficients=tuple(float(v) for v in coef), scale=e_dh / integral,
                    sun_irradiance=e_sun, diffuse_horizontal=e_dh, units=units, water=w,
                    limited=tuple(limited))
