"""Regenerate the pictures and the benchmark table of the documentation.

Run from the repository root::

    .venv/bin/python docs/make_figures.py                      # full bench (16 lights × 4 MP)
    .venv/bin/python docs/make_figures.py --quick              # quick bench (8 lights × 0.25 MP)
    .venv/bin/rendspace bench --json > /tmp/bench.json
    .venv/bin/python docs/make_figures.py --bench-json /tmp/bench.json

It writes

* ``docs/images/contact_sheet.png``, ``as_shot.png``, ``coloured.png`` — from ``rendspace demo``
  run into a temporary directory (a file over 500 KB is shrunk with OpenCV);
* ``docs/images/fit_match.png`` — the "match a reference" figure of ``docs/match-reference.md``:
  a target made from the demo's ``evening`` look plus a painted glow, fitted with ``scalar``,
  ``rgb`` and ``rgb`` + Huber weights, shown as target | fitted | ``|residual|`` (×4);
* ``docs/images/daylight_dome.png`` — steering error vs order against the dome ground truth
  and the oracle, and the truth vs steered images for one sun (``docs/daylight.md``);
* ``docs/images/daylight_sky_vs_paper.png`` — sky-aware steering against the paper's eq. 11–12:
  median dome error against the paper's order K and the sky method's SH degree D, for 10 / 16 /
  25 captures, with the oracle (``docs/daylight.md``);
* ``docs/images/daylight_day.png`` — a summer day in Paris steered from 25 dome captures,
  against the dome truth, and noon from clear to overcast (``docs/daylight.md``);
* ``docs/images/daylight_year.png`` — a typical year (NREL TMY3, Greensboro NC, pvlib's sample)
  of hourly mean luminance of the dome under each hour's Perez sky, by daylight coefficients,
  as a day × hour heat map (``docs/daylight.md``);
* ``docs/images/ingest_align_merge.png`` — alignment and bracket merge of synthetic RAW captures
  through ``rendspace_photo.ingest`` (``docs/capture.md``);
* ``docs/images/bench_relight.png`` — throughput and error of every relight method;
* ``docs/images/bench_relight.json`` — the bench result the figure and table were made from;
* ``docs/bench_table.md`` — the tables (relight rows, fit rows, then one table per other entry),
  also inserted into ``docs/benchmarks.md`` between ``<!-- bench-table:start -->`` and
  ``<!-- bench-table:end -->``.

``--skip-demo`` keeps the demo pictures and the fit figure as they are; ``--figures-only`` makes
them and leaves the bench figure and tables alone; ``--bench-only`` makes only the bench figures
and tables (one table per bench entry: every row of the result is in ``docs/bench_table.md``).

Nothing here types a number in: every value in the figure and the table comes from the bench
result.
"""
from __future__ import annotations

import argparse
import datetime as _dt
import json
import platform
import shutil
import sys
import tempfile
from pathlib import Path

DOCS = Path(__file__).resolve().parent
IMAGES = DOCS / "images"
BENCH_MD = DOCS / "benchmarks.md"
TABLE_MD = DOCS / "bench_table.md"
START, END = "<!-- bench-table:start -->", "<!-- bench-table:end -->"
MAX_BYTES = 500_000
DEMO_PICTURES = ("contact_sheet.png", "as_shot.png", "coloured.png")
FIT_PICTURE = "fit_match.png"
DOME_PICTURE = "daylight_dome.png"
INGEST_PICTURE = "ingest_align_merge.png"
DAY_PICTURE = "daylight_day.png"
SKY_PICTURE = "daylight_sky_vs_paper.png"
YEAR_PICTURE = "daylight_year.png"


# --- (a) demo pictures ----------------------------------------------------------------------
def _shrink_png(path: Path, max_bytes: int = MAX_BYTES) -> None:
    """Downscale a PNG (OpenCV, area filter) until it is at most ``max_bytes``."""
    import cv2

    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    scale = 1.0
    while path.stat().st_size > max_bytes and scale > 0.2:
        scale *= 0.85
        h, w = img.shape[:2]
        small = cv2.resize(img, (max(1, int(w * scale)), max(1, int(h * scale))),
                           interpolation=cv2.INTER_AREA)
        cv2.imwrite(str(path), small, [cv2.IMWRITE_PNG_COMPRESSION, 9])


def demo_pictures(fit_path: Path | None = IMAGES / FIT_PICTURE) -> dict:
    """Run the demo in a temporary directory and copy its pictures into docs/images/.

    With ``fit_path`` the "match a reference" figure is made from the same demo space.
    """
    from rendspace_photo.demo import run_demo

    IMAGES.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="rendspace-docs-") as tmp:
        result = run_demo(Path(tmp) / "demo", progress=lambda m: print(m, file=sys.stderr))
        for name in DEMO_PICTURES:
            dst = IMAGES / name
            shutil.copyfile(Path(tmp) / "demo" / name, dst)
            if dst.stat().st_size > MAX_BYTES:
                _shrink_png(dst)
            print(f"wrote {dst.relative_to(DOCS.parent)} ({dst.stat().st_size} bytes)",
                  file=sys.stderr)
        if fit_path is not None:
            result["fit_figure"] = fit_figure(Path(tmp) / "demo" / "space.exr",
                                              result["display_exposure"], fit_path)
    return result


# --- (a2) the "match a reference" figure ----------------------------------------------------
def fit_target(space):
    """The guide's target: the demo's ``evening`` look plus a warm glow painted on the room.

    The glow is a soft elliptical spot no combination of the lights makes, so the fit leaves it
    in the residual; the rest of the target is in the span (per band) of the basis.
    """
    import numpy as np

    from rendspace_photo.demo import DEMO_LOOKS
    from rendspace_photo.relight import relight

    evening = relight(space, DEMO_LOOKS["evening"])
    H, W = space.shape
    y, x = np.mgrid[0:H, 0:W].astype(np.float32)
    spot = np.exp(-(((x - 0.72 * W) / (0.09 * W)) ** 2 + ((y - 0.32 * H) / (0.12 * H)) ** 2))
    level = float(np.percentile(evening, 99))
    glow = spot[:, :, None] * np.float32(0.5 * level) * np.array([1.0, 0.55, 0.2], np.float32)
    return (evening + glow).astype(np.float32)


def fit_figure(space_path: Path, exposure: float, path: Path, *, tile_width: int = 320) -> dict:
    """Target | fitted | ``|residual|`` (×4) for ``scalar``, ``rgb`` and robust ``rgb`` fits."""
    import cv2
    import numpy as np

    from rendspace_photo.demo import contact_sheet
    from rendspace_photo.inverse import fit
    from rendspace_photo.io.images import write_image
    from rendspace_photo.io.store import load_space

    space = load_space(space_path)
    target = fit_target(space)
    H, W = space.shape
    size = (tile_width, int(round(H * tile_width / W)))

    def small(img):
        return cv2.resize(np.ascontiguousarray(img, np.float32), size,
                          interpolation=cv2.INTER_AREA)

    scale = np.float32(2.0 ** exposure)
    tnorm = float(np.linalg.norm(target.astype(np.float64)))
    tiles, stats = [], {}
    for label, kw in (("scalar", {"mode": "scalar"}), ("rgb", {"mode": "rgb"}),
                      ("rgb huber", {"mode": "rgb", "robust": "huber"})):
        res = fit(space, target, **kw)
        # unweighted ‖T − fit‖ / ‖T‖ (a robust fit's own relative_residual is Huber-weighted)
        rel = float(np.linalg.norm(res.residual.astype(np.float64))) / tnorm
        stats[label] = {"relative_residual": rel, "rank": res.rank, "condition": res.condition,
                        "solver": res.path, "weights": res.weights, "robust": res.robust}
        tiles += [("target: evening + glow", small(target) * scale),
                  (f"{label} fit, rel. residual {rel:.3f}", small(res.image) * scale),
                  (f"|residual| x4 ({label})", small(np.abs(res.residual)) * scale * 4)]
    sheet = contact_sheet(tiles, columns=3)
    write_image(path, sheet, colour_space=space.colour_space, force=True)
    if path.stat().st_size > MAX_BYTES:
        _shrink_png(path)
    print(f"wrote {path.relative_to(DOCS.parent)} ({path.stat().st_size} bytes); relative "
          "residual " + ", ".join(f"{m} {v['relative_residual']:.3f}" for m, v in stats.items()),
          file=sys.stderr)
    return stats


# --- (a2) daylight against the dome ---------------------------------------------------------
def dome_figure(path: Path = IMAGES / DOME_PICTURE) -> dict:
    """Steering error vs order against the dome truth and the oracle; truth vs steered images.

    The dome (``rendspace_photo._fixtures.dome``, 145 Tregenza patches at 96×72, cached) under
    the clear
    sky; 25 sun captures on a Fibonacci spiral; held-out suns from
    :func:`rendspace_photo.bench.dome.held_out_suns`. The images are for the held-out sun whose
    order-2 error is the median one.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    from rendspace_photo._fixtures.dome import render_dome

    from rendspace_photo.bench.dome import DOME_SIZE, steering_vs_dome
    from rendspace_photo.daylight import angles_from_direction
    from rendspace_photo.display import to_display

    w, h = DOME_SIZE
    res = steering_vs_dome(render_dome(width=w, height=h), sky="clear")
    orders = sorted(res["error"])
    med = [100 * float(np.median(res["error"][k])) for k in orders]
    worst = [100 * float(res["error"][k].max()) for k in orders]
    orc = res["oracle_error"]
    e2 = res["error"][2]
    t = int(np.argsort(e2)[len(e2) // 2])
    zen, az = angles_from_direction(res["suns"][t])
    truth = res["truth"][t]
    exposure = -float(np.log2(np.percentile(truth, 99.5)))

    def show(ax, img, title):
        enc, _ = to_display(img.astype(np.float32), colour_space="linear-srgb", exposure=exposure)
        ax.imshow(enc, interpolation="nearest")
        ax.set_title(title, fontsize=9)
        ax.axis("off")

    fig = plt.figure(figsize=(12, 5.6))
    gs = fig.add_gridspec(2, 3, width_ratios=[1.3, 1, 1])
    ax = fig.add_subplot(gs[:, 0])
    ax.semilogy(orders, med, "o-", color="tab:blue", label="steering, median")
    ax.semilogy(orders, worst, "v--", color="tab:blue", alpha=0.6, label="steering, worst")
    ax.axhline(100 * float(np.median(orc)), color="tab:green", linestyle=":",
               label="oracle: least squares of the\nsame captures, median")
    for k, m in zip(orders, med):
        ratio = float(np.median(res["error"][k] / orc))
        ax.annotate(f"{ratio:.1f}× oracle", (k, m), textcoords="offset points", xytext=(4, 6),
                    fontsize=8)
    ax.set_ylim(0.5 * 100 * float(np.median(orc)), 2 * max(worst))
    ax.set_xticks(orders)
    ax.set_xlabel("steering order K")
    ax.set_ylabel("relative RMS image error [%]")
    ax.set_title(f"{len(res['captures'])} sun captures vs dome truth (clear sky),\n"
                 f"{len(res['suns'])} held-out suns", fontsize=9)
    ax.grid(which="both", alpha=0.3)
    ax.legend(fontsize=8, loc="upper right")
    show(fig.add_subplot(gs[0, 1]), truth,
         f"dome truth: sun zenith {float(zen):.0f}°, azimuth {float(az):.0f}°")
    show(fig.add_subplot(gs[0, 2]), res["steered"][2][t], f"steered, K = 2 ({100 * e2[t]:.1f}%)")
    show(fig.add_subplot(gs[1, 1]), res["steered"][4][t],
         f"steered, K = 4 ({100 * res['error'][4][t]:.1f}%)")
    show(fig.add_subplot(gs[1, 2]), 10 * np.abs(res["steered"][2][t] - truth),
         "|K = 2 − truth| × 10")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    print(f"wrote {path.relative_to(DOCS.parent)}; steering median error "
          + ", ".join(f"K={k} {m:.2f}%" for k, m in zip(orders, med))
          + f"; oracle {100 * float(np.median(orc)):.2f}%", file=sys.stderr)
    return {"orders": orders, "median_percent": med, "worst_percent": worst,
            "oracle_median_percent": 100 * float(np.median(orc))}


def sky_figure(path: Path = IMAGES / SKY_PICTURE, *, sky: str = "clear") -> dict:
    """Median dome error against order: the paper's K and the sky method's SH degree D.

    The dome under ``sky``; 10 / 16 / 25 captures on Fibonacci spirals; 60 held-out suns
    (:func:`rendspace_photo.bench.dome.held_out_suns`); the oracle of each capture set dotted.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    from rendspace_photo._fixtures.analytic_sky import fibonacci_hemisphere
    from rendspace_photo._fixtures.dome import render_dome, sun_capture_space

    from rendspace_photo.bench.dome import DOME_SIZE, _rel_rms, held_out_suns
    from rendspace_photo.daylight.animate import steering_matrix
    from rendspace_photo.daylight.skymatch import sky_steering

    w, h = DOME_SIZE
    dome = render_dome(width=w, height=h)
    suns = held_out_suns(60)
    truth = dome.under(sky, suns).reshape(len(suns), -1)
    fig, ax = plt.subplots(figsize=(7.5, 4.8))
    out = {}
    for n, colour in zip((10, 16, 25), ("tab:orange", "tab:blue", "tab:green")):
        caps = fibonacci_hemisphere(n)
        space = sun_capture_space(dome, caps, sky=sky)
        C = space.images.reshape(n, -1).astype(np.float64)
        orders = [k for k in (1, 2, 3, 4) if (k + 1) ** 2 <= n]
        paper = [100 * float(np.median(_rel_rms(
            steering_matrix(space, suns, sky=sky, order=k)[0] @ C, truth))) for k in orders]
        degrees = list(range(2, 9))
        skym = [100 * float(np.median(_rel_rms(
            sky_steering(caps, space.images, sky=sky, degree=d).alpha(suns) @ C, truth)))
            for d in degrees]
        coef, *_ = np.linalg.lstsq(C.T, truth.T, rcond=None)
        oracle = 100 * float(np.median(_rel_rms(coef.T @ C, truth)))
        ax.semilogy(orders, paper, "s--", color=colour, label=f"paper eq. 11–12, {n} captures")
        ax.semilogy(degrees, skym, "o-", color=colour, label=f"sky steering, {n} captures")
        ax.axhline(oracle, color=colour, linestyle=":", linewidth=1)
        out[n] = {"paper": dict(zip(orders, paper)), "sky": dict(zip(degrees, skym)),
                  "oracle": oracle}
    ax.set_xlabel("order: paper's K (squares) / sky method's SH degree D (circles)")
    ax.set_ylabel("median relative RMS image error [%]")
    ax.set_title(f"dome truth, {sky} sky, {len(suns)} held-out suns (dotted: oracle)", fontsize=9)
    ax.grid(which="both", alpha=0.3)
    ax.legend(fontsize=7, ncol=2, loc="upper right")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    print(f"wrote {path.relative_to(DOCS.parent)}", file=sys.stderr)
    return out


# --- (a2b) a day of daylight ------------------------------------------------------------------
def day_figure(path: Path = IMAGES / DAY_PICTURE, *, order: int = 3) -> dict:
    """A day's frames steered from sun captures, the dome truth beneath, and cloudiness at noon.

    The dome (``rendspace_photo._fixtures.dome``, cached) gives 25 sun captures on a Fibonacci
    spiral
    under the clear sky; the frames are 21 June 2026 in Paris every two hours from 06:00 to
    20:00 (CEST) by order-``order`` steering (paper eq. 11), one matrix product for the day
    (``daylight.animate.steering_matrix``); the truth row is the dome under the same suns; the
    last row is 14:00 with cloudiness 0 … 1 (§6.7 blend). One display exposure for all.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    from rendspace_photo._fixtures.dome import render_dome

    from rendspace_photo.bench.dome import DOME_SIZE, steering_vs_dome
    from rendspace_photo.daylight import Site, sun_position
    from rendspace_photo.daylight.animate import steering_matrix
    from rendspace_photo.display import to_display

    w, h = DOME_SIZE
    dome = render_dome(width=w, height=h)
    hours = list(range(6, 21, 2))
    times = [f"2026-06-21T{hh:02d}:00:00+02:00" for hh in hours]
    pos = sun_position(times, Site(latitude=48.85, longitude=2.35))
    up = pos.zenith < 88
    hours = [hh for hh, u in zip(hours, up) if u]
    suns = pos.direction[up]
    res = steering_vs_dome(dome, sky="clear", orders=(order,), suns=suns)
    space = res["space"]
    clouds = (0.0, 0.25, 0.5, 0.75, 1.0)
    noon = sun_position(["2026-06-21T14:00:00+02:00"], Site(latitude=48.85,
                                                            longitude=2.35)).direction[0]
    W, _ = steering_matrix(space, np.repeat(noon[None], len(clouds), axis=0), sky="clear",
                           order=order, cloudiness=np.array(clouds))
    C = space.images.reshape(space.n_lights, -1).astype(np.float64)
    cloudy = (W @ C).reshape((len(clouds),) + space.images.shape[1:])
    exposure = -float(np.log2(np.percentile(res["truth"], 99.5)))
    ncol = len(hours)
    fig, axes = plt.subplots(3, ncol, figsize=(1.7 * ncol, 4.4))

    def show(ax, img, title):
        enc, _ = to_display(np.ascontiguousarray(img, np.float32), colour_space="linear-srgb",
                            exposure=exposure)
        ax.imshow(enc, interpolation="nearest")
        ax.set_title(title, fontsize=7)
        ax.axis("off")

    for j, hh in enumerate(hours):
        show(axes[0, j], res["steered"][order][j],
             f"{hh:02d}:00 steered ({100 * res['error'][order][j]:.1f}%)")
        show(axes[1, j], res["truth"][j], f"{hh:02d}:00 dome truth")
    for j in range(ncol):
        if j < len(clouds):
            show(axes[2, j], cloudy[j], f"14:00, cloudiness {clouds[j]:g}")
        else:
            axes[2, j].axis("off")
    fig.suptitle(f"21 June 2026, Paris: order-{order} steering from 25 sun captures "
                 "(relative RMS error vs the dome truth)", fontsize=9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    errs = [float(e) for e in res["error"][order]]
    print(f"wrote {path.relative_to(DOCS.parent)}; day errors "
          + ", ".join(f"{hh:02d}h {100 * e:.1f}%" for hh, e in zip(hours, errs)), file=sys.stderr)
    return {"hours": hours, "error": errs}


def year_figure(path: Path = IMAGES / YEAR_PICTURE) -> dict:
    """A typical year of hourly luminance: the dome under each hour's Perez sky (day × hour).

    NREL's TMY3 for Greensboro, NC (``723170TYA.CSV``, shipped with pvlib) through
    ``daylight.weather.read_weather``; the dome's sky-patch space (``_fixtures.dome``, cached)
    relit exactly by daylight coefficients (``daylight.annual.weather_weights``, luminance
    units) and reduced to the mean luminance of the whole image per hour
    (``daylight.annual.hourly_statistics``). Left: the heat map (days down, local standard time
    across); right: the daily sum against the file's global horizontal irradiance.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    import pvlib
    from rendspace_photo._fixtures.dome import patch_space, render_dome

    from rendspace_photo.bench.dome import DOME_SIZE
    from rendspace_photo.daylight.annual import hourly_statistics, weather_weights
    from rendspace_photo.daylight.weather import read_weather

    weather = read_weather(Path(pvlib.__file__).parent / "data" / "723170TYA.CSV")
    w, h = DOME_SIZE
    space = patch_space(render_dome(width=w, height=h))
    ww = weather_weights(space, weather)
    st = hourly_statistics(space, ww.W, valid=ww.valid)
    days = weather.hours // 24
    grid = np.nan_to_num(st.mean[: days * 24]).reshape(days, 24)
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(9.0, 4.6),
                                  gridspec_kw={"width_ratios": [1.6, 1.0]})
    im = ax.imshow(grid, aspect="auto", origin="upper", cmap="inferno",
                   extent=(0, 24, days, 0), interpolation="nearest")
    ax.set_xlabel("hour (local standard time)")
    ax.set_ylabel("day of the year")
    ax.set_xticks(range(0, 25, 3))
    fig.colorbar(im, ax=ax, label="mean image luminance (dome units × cd/m²)")
    ax.set_title(f"{weather.location.strip(chr(34)).title()}: {int(ww.valid.sum())} daylight "
                 "hours, Perez skies", fontsize=9)
    ghi = weather.global_horizontal[: days * 24].reshape(days, 24).sum(axis=1)
    daily = grid.sum(axis=1)
    ax2.scatter(ghi / 1000, daily, s=4, alpha=0.6)
    ax2.set_xlabel("daily global horizontal irradiation (kWh/m²)")
    ax2.set_ylabel("daily sum of the hourly mean luminance")
    corr = float(np.corrcoef(ghi, daily)[0, 1])
    ax2.set_title(f"per day, against the weather file (r = {corr:.3f})", fontsize=9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100, bbox_inches="tight")
    plt.close(fig)
    print(f"wrote {path.relative_to(DOCS.parent)}; {int(ww.valid.sum())} daylight hours, "
          f"daily correlation with GHI {corr:.3f}", file=sys.stderr)
    return {"daylight_hours": int(ww.valid.sum()), "correlation": corr,
            "peak": float(np.nanmax(st.mean))}


# --- (a3) ingest: alignment and bracket merge -----------------------------------------------
def ingest_figure(path: Path = IMAGES / INGEST_PICTURE) -> dict:
    """Alignment and bracket merge of synthetic DNGs, through the real ingest pipeline.

    Top: the room at 256×192 with a known albedo texture, the ``fill`` frame moved by 0.6° and
    (1.35, −0.8) px against the ``ambient`` frame (the default reference: it lights most of the
    frame); the lighting-robust images the aligner compares, and their difference before and
    after the estimated warp. Bottom: ``key`` shot at 1/250, 1/60 and 1/15 s (the longest clips),
    and the relative error of the merged radiance (channel mean) where the longest one clipped.
    """
    import tempfile

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    from rendspace_photo._fixtures import render_room
    from rendspace_photo._fixtures.dng import write_dng
    from rendspace_photo._fixtures.motion import (albedo_texture, corner_error_px, euclidean_matrix,
                                           moved_pair)

    from rendspace_photo.display import to_display
    from rendspace_photo.ingest import ingest, plan_from_args
    from rendspace_photo.ingest.align import apply_alignment, estimate_alignment, \
        lighting_robust_image

    room = render_room(width=256, height=192)
    frames = dict(zip(room.names, room.images))
    k = 0.5 / max(float(f.max()) for f in frames.values())
    tex = albedo_texture((192, 256), seed=1)
    truth_m = euclidean_matrix(angle_deg=0.6, shift=(1.35, -0.8), centre=(112, 80))
    pair = moved_pair(frames["ambient"] * 4 * k, frames["fill"] * k, truth_m, texture=tex)
    key = moved_pair(frames["ambient"] * 4 * k, frames["key"] * 3 * k, np.eye(3), texture=tex)
    rng = np.random.default_rng(7)
    times = (1 / 250, 1 / 60, 1 / 15)
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        write_dng(d / "amb.dng", pair.reference, time=1 / 30, rng=rng)
        write_dng(d / "fill.dng", pair.moving, time=1 / 60, rng=rng)
        args = [f"ambient={d / 'amb.dng'}", f"fill={d / 'fill.dng'}"]
        for j, t in enumerate(times):
            write_dng(d / f"key{j}.dng", key.moving, time=t, rng=rng)
            args.append(f"key={d / f'key{j}.dng'}")
        space, rep = ingest(plan_from_args(args, align="auto"))
        singles, _ = ingest(plan_from_args([f"k{j}={d / f'key{j}.dng'}" for j in range(3)]))
    amb, fill, merged = (space.images[space.names.index(n)] for n in ("ambient", "fill", "key"))
    al = rep["lights"][space.names.index("fill")]["alignment"]
    err_px = corner_error_px(np.asarray(al["matrix"]), truth_m, space.shape)
    # Robust images before and after (the pipeline warped 'fill'; redo it on the raw frame).
    raw_fill = pair.moving * (1 / 30) / (1 / 60)
    r_ref, ok_ref = lighting_robust_image(amb)
    r_mov, _ = lighting_robust_image(raw_fill)
    est = estimate_alignment(amb, raw_fill, model="auto")
    warped, valid = apply_alignment(raw_fill, est)
    r_aft, _ = lighting_robust_image(warped)
    # Merge error: the space unit is full scale at the reference exposure (ambient, 1/30 s);
    # the DNG radiance unit is full scale at 1/60 s. Relative error of the luminance-like mean.
    truth_key = key.moving * (1 / 30) / (1 / 60)
    clipped = key.moving.max(axis=2) * 4 > 0.9
    rel = np.abs(merged.mean(axis=2) - truth_key.mean(axis=2)) / np.maximum(
        truth_key.mean(axis=2), 1e-3)
    med_clip = float(np.median(rel[clipped]))
    exp_ev = -float(np.log2(np.percentile(merged, 99.5)))

    def show(ax, img, title, *, ev=exp_ev):
        enc, _ = to_display(np.ascontiguousarray(img, np.float32), colour_space="linear-srgb",
                            exposure=ev)
        ax.imshow(enc, interpolation="nearest")
        ax.set_title(title, fontsize=8)
        ax.axis("off")

    def grey(ax, img, title, vmax):
        ax.imshow(img, cmap="magma", vmin=0, vmax=vmax, interpolation="nearest")
        ax.set_title(title, fontsize=8)
        ax.axis("off")

    fig, axes = plt.subplots(2, 4, figsize=(13, 5.4))
    show(axes[0, 0], amb, "reference: ambient (broadest light)")
    show(axes[0, 1], raw_fill, "fill, moved 0.6° and (1.35, −0.8) px")
    vmax = float(np.percentile(np.abs(r_ref - r_mov)[ok_ref], 99))
    grey(axes[0, 2], np.where(ok_ref, np.abs(r_ref - r_mov), 0),
         "|robust ref − robust fill| before", vmax)
    grey(axes[0, 3], np.where(ok_ref & valid, np.abs(r_ref - r_aft), 0),
         f"after alignment (corner error {err_px:.3f} px)", vmax)
    for j, t in enumerate(times):
        show(axes[1, j], singles.images[j], f"key at 1/{round(1 / t)} s (own exposure)",
             ev=exp_ev + np.log2(t / times[0]))
    grey(axes[1, 3], np.where(clipped, rel, 0),
         f"merged: |error| in the clipped area, median {100 * med_clip:.2f}%", 0.05)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    print(f"wrote {path.relative_to(DOCS.parent)}; alignment corner error {err_px:.3f} px, "
          f"merge median error {100 * med_clip:.2f}% where 1/15 s clipped", file=sys.stderr)
    return {"alignment_corner_error_px": err_px, "merge_median_error_clipped": med_clip}


# --- (b) bench figure -----------------------------------------------------------------------
def _groups(rows):
    """Relight rows of a method (a throughput and an error), grouped by (storage, case) in
    bench order; the read bounds (no error) and the first-relight timings (no throughput)
    are left out."""
    groups: dict = {}
    for r in rows:
        if r.get("bench") != "relight" or r.get("gb_per_s") is None \
                or r.get("max_rel_error") is None:
            continue
        groups.setdefault((r["storage"], r["case"]), []).append(r)
    return groups


def bench_figure(result: dict, path: Path) -> None:
    """Throughput per method with the read bound, and max relative error, per (storage, case)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    rows = result["rows"]
    groups = _groups(rows)
    methods = list(dict.fromkeys(r["method"] for g in groups.values() for r in g))
    cmap = plt.get_cmap("tab20")
    colour = {m: cmap(i % 20) for i, m in enumerate(methods)}
    storage_colour = {"float32": "black", "half": "tab:red"}

    width = 0.8
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(15, 10), sharex=True)
    xticks, xlabels = [], []
    x0 = 0.0
    bound_labelled = set()
    for (storage, case), g in groups.items():
        k = len(g)
        bw = width / k
        xs = x0 + (np.arange(k) - (k - 1) / 2) * bw
        for x, r in zip(xs, g):
            ax1.bar(x, r["gb_per_s"], bw * 0.9, color=colour[r["method"]])
            if r.get("max_rel_error") is not None:
                ax2.bar(x, r["max_rel_error"], bw * 0.9, color=colour[r["method"]])
            if r.get("error_vs_float32_source") is not None:
                ax2.plot(x, r["error_vs_float32_source"], marker="v", color="tab:red",
                         markersize=7, linestyle="none")
        # the read bound of this group, recovered from any row: bound GB/s = GB/s / fraction
        r0 = g[0]
        bound = r0["gb_per_s"] / r0["fraction_of_bound"]
        lab = f"read bound ({storage})"
        ax1.hlines(bound, x0 - width / 2 - 0.05, x0 + width / 2 + 0.05,
                   colors=storage_colour.get(storage, "grey"), linestyles="--", linewidth=1.5,
                   label=lab if lab not in bound_labelled else None)
        bound_labelled.add(lab)
        xticks.append(x0)
        xlabels.append(f"{case}\n{storage}")
        x0 += 1.0

    cfg = result["config"]
    ax1.set_yscale("log")
    ax1.set_ylabel("throughput of basis bytes read [GB/s]")
    ax1.set_title(f"rendspace bench: relight, {cfg['lights']} lights × {cfg['megapixels']:g} MP, "
                  f"best of {cfg['repeats']} ({result['machine'].get('cpus')} CPUs)")
    ax1.grid(axis="y", which="both", alpha=0.3)
    handles = [plt.Rectangle((0, 0), 1, 1, color=colour[m]) for m in methods]
    leg1 = ax1.legend(handles, methods, fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0),
                      title="method")
    ax1.add_artist(leg1)
    ax1.legend(fontsize=8, loc="lower left", bbox_to_anchor=(1.01, 0.0))

    n = cfg["lights"]
    ax2.axhline(n * 2.0 ** -24, color="grey", linestyle=":", linewidth=1.2,
                label=f"N·2⁻²⁴ (N = {n}; the many-light rows' N is in their name)")
    ax2.axhline(2.0 ** -11, color="tab:red", linestyle=":", linewidth=1.2,
                label="2⁻¹¹ (half rounding)")
    ax2.plot([], [], marker="v", color="tab:red", linestyle="none",
             label="half: error vs float32 source")
    ax2.set_yscale("log")
    ax2.set_ylabel("max |out − ref| / max |ref|")
    ax2.grid(axis="y", which="both", alpha=0.3)
    ax2.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax2.set_xticks(xticks)
    ax2.set_xticklabels(xlabels, fontsize=8, rotation=35, ha="right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    print(f"wrote {path.relative_to(DOCS.parent)}", file=sys.stderr)


# --- (c) bench table ------------------------------------------------------------------------
def compress_figure(result: dict, path: Path) -> bool:
    """Compressed basis: relit error against time per case, the full basis beside it.

    Left: open + relight (what ``rendspace relight`` does); right: the product alone in memory.
    Returns False (nothing written) when the result has no ``compress`` rows.
    """
    rows = [r for r in result["rows"] if r["bench"] == "compress" and "rel_error" in r]
    if not rows:
        return False
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.6))
    cases = list(dict.fromkeys(r["case"] for r in rows))
    cmap = plt.get_cmap("tab10")
    for ax, key, title in ((axes[0], "seconds", "open the file + relight"),
                           (axes[1], "compute_s", "the product alone (in memory)")):
        for i, case in enumerate(cases):
            g = [r for r in rows if r["case"] == case]
            full = next(r for r in g if r["method"] == "full basis")
            comp = [r for r in g if r["method"] != "full basis" and "rank" in r["method"]]
            xs = [1e3 * r[key] for r in comp]
            ys = [max(r["rel_error"], 1e-8) for r in comp]
            ax.plot(xs, ys, "o-", color=cmap(i), label=f"{case}, compressed")
            for r, x, y in zip(comp, xs, ys):
                ax.annotate(f"k={r['rank']}" + (" (refused)" if r.get("refused") else ""),
                            (x, y), textcoords="offset points", xytext=(4, 4), fontsize=7)
            ax.axvline(1e3 * full[key], color=cmap(i), ls="--",
                       label=f"{case}, full basis ({full['rank']} lights)")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("time [ms]")
        ax.set_ylabel("relative error of the relit image (worst look)")
        ax.set_title(title)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    _shrink_png(path)
    return True


def _f(v, spec: str) -> str:
    return "—" if v is None else format(v, spec)


def _notes(rows) -> list[str]:
    notes = list(dict.fromkeys(r["note"] for r in rows if r.get("note")))
    if not notes:
        return []
    return [""] + [f"Note: {n}." if not n.endswith(".") else f"Note: {n}" for n in notes]


def fit_table(rows) -> list[str]:
    """Markdown lines of the ``fit`` rows (their columns differ from the relight rows')."""
    out = ["| case | method | seconds [s] | speed-up | max rel error (weights vs reference) "
           "| residual rel. diff | relative residual | error vs true weights |",
           "|---|---|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        out.append(
            f"| {r['case']} | {r['method']} | {_f(r.get('seconds'), '.3g')} "
            f"| {_f(r.get('speedup'), '.3g')}{'×' if r.get('speedup') is not None else ''} "
            f"| {_f(r.get('max_rel_error'), '.2e')} | {_f(r.get('residual_rel_diff'), '.1e')} "
            f"| {_f(r.get('relative_residual'), '.4g')} "
            f"| {_f(r.get('weight_error_vs_true'), '.2e')} |")
    summaries = list(dict.fromkeys(r["note"] for r in rows if r.get("note")))
    if summaries:
        out += ["", "Summary:", ""] + [f"- {n}" for n in summaries]
    return out


#: Keys of a row that are not table columns (the row's place, its prose, or structures).
_NOT_COLUMNS = {"bench", "case", "method", "note", "storage"}


def _cell(v) -> str:
    if v is None:
        return "—"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return format(v, ".0f") if 1e3 <= abs(v) < 1e7 else format(v, ".3g")
    return str(v).replace("|", "/")


def entry_table(rows) -> list[str]:
    """Markdown lines of one bench entry's rows: case, storage (when any row has one), method,
    then every scalar key the rows carry, in the order the rows first name them."""
    cols: list[str] = []
    for r in rows:
        for k, v in r.items():
            if k not in _NOT_COLUMNS and k not in cols and (
                    v is None or isinstance(v, (int, float, str, bool))):
                cols.append(k)
    has_storage = any(r.get("storage") for r in rows)
    head = ["case"] + (["storage"] if has_storage else []) + ["method"] + cols
    out = ["| " + " | ".join(head) + " |",
           "|" + "---|" * (len(head) - len(cols)) + "---:|" * len(cols)]
    for r in rows:
        cells = [_cell(r.get("case")), *([_cell(r.get("storage"))] if has_storage else []),
                 _cell(r.get("method")), *(_cell(r.get(k)) for k in cols)]
        out.append("| " + " | ".join(cells) + " |")
    return out + _notes(rows)


def bench_table(result: dict, *, source: str) -> str:
    """Markdown tables of a bench result: the relight rows, the fit rows, then one table per
    other entry in the order they ran, with the configuration and the machine."""
    cfg, mach = result["config"], result["machine"]
    by_entry: dict = {}
    for r in result["rows"]:
        by_entry.setdefault(r.get("bench"), []).append(r)
    rows = by_entry.pop("relight", [])
    fit_rows = by_entry.pop("fit", [])
    out = [f"Source: {source}.", "",
           f"Configuration: {cfg['lights']} lights × {cfg['megapixels']:g} MP, best of "
           f"{cfg['repeats']} runs after one warm-up, quick={cfg['quick']}, seed {cfg['seed']}.",
           "",
           "| case | storage | method | seconds [s] | GB/s | fraction of bound | max rel error "
           "| vs float32 source |",
           "|---|---|---|---:|---:|---:|---:|---:|"]
    for r in rows:
        out.append(
            f"| {r['case']} | {r.get('storage', '')} | {r['method']} "
            f"| {_f(r.get('seconds'), '.3g')} "
            f"| {_f(r.get('gb_per_s'), '.3g')} | {_f(r.get('fraction_of_bound'), '.2g')} "
            f"| {_f(r.get('max_rel_error'), '.2e')} "
            f"| {_f(r.get('error_vs_float32_source'), '.2e')} |")
    out += _notes(rows)
    if fit_rows:
        out += ["", f"Fit rows (`bench fit`; the image size is in the case name, {cfg['lights']} "
                "lights; float32 basis; the references on the full float64 design):", ""]
        out += fit_table(fit_rows)
    for name, entry_rows in by_entry.items():
        out += ["", f"`bench {name}` rows:", ""] + entry_table(entry_rows)
    warnings = result.get("warnings") or {}
    if any(warnings.values()):
        out += ["", "Warnings the runs raised (per entry, distinct messages):", ""]
        for name, msgs in warnings.items():
            out += [f"- `{name}`: " + "; ".join(str(m) for m in msgs)] if msgs else []
    out += ["", "Machine (from the bench result):", ""]
    for key in ("python", "numpy", "numba", "cpus", "numba_threads", "processor",
                "OPENBLAS_CORETYPE"):
        if key in mach:
            out.append(f"- {key}: {mach[key] if mach[key] not in ('', None) else '—'}")
    for b in mach.get("blas", []) or []:
        out.append("- thread pool: " + ", ".join(f"{k} {v}" for k, v in b.items()
                                                 if v is not None))
    if mach.get("cpu_model"):
        out.append(f"- CPU model (/proc/cpuinfo): {mach['cpu_model']}")
    return "\n".join(out) + "\n"


def insert_table(table: str, path: Path = BENCH_MD) -> None:
    text = path.read_text(encoding="utf-8")
    if START not in text or END not in text or text.index(START) > text.index(END):
        raise SystemExit(f"error: {path} lacks the markers {START} … {END}")
    head, rest = text.split(START, 1)
    _, tail = rest.split(END, 1)
    path.write_text(f"{head}{START}\n{table}{END}{tail}", encoding="utf-8")
    print(f"updated {path.relative_to(DOCS.parent)}", file=sys.stderr)


def _cpu_model() -> str | None:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or None


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--bench-json", metavar="FILE",
                    help="a result of 'rendspace bench --json' (default: run the bench here)")
    ap.add_argument("--quick", action="store_true",
                    help="run the quick bench (ignored with --bench-json)")
    ap.add_argument("--skip-demo", action="store_true",
                    help="keep the demo pictures and the fit figure as they are")
    ap.add_argument("--figures-only", action="store_true",
                    help="only the demo pictures and the fit figure (no bench, no tables)")
    ap.add_argument("--bench-only", action="store_true",
                    help="only the bench figures and tables (no demo, daylight or ingest "
                         "pictures)")
    args = ap.parse_args(argv)

    if not args.bench_only:
        if not args.skip_demo:
            demo_pictures()
        dome_figure()
        sky_figure()
        day_figure()
        year_figure()
        ingest_figure()
    if args.figures_only:
        return 0

    if args.bench_json:
        result = json.loads(Path(args.bench_json).read_text(encoding="utf-8"))
        # a result this script saved says how it was made; one from 'rendspace bench --json' not
        source = result.get("source") or \
            f"`rendspace bench --json` result `{Path(args.bench_json).name}`"
    else:
        from rendspace_photo.bench import run_bench

        print("running the bench (quick)…" if args.quick else "running the full bench…",
              file=sys.stderr)
        result = run_bench(quick=args.quick, progress=lambda m: print(m, file=sys.stderr))
        result["machine"]["cpu_model"] = _cpu_model()
        day = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d")
        source = (f"`rendspace_photo.bench.run_bench(quick={args.quick})` run by "
                  f"`docs/make_figures.py` on {day} (UTC)")
    result["source"] = source
    IMAGES.mkdir(parents=True, exist_ok=True)
    (IMAGES / "bench_relight.json").write_text(json.dumps(result, indent=1) + "\n",
                                               encoding="utf-8")
    bench_figure(result, IMAGES / "bench_relight.png")
    compress_figure(result, IMAGES / "bench_compress.png")
    table = bench_table(result, source=source)
    TABLE_MD.write_text("<!-- written by docs/make_figures.py; do not edit -->\n\n" + table,
                        encoding="utf-8")
    print(f"wrote {TABLE_MD.relative_to(DOCS.parent)}", file=sys.stderr)
    insert_table(table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
