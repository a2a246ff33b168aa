"""Video files: frames as RGB code values, read through OpenCV, written as H.264 through FFmpeg.

A video frame is display-referred (8-bit codes of a display encoding); this module only reads and
writes code values. Reading goes through OpenCV's FFmpeg back end (its BGR order turned into RGB).
Writing pipes the codes to the FFmpeg binary that imageio-ffmpeg ships in its wheel, which
encodes H.264 (libx264, 4:2:0, BT.709 Y'CbCr) into an MP4 whose index is at the front (it plays
while it downloads): OpenCV's own writer offers only MPEG-4 Part 2 (``mp4v``) everywhere, which
browsers, phones and editors handle worse. Linearising codes is the caller's business (see
:func:`rendspace_photo.ingest.target.video_targets`); so is encoding them
(:func:`rendspace_photo.io.display_codes.display_codes`).
"""
from __future__ import annotations

import itertools
import os
import subprocess
import tempfile
from fractions import Fraction
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from ..errors import FormatError, InputError, param, warn

__all__ = ["VIDEO_EXTENSIONS", "WRITE_EXTENSIONS", "CRF", "PRESET", "is_video",
           "read_video_frames", "write_video", "ffmpeg_command"]

#: File extensions read as videos.
VIDEO_EXTENSIONS = (".mp4", ".m4v", ".mov", ".avi", ".mkv", ".webm", ".mpg", ".mpeg")
#: File extensions :func:`write_video` writes (the MP4/QuickTime family: H.264 with the index
#: moved to the front, ``+faststart``).
WRITE_EXTENSIONS = (".mp4", ".m4v", ".mov")
#: libx264's constant rate factor (0 lossless … 51; 23 is its default). At 18 the day animation's
#: frames decode 41–43 dB from their codes (OpenCV's ``mp4v`` writer: 39–40 dB).
CRF = 18
#: libx264's preset. Measured on 12 frames of 1 MP of the bench's day animation (2 loaded
#: cores): ``veryfast`` 2.2–2.6 s, ``medium`` (its default) 6.0–6.4 s, at the same PSNR
#: (41.2–42.9 dB) and a 21 % larger file (355 against 293 KiB; ``mp4v``: 206 KiB, 0.6 s).
PRESET = "veryfast"
#: Display → H.264 colour primaries tag (``display`` of :func:`display_codes`).
_PRIMARIES = {"srgb": "bt709", "display-p3": "smpte432"}


def is_video(path) -> bool:
    """Whether ``path`` is read as a video (by extension)."""
    return Path(path).suffix.lower() in VIDEO_EXTENSIONS


def _open(path):
    # FFmpeg prints its own errors ("moov atom not found") straight to the process's stderr and
    # OpenCV adds a warning per failed open; the caller gets one FormatError instead. FFmpeg reads
    # its log level once, when OpenCV first starts the back end.
    os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")
    import cv2

    p = Path(path)
    if not p.is_file():
        raise FormatError(f"{str(p)!r}: no such file" if not p.exists()
                          else f"{str(p)!r} is not a file")
    level = cv2.utils.logging.getLogLevel()
    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_ERROR)
    try:
        cap = cv2.VideoCapture(str(p), cv2.CAP_FFMPEG)
    finally:
        cv2.utils.logging.setLogLevel(level)
    if not cap.isOpened():
        cap.release()
        raise FormatError(f"{str(p)!r} could not be opened as a video (empty, corrupt, or a "
                          "codec FFmpeg/OpenCV cannot decode)")
    return cap


def read_video_frames(path, *, step: int = 1, max_frames: int | None = None
                      ) -> Iterator[tuple[int, float | None, np.ndarray, int]]:
    """Decode every ``step``-th frame of a video.

    Parameters
    ----------
    path : path-like
    step : int, optional
        Keep frames 0, step, 2·step, … (the others are skipped without being converted).
    max_frames : int, optional
        Stop after this many kept frames.

    Yields
    ------
    index : int
        Frame number in the file (from 0).
    time : float or None
        ``index / fps`` [s] (``None`` when the file reports no frame rate).
    codes : (H, W, 3) ndarray of uint8 or uint16
        The frame's RGB code values (OpenCV's BGR reordered), display-referred.
    top : int
        The largest code (255 or 65535).

    Raises
    ------
    FormatError
        A file that cannot be opened, or that yields no frame at all.
    """
    import cv2

    if int(step) != step or step < 1:
        raise InputError(f"the frame step must be a whole number ≥ 1, got {step!r}")
    if max_frames is not None and (int(max_frames) != max_frames or max_frames < 1):
        raise InputError(f"the number of frames must be a whole number ≥ 1, got {max_frames!r}")
    cap = _open(path)
    try:
        rate = float(cap.get(cv2.CAP_PROP_FPS))
        fps = rate if np.isfinite(rate) and rate > 0 else None
        announced = int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
        index, kept, ended = 0, 0, False
        while max_frames is None or kept < max_frames:
            if index % step:
                if not cap.grab():
                    ended = True
                    break
                index += 1
                continue
            ok, frame = cap.read()
            if not ok or frame is None:
                ended = True
                break
            if frame.ndim == 2:
                frame = np.repeat(frame[:, :, None], 3, axis=2)
            top = 65535 if frame.dtype == np.uint16 else 255
            yield index, (None if fps is None else index / fps), \
                np.ascontiguousarray(frame[:, :, 2::-1]), top
            kept += 1
            index += 1
    finally:
        cap.release()
    if kept == 0:
        raise FormatError(f"{str(path)!r}: no frame could be decoded")
    if ended and 0 < index < announced:
        warn(f"{str(path)!r}: the video ends at frame {index} of the {announced} its header "
             "announces (truncated or damaged?)")


def ffmpeg_command(tmp, *, width: int, height: int, fps: float, display: str = "srgb"
                   ) -> list[str]:
    """The FFmpeg command line that :func:`write_video` runs (rgb24 frames on its stdin).

    Parameters
    ----------
    tmp : path-like
        The file FFmpeg writes (never an existing one: ``-n``).
    width, height : int
        The frames' size [px]; even for the encoder (4:2:0 chroma is sampled on 2×2 blocks,
        :func:`write_video` pads odd frames).
    fps : float
        Frame rate [1/s], passed as an exact fraction (``24000/1001`` stays so).
    display : {'srgb', 'display-p3'}, optional
        The display encoding of the codes: the primaries tag (BT.709 = sRGB's, or SMPTE
        EG 432 = Display P3's) and the transfer tag, IEC 61966-2-1 (the sRGB curve the codes
        carry, :func:`rendspace_photo.io.display_codes.display_codes`).

    Returns
    -------
    list of str
        ``[ffmpeg, …]``: RGB → Y'CbCr with the BT.709 matrix in limited range (the one the
        stream is tagged with; swscale's default would be BT.601), libx264 at :data:`CRF` and
        :data:`PRESET`, yuv420p, no audio, ``+faststart``.
    """
    import imageio_ffmpeg

    if display not in _PRIMARIES:
        raise InputError(f"unknown display {display!r}; valid: {', '.join(_PRIMARIES)}")
    try:
        exe = imageio_ffmpeg.get_ffmpeg_exe()
    except RuntimeError as exc:   # no binary for this platform and none on PATH
        raise OSError(f"no FFmpeg binary to write the video ({exc})") from None
    rate = Fraction(float(fps)).limit_denominator(100000)
    return [exe, "-hide_banner", "-nostats", "-loglevel", "error",
            "-n", "-f", "rawvideo", "-pix_fmt", "rgb24", "-s", f"{int(width)}x{int(height)}",
            "-r", f"{rate.numerator}/{rate.denominator}", "-i", "pipe:0", "-an",
            "-vf", ("scale=out_color_matrix=bt709:out_range=tv,format=yuv420p,"
                    f"setparams=range=tv:color_primaries={_PRIMARIES[display]}:"
                    "color_trc=iec61966-2-1:colorspace=bt709"),
            "-c:v", "libx264", "-preset", PRESET, "-crf", str(CRF), "-pix_fmt", "yuv420p",
            # the same tags as options too: the bundled FFmpeg 9 writes the frames' (setparams)
            # and ignores these; older builds read these
            "-color_primaries", _PRIMARIES[display], "-color_trc", "iec61966-2-1",
            "-colorspace", "bt709", "-color_range", "tv",
            "-movflags", "+faststart", "-f", "mp4", str(tmp)]


def _even(a: np.ndarray) -> np.ndarray:
    """``a`` (H, W, 3) grown to even sides by repeating its last row/column (4:2:0 needs them)."""
    H, W = a.shape[:2]
    if not (H % 2 or W % 2):
        return a
    return np.pad(a, ((0, H % 2), (0, W % 2), (0, 0)), mode="edge")


def _ffmpeg_failed(proc, log, what: str) -> OSError:
    """An OSError with FFmpeg's last two message lines (its stderr went to ``log``)."""
    proc.wait()
    log.seek(0)
    lines = [ln.strip() for ln in log.read().decode(errors="replace").splitlines()
             if ln.strip()]
    return OSError(f"FFmpeg {what} (exit status {proc.returncode}): "
                   f"{'; '.join(lines[-2:]) if lines else 'no message'}")


def write_video(path, frames, *, fps: float, size: tuple[int, int] | None = None,
                display: str = "srgb", force: bool = False) -> int:
    """Encode RGB code frames into an H.264 MP4, atomically.

    The frames are piped to FFmpeg (the binary of imageio-ffmpeg) as they come, so a generator
    of frames is encoded while it is produced and never held whole; FFmpeg encodes in its own
    threads. imageio-ffmpeg's ``write_frames`` is not used: it passes FFmpeg's messages
    straight to the process's stderr and does not check FFmpeg's exit status (a full disk
    would leave a cut file unreported); here FFmpeg's last messages become the error.

    Parameters
    ----------
    path : path-like
        The video: ``.mp4``, ``.m4v`` or ``.mov`` (:data:`WRITE_EXTENSIONS`).
    frames : iterable of (H, W, 3) ndarray of uint8
        Display codes, RGB, in order; all of one size.
    fps : float
        Frame rate [1/s], > 0.
    size : (width, height), optional
        The frames' size, if known before the first frame (else taken from it).
    display : {'srgb', 'display-p3'}, optional
        The display encoding the codes carry (the stream's colour tags; see
        :func:`ffmpeg_command`). No code is changed.
    force : bool, optional
        Replace an existing file.

    Returns
    -------
    int
        Frames written.

    Warns
    -----
    RendspaceWarning
        An odd width or height: 4:2:0 video needs even sides, so the last column and/or row is
        repeated and the video is one pixel wider and/or taller than the frames.

    Raises
    ------
    InputError
        Another extension; a frame of another size or type; no frame at all.
    OSError
        FFmpeg fails (its last message lines) or cannot be started.
    """
    from .atomic import atomic_output

    if Path(path).suffix.lower() not in WRITE_EXTENSIONS:
        raise InputError(f"{str(path)!r}: a video is written as H.264 in "
                         f"{'/'.join(WRITE_EXTENSIONS)}; got {Path(path).suffix or 'no'} "
                         "extension")
    if not (np.isfinite(fps) and fps > 0):
        raise InputError(f"the frame rate ({param('fps')}) must be a positive number, "
                         f"got {fps!r}")
    it = iter(frames)
    first = next(it, None) if size is None else None
    if size is None:
        if first is None:
            raise InputError("a video needs at least one frame")
        size = (first.shape[1], first.shape[0])
    W, H = (int(v) for v in size)
    ffmpeg_command("-", width=W, height=H, fps=fps, display=display)   # its checks, before work
    if W % 2 or H % 2:
        warn(f"{str(path)!r}: H.264 4:2:0 needs even sides; the {W}×{H} frames are written "
             f"as {W + W % 2}×{H + H % 2}, their last column/row repeated")
    n = 0
    with atomic_output(path, force=force) as tmp, \
            tempfile.TemporaryFile(prefix="rendspace-ffmpeg-") as log:
        cmd = ffmpeg_command(tmp, width=W + W % 2, height=H + H % 2, fps=fps, display=display)
        proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL,
                                stderr=log)
        assert proc.stdin is not None   # stdin=PIPE
        try:
            for frame in itertools.chain([] if first is None else [first], it):
                a = np.asarray(frame)
                if a.shape != (H, W, 3) or a.dtype != np.uint8:
                    raise InputError(f"video frame {n} is {a.dtype} {a.shape}; expected "
                                     f"uint8 ({H}, {W}, 3)")
                try:
                    proc.stdin.write(np.ascontiguousarray(_even(a)).data)
                except BrokenPipeError:   # FFmpeg stopped; not the CLI's "reader left"
                    raise _ffmpeg_failed(proc, log, f"stopped at frame {n}") from None
                n += 1
            if n == 0:
                raise InputError("a video needs at least one frame")
            try:
                proc.stdin.close()
            except BrokenPipeError:
                pass
            if proc.wait() != 0:
                raise _ffmpeg_failed(proc, log, "failed")
        finally:
            if proc.poll() is None:   # an error above: no half-encoded file is kept
                proc.kill()
                proc.wait()
            if not proc.stdin.closed:
                try:
                    proc.stdin.close()
                except BrokenPipeError:
                    pass
    return n
