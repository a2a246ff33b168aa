"""A day of daylight: many sun positions as one matrix product with the basis (paper §6.6).

For ``T`` frames the steering weights form a ``(T, N)`` matrix ``Ω`` and the frames are
``Ω · B`` with the basis viewed as ``(N, H·W·C)``. It is computed in groups of frames whose
output fits a memory budget; each group is one pass over the basis in pixel chunks (a float32
BLAS product per chunk), instead of ``T`` separate relights.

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
from collections.abc import Iterator
from dataclasses import dataclass, field
from datetime import timedelta
from pathlib import Path

import numpy as np

from ..blocks import block_rows, is_lazy, row_blocks, row_bytes, value_chunks
from ..budget import require
from ..errors import InputError, param
from .relight import check_cloudiness, daylight_weights

__all__ = ["steering_matrix", "day_frames", "FRAME_BUDGET_BYTES", "DayPlan", "DayResult",
           "plan_day", "day_weights", "render_day", "check_day_output", "FRAME_FORMATS",
           "MAX_FPS", "MAX_FRAMES", "VIDEO_NAME"]

#: Frame file formats of an animation (display-referred but ``exr``, which stays linear).
FRAME_FORMATS = ("png", "exr", "jpg", "tif")
#: Highest video frame rate.
MAX_FPS = 240.0
#: Most frames one animation makes.
MAX_FRAMES = 10000
#: The video's file name in the output directory.
VIDEO_NAME = "day.mp4"

#: Output bytes computed per group of frames.
FRAME_BUDGET_BYTES = 512 * 1024 ** 2
_CHUNK_VALUES = 1 << 20
_MIN_CHUNK = 1 << 12
#: Passes over a lazy basis (one per group of frames) beyond which the frames are spooled to a
#: temporary file instead: one decode, but every frame written to disk and read back. Measured
#: (16 lights × 2 MP, 48 frames, 46 MiB budget, this machine's disk): 79 s spooled against 161 s
#: for 48 passes; with 3 passes re-reading is cheaper than writing 1.1 GB.
_MAX_PASSES = 4


def steering_matrix(space, directions, *, sky="clear", order=2, basis="sh", cloudiness=0.0):
    """``Ω`` (T, N) — every light's weight per frame — and the per-frame warnings.

    ``cloudiness`` is one value in [0, 1] or one per frame (T,): the weights are linear in it
    (paper §6.7, :func:`~.relight.daylight_weights`), so the overcast end, which does not depend
    on the sun, is computed once and blended in.
    """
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
    notes = []
    index = {n: i for i, n in enumerate(space.names)}
    for t, s in enumerate(d):
        dw = daylight_weights(space, s, sky=sky, order=order, basis=basis)
        for name, w in dw.weights.items():
            W[t, index[name]] = w
        notes.append(dw.warnings)
    if np.any(c > 0):
        ov = daylight_weights(space, d[0], sky=sky, order=order, basis=basis, cloudiness=1.0)
        W1 = np.zeros(space.n_lights)
        for name, w in ov.weights.items():
            W1[index[name]] = w
        W = (1.0 - c)[:, None] * W + c[:, None] * W1[None, :]
    return W, notes


def day_frames(space, W, *, budget_bytes: int = FRAME_BUDGET_BYTES) -> Iterator[np.ndarray]:
    """Yield the frames ``Ω · B`` one at a time, each (H, W, C) float32, in order.

    Parameters
    ----------
    space : RenderingSpace
    W : (T, N) array_like
        Scalar weight of every light per frame (see :func:`steering_matrix`).
    budget_bytes : int, optional
        Output computed per group, at most (the memory budget, :mod:`rendspace_photo.budget`,
        bounds it too). A lazy space (``load_space``) is read once per group, in row blocks;
        when that would be more than four passes, the frames are spooled to a temporary file
        after a single pass instead.
    """
    W = np.asarray(W, dtype=np.float32)
    N = space.n_lights
    if W.ndim != 2 or W.shape[1] != N:
        raise InputError(f"steering matrix must be (T, {N}), got {W.shape}")
    basis = space.basis
    shape = tuple(basis.shape[1:])
    H, Wd, C = shape
    L = H * Wd * C
    block = row_bytes(basis) if is_lazy(basis) else 0
    avail = require(f"daylight frames of {N} lights × {Wd}×{H} px", 4 * L,
                    block + N * _MIN_CHUNK * 4, advice="fewer lights", held_name="one frame")
    # values per chunk: every output value is one dot product over the lights whatever the
    # chunk, so the chunk may follow the budget (a quarter of what is left for it)
    cv = int(min(_CHUNK_VALUES, max(_MIN_CHUNK, (avail - block) // 4 // (4 * N))))
    group = max(1, int(min(budget_bytes, avail - block - N * cv * 4 + 4 * L) // (4 * L)))
    if is_lazy(basis) and -(-W.shape[0] // group) > _MAX_PASSES:   # decode the file once
        yield from _spooled(basis, W, avail, shape)
        return
    for g0 in range(0, W.shape[0], group):
        Wg = W[g0:g0 + group]
        out = np.empty((Wg.shape[0], L), np.float32)
        for i, X in enumerate(value_chunks(basis, cv)):   # the product into its place (BLAS)
            j = i * cv
            np.matmul(Wg, X if X.dtype == np.float32 else X.astype(np.float32),
                      out=out[:, j:j + X.shape[1]])
        for t in range(Wg.shape[0]):
            yield out[t].reshape(shape)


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
                exposure: float = 0.0) -> tuple[np.ndarray, list[str]]:
    """The ``(T, N)`` weight matrix of a day: steering (eq. 11) or daylight coefficients.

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
        :func:`~.coefficients.coefficient_matrix`).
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
    from ..relight.weights import weight_matrix
    from .coefficients import coefficient_matrix, has_patch_lights

    d = np.atleast_2d(np.asarray(directions, dtype=np.float64))
    if has_patch_lights(space):
        W = coefficient_matrix(space, sky, d, cloudiness=cloudiness,
                               sun_irradiance=sun_irradiance)
        notes: list = []
    else:
        W, notes = steering_matrix(space, d, sky=sky, order=order, basis=basis,
                                   cloudiness=cloudiness)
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
    return W, sorted({w for ws in notes for w in ws})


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


def _check_fps(fps) -> float:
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

    def to_json(self) -> dict:
        return {"directory": str(self.directory), "frames": self.frames,
                "video": None if self.video is None else str(self.video),
                "skipped_below_horizon": list(self.skipped), "seconds": self.seconds,
                "frames_per_second": self.frames / self.seconds if self.seconds > 0 else None,
                "clipped_frames": self.clipped_frames, "warnings": list(self.warnings)}


def render_day(space, plan: DayPlan, output_dir, *, frame_format: str = "png", fps: float = 12.0,
               video: bool = True, sky: str = "clear", order: int = 2, basis: str = "sh",
               cloudiness=0.0, sun_irradiance: float = 0.0, weights=None, exposure: float = 0.0,
               display: str = "srgb", force: bool = False, threads: int | None = None,
               budget_bytes: int = FRAME_BUDGET_BYTES // 2) -> DayResult:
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
        Write :data:`VIDEO_NAME` (OpenCV, MPEG-4 ``mp4v``).
    sky, order, basis, cloudiness, sun_irradiance, weights, exposure :
        See :func:`day_weights`.
    display : {'srgb', 'display-p3'}, optional
        Display encoding of the display-referred frames and of the video.
    force : bool, optional
        Replace existing frames.
    threads : int, optional
        Frame writers (default: the CPU count).
    budget_bytes : int, optional
        Float output computed per group of frames.

    Returns
    -------
    DayResult
    """
    import time

    from ..io.atomic import output_group

    if frame_format not in FRAME_FORMATS:
        raise InputError(f"unknown frame format {frame_format!r}; valid: "
                         f"{', '.join(FRAME_FORMATS)}")
    fps = _check_fps(fps)
    names = plan.names(frame_format)
    out = check_day_output(output_dir, names if video else names[:-1], force=force)
    if (video or frame_format != "exr") and space.n_bands != 3:
        raise InputError(f"a {space.n_bands}-band space cannot be shown on a display: write "
                         "EXR frames without a video")
    if video or frame_format != "exr":
        from ..display import display_matrix

        display_matrix(space.colour_space, display)    # refuses spaces without primaries
    W, notes = day_weights(space, plan.directions, sky=sky, order=order, basis=basis,
                           cloudiness=cloudiness, sun_irradiance=sun_irradiance,
                           weights=weights, exposure=exposure)
    created = not out.exists()
    out.mkdir(exist_ok=True)
    t0 = time.perf_counter()
    try:
        with output_group():
            clipped = _write_frames(space, W, out, names, frame_format=frame_format, fps=fps,
                                    video=video, display=display, force=force,
                                    threads=threads or os.cpu_count() or 1,
                                    budget_bytes=budget_bytes)
    except BaseException:
        if created and not any(out.iterdir()):
            out.rmdir()   # nothing written: leave no empty directory behind
        raise
    secs = time.perf_counter() - t0
    return DayResult(directory=out, frames=plan.frames, video=out / VIDEO_NAME if video else None,
                     seconds=secs, skipped=plan.skipped, warnings=notes, clipped_frames=clipped)


def _write_frames(space, W, out, names, *, frame_format, fps, video, display, force, threads,
                  budget_bytes) -> int:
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
        vid = (run(vpool, write_video, out / VIDEO_NAME, from_queue(), fps=fps, size=(Wd, H),
                   display=display, force=force) if video else None)
        try:
            for i, frame in enumerate(day_frames(space, W, budget_bytes=budget_bytes)):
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


def _spooled(basis, W, avail: int, shape) -> Iterator[np.ndarray]:
    """The frames of a lazy basis whose frames do not fit the budget together: one pass over
    the file's row blocks writes every frame's values to a temporary file (``T·H·W·C·4``
    bytes on disk, removed afterwards), then the frames are read back one at a time. Each value
    is the same dot product over the lights as in memory."""
    import os
    import tempfile

    T, N = W.shape
    L = int(np.prod(shape))
    frame = 4 * L
    share = max(1, (avail - frame) // 2)         # half for the block, half for its products
    rows, _ = block_rows(basis, share)
    cv = int(max(_MIN_CHUNK, min(_CHUNK_VALUES, share // (4 * (T + N)))))
    with tempfile.TemporaryFile(prefix="rendspace-frames-") as spool:
        fd = spool.fileno()
        j0 = 0
        for _, _, blk in row_blocks(basis, rows):
            flat = blk.reshape(N, -1)
            for c0 in range(0, flat.shape[1], cv):
                Y = W @ flat[:, c0:c0 + cv].astype(np.float32)          # (T, n)
                for t in range(T):
                    os.pwrite(fd, Y[t].tobytes(), 4 * (t * L + j0 + c0))
            j0 += flat.shape[1]
            del blk, flat
        for t in range(T):
            out = np.empty(L, np.float32)
            if os.preadv(fd, [out.data.cast("B")], 4 * t * L) != frame:
                raise OSError("the temporary frame file was cut short")
            yield out.reshape(shape)
