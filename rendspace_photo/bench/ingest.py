"""Ingest benchmark: time per frame by stage against rawpy's own decode, and accuracy vs truth.

The captures are synthetic DNGs (``rendspace_photo._fixtures.dng``) of a textured scene lit by a few
lights, each at its own shutter/aperture/ISO, with shot and read noise; one light is bracketed
(three exposures two stops apart, the longest clipping its highlights) and one frame is an
ambient to subtract. ``error_vs_truth`` is the median relative error of the ingested basis
against the known radiance on well-exposed pixels (noise-limited); for the bracket it is taken
over the pixels the longest exposure clipped.

Baselines a user would write: LibRaw's linear decode alone (``rawpy.postprocess`` with gamma 1,
16 bits, fixed multipliers — the floor any RAW ingest pays) and rawpy's default postprocess.
"""
from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import numpy as np

from ..space import RenderingSpace
from . import BenchConfig, best_time, register

__all__ = ["bench_ingest", "textured_scene"]


def textured_scene(rng, height: int, width: int, n_lights: int) -> np.ndarray:
    """(n_lights, H, W, 3) linear radiance: one albedo texture lit by smooth light falloffs."""
    import cv2

    tex = cv2.GaussianBlur(rng.uniform(0.2, 1.0, (height, width, 3)).astype(np.float32),
                           (0, 0), 1.5)
    yy, xx = np.mgrid[0:height, 0:width].astype(np.float32)
    out = []
    for _ in range(n_lights):
        cy, cx = rng.uniform(0, height), rng.uniform(0, width)
        r2 = ((yy - cy) ** 2 + (xx - cx) ** 2) / (0.5 * max(height, width)) ** 2
        tint = rng.uniform(0.6, 1.0, 3).astype(np.float32)
        out.append(tex * (0.4 / (1 + 3 * r2))[..., None] * tint)
    return np.stack(out)


def _median_rel(got, truth, ok):
    return float(np.median(np.abs(got[ok] - truth[ok]) / truth[ok]))


@register("ingest")
def bench_ingest(cfg: BenchConfig, say) -> list[dict]:
    import rawpy

    from rendspace_photo._fixtures.dng import write_dng

    from ..ingest import ingest, ingest_to_file, plan_from_args
    from ..ingest.raw import raw_white_balance

    rng = np.random.default_rng(cfg.seed + 11)
    mp = min(cfg.megapixels, 2.0)
    width = int(np.sqrt(mp * 1e6 * 4 / 3)) // 2 * 2
    height = int(width * 3 / 4) // 2 * 2
    n = 3 if cfg.quick else 4
    rad = textured_scene(rng, height, width, n)
    settings = [(1 / 60, 8.0, 100), (1 / 30, 5.6, 200), (1 / 125, 8.0, 400), (1 / 15, 11.0, 100)]
    rows: list[dict] = []
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        args = []
        for i in range(n):
            t, f, iso = settings[i]
            write_dng(d / f"l{i}.dng", rad[i], time=t, f_number=f, iso=iso, rng=rng)
            args.append(f"l{i}={d / f'l{i}.dng'}")
        amb = 0.05 * rad[0]               # what is there with the key off, in every key frame
        write_dng(d / "amb.dng", amb, time=1 / 8, f_number=8, iso=100, rng=rng)
        bracket = 6.0 * rad[1]            # clips at 1/15 s, not at 1/250 s
        for j, t in enumerate((1 / 250, 1 / 60, 1 / 15)):
            write_dng(d / f"b{j}.dng", bracket + amb, time=t, f_number=8, iso=100, rng=rng)
        files = [d / f"l{i}.dng" for i in range(n)]
        wb = raw_white_balance(files[0])
        say(f"  ingest: {n} frames × {width * height / 1e6:.2f} MP")

        def libraw_decode():
            for p in files:
                with rawpy.imread(str(p)) as raw:
                    raw.postprocess(gamma=(1, 1), no_auto_bright=True, output_bps=16,
                                    user_wb=[float(wb[0]), 1.0, float(wb[2]), 1.0],
                                    adjust_maximum_thr=0.0, user_flip=0)

        def libraw_default():
            for p in files:
                with rawpy.imread(str(p)) as raw:
                    raw.postprocess()

        reps = max(1, cfg.repeats // 2)
        t_dec = best_time(libraw_decode, reps) / n
        t_def = best_time(libraw_default, reps) / n
        stages = {}
        best = float("inf")
        space: RenderingSpace | None = None
        for _ in range(reps + 1):         # what `rendspace ingest` runs: straight to the file
            t0 = time.perf_counter()
            space, rep = ingest_to_file(plan_from_args(args, align="off"), d / "space.exr",
                                        force=True)
            total = time.perf_counter() - t0
            if total < best:
                best, stages = total, {k: v for k, v in rep["seconds"].items()}
        truth_ok = rad.max(axis=3) > 0.02
        assert space is not None           # reps + 1 ≥ 1 runs
        err = max(_median_rel(space.images[i], rad[i], truth_ok[i]) for i in range(n))
        per = best / n
        rows.append({"bench": "ingest", "case": f"{n} RAW × {width * height / 1e6:.2f} MP",
                     "storage": "uint16", "method": "LibRaw linear decode (rawpy)",
                     "seconds": t_dec, "max_rel_error": None})
        rows.append({"bench": "ingest", "case": f"{n} RAW × {width * height / 1e6:.2f} MP",
                     "storage": "uint8", "method": "rawpy default postprocess",
                     "seconds": t_def, "max_rel_error": None})
        rows.append({"bench": "ingest", "case": f"{n} RAW × {width * height / 1e6:.2f} MP",
                     "storage": "half", "method": "rendspace ingest (to the file)",
                     "seconds": per, "max_rel_error": None, "error_vs_truth": err,
                     "ratio_to_decode": per / t_dec,
                     "stages_per_frame": {k: v / n for k, v in stages.items()},
                     "note": f"ingest: {per:.3f} s per RAW frame = {per / t_dec:.2f}× LibRaw's "
                             f"linear decode ({t_dec:.3f} s; target ≤ 1.3×); by stage "
                             + ", ".join(f"{k} {v / n:.3f}" for k, v in stages.items() if v > 1e-4)
                             + f" s; median error vs truth {100 * err:.2f}% (shot noise)"})
        # Half-size preview against full size.
        t0 = time.perf_counter()
        half, _ = ingest(plan_from_args(args, align="off", half_size=True))
        t_half = (time.perf_counter() - t0) / n
        binned = rad.reshape(n, height // 2, 2, width // 2, 2, 3).mean(axis=(2, 4))
        ok_h = binned.max(axis=3) > 0.02
        err_h = max(_median_rel(half.images[i], binned[i], ok_h[i]) for i in range(n))
        rows.append({"bench": "ingest", "case": "half-size preview", "storage": "half",
                     "method": "rendspace ingest --half-size", "seconds": t_half,
                     "max_rel_error": None, "error_vs_truth": err_h,
                     "note": f"half-size ingest: {t_half:.3f} s per frame ({t_half / per:.2f}× "
                             f"the full ingest's time), median error {100 * err_h:.2f}% vs the "
                             f"2×2-binned truth (full size: {100 * err:.2f}%)"})
        # A bracket with clipped highlights, and an ambient to subtract.
        bargs = [f"key={d / f'b{j}.dng'}" for j in range(3)] + [f"amb={d / 'amb.dng'}"]
        t0 = time.perf_counter()
        bsp, brep = ingest(plan_from_args(bargs, ambient=["amb"], align="off",
                                          subtract_ambient=True))
        t_b = time.perf_counter() - t0
        clipped = (bracket + amb).max(axis=2) * (1 / 15) / (1 / 60) > 0.9  # clipped at 1/15 s
        # The space's unit is full scale at the reference (first, 1/250 s) exposure; the DNG
        # model's radiance unit is full scale at 1/60 s. Subtracting the ambient leaves the key.
        truth_b = bracket * (60 / 250)
        okb = clipped & (truth_b.max(axis=2) > 0.02)
        err_b = _median_rel(bsp.images[0], truth_b, okb)
        rows.append({"bench": "ingest", "case": "3-shot bracket + ambient", "storage": "half",
                     "method": "rendspace merge + subtract", "seconds": t_b,
                     "max_rel_error": None, "error_vs_truth": err_b,
                     "merge_seconds": brep["seconds"]["merge"],
                     "note": f"bracket merge: median error {100 * err_b:.2f}% over the "
                             f"{100 * okb.mean():.0f}% of pixels the longest exposure clipped "
                             f"(target 2%); merge {brep['seconds']['merge']:.3f} s"})
        rows.extend(_exr_rows(d, rad, reps))
    say(rows[2]["note"])
    say(rows[-1]["note"])
    return rows


def _exr_rows(d: Path, rad: np.ndarray, reps: int) -> list[dict]:
    """Linear float EXR frames: OpenImageIO's read alone against the streamed ingest, whose
    traced peak memory is measured under a budget of the frames decoding holds plus a quarter
    of the set."""
    from rendspace_photo.io.oiio_files import oiio

    from ..budget import memory_limit
    from ..ingest import ingest_to_file, plan_from_args
    from ..ingest.pipeline import FRAMES_HELD
    from . import traced_peak

    io_ = oiio()
    k, H, W, _ = rad.shape
    n = 4 * k                            # enough frames for a budget well below the set
    files = []
    for i in range(n):
        p = d / f"e{i}.exr"
        spec = io_.ImageSpec(W, H, 3, io_.FLOAT)
        out = io_.ImageOutput.create(str(p))
        out.open(str(p), spec)
        out.write_image(np.ascontiguousarray(rad[i % k] * (1 + 0.1 * i), np.float32))
        out.close()
        files.append(p)

    def oiio_read():
        for p in files:
            inp = io_.ImageInput.open(str(p))
            inp.read_image(io_.FLOAT)
            inp.close()

    from .stream_read import timed

    t_read, c_read = _best_of(oiio_read, reps)
    t_read, c_read = t_read / n, c_read / n
    args = [f"e{i}={p}" for i, p in enumerate(files)]
    frame = H * W * 12
    budget = max(2 << 20, FRAMES_HELD["decode"] * frame + n * frame // 4)
    best, stages, peak, cpu = float("inf"), {}, 0.0, 0.0
    for _ in range(reps + 1):
        with memory_limit(budget):
            ((_, rep), pk), total, c = timed(lambda: traced_peak(lambda: ingest_to_file(
                plan_from_args(args, align="off"), d / "e-space.exr", force=True)))
        if total < best:
            best, stages, peak, cpu = total, rep["seconds"], pk, c
    # the write's floor: OpenEXR compressing the same space (PIZ, half) with nothing else
    inp = io_.ImageInput.open(str(d / "e-space.exr"))
    spec = inp.spec()
    pixels = inp.read_image(0, 0, 0, spec.nchannels, io_.HALF)
    inp.close()

    def piz_write():
        out = io_.ImageOutput.create(str(d / "w.exr"))
        out.open(str(d / "w.exr"), spec)
        out.write_image(pixels)
        out.close()

    t_write, c_write = _best_of(piz_write, reps)
    t_write, c_write = t_write / n, c_write / n
    per, cpu = best / n, cpu / n
    case = f"{n} float EXR × {H * W / 1e6:.2f} MP"
    load = os.getloadavg()[0]
    return [{"bench": "ingest", "case": case, "storage": "float",
             "method": "OpenImageIO read_image alone", "seconds": t_read,
             "cpu_seconds": c_read, "max_rel_error": None, "load_average": load},
            {"bench": "ingest", "case": case, "storage": "half",
             "method": "OpenImageIO PIZ write of the space alone", "seconds": t_write,
             "cpu_seconds": c_write, "max_rel_error": None, "load_average": load},
            {"bench": "ingest", "case": case, "storage": "half",
             "method": "rendspace ingest (to the file, a budget below the set)",
             "seconds": per, "cpu_seconds": cpu, "max_rel_error": None,
             "ratio_to_decode": per / t_read, "cpu_ratio_to_decode": cpu / c_read,
             "ratio_to_decode_plus_write": per / (t_read + t_write), "load_average": load,
             "peak_mb": peak, "budget_mb": budget / 1e6,
             "stages_per_frame": {k: v / n for k, v in stages.items()},
             "note": f"EXR ingest: {per:.3f} s per frame = {per / t_read:.2f}× OpenImageIO's "
                     f"read alone ({t_read:.3f} s; target ≤ 1.3×), "
                     f"{per / (t_read + t_write):.2f}× the read and the PIZ write of the space "
                     f"alone ({t_write:.3f} s); traced peak {peak:.1f} MB "
                     f"in a {budget / 1e6:.1f} MB budget (the frames: {n * H * W * 12 / 1e6:.1f} "
                     "MB); by stage " + ", ".join(f"{k} {v / n:.3f}" for k, v in stages.items()
                                                  if v > 1e-4) + " s"}]


def _best_of(fn, reps: int) -> tuple[float, float]:
    """(wall, cpu) seconds of the fastest of ``reps`` calls of ``fn`` after one warm-up."""
    from .stream_read import timed

    fn()
    runs = [timed(fn)[1:] for _ in range(max(1, reps))]
    return min(runs)
