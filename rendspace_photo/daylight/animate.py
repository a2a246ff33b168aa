"""A day of daylight: many sun positions as one matrix product with the basis (paper §6.6).

For ``T`` frames the steering weights form a ``(T, N)`` matrix ``Ω`` and the frames are
``Ω · B`` with the basis viewed as ``(N, H·W·C)``, computed in groups within the memory budget
(:func:`rendspace_photo.daylight.frames.day_frames`, re-exported here), instead of ``T``
separate relights.

:func:`render_day` is the whole animation behind ``rendspace daylight --frames``: the time grid
and the sun positions (:func:`plan_day`), the weight matrix (:func:`day_weights`), the frames
(:func:`day_frames`), one display conversion per frame
(:func:`rendspace_photo.io.display_codes.display_codes`), and the frame files and the video
encoded and written by a pool of threads while the next frames are computed (OpenImageIO and
OpenCV release the GIL while they encode). The time is then the encoders' time (figures in
``docs/benchmarks.md``, ``bench animation``).
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from datetime import timedelta
from pathlib import Path

import numpy as np

from ..cluster import scheduled
from ..errors import InputError, param
from .frames import FRAME_BUDGET_BYTES, day_frames
from .relight import check_cloudiness, check_method, daylight_weights, sky_weights
from .skymatch import SKY_DEGREE

__all__ = ["steering_matrix", "day_frames", "FRAME_BUDGET_BYTES", "DayPlan", "DayResult",
           "plan_day", "day_weights", "render_day", "check_day_output", "FRAME_FORMATS",
           "MAX_FPS", "MAX_FRAMES", "VIDEO_NAME", "write_frames", "fixed_weights",
           "check_fps"]

#: Frame file formats of an animation (display-referred but ``exr``, which stays linear).
FRAME_FORMATS = ("png", "exr", "jpg", "tif")
#: Highest video frame rate.
MAX_FPS = 240.0
#: Most frames one animation makes.
MAX_FRAMES = 10000
#: The video's file name in the output directory.
VIDEO_NAME = "day.mp4"


def steering_matrix(space, directions, *, sky="clear", order=2, basis="sh", cloudiness=0.0,
                    method: str = "paper", degree: int = SKY_DEGREE,
                    sun_irradiance: float = 0.0, noise=None, report: dict | None = None):
    """``Ω`` (T, N) — every light's weight per frame — and the per-frame warnings.

    ``cloudiness`` is one value in [0, 1] or one per frame (T,): the weights are linear in it
    (paper §6.7, :func:`~.relight.daylight_weights`), so the overcast end, which does not depend
    on the sun, is computed once and blended in.

    ``method='sky'`` (``degree``, ``sun_irradiance``, ``noise``): sky-aware steering
    (:func:`~.relight.sky_weights`): the captured skies' expansion, the prior and the
    factorisation are computed once for all frames, each row the weights of that instant's sky
    (its own cloudiness), equal to :func:`~.relight.daylight_weights` ``(method='sky')`` per
    frame to rounding. ``'paper'``: eq. 11–12 of ``order`` per frame (``noise``: the rank by
    noise; ``sun_irradiance`` refused). ``noise`` is a number or ``'estimate'``, as for
    :func:`~.relight.daylight_weights`. ``report``, when given, receives the steering's design
    (``method`` and, for the sky method, its prior).
    """
    check_method(method)
    d = np.atleast_2d(np.asarray(directions, dtype=np.float64))
    if d.shape[0] == 0:
        raise InputError("no frames")
    c = np.asarray(cloudiness, dtype=object)
    if c.ndim == 0:
        c = np.full(d.shape[0], check_cloudiness(cloudiness))
    elif c.shape != (d.shape[0],):
        raise InputError(f"cloudiness must be one value or one per frame ({d.shape[0]}), "
                         f"got shape {c.shape}")
    else:
        c = np.array([check_cloudiness(v) for v in c])
    W = np.zeros((d.shape[0], space.n_lights))
    if method == "sky":
        sw = sky_weights(space, d, sky=sky, degree=degree, cloudiness=c,
                         sun_irradiance=sun_irradiance,
                         noise=None if noise == "estimate" else noise)
        W[:, list(sw.idx)] = sw.alpha
        if report is not None:
            report.update(sw.steering.to_json())
        return W, list(sw.warnings)
    if sun_irradiance:
        raise InputError("the sun's irradiance goes with method 'sky' (the paper's steering "
                         "normalises by the sky's L1 and has no sun disc)")
    notes = []
    index = {n: i for i, n in enumerate(space.names)}
    for t, s in enumerate(d):
        dw = daylight_weights(space, s, sky=sky, order=order, basis=basis, noise=noise)
        for name, w in dw.weights.items():
            W[t, index[name]] = w
        notes.append(dw.warnings)
        if report is not None and not report:
            report.update({"method": "paper"} | dw.design)
    if np.any(c > 0):
        ov = daylight_weights(space, d[0], sky=sky, order=order, basis=basis, cloudiness=1.0)
        W1 = np.zeros(space.n_lights)
        for name, w in ov.weights.items():
            W1[index[name]] = w
        W = (1.0 - c)[:, None] * W + c[:, None] * W1[None, :]
    return W, notes


@dataclass(frozen=True)
class DayPlan:
    """The instants of a day animation and where the sun is at each.

    Attributes
    ----------
    times : tuple of datetime
        Every requested instant, ``start, start + step, …`` up to ``end``.
    above : (len(times),) ndarray of bool
        Whether the sun is above the horizon (zenith < 90°) then; only those become frames.
    directions : (frames, 3) ndarray of float64
        Unit vectors towards the sun at the frames' instants (x east, y north, z up).
    """

    times: tuple
    above: np.ndarray
    directions: np.ndarray

    @property
    def frames(self) -> int:
        return int(self.directions.shape[0])

    @property
    def skipped(self) -> list[str]:
        """The instants left out, the sun below the horizon (ISO 8601)."""
        return [t.isoformat() for t, u in zip(self.times, self.above) if not u]

    def names(self, frame_format: str = "png") -> list[str]:
        """The file names written: ``frame_0000.<fmt>`` … and :data:`VIDEO_NAME`."""
        return [f"frame_{i:04d}.{frame_format}" for i in range(self.frames)] + [VIDEO_NAME]


def plan_day(start, end, step_minutes: float, *, site, max_frames: int = MAX_FRAMES) -> DayPlan:
    """The time grid of a day animation and the sun position (NREL SPA) at every instant.

    Parameters
    ----------
    start, end : str or datetime
        ISO 8601 instants with UTC offsets; ``end`` is included when the grid reaches it.
    step_minutes : float
        Time between frames [min], > 0.
    site : Site
    max_frames : int, optional
        Most instants accepted.

    Raises
    ------
    InputError
        ``end`` before ``start``, a step that is not a positive number, more than
        ``max_frames`` instants, or the sun below the horizon at every one of them.
    """
    from .sun import parse_time, sun_position

    t0, t1 = parse_time(start), parse_time(end)
    step = float(step_minutes)
    if not (math.isfinite(step) and step > 0):
        raise InputError(f"the time step must be a positive number of minutes, got "
                         f"{step_minutes!r}")
    if t1 < t0:
        raise InputError("the end of the animation is before its start")
    n = int((t1 - t0).total_seconds() // (60 * step)) + 1
    if n > max_frames:
        raise InputError(f"the animation would make {n} frames; at most {max_frames}")
    times = tuple(t0 + timedelta(minutes=step * i) for i in range(n))
    pos = sun_position(list(times), site)
    up = np.asarray(pos.zenith < 90.0)
    if not up.any():
        raise InputError("the sun is below the horizon at every requested time")
    return DayPlan(times=times, above=up, directions=np.asarray(pos.direction)[up])


def day_weights(space, directions, *, sky: str = "clear", order: int = 2, basis: str = "sh",
                cloudiness=0.0, sun_irradiance: float = 0.0, weights=None,
                exposure: float = 0.0, method: str = "paper", degree: int = SKY_DEGREE,
                noise=None, report: dict | None = None) -> tuple[np.ndarray, list[str]]:
    """The ``(T, N)`` weight matrix of a day: steering (sky-aware or eq. 11) or daylight
    coefficients.

    Parameters
    ----------
    space : RenderingSpace
        Sun captures (steered) or sky-patch images (daylight coefficients, exact for the sky).
    directions : (T, 3) array_like
        Sun directions of the frames.
    sky, order, basis, cloudiness :
        As :func:`steering_matrix` (``order``/``basis`` unused for sky patches).
    sun_irradiance : float, optional
        Sky-patch spaces: the direct sun's irradiance (see
        :func:`~.coefficients.coefficient_matrix`); sun captures with ``method='sky'``: the
        sun's disc in the captures and the targets (sky units × sr).
    method, degree, noise, report :
        Sun captures: as :func:`steering_matrix` (``'sky'``: sky-aware steering, one
        factorisation for all frames; ``'paper'``: eq. 11–12).
    weights : mapping of str to weight, optional
        The other (artificial) lights: scalar weights only (look-file values), the same in
        every frame.
    exposure : float, optional
        Global exposure [stops].

    Returns
    -------
    W : (T, N) ndarray of float64
    warnings : list of str
        The distinct steering warnings of all frames.
    """
    from .coefficients import coefficient_matrix, has_patch_lights

    d = np.atleast_2d(np.asarray(directions, dtype=np.float64))
    if has_patch_lights(space):
        W = coefficient_matrix(space, sky, d, cloudiness=cloudiness,
                               sun_irradiance=sun_irradiance)
        notes: list = []
    else:
        W, notes = steering_matrix(space, d, sky=sky, order=order, basis=basis,
                                   cloudiness=cloudiness, method=method, degree=degree,
                                   sun_irradiance=sun_irradiance, noise=noise, report=report)
    W = fixed_weights(space, W, weights, exposure=exposure)
    return W, sorted({w for ws in notes for w in ws})


def fixed_weights(space, W, weights=None, *, exposure: float = 0.0) -> np.ndarray:
    """``W`` (T, N) with the other (artificial) lights set the same in every frame, times
    ``2^exposure``; refused when a weight leaves the float32 range.

    ``weights`` maps light names to scalar weights (look-file values); sky patches and sun
    captures are weighted by the sky and refused here.
    """
    from ..relight.weights import weight_matrix

    W = np.array(W, dtype=np.float64)
    for name, value in (weights or {}).items():
        idx = space.index(name)
        info = space.lights[idx]
        if "patch" in info.extra or info.kind == "sun":
            raise InputError(f"{name}: the sky weights the "
                             f"{'sky patches' if 'patch' in info.extra else 'sun captures'}; "
                             "weights take the other lights")
        m = weight_matrix(value, n_bands=space.n_bands, colour_space=space.colour_space, name=name)
        if not np.allclose(m, m[0, 0] * np.eye(space.n_bands)):
            raise InputError(f"{name}: animations take scalar weights for artificial lights")
        W[:, idx] = m[0, 0]
    W *= 2.0 ** float(exposure)
    if not np.all(np.abs(W) <= np.finfo(np.float32).max):
        from ..errors import NonFiniteError

        raise NonFiniteError("the frames' weights exceed the float32 range (exposure too "
                             "high?); nothing written")
    return W


def check_day_output(output_dir, names, *, force: bool = False) -> Path:
    """Refuse an animation's output directory before any work.

    ``output_dir`` may exist (a directory) or be created in an existing directory; its files
    ``names`` need ``force`` to be replaced.
    """
    out = Path(output_dir)
    if out.exists() and not out.is_dir():
        raise InputError(f"the animation's output is a directory; {str(out)!r} is a file")
    if out.parent.exists() and not out.parent.is_dir():
        raise InputError(f"output directory {str(out.parent)!r} is a file, not a directory")
    if not out.parent.is_dir():
        raise InputError(f"output directory {str(out.parent)!r} does not exist")
    if out.is_dir() and not force:
        clash = [nm for nm in names if (out / nm).exists()]
        if clash:
            raise InputError(f"{str(out / clash[0])!r} exists (use {param('force', True)} to "
                             "replace it)")
    return out


def check_fps(fps) -> float:
    """``fps`` as a float in (0, :data:`MAX_FPS`], or an error."""
    fps = float(fps)
    if not (math.isfinite(fps) and 0 < fps <= MAX_FPS):
        raise InputError(f"the frame rate must be a number in (0, {MAX_FPS:g}], got {fps:g}")
    return fps


@dataclass
class DayResult:
    """What :func:`render_day` wrote."""

    directory: Path
    frames: int
    video: Path | None
    seconds: float
    skipped: list = field(default_factory=list)
    warnings: list = field(default_factory=list)
    clipped_frames: int = 0
    steering: dict = field(default_factory=dict)

    def to_json(self) -> dict:
        return {"directory": str(self.directory), "frames": self.frames,
                "video": None if self.video is None else str(self.video),
                "skipped_below_horizon": list(self.skipped), "seconds": self.seconds,
                "frames_per_second": self.frames / self.seconds if self.seconds > 0 else None,
                "clipped_frames": self.clipped_frames, "warnings": list(self.warnings),
                "method": self.steering.get("method", "daylight coefficients"),
                "steering": dict(self.steering)}


@scheduled
def render_day(space, plan: DayPlan, output_dir, *, frame_format: str = "png", fps: float = 12.0,
               video: bool = True, sky: str = "clear", order: int = 2, basis: str = "sh",
               cloudiness=0.0, sun_irradiance: float = 0.0, weights=None, exposure: float = 0.0,
               display: str = "srgb", force: bool = False, threads: int | None = None,
               budget_bytes: int = FRAME_BUDGET_BYTES // 2, method: str = "paper",
               degree: int = SKY_DEGREE, noise=None) -> DayResult:
    """Write a day animation: one frame file per instant of ``plan`` and an MP4 of them.

    The lighting of all frames is the product ``Ω · B`` (:func:`day_frames`, in groups bounded
    by ``budget_bytes``); each frame is converted to display codes once (for its PNG/JPEG file
    and for the video); frame files are encoded and written by ``threads`` threads and the video
    by one more, while the next frames are computed. Every output is written atomically and as
    a group: a failure leaves none of them, and no directory that was created for them.

    Parameters
    ----------
    space : RenderingSpace
        Sun captures or sky-patch images (see :func:`day_weights`).
    plan : DayPlan
        From :func:`plan_day`.
    output_dir : path-like
        Directory of the frames (created if its parent exists).
    frame_format : {'png', 'exr', 'jpg', 'tif'}, optional
        ``exr`` frames are linear float (the video still shows display codes).
    fps : float, optional
        Video frame rate, in (0, :data:`MAX_FPS`].
    video : bool, optional
        Write :data:`VIDEO_NAME` (H.264, :func:`rendspace_photo.io.video.write_video`).
    sky, order, basis, cloudiness, sun_irradiance, weights, exposure, method, degree, noise :
        See :func:`day_weights` (``method='sky'``: sky-aware steering of sun captures, the
        default of ``rendspace daylight``; ``'paper'``: eq. 11–12).
    display : {'srgb', 'display-p3'}, optional
        Display encoding of the display-referred frames and of the video.
    force : bool, optional
        Replace existing frames.
    threads : int, optional
        Frame writers (default: the CPU count).
    budget_bytes : int, optional
        Float output computed per group of frames.
    scheduler : str or distributed.Client, optional
        Compute the frames on Dask (``'threads'``, ``'processes'``, an address:
        :func:`rendspace_photo.cluster.use_scheduler`; default the one in force, else local),
        each group's row blocks as tasks; the frames are written here, in order.

    Returns
    -------
    DayResult
    """
    if frame_format not in FRAME_FORMATS:
        raise InputError(f"unknown frame format {frame_format!r}; valid: "
                         f"{', '.join(FRAME_FORMATS)}")
    fps = check_fps(fps)
    names = plan.names(frame_format)
    out = check_day_output(output_dir, names if video else names[:-1], force=force)
    if (video or frame_format != "exr") and space.n_bands != 3:
        raise InputError(f"a {space.n_bands}-band space cannot be shown on a display: write "
                         "EXR frames without a video")
    if video or frame_format != "exr":
        from ..display import display_matrix

        display_matrix(space.colour_space, display)    # refuses spaces without primaries
    steering: dict = {}
    W, notes = day_weights(space, plan.directions, sky=sky, order=order, basis=basis,
                           cloudiness=cloudiness, sun_irradiance=sun_irradiance,
                           weights=weights, exposure=exposure, method=method, degree=degree,
                           noise=noise, report=steering)
    clipped, secs = write_frames(space, W, out, names if video else names[:-1],
                                 frame_format=frame_format, fps=fps, video=video,
                                 display=display, force=force, threads=threads,
                                 budget_bytes=budget_bytes)
    return DayResult(directory=out, frames=plan.frames, video=out / VIDEO_NAME if video else None,
                     seconds=secs, skipped=plan.skipped, warnings=notes, clipped_frames=clipped,
                     steering=steering)


def write_frames(space, W, output_dir, names, *, frame_format: str = "png", fps: float = 12.0,
                 video: bool = True, display: str = "srgb", force: bool = False,
                 threads: int | None = None, budget_bytes: int = FRAME_BUDGET_BYTES // 2,
                 on_frame=None, finish=None) -> tuple[int, float]:
    """Write the frames ``W · B`` (and their video) into ``output_dir``, all or none.

    The writer of :func:`render_day`, for any ``(T, N)`` weight matrix (a weather file's hours,
    :mod:`.year`). The directory is created if missing (and removed again if nothing was
    written); every file is written atomically in one output group.

    Parameters
    ----------
    space : RenderingSpace
    W : (T, N) array_like
        Scalar weight of every light per frame.
    output_dir : path-like
        Checked by :func:`check_day_output` first.
    names : sequence of str
        ``T`` frame file names, then the video's name when ``video``.
    frame_format, fps, video, display, force, threads, budget_bytes :
        As :func:`render_day`.
    on_frame : callable, optional
        ``on_frame(t, frame)`` with every linear frame (H, W, C) float32 before it is written;
        an exception there abandons every output.
    finish : callable, optional
        Called once the frames are complete, inside the output group: the files it writes
        atomically (a statistics table) are committed with the frames, or not at all.

    Returns
    -------
    clipped : int
        Frames with display values over 1.
    seconds : float
        Time spent computing and writing.
    """
    import time

    from ..io.atomic import output_group

    out = Path(output_dir)
    created = not out.exists()
    out.mkdir(exist_ok=True)
    t0 = time.perf_counter()
    try:
        with output_group():
            clipped = _write_frames(space, W, out, list(names), frame_format=frame_format,
                                    fps=fps, video=video, display=display, force=force,
                                    threads=threads or os.cpu_count() or 1,
                                    budget_bytes=budget_bytes, on_frame=on_frame)
            if finish is not None:
                finish()
    except BaseException:
        if created and not any(out.iterdir()):
            out.rmdir()   # nothing written: leave no empty directory behind
        raise
    return clipped, time.perf_counter() - t0


def _write_frames(space, W, out, names, *, frame_format, fps, video, display, force, threads,
                  budget_bytes, on_frame=None) -> int:
    """Frames computed here, written by a thread pool, the video by its own thread, in order."""
    import collections
    import contextlib
    import contextvars
    import queue
    from concurrent.futures import ThreadPoolExecutor

    from ..io.display_codes import display_codes
    from ..io.images import write_codes, write_image
    from ..io.video import write_video

    H, Wd = space.shape
    frames_q: queue.Queue = queue.Queue(maxsize=2 * threads)
    stop = object()

    def from_queue():
        while True:
            item = frames_q.get()
            if item is stop:
                return
            if item is _Abort:
                raise RuntimeError("the animation failed; the video is abandoned")
            yield item

    def run(pool, fn, *args, **kw):   # each task in a copy of the context: the output group
        return pool.submit(contextvars.copy_context().run, fn, *args, **kw)

    clipped = 0
    pending: collections.deque = collections.deque()
    with ThreadPoolExecutor(max_workers=threads) as pool, \
            ThreadPoolExecutor(max_workers=1) as vpool:
        vid = (run(vpool, write_video, out / names[-1], from_queue(), fps=fps, size=(Wd, H),
                   display=display, force=force) if video else None)
        try:
            for i, frame in enumerate(day_frames(space, W, budget_bytes=budget_bytes)):
                if not np.isfinite(frame).all():
                    from ..errors import NonFiniteError

                    raise NonFiniteError(f"{names[i]}: the frame holds non-finite values "
                                         "(basis × weights overflow float32); nothing written")
                if on_frame is not None:
                    on_frame(i, frame)
                codes = None
                if video or frame_format != "exr":
                    codes, clip = display_codes(frame, colour_space=space.colour_space,
                                                display=display)
                    clipped += clip.over > 0
                if frame_format in ("png", "jpg"):
                    task = run(pool, write_codes, out / names[i], codes, display=display,
                               force=force)
                else:   # linear EXR, or 16-bit TIFF (its own display conversion)
                    task = run(pool, write_image, out / names[i], frame,
                               colour_space=space.colour_space, display=display, force=force)
                pending.append(task)
                if vid is not None:
                    while True:   # hand the codes on, unless the video writer has failed
                        try:
                            frames_q.put(codes, timeout=0.1)
                            break
                        except queue.Full:
                            if vid.done():
                                vid.result()
                while len(pending) > 2 * threads or (pending and pending[0].done()):
                    pending.popleft().result()
            while pending:
                pending.popleft().result()
            if vid is not None:
                frames_q.put(stop)
                vid.result()
        except BaseException:
            for task in pending:
                task.cancel()
            while video:   # unblock the video writer: it takes the abort and writes nothing
                try:
                    frames_q.put_nowait(_Abort)
                    break
                except queue.Full:
                    with contextlib.suppress(queue.Empty):
                        frames_q.get_nowait()
            raise
    return clipped


class _Abort:
    """Put in the video's queue when the animation fails (the writer raises, writing nothing)."""


