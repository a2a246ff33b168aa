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
few tenths of a degree beyond it (measured in ``tests/inverse/test_sun.py``).

**Cloudiness** (paper §6.7). The steered sun weights blend linearly between the clear sky and the
overcast sky of eq. 5, ``w(s, c) = (1 − c) w_cl(s) + c w_ov`` (``c`` = cloudiness, the paper's
``1 − b``; see :mod:`rendspace_photo.daylight.relight` for the normalisation). With the unknown
exposure ``k`` the sun term ``k w(s, c) = c_cl w_cl(s) + c_ov w_ov`` is *linear* in
``(c_cl, c_ov) = k (1 − c, c)``: fitting the cloudiness adds a second linear coefficient to the
variable projection, not a nonlinear parameter, and ``c = c_ov / (c_cl + c_ov)``,
``k = c_cl + c_ov``. The bound ``c ∈ [0, 1]`` (with ``k ≥ 0``) is ``c_cl, c_ov ≥ 0``, enforced
exactly by active sets. This holds because ``L1(s)`` multiplies the clear part only; a nonlinear
search over ``c`` would find the same minimum, slower. The direction stays a 2-D search; near
``c = 1`` the overcast part does not depend on the sun and the direction is weakly determined.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..daylight.relight import check_cloudiness, overcast_alpha
from ..daylight.sky import get_sky
from ..daylight.steer import design
from ..daylight.sun import angles_from_direction, direction_from_angles
from ..errors import InputError, param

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
    cloudiness: float | None = None
    cloudiness_fitted: bool = False
    cloudiness_uncertainty: float | None = None

    def to_json(self) -> dict:
        return {"direction": list(self.direction), "zenith": self.zenith,
                "azimuth": self.azimuth, "uncertainty_deg": self.uncertainty_deg,
                "intensity": self.intensity, "relative_residual": self.relative_residual,
                "outside_span": self.outside_span, "cloudiness": self.cloudiness,
                "cloudiness_fitted": self.cloudiness_fitted,
                "cloudiness_uncertainty": self.cloudiness_uncertainty, "times": self.times,
                "warnings": self.warnings}


def _sky_steering_weights(space, sun_idx, caps, sky):
    """Clear-sky weight function ``S (T, 3) → (T, n)``, overcast weights (n,) and the mismatch.

    Sky-aware steering (:mod:`rendspace_photo.daylight.skymatch`) of the space's sun captures.
    """
    from ..daylight.skymatch import sample_captures, sky_steering

    st = sky_steering(caps, sample_captures(space.images, sun_idx), sky=sky)

    def clear(S):
        return st.alpha(S)

    w_ov = st.alpha([0.0, 0.0, 1.0], cloudiness=1.0)[0]

    def mismatch(s):
        target = st.targets(s)
        return float(st.mismatch(st.factor.alpha(target), target)[0])

    return clear, w_ov, mismatch


def _objective_factory(space, G, b, tt, sky, order, basis, cloudiness, method="paper"):
    """Variable-projection objective over the sun direction.

    The sun part of the model is ``A_sun (c_cl w_cl(s) + c_ov w_ov)`` with the clear and overcast
    steering weights of :func:`~rendspace_photo.daylight.relight.daylight_weights`: linear in
    ``(c_cl, c_ov) = k (1 − c, c)``. A fixed cloudiness gives one column ``(1 − c) w_cl + c w_ov``;
    ``'fit'`` gives both, constrained to ``c_cl, c_ov ≥ 0`` (``c ∈ [0, 1]`` with ``k ≥ 0``) by
    trying the active sets {both, clear only, overcast only} and keeping the best feasible one.
    """
    sun_idx = [i for i, k in enumerate(space.kinds) if k == "sun"]
    art_idx = [i for i, k in enumerate(space.kinds) if k != "sun"]
    caps = np.array([space.lights[i].direction for i in sun_idx])
    N = len(space.names)
    fit_c = cloudiness == "fit"
    c_fixed = 0.0 if cloudiness is None or fit_c else float(cloudiness)
    n_sun = 2 if fit_c else 1
    n_art = len(art_idx)
    if method == "sky":
        clear_weights, w_ov, span = _sky_steering_weights(space, sun_idx, caps, sky)
    else:
        model = get_sky(sky)
        dsg = design(caps, order=order, basis=basis)
        l1_caps = model.l1(caps)
        w_ov = overcast_alpha(caps, dsg, sky=model) / l1_caps if (fit_c or c_fixed > 0) else None

        def clear_weights(S):
            return model.l1(S)[..., None] * dsg.alpha(S) / l1_caps

        def span(s):
            return float(dsg.outside_span(s))

    def sun_columns(S):
        """(T, n_sun_lights, n_sun) steering columns."""
        wc = clear_weights(S)
        if fit_c:
            return np.stack([wc, np.broadcast_to(w_ov, wc.shape)], axis=-1)
        if c_fixed > 0:
            wc = (1.0 - c_fixed) * wc + c_fixed * w_ov
        return wc[..., None]

    def _lsq(M):
        GM = np.einsum("tnk,nm,tml->tkl", M, G, M)
        Mb = np.einsum("tnk,n->tk", M, b)
        theta = np.einsum("tkl,tl->tk", np.linalg.pinv(GM, rcond=1e-12), Mb)
        return tt - np.einsum("tk,tk->t", Mb, theta), theta

    def solve_many(S):
        """f(s) and θ = (sun coefficients…, artificial β…) for directions S (T, 3), batched."""
        S = np.atleast_2d(S)
        cols = sun_columns(S)
        M = np.zeros((len(S), N, n_sun + n_art))
        M[:, sun_idx, :n_sun] = cols
        for j, i in enumerate(art_idx):
            M[:, i, n_sun + j] = 1.0
        f, theta = _lsq(M)
        if not fit_c:
            return f, theta
        # active sets: both coefficients free, or one of them pinned to 0
        best_f = np.where(np.all(theta[:, :2] >= 0, axis=1), f, np.inf)
        best = theta.copy()
        for keep in (0, 1):
            sub = np.delete(M, 1 - keep, axis=2)
            fk, tk = _lsq(sub)
            ok = (tk[:, 0] >= 0) & (fk < best_f)
            full = np.insert(tk, 1 - keep, 0.0, axis=1)
            best_f = np.where(ok, fk, best_f)
            best[ok] = full[ok]
        # nothing feasible (a negative exposure either way): sun off, artificial lights only
        none = ~np.isfinite(best_f)
        if np.any(none):
            best[none] = 0.0
            if n_art:
                f0, t0 = _lsq(M[none][:, :, 2:])
                best_f[none] = f0
                best[np.flatnonzero(none)[:, None], 2 + np.arange(n_art)] = t0
            else:
                best_f[none] = tt
        return best_f, best

    def gram(s):
        """``Mᵀ G M`` at one direction (for the covariance of the linear coefficients)."""
        M = np.zeros((N, n_sun + n_art))
        M[sun_idx, :n_sun] = sun_columns(np.atleast_2d(s))[0]
        for j, i in enumerate(art_idx):
            M[i, n_sun + j] = 1.0
        return M.T @ G @ M

    def solve(s):
        f, theta = solve_many(s)
        x = np.zeros(N)
        x[sun_idx] = sun_columns(np.atleast_2d(s))[0] @ theta[0][:n_sun]
        x[art_idx] = theta[0][n_sun:]
        return float(f[0]), theta[0], x

    return solve, solve_many, span, n_sun, gram


def recover_sun(space, target, *, sky: str = "clear", order: int = 2, basis: str = "sh",
                mask=None, grid_deg: float | None = None, cloudiness=None,
                method: str = "paper") -> SunFit:
    """Sun direction (and intensity) whose steered image best matches ``target``.

    Parameters
    ----------
    space : RenderingSpace
        With lights of kind ``sun`` (capture directions); other lights are fitted freely.
    target : (H, W, C) array_like or TargetImage
    sky, order, basis : optional
        Steering as in :func:`rendspace_photo.daylight.daylight_weights`.
    mask : optional
        Per-pixel weights (see :func:`rendspace_photo.inverse.fit`).
    grid_deg : float, optional
        Spacing [°] of the global search before refinement: default 1° for ``paper``, 2° for
        ``sky`` (its weights cost a sky expansion per direction, 0.5 ms; the refinement then
        starts within 1.4° of the grid's best and reached the same minimum on the dome).
    cloudiness : None, float or 'fit', optional
        ``None`` (default): the captures' clear sky (cloudiness 0, not modelled); a number in
        [0, 1]: that fixed blend with the overcast sky; ``'fit'``: recovered with the direction.
    method : {'paper', 'sky'}, optional
        The steering model searched: eq. 11–12 of ``order`` (``basis``), or sky-aware steering
        (:mod:`rendspace_photo.daylight.skymatch`; ``order`` and ``basis`` unused). The sky
        method's cloudiness blend is the target sky's, so ``k w(s, c)`` stays linear in
        ``k (1 − c, c)`` as above.

    Returns
    -------
    SunFit
    """
    from scipy.optimize import minimize

    from .fit import _pixel_weights, target_array
    from .target import TargetImage
    from .normal import gram_pass

    from ..daylight.relight import check_method

    check_method(method)
    if grid_deg is None:
        grid_deg = 2.0 if method == "sky" else 1.0
    if cloudiness is not None and not (isinstance(cloudiness, str) and cloudiness == "fit"):
        cloudiness = check_cloudiness(cloudiness)
    if not any(k == "sun" for k in space.kinds):
        raise InputError("sun recovery needs a space with sun captures (lights of kind 'sun' "
                         "with a direction; see 'rendspace ingest --sun')")
    target = target_array(target)
    if isinstance(target, TargetImage):
        target = target.image
    T = np.asarray(target, dtype=np.float32)
    if T.ndim == 2:
        T = T[:, :, None]
    if T.shape[:2] != space.shape or T.shape[2] != space.n_bands:
        raise InputError(f"target shape {T.shape} does not match the space "
                         f"{space.shape + (space.n_bands,)}")
    w, _bad = _pixel_weights(space, T, mask)
    Tc = np.where(np.isfinite(T), T, 0.0).astype(np.float32)
    plain = mask is None and _bad == 0
    prob = gram_pass("scalar", space.basis, Tc, None if plain else w)[0]
    G, b, tt = prob.G, prob.b[:, 0], float(prob.tt[0])
    solve, solve_many, span, n_sun, gram = _objective_factory(space, G, b, tt, sky, order, basis,
                                                              cloudiness, method)

    # global search on a zenith/azimuth grid over the upper hemisphere, then Nelder–Mead
    nodes = []
    for z in np.arange(0.5 * grid_deg, 90.0, grid_deg):
        n_az = max(4, int(round(360.0 * np.sin(np.radians(z)) / grid_deg)))
        nodes += [(z, a) for a in np.arange(n_az) * (360.0 / n_az)]
    grid = np.array(nodes)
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
    out = span(s)
    if out > 1e-2:
        warnings.append(f"the recovered sun lies {100 * out:.1f}% outside what the captures span")
    intensity, cloud, cloud_unc = float(theta[0]), cloudiness, None
    if n_sun == 2:
        c_cl, c_ov = float(theta[0]), float(theta[1])
        intensity = c_cl + c_ov
        cloud = c_ov / intensity if intensity > 0 else None   # undetermined (warned below)
        if intensity > 0:
            cov = sigma2 * np.linalg.pinv(gram(s), rcond=1e-12)[:2, :2]
            g = np.array([-c_ov, c_cl]) / intensity ** 2
            cloud_unc = float(np.sqrt(max(g @ cov @ g, 0.0)))
        else:
            warnings.append("the fit gives the sun no weight: the cloudiness is undetermined")
        if cloud is not None and cloud > 0.95:
            warnings.append(f"cloudiness {cloud:.2f}: the sky is nearly overcast, which does not "
                            "depend on the sun; the direction is weakly determined")
    zen, az = angles_from_direction(s)
    return SunFit(direction=tuple(float(v) for v in s), zenith=float(zen), azimuth=float(az),
                  uncertainty_deg=unc, intensity=intensity,
                  relative_residual=float(np.sqrt(max(fmin, 0.0) / tt)) if tt > 0 else float("inf"),
                  outside_span=out, times=[], warnings=warnings,
                  weights={n: float(v) for n, v in zip(space.names, x)},
                  cloudiness=cloud, cloudiness_fitted=n_sun == 2,
                  cloudiness_uncertainty=cloud_unc)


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
        raise InputError(f"{param('date')}/{param('utc_offset')}: {exc}") from None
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
