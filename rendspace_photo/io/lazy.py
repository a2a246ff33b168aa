"""A basis opened, not read: row blocks of a space file decoded on demand.

:class:`LazyBasis` stands for the ``(N, H, W, C)`` basis of a space file (``io/store.py``) and
reads scanline blocks of it when asked (:meth:`LazyBasis.read_rows`), optionally only the
channels of some lights. The file stays the multi-layer scanline EXR that other tools read; a
block read decodes the EXR chunks (32 scanlines for PIZ) that cover its rows, so blocks of a
multiple of 32 rows decode every chunk once. Memory of a read: the block as stored plus one copy
in basis order, ``2 · n · rows · W · C · itemsize`` bytes for ``n`` lights. Measurements behind
the layout are in ``docs/file-format.md``.

Nothing is cached between reads: every block is read from the file (or the page cache).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import FormatError, NonFiniteError, param
from .oiio_files import _oiio, open_input

__all__ = ["LazyBasis"]


class LazyBasis:
    """The basis of a space file, read in row blocks.

    Parameters
    ----------
    path : path-like
        A space file (its header already validated by the caller).
    channels : sequence of int
        File channel index of every basis value, light-major: entry ``n·C + c`` is light ``n``,
        band ``c``.
    shape : (N, H, W, C) tuple of int
    dtype : numpy dtype
        float16 (half files) or float32.
    allow_nonfinite : bool, optional
        Replace NaN/Inf by 0 in every block read (as :class:`~rendspace_photo.RenderingSpace`
        does for an in-memory basis); otherwise a block holding one is a
        :class:`~rendspace_photo.errors.NonFiniteError`.

    Attributes
    ----------
    shape, dtype, ndim, nbytes, itemsize
        As for the ndarray it stands for (``nbytes``: of the whole basis in memory).
    """

    def __init__(self, path, channels, shape, dtype, *, allow_nonfinite: bool = False):
        self.path = Path(path)
        self.channels = np.asarray(channels, dtype=np.int64)
        self.shape = tuple(int(s) for s in shape)
        self.dtype = np.dtype(dtype)
        self.allow_nonfinite = bool(allow_nonfinite)
        if self.channels.shape != (self.shape[0] * self.shape[3],):
            raise FormatError(f"{str(self.path)!r}: channel map does not match the basis shape")

    ndim = 4

    @property
    def itemsize(self) -> int:
        return self.dtype.itemsize

    @property
    def nbytes(self) -> int:
        """Bytes of the whole basis in memory (what :meth:`read_all` allocates)."""
        N, H, W, C = self.shape
        return N * H * W * C * self.itemsize

    def row_bytes(self, lights=None) -> int:
        """Bytes one scanline takes in :meth:`read_rows` of ``lights`` (default all): the file's
        channel range covering them plus the copy in basis order."""
        N, _, W, C = self.shape
        idx = np.arange(N) if lights is None else np.asarray(lights, dtype=np.int64)
        if idx.size == 0:
            return 0
        want = self.channels.reshape(N, C)[idx]
        span = int(want.max()) - int(want.min()) + 1
        # the file's buffer, the block, and one light's copy and finiteness mask
        return (span + idx.size * C + C) * W * self.itemsize + C * W

    def read_rows(self, y0: int, y1: int, lights=None, *, check_finite: bool = True
                  ) -> np.ndarray:
        """Rows ``y0 … y1 − 1`` of the basis, ``(n, y1 − y0, W, C)``, as stored.

        Parameters
        ----------
        y0, y1 : int
            Row range, ``0 ≤ y0 < y1 ≤ H``.
        lights : sequence of int, optional
            Basis indices of the lights to read (default all), in the order wanted. Only the
            file's channel range covering them is decoded.
        check_finite : bool, optional
            False: return NaN/Inf as stored (for a caller that checks them itself).

        Raises
        ------
        FormatError
            The file cannot be read (changed or truncated since it was opened).
        NonFiniteError
            A NaN/Inf value and ``allow_nonfinite`` is off.
        """
        N, H, W, C = self.shape
        y0, y1 = int(y0), int(y1)
        if not 0 <= y0 < y1 <= H:
            raise FormatError(f"row range {y0}…{y1} outside the basis (0…{H})")
        idx = np.arange(N) if lights is None else np.asarray(lights, dtype=np.int64)
        want = self.channels.reshape(N, C)[idx]                       # (n, C) file channels
        ch0, ch1 = int(want.min()), int(want.max()) + 1
        oiio = _oiio()
        inp = open_input(self.path)
        try:
            spec = inp.spec()
            if (spec.width, spec.height) != (W, H) or spec.nchannels < ch1:
                raise FormatError(f"{str(self.path)!r} changed since it was opened")
            fmt = oiio.HALF if self.dtype == np.float16 else oiio.FLOAT
            data = inp.read_scanlines(0, 0, y0, y1, 0, ch0, ch1, fmt)
            if data is None:
                raise FormatError(f"cannot read rows {y0}…{y1} of {str(self.path)!r}: "
                                  f"{inp.geterror()}")
        finally:
            inp.close()
        data = np.asarray(data).reshape(y1 - y0, W, ch1 - ch0)
        out = np.empty((len(idx), y1 - y0, W, C), self.dtype)
        bad = 0
        for i in range(len(idx)):           # one light at a time: the temporaries stay small
            out[i] = data[:, :, want[i] - ch0]
            if check_finite:
                finite = np.isfinite(out[i])
                if not finite.all():
                    bad += int(finite.size - np.count_nonzero(finite))
                    out[i][~finite] = 0
        del data
        if bad and not self.allow_nonfinite:
            raise NonFiniteError(
                f"{bad} NaN/Inf value(s) in rows {y0}…{y1} of {str(self.path)!r}; pass "
                f"{param('allow_nonfinite', True)} to replace them by 0")
        return out

    def read_all(self, *, check_finite: bool = True) -> np.ndarray:
        """The whole basis ``(N, H, W, C)`` in memory (``nbytes`` bytes plus one block)."""
        N, H, W, C = self.shape
        out = np.empty(self.shape, self.dtype)
        rows = max(32, (64 << 20) // max(1, self.row_bytes()) // 32 * 32)
        for y0 in range(0, H, rows):
            y1 = min(H, y0 + rows)
            out[:, y0:y1] = self.read_rows(y0, y1, check_finite=check_finite)
        return out

    def __repr__(self) -> str:
        N, H, W, C = self.shape
        return f"LazyBasis({str(self.path)!r}, {N}×{H}×{W}×{C} {self.dtype})"
