"""Day animation: ``render_day`` against writing the same frames from memory, and the 0.1.0 path.

A space of sun captures (``max(lights, 9)`` smooth random images at Fibonacci directions, the
bench's size) is animated over ``frames`` instants of a midsummer day in Paris, PNG frames and
an MP4, by:

* ``render_day`` — the library call behind ``rendspace daylight --frames``;
* ``from memory, parallel`` — the same 8-bit codes, computed beforehand and held in memory,
  written by the same encoders (OpenImageIO PNG, H.264 through FFmpeg) with the same thread
  pool: the floor the animation is measured against (``ratio_to_memory``);
* ``from memory, sequential`` — the same, one file after the other;
* ``from memory, OpenCV mp4v`` — the parallel floor with the video written by OpenCV's
  ``cv2.VideoWriter`` (MPEG-4 Part 2, the writer before issue 15): what H.264 costs;
* ``0.1.0 path`` — what the command did before: per frame ``to_display`` (float64 through
  colour-science) for the PNG and again for the video, written one after the other.

Each row is one run (a run writes every frame; timings under load vary by tens of percent).
"""
from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from . import BenchConfig, register

__all__ = ["bench_animation", "sun_capture_basis"]


def sun_capture_basis(cfg: BenchConfig):
    """A :class:`RenderingSpace` of ``max(cfg.lights, 9)`` sun captures of ``cfg`` size (each
    side rounded down to even)."""
    from dataclasses import replace

    from ..daylight.patches import fibonacci_hemisphere
    from ..space import LightInfo, RenderingSpace
    from .relight import make_basis

    n = max(cfg.lights, 9)
    B = make_basis(replace(cfg, lights=n))
    # even sides, as 4:2:0 video needs (4 MP is 2309 × 1732): the rows time the encoders, not
    # write_video's padding of an odd column (and its warning)
    B = np.ascontiguousarray(B[:, :B.shape[1] - B.shape[1] % 2, :B.shape[2] - B.shape[2] % 2])
    caps = fibonacci_hemisphere(n)
    return RenderingSpace(B, [f"sun{i}" for i in range(n)],
                          lights=[LightInfo(kind="sun", direction=tuple(c)) for c in caps])


def _timed(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def _opencv_mp4v(path, codes, *, fps: float) -> None:
    """The video as OpenCV writes it (MPEG-4 Part 2): the alternative to H.264."""
    import cv2

    H, W = codes[0].shape[:2]
    video = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"mp4v"), float(fps), (W, H))
    try:
        for c in codes:
            video.write(cv2.cvtColor(c, cv2.COLOR_RGB2BGR))
    finally:
        video.release()


def _from_memory(codes, outdir: Path, *, fps: float, threads: int, video=None) -> None:
    """The same frames and video, already encoded as codes: the encoders' time only."""
    from concurrent.futures import ThreadPoolExecutor

    from ..io.images import write_codes
    from ..io.video import write_video

    with ThreadPoolExecutor(max_workers=threads) as pool, \
            ThreadPoolExecutor(max_workers=1) as vpool:
        vid = vpool.submit(video or write_video, outdir / "day.mp4", codes, fps=fps)
        list(pool.map(lambda i: write_codes(outdir / f"frame_{i:04d}.png", codes[i]),
                      range(len(codes))))
        vid.result()


def _sequential(codes, outdir: Path, *, fps: float) -> None:
    from ..io.images import write_codes
    from ..io.video import write_video

    for i, c in enumerate(codes):
        write_codes(outdir / f"frame_{i:04d}.png", c)
    write_video(outdir / "day.mp4", codes, fps=fps)


def _before(space, W, outdir: Path, *, fps: float) -> None:
    """The 0.1.0 command: to_display twice per frame, everything in one thread."""
    from ..daylight.animate import day_frames
    from ..display import to_display
    from ..io.images import write_codes
    from ..io.video import write_video

    def frames():
        for i, frame in enumerate(day_frames(space, W)):
            enc, _ = to_display(frame, colour_space=space.colour_space)
            write_codes(outdir / f"frame_{i:04d}.png", np.round(enc * 255).astype(np.uint8))
            enc, _ = to_display(frame, colour_space=space.colour_space)
            yield np.round(enc * 255).astype(np.uint8)

    write_video(outdir / "day.mp4", frames(), fps=fps)


@register("animation")
def bench_animation(cfg: BenchConfig, say) -> list[dict]:
    import os

    from ..daylight import Site
    from ..daylight.animate import day_frames, day_weights, plan_day, render_day
    from ..io.display_codes import display_codes

    space = sun_capture_basis(cfg)
    T = 4 if cfg.quick else 12
    plan = plan_day("2026-06-21T08:00:00+02:00", "2026-06-21T20:00:00+02:00", 720 / (T - 1),
                    site=Site(latitude=48.85, longitude=2.35))
    threads = os.cpu_count() or 1
    W, _ = day_weights(space, plan.directions)
    H, Wd = space.shape
    mp = H * Wd / 1e6
    case = f"{plan.frames} frames × {mp:.2g} MP"
    say(f"  animation: {space.n_lights} captures, {case}, PNG + MP4, {threads} writer threads")
    codes = [display_codes(f, colour_space=space.colour_space)[0].copy()
             for f in day_frames(space, W)]
    fps = 12.0
    times = {}
    with tempfile.TemporaryDirectory(prefix="rendspace-bench-") as tmp:
        def run(label, fn):
            d = Path(tmp) / label.replace(" ", "_").replace(",", "")
            d.mkdir()
            times[label] = _timed(lambda: fn(d))

        run("render_day", lambda d: render_day(space, plan, d / "day", threads=threads))
        run("from memory, parallel", lambda d: _from_memory(codes, d, fps=fps, threads=threads))
        run("from memory, sequential", lambda d: _sequential(codes, d, fps=fps))
        run("from memory, OpenCV mp4v", lambda d: _from_memory(codes, d, fps=fps,
                                                               threads=threads,
                                                               video=_opencv_mp4v))
        run("0.1.0 path", lambda d: _before(space, W, d, fps=fps))
    floor = times["from memory, parallel"]
    rows = []
    for label, t in times.items():
        rows.append({"bench": "animation", "case": case, "storage": "float32",
                     "method": label, "seconds": t, "max_rel_error": None,
                     "seconds_per_frame": t / plan.frames, "ratio_to_memory": t / floor,
                     "frames": plan.frames, "lights": space.n_lights, "threads": threads})
    r = times["render_day"]
    rows[0]["note"] = (f"day animation ({space.n_lights} captures, {case}, PNG + MP4): "
                       f"render_day {r / plan.frames:.3f} s/frame = {r / floor:.2f}× writing the "
                       f"same codes from memory ({threads} threads; with OpenCV's mp4v "
                       f"video instead of H.264 the floor is "
                       f"{times['from memory, OpenCV mp4v'] / floor:.2f}×), "
                       f"{times['0.1.0 path'] / r:.1f}× faster than the 0.1.0 path")
    return rows
