"""Daylight coefficients: one basis image per sky patch, any sky as a weighted sum (Tregenza 1983).

Radiance's daylight-coefficient method (Tregenza & Waters 1983; Reinhart & Herkel 2000) is the
brute-force relative of steering (paper §6): the sky is cut into patches
(:mod:`~rendspace_photo.daylight.patches`), the scene is rendered once per patch with that patch
glowing at unit radiance and the rest of the sky black, and the image under any sky is

.. math::  I = \\sum_i \\bar L_i\\, B_i, \\qquad
           \\bar L_i = \\frac{1}{\\Omega_i} \\int_{P_i} L(u; s)\\, d\\omega(u),

with ``B_i`` the image of patch ``i`` per unit patch radiance (so it carries the patch's solid
angle ``Ω_i``) and ``L̄_i`` the sky's mean radiance over the patch: one matrix–vector
product.
It is exact for any sky model given the per-patch basis; its only approximation is that light
from within one patch reaches the scene as from one direction (the patch centre when the basis
is rendered with one directional light per patch). A photographed scene cannot have this basis
(one cannot switch sky patches on one at a time); a rendered one can — see
``rendspace_photo._fixtures.dome`` — which makes it the ground truth for steering.

Space convention. A space holding such a basis marks its patch images as ordinary lights
(``kind='light'``; ``sun`` lights must carry a capture direction and are steered) with
``extra={"patch": i, "subdivision": "tregenza"}`` — :func:`patch_lights` builds the metadata.
Other lights of the space (lamps, an ambient term) are left out of the sky relight.

Quadrature. ``L̄_i`` is a ``n × n`` Gauss–Legendre product rule in ``(sin(altitude), azimuth)``,
in which the solid angle is uniform (``dω = d sin(alt) d az``), so the patch's own area is
integrated exactly. The indicatrix of CIE skies has a cusp at the sun (``e^{dχ}`` is not smooth
at ``χ = 0``), so the patch holding the sun is split into
:data:`SUN_PATCH_SPLIT` ² sub-patches, each with the same rule.

The direct sun. The sky models of :func:`~rendspace_photo.daylight.sky.get_sky` are sky
luminance only (CIE: relative to the zenith). A solar disc of normal irradiance ``E_sun`` (same
units × sr) is optional: it is added to the patch containing the sun as ``E_sun / Ω_i`` — the
same flux, arriving from the patch's direction (the sun's 0.53° disc is far smaller than any
patch; shadows then fall as from the patch centre, Radiance's ``gendaymtx`` behaviour without
``-5``).

Partial cloud. ``sky`` may be a name or any object with a ``radiance(u, s)`` method (a
:class:`~rendspace_photo.daylight.sky.SkyModel` or a blend of skies): the weights are linear in
the sky, so a blend ``(1 − b) L₀ + b L₁`` has weights ``(1 − b) L̄₀ + b L̄₁``.

References
----------
Tregenza, P. R. & Waters, I. M. (1983). Daylight coefficients. *Lighting Research and
Technology* 15(2), 65–71. doi:10.1177/096032718301500201

Reinhart, C. F. & Herkel, S. (2000). The simulation of annual daylight illuminance
distributions — a state-of-the-art comparison of six RADIANCE-based methods. *Energy and
Buildings* 32(2), 167–187. doi:10.1016/S0378-7788(00)00042-6
"""
from __future__ import annotations

import numpy as np

from ..directions import unit_vectors
from ..errors import InputError
from ..space import LightInfo
from .patches import get_subdivision, patch_index
from .sky import get_sky

__all__ = ["sky_patch_weights", "patch_lights", "coefficient_weights", "coefficient_matrix",
           "has_patch_lights", "relight_sky", "DEFAULT_NODES", "SUN_PATCH_SPLIT"]

#: Gauss–Legendre nodes per axis in each patch (n² radiance samples per patch).
DEFAULT_NODES = 8
#: The patch holding the sun is split into this many sub-patches per axis.
SUN_PATCH_SPLIT = 4


def _sky(sky):
    if isinstance(sky, str):
        return get_sky(sky)
    if not callable(getattr(sky, "radiance", None)):
        raise InputError(f"sky must be a sky name or have a radiance(u, s) method, got {sky!r}")
    return sky


def _suns(sun_direction, sky) -> tuple[np.ndarray, bool]:
    if sun_direction is None:
        if getattr(sky, "sun_dependent", True):
            raise InputError(f"sky {getattr(sky, 'name', sky)!r} depends on the sun: give its "
                             "direction")
        return np.array([[0.0, 0.0, 1.0]]), True
    s = np.asarray(sun_direction, dtype=np.float64)
    single = s.ndim == 1
    s = np.atleast_2d(s)
    if s.ndim != 2 or s.shape[1] != 3 or s.shape[0] == 0:
        raise InputError(f"sun direction must be (3,) or (T, 3), got shape {s.shape}")
    s = unit_vectors(s, what="sun directions")
    if np.any(s[:, 2] < 0):
        raise InputError("the sun is below the horizon (s_z < 0): the sky models describe "
                         "daylight skies only")
    return s, single


def _gauss(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Gauss–Legendre nodes on [0, 1] and weights summing to 1."""
    x, w = np.polynomial.legendre.leggauss(n)
    return 0.5 * (x + 1), 0.5 * w


def _patch_means(model, s, bounds, nodes):
    """Mean radiance over each (alt0, alt1, az0, az1) rectangle (B, 4) for sun s (3,), (B,)."""
    x, w = _gauss(nodes)
    z0, z1 = np.sin(bounds[:, 0]), np.sin(bounds[:, 1])
    z = z0[:, None] + (z1 - z0)[:, None] * x                        # (B, n)
    az = bounds[:, 2:3] + (bounds[:, 3] - bounds[:, 2])[:, None] * x  # (B, n)
    c = np.sqrt(np.clip(1 - z ** 2, 0, None))
    u = np.stack(np.broadcast_arrays(c[:, :, None] * np.sin(az)[:, None, :],
                                     c[:, :, None] * np.cos(az)[:, None, :],
                                     z[:, :, None]), axis=-1)      # (B, n_z, n_az, 3)
    L = np.asarray(model.radiance(u, s), dtype=np.float64)
    return np.einsum("bij,i,j->b", L, w, w)


def sky_patch_weights(sky, sun_direction, *, subdivision="tregenza", nodes: int = DEFAULT_NODES,
                      sun_irradiance: float = 0.0) -> np.ndarray:
    """Mean sky radiance over every patch: the daylight-coefficient weights of a sky.

    Parameters
    ----------
    sky : str or sky model
        A name of :func:`~rendspace_photo.daylight.sky.get_sky` (``clear``, ``overcast``,
        ``cie:1`` … ``cie:15``) or an object with ``radiance(u, s)`` (``u`` (…, 3), ``s`` (3,)).
    sun_direction : (3,) or (T, 3) array_like, or None
        Unit vector(s) towards the sun, scene frame (x east, y north, z up; normalised here),
        ``s_z ≥ 0``. ``None`` only for a sky that does not depend on the sun.
    subdivision : str or Subdivision, optional
        ``tregenza`` or ``reinhart:N`` (see :func:`~.patches.get_subdivision`).
    nodes : int, optional
        Gauss–Legendre nodes per axis in every patch (``nodes²`` samples; the sun's patch gets
        :data:`SUN_PATCH_SPLIT` ² times as many).
    sun_irradiance : float, optional
        Normal irradiance of the solar disc, in the sky's radiance units × sr (0: sky only); it
        is added to the patch containing the sun as ``sun_irradiance / Ω``.

    Returns
    -------
    (P,) or (T, P) ndarray of float64
        ``L̄_i``, in the sky model's radiance units (relative to the zenith for CIE skies).

    Raises
    ------
    InputError
        Unknown sky or subdivision, bad or below-horizon sun, ``nodes < 1``, negative or
        non-finite ``sun_irradiance``.
    """
    model = _sky(sky)
    sub = get_subdivision(subdivision)
    if isinstance(nodes, bool) or not isinstance(nodes, (int, np.integer)) or nodes < 1:
        raise InputError(f"nodes must be an integer ≥ 1, got {nodes!r}")
    e_sun = float(sun_irradiance)
    if not np.isfinite(e_sun) or e_sun < 0:
        raise InputError(f"sun_irradiance must be finite and ≥ 0, got {sun_irradiance!r}")
    suns, single = _suns(sun_direction, model)
    bounds = sub.bounds
    k = SUN_PATCH_SPLIT
    out = np.empty((len(suns), sub.n_patches))
    for t, s in enumerate(suns):
        out[t] = _patch_means(model, s, bounds, int(nodes))
        i = int(patch_index(s, sub))
        # the sun's patch: k × k sub-rectangles of equal solid angle (equal steps in sin(alt))
        a0, a1, z0, z1 = bounds[i]
        zs = np.arcsin(np.linspace(np.sin(a0), np.sin(a1), k + 1))
        azs = np.linspace(z0, z1, k + 1)
        sb = np.array([(zs[p], zs[p + 1], azs[q], azs[q + 1]) for p in range(k) for q in range(k)])
        out[t, i] = _patch_means(model, s, sb, int(nodes)).mean()
        if e_sun:
            out[t, i] += e_sun / sub.solid_angles[i]
    return out[0] if single else out


def patch_lights(subdivision="tregenza") -> tuple[tuple[str, ...], list[LightInfo]]:
    """Light names and metadata for a basis of one image per sky patch, in patch order.

    Each light is ``kind='light'`` with ``extra={"patch": i, "subdivision": name,
    "direction": [x, y, z], "solid_angle": Ω}`` (the last two for reference only).
    """
    sub = get_subdivision(subdivision)
    lights = [LightInfo(kind="light", extra={"patch": i, "subdivision": sub.name,
                                              "direction": [float(v) for v in sub.directions[i]],
                                              "solid_angle": float(sub.solid_angles[i])})
              for i in range(sub.n_patches)]
    return sub.patch_names(), lights


def _patch_map(space):
    """(subdivision, names in patch order) of the patch lights of ``space``."""
    found = {}
    subs = set()
    for name, info in zip(space.names, space.lights):
        if "patch" in info.extra:
            subs.add(str(info.extra.get("subdivision", "tregenza")))
            found[name] = info.extra["patch"]
    if not found:
        raise InputError("the space has no sky-patch lights (lights with extra "
                         "{'patch': i, 'subdivision': …}; see patch_lights)")
    if len(subs) != 1:
        raise InputError(f"the space mixes sky subdivisions: {', '.join(sorted(subs))}")
    sub = get_subdivision(subs.pop())
    order = [None] * sub.n_patches
    for name, i in found.items():
        integer = isinstance(i, (int, np.integer)) and not isinstance(i, bool)
        if not integer or not 0 <= i < sub.n_patches:
            raise InputError(f"light {name!r}: patch {i!r} is not a patch of {sub.name} "
                             f"(0 … {sub.n_patches - 1})")
        if order[i] is not None:
            raise InputError(f"lights {order[i]!r} and {name!r} are both patch {i}")
        order[i] = name
    missing = [i for i, n in enumerate(order) if n is None]
    if missing:
        raise InputError(f"{len(missing)} of the {sub.n_patches} {sub.name} patches have no "
                         f"image (first: {missing[0]}): the sky would be incomplete")
    return sub, order


def coefficient_weights(space, sky, sun_direction, *, nodes: int = DEFAULT_NODES,
                        sun_irradiance: float = 0.0) -> dict:
    """Weight of every patch light of ``space`` for a sky: a look-file mapping for ``relight``.

    The subdivision is read from the lights' metadata; every patch must be there once.
    """
    sub, order = _patch_map(space)
    w = sky_patch_weights(sky, sun_direction, subdivision=sub, nodes=nodes,
                          sun_irradiance=sun_irradiance)
    if w.ndim != 1:
        raise InputError("coefficient_weights takes one sun direction")
    return {name: float(v) for name, v in zip(order, w)}


def has_patch_lights(space) -> bool:
    """Whether any light of ``space`` is a sky patch (``extra["patch"]``)."""
    return any("patch" in info.extra for info in space.lights)


def coefficient_matrix(space, sky, sun_directions, *, cloudiness=0.0, nodes: int = DEFAULT_NODES,
                       sun_irradiance: float = 0.0) -> np.ndarray:
    """``W`` (T, N): every light's weight per sun for the patch lights of ``space``.

    Lights that are not patches get 0. ``cloudiness`` c (one value or one per sun) blends the
    sky radiances, ``(1 − c)·L_sky + c·L_overcast`` (each model in its own units, relative to
    its zenith luminance); the direct sun, if any, is scaled by ``1 − c``.
    """
    from .relight import check_cloudiness

    sub, order = _patch_map(space)
    d = np.atleast_2d(np.asarray(sun_directions, dtype=np.float64))
    c = np.asarray(cloudiness, dtype=object)
    c = (np.full(len(d), check_cloudiness(cloudiness)) if c.ndim == 0
         else np.array([check_cloudiness(v) for v in c], dtype=np.float64))
    if c.shape != (len(d),):
        raise InputError(f"cloudiness must be one value or one per sun ({len(d)})")
    w = np.atleast_2d(sky_patch_weights(sky, d, subdivision=sub, nodes=nodes,
                                        sun_irradiance=sun_irradiance))
    if np.any(c > 0):
        ov = np.atleast_2d(sky_patch_weights("overcast", d[:1], subdivision=sub, nodes=nodes))
        w = (1.0 - c)[:, None] * w + c[:, None] * ov
    W = np.zeros((len(d), space.n_lights))
    index = {n: i for i, n in enumerate(space.names)}
    for j, name in enumerate(order):
        W[:, index[name]] = w[:, j]
    return W


def relight_sky(space, sky, sun_direction, *, nodes: int = DEFAULT_NODES,
                sun_irradiance: float = 0.0, exposure: float = 0.0) -> np.ndarray:
    """Image of ``space`` under a sky: ``Σ_i L̄_i B_i`` over its patch lights (other lights off).

    Returns
    -------
    (H, W, C) ndarray of float32
        Linear, in the space's colour space (the float32 kernel of
        :func:`rendspace_photo.relight.relight`).
    """
    from ..relight import relight

    w = coefficient_weights(space, sky, sun_direction, nodes=nodes,
                            sun_irradiance=sun_irradiance)
    return relight(space, w, only=list(w), exposure=exposure)
