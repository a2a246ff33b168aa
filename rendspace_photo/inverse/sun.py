"""Recover the sun direction of a target image, and the times of day that put the sun there.

Paper §7, last paragraph: find the sun direction ``s`` whose steered image best matches the
target. With the sun captures ``A_sun`` steered by ``w(s)`` (eq. 11, see
:func:`rendspace_photo.daylight.daylight_weights`), an unknown overall sun intensity ``k`` (the
target's exposure) and the space's artificial lights free, the model is

.. math::

    T \\approx k\\, A_{sun}\\, w(s) + A_{art}\\, \\beta
        = A\\, M(s)\\, \\theta, \\qquad M(s) = \\mathrm{diag}(w(s), I),\\ \\theta = (k, \\beta)

For fixed ``s`` the best ``θ`` is linear least squares, so the objective depends on ``s`` only
(variable projection) and needs nothing but the Gram matrix ``G`` and ``b = Aᵀt``:

.. math::

    f(s) = t^\\mathsf{T}t - b^\\mathsf{T} M (M^\\mathsf{T} G M)^{-1} M^\\mathsf{T} b

It is minimised over the upper hemisphere by a global grid search (1° in zenith and azimuth)
refined with Nelder–Mead; no image pass is needed after the one that computes ``b``. The
angular uncertainty comes from the curvature of ``f`` at the minimum with the noise variance
estimated from the residual: ``cov = 2 σ² H⁻¹``. It treats the residual as white noise, so the
steering's own approximation error (about 1% of the image at order 3) biases the direction by a
few tenths of a degree beyond it (measured in ``tests/inverse/test_sun.py``). Cloudiness is not
fitted (b = 1: the captures' own sky).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..daylight.sky import get_sky
from ..daylight.steer import design
from ..daylight.sun import angles_from_direction, direction_from_angles
from ..errors import InputError

__all__ = ["SunFit", "recover_sun", "sun_times"]


@dataclass
class SunFit:
    """The recovered sun and its diagnostics."""

    direction: tuple
    zenith: float
    azimuth: float
    uncertainty_deg: float
    intensity: float
    relative_residual: float
    outside_span: float
    times: list
    warnings: list
    weights: dict

    def to_json(self) -> dict:
        return {"direction": list(self.direction), "zenith": self.zenith,
                "azimuth": self.azimuth, "uncertainty_deg": self.uncertainty_deg,
                "intensity": self.intensity, "relative_residual": self.relative_residual,
                "outside_span": self.outside_span, "cloudiness": None, "times": self.times,
                "warnings": self.warnings}


def _objective_factory(space, G, b, tt, sky, order, basis):
    sun_idx = [i for i, k in enumerate(space.kinds) if k == "sun"]
    art_idx = [i for i, k in enumerate(space.kinds) if k != "sun"]
    caps = np.array([space.lights[i].direction for i in sun_idx])
    model = get_sky(sky)
    dsg = design(caps, order=order, basis=basis)
    l1_caps = model.l1(caps)
    N = len(space.names)

    def weights(s):
        return model.l1(s)[..., None] * dsg.alpha(s) / l1_caps

    def solve_many(S):
        """f(s), θ for directions S (T, 3), batched."""
        S = np.atleast_2d(S)
        M = np.zeros((len(S), N, 1 + len(art_idx)))
        M[:, sun_idx, 0] = weights(S)
        for j, i in enumerate(art_idx):
            M[:, i, 1 + j] = 1.0
        GM = np.einsum("tnk,nm,tml->tkl", M, G, M)
        Mb = np.einsum("tnk,n->tk", M, b)
        theta = np.einsum("tkl,tl->tk", np.linalg.pinv(GM, rcond=1e-12), Mb)
        return tt - np.einsum("tk,tk->t", Mb, theta), theta

    def solve(s):
        f, theta = solve_many(s)
        x = np.zeros(N)
        x[sun_idx] = theta[0][0] * weights(np.atleast_2d(s))[0]
        x[art_idx] = theta[0][1:]
        return float(f[0]), theta[0], x

    return solve, solve_many, dsg


def recover_sun(space, target, *, sky: str = "clear", order: int = 2, basis: str = "sh",
                mask=None, grid_deg: float = 1.0) -> SunFit:
    """Sun direction (and intensity) whose steered image best matches ``target``.

    Parameters
    ----------
    space : RenderingSpace
        With lights of kind ``sun`` (capture directions); other lights are fitted freely.
    target : (H, W, C) array_like or path-like
    sky, order, basis : optional
        Steering as in :func:`rendspace_photo.daylight.daylight_weights`.
    mask : optional
        Per-pixel weights (see :func:`rendspace_photo.inverse.fit`).
    grid_deg : float, optional
        Spacing [°] of the global search before refinement.

    Returns
    -------
    SunFit
    """
    from scipy.optimize import minimize

    from .fit import _pixel_weights, read_target
    from .normal import gram_pass

    if not any(k == "sun" for k in space.kinds):
        raise InputError("--sun needs a space with sun captures (lights of kind 'sun' with a "
                         "direction; see 'rendspace ingest --sun')")
    if isinstance(target, (str, bytes)) or hasattr(target, "__fspath__"):
        target, _ = read_target(target, colour_space=space.colour_space)
    T = np.asarray(target, dtype=np.float32)
    if T.ndim == 2:
        T = T[:, :, None]
    if T.shape[:2] != space.shape or T.shape[2] != space.n_bands:
        raise InputError(f"target shape {T.shape} does not match the space "
                         f"{space.shape + (space.n_bands,)}")
    w, _bad = _pixel_weights(space, T, mask)
    Tc = np.where(np.isfinite(T), T, 0.0).astype(np.float32)
    plain = mask is None and _bad == 0
    prob = gram_pass("scalar", space.images, Tc, None if plain else w)[0]
    G, b, tt = prob.G, prob.b[:, 0], float(prob.tt[0])
    solve, solve_many, dsg = _objective_factory(space, G, b, tt, sky, order, basis)

    # global search on a zenith/azimuth grid over the upper hemisphere, then Nelder–Mead
    grid = []
    for z in np.arange(0.5 * grid_deg, 90.0, grid_deg):
        n_az = max(4, int(round(360.0 * np.sin(np.radians(z)) / grid_deg)))
        grid += [(z, a) for a in np.arange(n_az) * (360.0 / n_az)]
    grid = np.array(grid)
    f_grid = np.concatenate([solve_many(direction_from_angles(g[:, 0], g[:, 1]))[0]
                             for g in np.array_split(grid, max(1, len(grid) // 2000))])
    k = int(np.argmin(f_grid))
    best = (float(f_grid[k]), float(grid[k, 0]), float(grid[k, 1]))

    def f_angles(p):
        z, a = p
        z = abs(z) % 180.0
        if z > 90.0:
            return 1e300
        return solve(direction_from_angles(z, a))[0]

    res = minimize(f_angles, x0=[best[1], best[2]], method="Nelder-Mead",
                   options={"xatol": 1e-6, "fatol": 1e-12 * max(tt, 1e-300), "maxiter": 2000})
    z, a = abs(res.x[0]) % 180.0, res.x[1] % 360.0
    s = direction_from_angles(z, a)
    fmin, theta, x = solve(s)
    # uncertainty from the curvature in a local tangent frame (degrees along two great circles)
    e1 = np.cross(s, [0.0, 0.0, 1.0]) if abs(s[2]) < 0.999 else np.array([1.0, 0.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(s, e1)
    h = np.radians(0.05)

    def f_tan(u, v):
        d = s + u * e1 + v * e2
        return solve(d / np.linalg.norm(d))[0]

    f0 = fmin
    H = np.empty((2, 2))
    H[0, 0] = (f_tan(h, 0) - 2 * f0 + f_tan(-h, 0)) / h ** 2
    H[1, 1] = (f_tan(0, h) - 2 * f0 + f_tan(0, -h)) / h ** 2
    H[0, 1] = H[1, 0] = (f_tan(h, h) - f_tan(h, -h) - f_tan(-h, h) + f_tan(-h, -h)) / (4 * h * h)
    n_values = int(np.count_nonzero(w > 0)) * space.n_bands
    dof = max(1, n_values - (2 + len(theta)))
    sigma2 = max(fmin, 0.0) / dof
    warnings = []
    try:
        lam = np.linalg.eigvalsh(H)
        unc = float(np.degrees(np.sqrt(2 * sigma2 / lam.min()))) if lam.min() > 0 else float("inf")
    except np.linalg.LinAlgError:
        unc = float("inf")
    if not np.isfinite(unc):
        warnings.append("the fit does not constrain the sun direction (flat objective)")
    out = float(dsg.outside_span(s))
    if out > 1e-2:
        warnings.append(f"the recovered sun lies {100 * out:.1f}% outside what the captures span")
    zen, az = angles_from_direction(s)
    return SunFit(direction=tuple(float(v) for v in s), zenith=float(zen), azimuth=float(az),
                  uncertainty_deg=unc, intensity=float(theta[0]),
                  relative_residual=float(np.sqrt(max(fmin, 0.0) / tt)) if tt > 0 else float("inf"),
                  outside_span=out, times=[], warnings=warnings,
                  weights={n: float(v) for n, v in zip(space.names, x)})


def sun_times(direction, date: str, site, *, utc_offset: str, uncertainty_deg: float = 0.0,
              max_times: int = 2, step_minutes: float = 1.0) -> list[dict]:
    """Times on ``date`` (local, ``utc_offset``) when the sun stands closest to ``direction``.

    The day is scanned at ``step_minutes`` with the SPA; local minima of the angle to the
    direction are refined to a second and returned best first (at most ``max_times``), each with
    its angular mismatch [°] and a time uncertainty [min] = ``uncertainty_deg`` divided by the
    sun's angular speed there.
    """
    from datetime import datetime, timedelta

    from ..daylight.sun import parse_time, sun_position

    try:
        day0 = parse_time(f"{date}T00:00:00{utc_offset}")
    except InputError as exc:
        raise InputError(f"--date/--utc-offset: {exc}") from None
    d = np.asarray(direction, dtype=np.float64)
    d = d / np.linalg.norm(d)
    n = int(round(24 * 60 / step_minutes)) + 1
    times = [day0 + timedelta(minutes=step_minutes * i) for i in range(n)]
    pos = sun_position(times, site)
    ang = np.degrees(np.arccos(np.clip(pos.direction @ d, -1.0, 1.0)))
    minima = [i for i in range(1, n - 1) if ang[i] <= ang[i - 1] and ang[i] <= ang[i + 1]]
    out = []
    for i in sorted(minima, key=lambda i: ang[i])[:max_times]:
        half = int(round(1.5 * step_minutes * 60))  # ±1.5 steps, at 1 s
        fine = [times[i] + timedelta(seconds=x) for x in range(-half, half + 1)]
        fp = sun_position(fine, site)
        fa = np.degrees(np.arccos(np.clip(fp.direction @ d, -1.0, 1.0)))
        j = int(np.argmin(fa))
        t = fine[j]
        # angular speed [°/min] from neighbouring minutes
        a0, a1 = sun_position([t - timedelta(minutes=1), t + timedelta(minutes=1)], site).direction
        speed = float(np.degrees(np.arccos(np.clip(a0 @ a1, -1.0, 1.0)))) / 2.0
        out.append({"time": t.isoformat() if isinstance(t, datetime) else str(t),
                    "mismatch_deg": float(fa[j]),
                    "uncertainty_minutes": float(uncertainty_deg / speed) if speed > 0 else None})
    return out
