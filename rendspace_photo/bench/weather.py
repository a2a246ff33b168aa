"""``weather`` entry: a typical year of hourly luminance statistics, against a loop of relights.

Weather: NREL's TMY3 for Greensboro, NC (``723170TYA.CSV``, shipped with pvlib), read by
:func:`~rendspace_photo.daylight.weather.read_weather`; the quick run takes its first ten days.
Space: a random basis of one image per Tregenza patch (145 lights, the sizes of the run, at
most :data:`MAX_MEGAPIXELS`) — the timing and memory do not depend on what the images show.

Rows:

* ``weather_weights`` — the Perez sky of every daylight hour and its daylight coefficients
  (the (hours × 145) weight matrix);
* ``hourly_statistics`` — mean / min / max luminance over the whole image for every hour, in
  blocks of hours × pixel chunks (:mod:`~rendspace_photo.daylight.annual`);
* ``relight per hour + luminance`` — what a user would write otherwise: one
  :func:`rendspace_photo.relight` per daylight hour, then the frame's luminance statistics.
* ``render_year`` — every daylight hour as a PNG frame and its statistics
  (:mod:`~rendspace_photo.daylight.year`, ``night='skip'``, no video), against the loop a user
  would write: ``relight`` + ``write_image`` (PNG) + the luminance mean per hour; both from the
  weather file's rows (the hours' weights, :func:`~.annual.weather_weights`, are in both times).

* ``sky steering weights, … hours`` — the (hours × lights) weights of a sun-capture space (the
  dome's 25 captures below) for every hour of the file by sky steering: the time, per daylight
  hour and in all;
* ``sky steering vs the dome`` — accuracy of the steered hours of a sun-capture space: 25
  captures (Fibonacci spiral, clear sky, no sun disc) of the dome (``_fixtures.dome``), steered
  to random daylight hours of the year (:data:`DOME_HOURS`, sun ≥ 6° up), against the dome under
  the same Perez sky: once for the sky alone, once with the hour's direct sun (in the truth, the
  sun's flux arrives from its patch's centre). ``rel_rms_median`` / ``rel_rms_max``: relative
  RMS image error over the hours.

``max_rel_error`` of the statistics rows is the largest ``|mean − ref| / max |ref|`` against a
float64 reference (the weights applied to the float64 luminance of each light); ``peak_mb`` is
the largest memory held at once (:mod:`tracemalloc`).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from . import BenchConfig, best_time, register, traced_peak

__all__ = ["MAX_MEGAPIXELS", "QUICK_MEGAPIXELS", "QUICK_DAYS", "DOME_HOURS"]

#: Image size caps [MP]: 145 float32 RGB images of 0.05 MP are 87 MB.
MAX_MEGAPIXELS = 0.05
QUICK_MEGAPIXELS = 0.003
#: Days of the year the quick run takes.
QUICK_DAYS = 10
#: Hours of the dome accuracy rows (quick, full).
DOME_HOURS = (6, 40)


def _tmy3() -> Path:
    import pvlib

    return Path(pvlib.__file__).parent / "data" / "723170TYA.CSV"


@register("weather")
def bench_weather(cfg: BenchConfig, progress) -> list[dict]:
    from ..colourspaces import luminance_weights
    from ..daylight.annual import hourly_statistics, weather_weights
    from ..daylight.coefficients import patch_lights
    from ..daylight.weather import read_weather
    from ..relight import relight
    from ..space import RenderingSpace

    path = _tmy3()
    if not path.exists():
        progress("  weather: pvlib's TMY3 sample is not installed; skipped")
        return []
    weather = read_weather(path)
    hours = QUICK_DAYS * 24 if cfg.quick else weather.hours
    rows_idx = np.arange(hours)
    mp = min(cfg.megapixels, QUICK_MEGAPIXELS if cfg.quick else MAX_MEGAPIXELS)
    W_px = max(8, int(round((mp * 1e6 * 4 / 3) ** 0.5)))
    H_px = max(6, int(round(W_px * 3 / 4)))
    names, lights = patch_lights("tregenza")
    rng = np.random.default_rng(cfg.seed + 14)
    B = rng.random((len(names), H_px, W_px, 3), dtype=np.float32)
    space = RenderingSpace(B, names, lights=lights)
    case = f"{weather.location.strip(chr(34))} TMY3, {hours} h, 145 patches {W_px}x{H_px}"
    progress(f"  weather: {case} …")

    def weights():
        return weather_weights(space, weather, rows_idx)

    t_w = best_time(weights, min(cfg.repeats, 1 if not cfg.quick else cfg.repeats))
    ww = weights()
    valid = ww.valid
    y = luminance_weights(space.colour_space).astype(np.float64)
    Y = np.stack([B[n].astype(np.float64) @ y for n in range(len(names))])   # (N, H, W)
    ref = np.tensordot(ww.W[valid], Y, axes=1).reshape(int(valid.sum()), -1).mean(axis=1)
    scale = float(np.max(np.abs(ref)))

    def ours():
        return hourly_statistics(space, ww.W, valid=valid).mean[valid]

    def loop():
        out = []
        for t in np.flatnonzero(valid):
            wt = {n: float(v) for n, v in zip(names, ww.W[t])}
            img = relight(space, wt, only=list(wt))
            out.append(float((img.astype(np.float64) @ y).mean()))
        return np.array(out)

    rows = [{"bench": "weather", "case": case, "storage": "float32", "method": "weather_weights "
             "(Perez skies → daylight coefficients)", "seconds": t_w, "max_rel_error": None,
             "daylight_hours": int(valid.sum())}]
    for method, fn in (("hourly_statistics (hour blocks × pixel chunks)", ours),
                       ("relight per hour + luminance", loop)):
        progress(f"  weather: {method} …")
        seconds = best_time(fn, 1 if not cfg.quick else cfg.repeats)
        out, peak = traced_peak(fn)
        rows.append({"bench": "weather", "case": case, "storage": "float32", "method": method,
                     "seconds": seconds, "max_rel_error": float(np.max(np.abs(out - ref)) / scale),
                     "peak_mb": peak, "daylight_hours": int(valid.sum())})
    return rows + _frame_rows(cfg, weather, space, ww, ref, scale, progress) + _dome_rows(
        cfg, weather, progress)


def _frame_rows(cfg: BenchConfig, weather, space, ww, ref, scale, progress) -> list[dict]:
    """Every daylight hour as a PNG frame with its statistics: ``render_year`` against a loop."""
    import tempfile

    from ..colourspaces import luminance_weights
    from ..daylight.annual import weather_weights
    from ..daylight.year import plan_year, render_year
    from ..io.images import write_image
    from ..relight import relight

    rows_idx = ww.rows
    valid = ww.valid
    plan = plan_year(weather, rows_idx, night="skip")
    names = space.names
    y = luminance_weights(space.colour_space).astype(np.float64)
    case = (f"{weather.location.strip(chr(34))} TMY3, {int(valid.sum())} daylight hours as PNG "
            f"frames, 145 patches {space.shape[1]}x{space.shape[0]}")
    out: dict = {}

    with tempfile.TemporaryDirectory(prefix="rendspace-bench-year-") as tmp:
        def ours():
            res = render_year(space, weather, plan, Path(tmp) / "year", video=False,
                              force=True)
            out["ours"] = np.array([r["mean"] for r in res.table if r["sky"]])

        def loop():
            means = []
            W = weather_weights(space, weather, rows_idx).W       # as render_year does
            for t in np.flatnonzero(valid):
                wt = {n: float(v) for n, v in zip(names, W[t])}
                img = relight(space, wt, only=list(wt))
                write_image(Path(tmp) / "loop.png", img, colour_space=space.colour_space,
                            force=True)
                means.append(float((img.astype(np.float64) @ y).mean()))
            out["loop"] = np.array(means)

        rows = []
        for method, fn, key in (("render_year (frames + statistics, no video)", ours, "ours"),
                                ("relight + write_image + luminance per hour", loop, "loop")):
            progress(f"  weather: {method} …")
            seconds = best_time(fn, 1)
            err = float(np.max(np.abs(out[key] - ref)) / scale)
            rows.append({"bench": "weather", "case": case, "storage": "float32",
                         "method": method, "seconds": seconds, "max_rel_error": err,
                         "frames": int(valid.sum()),
                         "frames_per_second": int(valid.sum()) / seconds})
    return rows


def _dome_rows(cfg: BenchConfig, weather, progress) -> list[dict]:
    from rendspace_photo._fixtures.dome import render_dome, sun_capture_space

    from ..daylight.patches import fibonacci_hemisphere
    from ..daylight.skymatch import sample_captures, sky_alpha, sky_coefficients, sky_steering
    from .dome import DOME_SIZE

    w, h = DOME_SIZE
    dome = render_dome(width=w, height=h)
    caps = fibonacci_hemisphere(25)
    space = sun_capture_space(dome, caps, sky="clear")
    st = sky_steering(caps, sample_captures(space.images), sky="clear")
    rng = np.random.default_rng(cfg.seed + 15)
    pool = np.flatnonzero(weather.sun_up & (weather.zenith < 84.0))
    picks = rng.choice(pool, DOME_HOURS[0] if cfg.quick else DOME_HOURS[1], replace=False)
    B = space.images.astype(np.float64)
    errs: dict[str, list[float]] = {"sky only": [], "sky + direct sun": []}
    for r in picks:
        try:
            sky = weather.sky(int(r), units="radiance", warn=False)
        except Exception:       # no valid Perez sky for this hour
            continue
        s = np.array(sky.sun)
        for case, e_sun in (("sky only", 0.0), ("sky + direct sun", sky.sun_irradiance)):
            target = sky_coefficients(sky, s, degree=st.degree, sun_irradiance=e_sun)
            alpha = sky_alpha(st.coeffs, target, st.prior, degree=st.degree)[0]
            est = np.tensordot(alpha, B, axes=1)
            truth = dome.under(sky, s, sun_irradiance=e_sun)
            errs[case].append(float(np.sqrt(np.mean((est - truth) ** 2) / np.mean(truth ** 2))))
    rows = [_steered_year_row(cfg, weather, space, progress)]
    for case, e in errs.items():
        progress(f"  weather: sky steering vs the dome, {case} …")
        rows.append({"bench": "weather", "case": f"sky steering vs the dome, Perez {case}",
                     "storage": "float64", "method": "sky steering, 25 clear-sky captures",
                     "seconds": None, "max_rel_error": None, "hours": len(e),
                     "rel_rms_median": float(np.median(e)), "rel_rms_max": float(np.max(e)),
                     "note": f"weather: sky steering of Perez {case} vs the dome, {len(e)} hours: "
                             f"median {100 * np.median(e):.2f}%, worst {100 * np.max(e):.2f}%"})
    return rows


def _steered_year_row(cfg: BenchConfig, weather, space, progress) -> dict:
    """``weather_weights`` of a sun-capture space for every hour of the file: one sky steering
    (the captured skies' expansion, the prior, the factorisation) and, per daylight hour, the
    Perez sky and its SH expansion, then one product for all hours."""
    import time

    from ..daylight.annual import weather_weights

    hours = QUICK_DAYS * 24 if cfg.quick else weather.hours
    progress(f"  weather: sky steering of {hours} hours on 25 dome sun captures …")
    t0 = time.perf_counter()
    ww = weather_weights(space, weather, np.arange(hours), units="radiance")
    t = time.perf_counter() - t0
    n = int(ww.valid.sum())
    return {"bench": "weather", "case": f"sky steering weights, {hours} hours, 25 dome captures",
            "storage": "float64", "method": "weather_weights (Perez skies → sky steering)",
            "seconds": t, "max_rel_error": None, "hours": hours, "daylight_hours": n,
            "note": f"weather: {hours} hours ({n} with a valid sky) steered from 25 sun captures "
                    f"in {t:.2f} s ({1e3 * t / max(n, 1):.2f} ms per daylight hour: its Perez "
                    "sky and SH expansion; one factorisation for all)"}
