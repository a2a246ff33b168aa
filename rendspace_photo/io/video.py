"""Video files through OpenCV's FFmpeg back end: frames as RGB code values, read and written.

A video frame is display-referred (8-bit, BT.709/sRGB-like encoding); this module only reads and
writes code values and turns OpenCV's BGR order into RGB and back. Linearising them is the
caller's business (see :func:`rendspace_photo.ingest.target.video_targets`); so is encoding
them (:func:`rendspace_photo.io.display_codes.display_codes`).
"""
from __future__ import annotations

import itertools
import os
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from ..errors import FormatError, InputError
from ..errors import warn

__all__ = ["VIDEO_EXTENSIONS", "is_video", "read_video_frames", "write_video"]

#: File extensions read as videos.
VIDEO_EXTENSIONS = (".mp4", ".m4v", ".mov", ".avi", ".mkv", ".webm", ".mpg", ".mpeg")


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


def write_video(path, frames, *, fps: float, size: tuple[int, int] | None = None,
                codec: str = "mp4v", force: bool = False) -> int:
    """Encode RGB code frames into a video file, atomically.

    Parameters
    ----------
    path : path-like
        The video (``.mp4``; the container follows the extension).
    frames : iterable of (H, W, 3) ndarray of uint8
        Display codes, RGB, in order; all of one size.
    fps : float
        Frame rate [1/s], > 0.
    size : (width, height), optional
        The frames' size, if known before the first frame (else taken from it).
    codec : str, optional
        FourCC; ``mp4v`` (MPEG-4 Part 2) is the one OpenCV's bundled FFmpeg encodes everywhere.
    force : bool, optional
        Replace an existing file.

    Returns
    -------
    int
        Frames written.

    Raises
    ------
    InputError
        A frame of another size or type; no frame at all.
    OSError
        OpenCV cannot open an encoder for ``path``.
    """
    import cv2

    from .atomic import atomic_output

    if not (np.isfinite(fps) and fps > 0):
        raise InputError(f"the frame rate must be a positive number, got {fps!r}")
    it = iter(frames)
    first = next(it, None) if size is None else None
    if size is None:
        if first is None:
            raise InputError("a video needs at least one frame")
        size = (first.shape[1], first.shape[0])
    W, H = (int(v) for v in size)
    n = 0
    with atomic_output(path, force=force) as tmp:
        fourcc = cv2.VideoWriter.fourcc(*codec)   # cv2.VideoWriter_fourcc, typed
        video = cv2.VideoWriter(str(tmp), fourcc, float(fps), (W, H))
        if not video.isOpened():
            raise OSError(f"OpenCV cannot write {Path(path).suffix or 'this'} video ({codec}) "
                          "here")
        try:
            for frame in itertools.chain([] if first is None else [first], it):
                a = np.asarray(frame)
                if a.shape != (H, W, 3) or a.dtype != np.uint8:
                    raise InputError(f"video frame {n} is {a.dtype} {a.shape}; expected "
                                     f"uint8 ({H}, {W}, 3)")
                video.write(cv2.cvtColor(a, cv2.COLOR_RGB2BGR))
                n += 1
        finally:
            video.release()
        if n == 0:
            raise InputError("a video needs at least one frame")
    return n
