"""Where decoded frames wait between the passes of an ingest: in memory, or a scratch file.

An ingest decodes every frame before it writes any row of the space, because the space file
interleaves the lights scanline by scanline and alignment needs its reference frame. The
frames wait in a :class:`FrameSpool`: one ``(n, H, W, C)`` array when the whole set fits the
memory budget (it becomes the in-memory space), otherwise an anonymous scratch file (created
unlinked, so nothing is left behind even if the process dies) holding the full-resolution
linear float32 frames back to back, read with ``pread`` — row ranges, no memory map (mapped
pages would count against the process's resident memory). Measured on 16 frames × 6 MP
(float32, 72 MB each): writing and reading them back costs 0.37 s per frame on a loaded 2-core
machine, against 0.55 s to decode the same EXR with OpenImageIO and 1.15 s for a DNG with
LibRaw, so spooling is cheaper than decoding twice (docs/memory.md).
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["FrameSpool"]


class FrameSpool:
    """``n`` frames of shape ``(H, W, C)`` float32, written once each, read by rows.

    Parameters
    ----------
    n : int
        Number of frames.
    shape : (H, W, C) tuple of int
    directory : path-like or None, optional
        Where the scratch file goes; None keeps the frames in memory.
    """

    def __init__(self, n: int, shape, *, directory=None):
        self.n = int(n)
        self.shape = tuple(int(s) for s in shape)
        self.frame_bytes = int(np.prod(self.shape)) * 4
        self._stack: np.ndarray | None = None
        self._file: Any = None
        if directory is None:
            self._stack = np.empty((self.n,) + self.shape, np.float32)
        else:
            self._file = tempfile.TemporaryFile(dir=Path(directory), prefix=".rs-spool-")

    @property
    def in_memory(self) -> bool:
        return self._stack is not None

    @property
    def stack(self) -> np.ndarray:
        """The frames in memory, ``(n, H, W, C)`` float32 (in-memory spools only)."""
        if self._stack is None:
            raise ValueError("a spool on file has no stack in memory")
        return self._stack

    def put(self, i: int, image: np.ndarray) -> None:
        """Store frame ``i`` (``(H, W, C)``, converted to float32)."""
        if tuple(image.shape) != self.shape:
            raise ValueError(f"frame {image.shape} in a spool of {self.shape}")
        if self._stack is not None:
            self._stack[i] = image
            return
        img = np.ascontiguousarray(image, np.float32)
        view = img.reshape(-1).view(np.uint8).data
        off, done = i * self.frame_bytes, 0
        while done < len(view):
            done += os.pwrite(self._file.fileno(), view[done:], off + done)

    def _read(self, i: int, y0: int, out: np.ndarray) -> None:
        W, C = self.shape[1:]
        view = out.reshape(-1).view(np.uint8).data
        off, done = i * self.frame_bytes + y0 * W * C * 4, 0
        while done < len(view):
            got = os.preadv(self._file.fileno(), [view[done:]], off + done)
            if got <= 0:
                raise OSError(f"scratch file ended at frame {i}, row {y0}")
            done += got

    def rows(self, i: int, y0: int, y1: int) -> np.ndarray:
        """Rows ``y0 … y1 − 1`` of frame ``i``, ``(y1 − y0, W, C)`` (a view in memory, a read
        from the scratch file otherwise)."""
        if self._stack is not None:
            return self._stack[i, y0:y1]
        out = np.empty((y1 - y0,) + self.shape[1:], np.float32)
        self._read(i, y0, out)
        return out

    def block(self, y0: int, y1: int) -> np.ndarray:
        """Rows ``y0 … y1 − 1`` of every frame, ``(n, y1 − y0, W, C)``: a view of the stack in
        memory (writable: pass 3 subtracts in place), one read per frame otherwise."""
        if self._stack is not None:
            return self._stack[:, y0:y1]
        out = np.empty((self.n, y1 - y0) + self.shape[1:], np.float32)
        for i in range(self.n):
            self._read(i, y0, out[i])
        return out

    def get(self, i: int) -> np.ndarray:
        """Frame ``i`` whole, ``(H, W, C)``."""
        return self.rows(i, 0, self.shape[0])

    def close(self) -> None:
        """Release the frames (the scratch file is deleted)."""
        self._stack = None
        if self._file is not None:
            self._file.close()
            self._file = None

    def __enter__(self) -> FrameSpool:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
