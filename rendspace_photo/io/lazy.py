"""A basis opened, not read: row blocks of a space file decoded on demand.

:class:`LazyBasis` stands for the ``(N, H, W, C)`` basis of a space file (``io/store.py``) and
reads scanline blocks of it when asked (:meth:`LazyBasis.read_rows`), optionally only the
channels of some lights. The file stays the multi-layer scanline EXR that other tools read; a
block read decodes the EXR chunks (32 scanlines for PIZ) that cover its rows, so blocks of a
multiple of 32 rows decode every chunk once.

Memory of a read: the block in basis order, ``n · rows · W · C · itemsize`` bytes for ``n``
lights, plus a fixed :meth:`LazyBasis.read_overhead` per decoder that does not grow with the
block: each decoder decodes one chunk-aligned step at a time, and OpenEXR decodes a chunk with
*every* channel of the file, whichever were asked for. Measured (OpenImageIO 3, PIZ, 768 px
wide, half): reading 32 rows of one light of a 144-light file raised the peak RSS by 59 MB, 2.8×
the chunk's 21 MB of decoded channels, and each further chunk decoded at once (the OpenImageIO
thread pool) by 47 MB more — so a read spanning many chunks in one call cost ``threads × 2.5``
chunks outside any budget. A read therefore runs ``threads`` decoders of its own (each its own
``ImageInput``, taking the next step in file order; OpenImageIO releases the GIL while it
decodes), as many as the budget of the pass holds (:meth:`LazyBasis.read_threads`, counted by
:func:`rendspace_photo.blocks.read_overhead`), and de-interleaves each step into the block as it
comes (:mod:`._read_kernel`, compiled, for blocks of :data:`COMPILED_MIN_VALUES` or more).
Measurements behind the layout are in ``docs/file-format.md``.

Nothing is cached between reads: every block is read from the file (or the page cache).
"""
from __future__ import annotations

import os
import sys
import threading
from pathlib import Path

import numpy as np

from ..errors import FormatError, NonFiniteError, param
from .oiio_files import _oiio, open_input

__all__ = ["LazyBasis", "CHUNK_ROWS", "DECODE_FACTOR", "MAX_THREADS", "COMPILED_MIN_VALUES"]

#: Scanlines per chunk of each OpenEXR compression (OpenEXR's "Reading and Writing Image Files":
#: none, RLE and ZIPS one line; ZIP and PXR24 16; PIZ, B44(A) and DWAA 32; DWAB 256; ZSTD, new in
#: OpenEXR 3.5, one: counted from a file's offset table here). Another name is taken as the
#: largest.
CHUNK_ROWS = {"none": 1, "rle": 1, "zips": 1, "zstd": 1, "zip": 16, "pxr24": 16, "piz": 32,
              "b44": 32, "b44a": 32, "dwaa": 32, "dwab": 256}
#: Peak memory of decoding one chunk, in units of its decoded bytes (every channel of the file):
#: 2.8 measured for PIZ (the compressed buffer, the wavelet buffer, the decoded lines); rounded
#: up.
DECODE_FACTOR = 3
#: Scanlines decoded per call at the least (chunks of fewer lines are read together, so a
#: one-line compression does not make one call per line).
MIN_READ_ROWS = 32
#: Decoders a read may run side by side at most (:meth:`LazyBasis.read_threads`; each holds
#: one step): the machine's cores, at most 8.
MAX_THREADS = max(1, min(8, os.cpu_count() or 1))
#: Blocks of at least this many values are de-interleaved by the compiled loop
#: (:mod:`._read_kernel`, numba) once numba is loaded (a kernel pass loads it); smaller ones in
#: numpy.
COMPILED_MIN_VALUES = 1 << 20
#: While numba is not loaded, the basis must hold this many times more values (a pass reads it
#: all): importing numba and its cached loop costs about 1 s here against a few ns saved per
#: value (``rendspace info`` of the demo room's 2.6 M values took 1.24–1.45 s with the import,
#: 0.42–0.57 s without, load 1–3).
IMPORT_FACTOR = 256
#: The exponent bits of a float of each item size: all set means NaN or Inf.
_EXPONENT = {2: 0x7C00, 4: 0x7F800000}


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
    file_channels : int, optional
        Channels of the file (default: the highest basis channel + 1); a chunk decodes all.
    compression : str, optional
        The file's compression (the ``compression`` attribute), which sets the chunk height
        (:data:`CHUNK_ROWS`; default ``"piz"``).

    Attributes
    ----------
    shape, dtype, ndim, nbytes, itemsize
        As for the ndarray it stands for (``nbytes``: of the whole basis in memory).
    """

    def __init__(self, path, channels, shape, dtype, *, allow_nonfinite: bool = False,
                 file_channels: int | None = None, compression: str = "piz"):
        self.path = Path(path)
        self.channels = np.asarray(channels, dtype=np.int64)
        self.shape = tuple(int(s) for s in shape)
        self.dtype = np.dtype(dtype)
        self.allow_nonfinite = bool(allow_nonfinite)
        if self.channels.shape != (self.shape[0] * self.shape[3],):
            raise FormatError(f"{str(self.path)!r}: channel map does not match the basis shape")
        top = int(self.channels.max()) + 1 if self.channels.size else 0
        self.file_channels = max(top, int(file_channels or 0))
        name = str(compression or "none").split(":")[0].lower()
        chunk = CHUNK_ROWS.get(name, max(CHUNK_ROWS.values()))
        #: scanlines decoded per call: whole chunks, at least MIN_READ_ROWS
        self.read_step = chunk * max(1, -(-MIN_READ_ROWS // chunk))
        #: decoders a read may run side by side (:meth:`read_threads`)
        self.max_threads = MAX_THREADS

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
        """Bytes one scanline of the block :meth:`read_rows` returns for ``lights`` (default
        all) takes; the decoding costs :meth:`read_overhead` on top, whatever the rows."""
        N, _, W, C = self.shape
        n = N if lights is None else len(lights)
        return n * W * C * self.itemsize

    def step_overhead(self, lights=None) -> int:
        """Bytes one decoder holds while it decodes a step of :attr:`read_step` scanlines:
        :data:`DECODE_FACTOR` × every channel of the file, the channel range covering
        ``lights`` as returned by the decoder, and a finiteness mask of one light's step."""
        N, H, W, C = self.shape
        idx = np.arange(N) if lights is None else np.asarray(lights, dtype=np.int64)
        if idx.size == 0:
            return 0
        want = self.channels.reshape(N, C)[idx]
        span = int(want.max()) - int(want.min()) + 1
        rows = min(H, self.read_step)
        return rows * W * ((DECODE_FACTOR * self.file_channels + span) * self.itemsize + C)

    def read_overhead(self, lights=None, *, threads: int = 1) -> int:
        """Bytes a read on ``threads`` decoders holds besides its block, whatever its rows:
        ``threads`` × :meth:`step_overhead` (each decoder holds one step at a time)."""
        return max(1, int(threads)) * self.step_overhead(lights)

    def read_threads(self, budget: int, lights=None) -> int:
        """Decoders a block read of ``budget`` bytes (block and decoders together) runs: the
        most, up to :attr:`max_threads`, whose steps in flight leave a block of at least one
        step per decoder; 1 when even two do not fit."""
        per = self.step_overhead(lights)
        step = min(self.shape[1], self.read_step) * self.row_bytes(lights)
        t = max(1, min(self.max_threads, int(budget) // max(1, per + step)))
        return t

    def read_rows(self, y0: int, y1: int, lights=None, *, check_finite: bool = True,
                  out: np.ndarray | None = None, threads: int = 1) -> np.ndarray:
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
        out : (n, y1 − y0, W, C) ndarray, optional
            Where to write the block (a view of a larger array is fine), else a new array.
        threads : int, optional
            Decoders run side by side (each its own ``ImageInput``, taking the next
            chunk-aligned step in file order): a read holds ``threads`` ×
            :meth:`step_overhead` besides its block (:meth:`read_overhead`). The result does not
            depend on it.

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
        if out is None:
            out = np.empty((len(idx), y1 - y0, W, C), self.dtype)
        elif out.shape != (len(idx), y1 - y0, W, C) or out.dtype != self.dtype:
            raise FormatError(f"out must be {(len(idx), y1 - y0, W, C)} {self.dtype}, got "
                              f"{out.shape} {out.dtype}")
        step = self.read_step
        # chunk-aligned steps: a call spanning k chunks would decode them at once in OpenImageIO's
        # thread pool, each with every channel of the file, outside the budget (read_overhead)
        cuts = [y0] + list(range((y0 // step + 1) * step, y1, step)) + [y1]
        steps = list(zip(cuts[:-1], cuts[1:]))
        compiled = out.size >= COMPILED_MIN_VALUES and (
            "numba" in sys.modules or N * H * W * C >= COMPILED_MIN_VALUES * IMPORT_FACTOR)
        todo = iter(steps)
        lock = threading.Lock()

        def decoder() -> int:   # one ImageInput, the next step until none is left
            bad = 0
            inp = open_input(self.path, streamed=True)
            try:
                spec = inp.spec()
                if (spec.width, spec.height) != (W, H) or spec.nchannels < int(want.max()) + 1:
                    raise FormatError(f"{str(self.path)!r} changed since it was opened")
                while True:
                    with lock:
                        ab = next(todo, None)
                    if ab is None:
                        return bad
                    bad += self._decode_step(inp, ab[0], ab[1], want, out[:, ab[0] - y0:ab[1] - y0],
                                             check_finite, compiled)
            finally:
                inp.close()

        threads = max(1, min(int(threads), len(steps)))
        if threads == 1:
            bad = decoder()
        else:
            from concurrent.futures import ThreadPoolExecutor

            with ThreadPoolExecutor(threads, thread_name_prefix="rendspace-read") as pool:
                futures = [pool.submit(decoder) for _ in range(threads)]
                bad = sum(f.result() for f in futures)
        if bad and not self.allow_nonfinite:
            raise NonFiniteError(
                f"{bad} NaN/Inf value(s) in rows {y0}…{y1} of {str(self.path)!r}; pass "
                f"{param('allow_nonfinite', True)} to replace them by 0")
        return out

    def _decode_step(self, inp, a: int, b: int, want: np.ndarray, part: np.ndarray,
                     check_finite: bool, compiled: bool) -> int:
        """Decode rows ``a … b − 1`` (within one step) into ``part`` ``(n, b − a, W, C)``;
        the NaN/Inf values found (and replaced by 0) when ``check_finite``."""
        W = self.shape[2]
        ch0, ch1 = int(want.min()), int(want.max()) + 1
        oiio = _oiio()
        fmt = oiio.HALF if self.dtype == np.float16 else oiio.FLOAT
        data = inp.read_scanlines(0, 0, a, b, 0, ch0, ch1, fmt)
        if data is None:
            raise FormatError(f"cannot read rows {a}…{b} of {str(self.path)!r}: "
                              f"{inp.geterror()}")
        data = np.asarray(data).reshape(b - a, W, ch1 - ch0)
        rel = want - ch0
        if compiled:
            from ._read_kernel import deinterleave

            bits = np.uint16 if self.itemsize == 2 else np.uint32
            mask = bits(_EXPONENT[self.itemsize] if check_finite else 0)
            return int(deinterleave(np.ascontiguousarray(data).view(bits), rel,
                                    part.view(bits), mask))
        bad = 0
        for i in range(len(rel)):   # one light at a time: the temporaries stay small
            light = part[i]
            light[...] = data[:, :, rel[i]]
            if check_finite:
                finite = np.isfinite(light)
                if not finite.all():
                    bad += int(finite.size - np.count_nonzero(finite))
                    light[~finite] = 0
        return bad

    def read_all(self, *, check_finite: bool = True) -> np.ndarray:
        """The whole basis ``(N, H, W, C)`` in memory (``nbytes`` bytes plus one read's
        :meth:`read_overhead`)."""
        N, H, W, C = self.shape
        out = np.empty(self.shape, self.dtype)
        rows = max(32, (64 << 20) // max(1, self.row_bytes()) // 32 * 32)
        for y0 in range(0, H, rows):
            y1 = min(H, y0 + rows)
            self.read_rows(y0, y1, check_finite=check_finite, out=out[:, y0:y1])
        return out

    def __repr__(self) -> str:
        N, H, W, C = self.shape
        return f"LazyBasis({str(self.path)!r}, {N}×{H}×{W}×{C} {self.dtype})"
