"""Daylight against the dome ground truth: steering error vs order, the oracle, coefficients, fps.

The truth is ``rendspace_photo._fixtures.dome``: an outdoor scene rendered once per Tregenza patch
(145 shadowed directional lights, 96×72), so the exact image under any sky is a matrix–vector
product. Rows:

* ``steer K=k`` — eq. 11 steering of order k from 25 sun captures on a Fibonacci spiral (each
  capture the dome under the clear sky for that sun) at held-out suns: the relative RMS image
  error (``rel_rms_median`` / ``rel_rms_worst``), ``oracle_ratio`` = median over the suns of
  steering error / oracle error, and the time per frame (``daylight_weights`` + ``relight``);
* ``oracle`` — the best combination of the same 25 captures (least squares against the truth
  image, possible only on a fixture): the floor any weights from those captures can reach;
* ``coefficients`` — the daylight-coefficient relight (``relight_sky``, float32 kernel over the
  145 patch images) against the float64 dome truth, over every sky of ``SKY_NAMES``: the one
  row here with ``max_rel_error`` (rounding only);
* ``animation`` — frames per second of a day (48 instants, Paris midsummer, the sun above the
  horizon) by steering (``steering_matrix`` + ``day_frames``, order 3 and the sky method: its
  captured skies' expansion, prior and factorisation once for the day) and by daylight
  coefficients
  (``sky_patch_weights`` for all frames + ``day_frames`` over the patch basis);
* ``dome render`` — rendering the 145 patches (or loading them from the fixture cache);
* ``sky vs paper …`` — sky-aware steering (:mod:`rendspace_photo.daylight.skymatch`) against the
  paper's eq. 11–12 at every order the captures allow (K = 2 … 4: (K+1)² ≤ n) and the oracle, for
  10 / 16 / 25 Fibonacci captures under clear, overcast, CIE 9, CIE 14 and the 50% cloudiness
  blend (clear captures): medians and worst errors, ``sky_over_paper`` = median sky error / median
  error of the paper's best order, ``worst_sun_ratio`` = the largest per-sun ratio of sky error to
  the error of the paper's best order at that number of captures (≤ 1: never worse at any sun);
* ``noisy captures …`` — 25 captures with Gaussian noise (0.5%, 2% of their RMS): the paper's
  order 4 with the fixed rank tolerance, with the rank by noise (σ given, and estimated from the
  images by :func:`~rendspace_photo.daylight.noise.estimate_noise`), and sky steering with its
  likelihood ridge: median error and the rank / noise each chose;
* ``sun recovery, noise 0.5%, …`` — :func:`rendspace_photo.bench.sun.dome_sun_rows`.

Steering errors leave ``max_rel_error`` empty (they are approximation errors, not rounding).
"""
from __future__ import annotations

import time

import numpy as np

from . import BenchConfig, best_time, register

__all__ = ["bench_dome", "steering_vs_dome", "sky_vs_paper", "N_CAPTURES", "DOME_SIZE",
           "SKY_CASES", "CAPTURE_COUNTS"]

#: Sun captures on a Fibonacci spiral (enough for order 4: (4 + 1)² = 25).
N_CAPTURES = 25
#: Dome image size (width, height) [px]; the tests use the same, so the cache is shared.
DOME_SIZE = (96, 72)


def _rel_rms(a, b):
    """Relative RMS error per row of (T, L) arrays."""
    return np.sqrt(((a - b) ** 2).mean(axis=1)) / np.sqrt((b ** 2).mean(axis=1))


#: (label, capture sky, cloudiness of the target) of the sky-vs-paper rows.
SKY_CASES = (("clear", "clear", 0.0), ("overcast", "overcast", 0.0), ("cie:9", "cie:9", 0.0),
             ("cie:14", "cie:14", 0.0), ("clear, 50% cloudiness", "clear", 0.5))
#: Capture counts of the sky-vs-paper rows (Fibonacci spirals).
CAPTURE_COUNTS = (10, 16, 25)


def held_out_suns(n: int) -> np.ndarray:
    """``n``-point Fibonacci spiral mirrored north–south, kept above 6° altitude: suns that are
    not capture directions."""
    from rendspace_photo._fixtures.analytic_sky import fibonacci_hemisphere

    d = fibonacci_hemisphere(n) @ np.diag([1.0, -1.0, 1.0])
    return d[d[:, 2] > np.sin(np.radians(6.0))]


def steering_vs_dome(dome, *, sky="clear", orders=(1, 2, 3, 4), captures=None, suns=None,
                     basis="sh", truth=None) -> dict:
    """Steering error against the dome truth at held-out suns, per order, and the oracle's.

    Parameters
    ----------
    dome : rendspace_photo._fixtures.dome.Dome
    sky : str
    orders : sequence of int
    captures : (n, 3) array_like, optional
        Capture suns (default 25 on a Fibonacci spiral).
    suns : (T, 3) array_like, optional
        Held-out suns (default :func:`held_out_suns` (40)).
    truth : (T, H, W, 3) ndarray, optional
        ``dome.under(sky, suns)`` when already computed (several capture sets, the same suns).

    Returns
    -------
    dict
        ``captures`` (n, 3), ``suns`` (T, 3), ``truth`` (T, H, W, 3) float64, ``oracle`` and
        ``steered[k]`` (T, H, W, 3), ``oracle_error`` (T,) and ``error[k]`` (T,) relative RMS.
    """
    from rendspace_photo._fixtures.analytic_sky import fibonacci_hemisphere
    from rendspace_photo._fixtures.dome import sun_capture_space

    from ..daylight.animate import steering_matrix

    caps = fibonacci_hemisphere(N_CAPTURES) if captures is None else np.asarray(captures, float)
    suns = held_out_suns(40) if suns is None else np.atleast_2d(np.asarray(suns, float))
    space = sun_capture_space(dome, caps, sky=sky)
    truth = dome.under(sky, suns) if truth is None else truth
    T = len(suns)
    C = space.images.reshape(len(caps), -1).astype(np.float64)
    tr = truth.reshape(T, -1)
    coef, *_ = np.linalg.lstsq(C.T, tr.T, rcond=None)
    oracle = coef.T @ C
    out = {"captures": caps, "suns": suns, "truth": truth, "space": space,
           "oracle": oracle.reshape(truth.shape), "oracle_error": _rel_rms(oracle, tr),
           "steered": {}, "error": {}}
    for k in orders:
        W, _ = steering_matrix(space, suns, sky=sky, order=k, basis=basis)
        st = W @ C
        out["steered"][k] = st.reshape(truth.shape)
        out["error"][k] = _rel_rms(st, tr)
    return out


def sky_vs_paper(dome, *, sky="clear", cloudiness=0.0, captures, suns) -> dict:
    """Sky-aware steering, the paper's at every order ``(K+1)² ≤ n`` (K ≤ 4) and the oracle.

    Parameters
    ----------
    dome : rendspace_photo._fixtures.dome.Dome
    sky : str
        The captures' sky (and the target's, blended with ``cloudiness`` of overcast).
    cloudiness : float
    captures : (n, 3) array_like
    suns : (T, 3) array_like
        Held-out target suns.

    Returns
    -------
    dict
        ``sky`` (T,), ``paper`` {K: (T,)}, ``oracle`` (T,) relative RMS errors, ``steering``
        (the :class:`~rendspace_photo.daylight.skymatch.SkySteering`).
    """
    from rendspace_photo._fixtures.dome import sun_capture_space

    from ..daylight.animate import steering_matrix
    from ..daylight.skymatch import sky_steering

    caps = np.asarray(captures, float)
    suns = np.atleast_2d(np.asarray(suns, float))
    space = sun_capture_space(dome, caps, sky=sky)
    truth = dome.under(sky, suns).reshape(len(suns), -1)
    if cloudiness:
        truth = (1 - cloudiness) * truth + cloudiness * dome.under("overcast", suns).reshape(
            len(suns), -1)
    C = space.images.reshape(len(caps), -1).astype(np.float64)
    coef, *_ = np.linalg.lstsq(C.T, truth.T, rcond=None)
    st = sky_steering(caps, space.images, sky=sky)
    out = {"oracle": _rel_rms(coef.T @ C, truth), "steering": st,
           "sky": _rel_rms(st.alpha(suns, cloudiness=cloudiness) @ C, truth), "paper": {},
           "space": space}
    for k in (2, 3, 4):
        if (k + 1) ** 2 <= len(caps):
            W, _ = steering_matrix(space, suns, sky=sky, order=k, cloudiness=cloudiness)
            out["paper"][k] = _rel_rms(W @ C, truth)
    return out


def _sky_rows(dome, cfg, say) -> list[dict]:
    from rendspace_photo._fixtures.analytic_sky import fibonacci_hemisphere

    from ..daylight import daylight_weights

    suns = held_out_suns(24 if cfg.quick else 60)
    cases = SKY_CASES[::2] if cfg.quick else SKY_CASES
    counts = (16,) if cfg.quick else CAPTURE_COUNTS
    rows = []
    for label, sky, cloud in cases:
        for n in counts:
            r = sky_vs_paper(dome, sky=sky, cloudiness=cloud, captures=fibonacci_hemisphere(n),
                             suns=suns)
            e, eo = r["sky"], r["oracle"]
            med = {k: float(np.median(v)) for k, v in r["paper"].items()}
            kb = min(med, key=med.__getitem__)
            floor = np.abs(r["paper"][kb]) + 1e-12      # the exact skies (overcast): 0 vs 0
            worst_ratio = float(np.max((e + 1e-12) / floor))
            ratio = float((np.median(e) + 1e-12) / (med[kb] + 1e-12))
            space = r["space"]
            t = best_time(lambda: daylight_weights(space, suns[0], sky=sky, cloudiness=cloud,
                                                   method="sky"), cfg.repeats)
            paper = ", ".join(f"K={k} {100 * med[k]:.3f}% (worst "
                              f"{100 * r['paper'][k].max():.3f}%)" for k in sorted(med))
            rows.append({
                "bench": "dome", "case": f"sky vs paper, {label}, {n} caps", "storage": "float32",
                "method": "daylight_weights(method='sky')", "seconds": t, "max_rel_error": None,
                "rel_rms_median": float(np.median(e)), "rel_rms_worst": float(e.max()),
                "paper_median": {str(k): v for k, v in med.items()},
                "paper_worst": {str(k): float(v.max()) for k, v in r["paper"].items()},
                "oracle_median": float(np.median(eo)), "sky_over_paper": ratio,
                "paper_best_order": kb, "worst_sun_ratio": worst_ratio,
                "prior": r["steering"].prior.to_json(),
                "note": f"{label}, {n} Fibonacci captures, {len(suns)} held-out suns: sky "
                        f"steering median {100 * np.median(e):.3f}% (worst {100 * e.max():.3f}%), "
                        f"paper {paper}, oracle {100 * np.median(eo):.3f}%; sky/paper(K={kb}) "
                        f"{ratio:.2f}×, worst per-sun ratio {worst_ratio:.2f}"})
            say(f"  {label}, {n} captures: sky {100 * np.median(e):.3f}%, paper K={kb} "
                f"{100 * med[kb]:.3f}% ({ratio:.2f}×, worst sun {worst_ratio:.2f})")
    return rows


def _noise_rows(dome, cfg, say) -> list[dict]:
    from rendspace_photo._fixtures.analytic_sky import fibonacci_hemisphere
    from rendspace_photo._fixtures.dome import sun_capture_space

    from ..daylight.noise import estimate_noise, noise_rank
    from ..daylight.skymatch import sky_steering
    from ..daylight.sky import get_sky
    from ..daylight.steer import basis_functions, design

    n, K, m = 25, 4, get_sky("clear")
    caps = fibonacci_hemisphere(n)
    space = sun_capture_space(dome, caps)
    suns = held_out_suns(24 if cfg.quick else 60)
    truth = dome.under("clear", suns).reshape(len(suns), -1)
    C = space.images.reshape(n, -1).astype(np.float64)
    v = basis_functions(suns, order=K)
    rng = np.random.default_rng(cfg.seed + 14)
    rows = []
    for frac in ((0.02,) if cfg.quick else (0.005, 0.02)):
        sigma = frac * float(np.sqrt(np.mean(C ** 2)))
        noisy = C + rng.normal(scale=sigma, size=C.shape)
        est = estimate_noise(noisy.reshape(space.images.shape))
        res = {}
        for label, sig in (("fixed tolerance", None), ("noise given", sigma),
                           ("noise estimated", est)):
            rank = None if sig is None else noise_rank(caps, noisy, order=K, sigma=sig,
                                                       l1=m.l1(caps)).rank
            d = design(caps, order=K, rank=rank)
            W = m.l1(suns)[:, None] * (v @ d.pinv) / m.l1(caps)
            res[f"paper K=4, {label}"] = (_rel_rms(W @ noisy, truth), f"rank {d.rank}")
        st = sky_steering(caps, noisy)
        res["sky, likelihood ridge"] = (_rel_rms(st.alpha(suns) @ noisy, truth),
                                        f"σ̂ {st.prior.noise_rms:.2e}")
        base = float(np.median(res["paper K=4, fixed tolerance"][0]))
        for label, (e, what) in res.items():
            rows.append({"bench": "dome", "case": f"noisy captures {100 * frac:g}%, {label}",
                         "storage": "float32", "method": label, "seconds": None,
                         "max_rel_error": None, "rel_rms_median": float(np.median(e)),
                         "rel_rms_worst": float(e.max()), "over_fixed": float(np.median(e)) / base,
                         "note": f"25 captures, noise σ = {sigma:.2e} ({100 * frac:g}% of the "
                                 f"RMS; estimated from the images {est:.2e}), {label}: {what}, "
                                 f"median {100 * np.median(e):.3f}% "
                                 f"({np.median(e) / base:.2f}× the fixed tolerance)"})
            say(f"  noise {100 * frac:g}%, {label}: {what}, median {100 * np.median(e):.3f}%")
    return rows


@register("dome")
def bench_dome(cfg: BenchConfig, say) -> list[dict]:
    from rendspace_photo._fixtures import cache as fixture_cache
    from rendspace_photo._fixtures.dome import dome_params, patch_space, render_dome

    from ..daylight import Site, daylight_weights, sun_position
    from ..daylight.animate import day_frames, steering_matrix
    from ..daylight.coefficients import relight_sky, sky_patch_weights
    from ..daylight.sky import SKY_NAMES
    from ..relight import relight

    rows = []
    w, h = DOME_SIZE
    # the full run renders afresh (to time it); the quick one takes the cached dome if there is one
    cached = cfg.quick and fixture_cache.cache_path(dome_params(width=w, height=h)).is_file()
    t0 = time.perf_counter()
    dome = render_dome(width=w, height=h, cache=cfg.quick)
    t_render = time.perf_counter() - t0
    P = len(dome.names)
    rows.append({"bench": "dome", "case": "dome render", "storage": "float32",
                 "method": f"render_dome, {P} × {w}×{h}", "seconds": t_render,
                 "max_rel_error": None,
                 "note": f"dome: {P} shadowed directional-light renders at {w}×{h} "
                         f"{'loaded from the fixture cache' if cached else 'rendered'} in "
                         f"{t_render:.2f} s"})

    sky = "clear"
    suns = held_out_suns(16 if cfg.quick else 60)
    say(f"  steering vs dome: {N_CAPTURES} captures, {len(suns)} held-out suns")
    res = steering_vs_dome(dome, sky=sky, suns=suns)
    space = res["space"]
    eo = res["oracle_error"]
    C = space.images.reshape(N_CAPTURES, -1).T.astype(np.float64)
    t_or = best_time(lambda: np.linalg.lstsq(C, res["truth"][0].reshape(-1), rcond=None),
                     cfg.repeats)
    rows.append({"bench": "dome", "case": "oracle", "storage": "float32",
                 "method": f"lstsq vs truth ({N_CAPTURES} caps)", "seconds": t_or,
                 "max_rel_error": None, "rel_rms_median": float(np.median(eo)),
                 "rel_rms_worst": float(eo.max()),
                 "note": f"oracle (least squares of the {N_CAPTURES} captures against the truth, "
                         f"{sky} sky): relative RMS median {100 * np.median(eo):.2f}%, worst "
                         f"{100 * eo.max():.2f}%"})
    s0 = suns[0]
    for k in (1, 2, 3, 4):
        e = res["error"][k]
        ratio = e / eo
        def steer_one():
            return relight(space, daylight_weights(space, s0, sky=sky, order=k).weights)

        t_k = best_time(steer_one, cfg.repeats)
        rows.append({"bench": "dome", "case": f"steer K={k}", "storage": "float32",
                     "method": "daylight_weights + relight", "seconds": t_k,
                     "max_rel_error": None, "rel_rms_median": float(np.median(e)),
                     "rel_rms_worst": float(e.max()), "oracle_ratio": float(np.median(ratio)),
                     "note": f"steering order {k} vs dome truth ({sky} sky, {len(suns)} held-out "
                             f"suns): relative RMS median {100 * np.median(e):.2f}%, worst "
                             f"{100 * e.max():.2f}%; steering/oracle median "
                             f"{np.median(ratio):.2f}×"})
        say(f"  order {k}: median {100 * np.median(e):.2f}% (oracle ×{np.median(ratio):.2f})")

    rows += _sky_rows(dome, cfg, say)
    rows += _noise_rows(dome, cfg, say)
    from .sun import dome_sun_rows

    rows += dome_sun_rows(dome, cfg, say)

    pspace = patch_space(dome)
    skies = ("clear", "overcast", "cie:1", "cie:15") if cfg.quick else SKY_NAMES
    worst = 0.0
    for name in skies:
        for s in suns[:: 4 if cfg.quick else 2]:
            ref = dome.under(name, s)
            out = relight_sky(pspace, name, s)
            worst = max(worst, float(np.abs(out - ref).max() / np.abs(ref).max()))
    t_dc = best_time(lambda: relight_sky(pspace, sky, s0), cfg.repeats)
    rows.append({"bench": "dome", "case": "coefficients", "storage": "float32",
                 "method": f"relight_sky ({P} patches)", "seconds": t_dc, "max_rel_error": worst,
                 "note": f"daylight coefficients vs dome truth over {len(skies)} skies: max "
                         f"relative error {worst:.1e} (float32 kernel over {P} images)"})

    times = [f"2026-06-21T{h_:02d}:{m_:02d}:00+02:00" for h_ in range(5, 23) for m_ in (0, 20, 40)]
    pos = sun_position(times, Site(latitude=48.85, longitude=2.35))
    day = pos.direction[pos.direction[:, 2] > 0][:48]
    n = len(day)

    def steer_day():
        W, _ = steering_matrix(space, day, sky=sky, order=3)
        for _f in day_frames(space, W):
            pass

    def sky_day():
        W, _ = steering_matrix(space, day, sky=sky, method="sky")
        for _f in day_frames(space, W):
            pass

    def coeff_day():
        W = sky_patch_weights(sky, day)
        for _f in day_frames(pspace, W):
            pass

    for label, short, fn, nb in (("steering order 3", "steer K=3", steer_day, N_CAPTURES),
                                 ("sky steering (one factorisation)", "sky", sky_day,
                                  N_CAPTURES),
                                 ("daylight coefficients", "coefficients", coeff_day, P)):
        t = best_time(fn, max(1, cfg.repeats // 2))
        rows.append({"bench": "dome", "case": f"animation {n} frames", "storage": "float32",
                     "method": f"{short} + day_frames", "seconds": t, "max_rel_error": None,
                     "fps": n / t,
                     "note": f"day animation by {label} ({nb} basis images, {w}×{h}): "
                             f"{n / t:.0f} frames/s"})
    return rows
