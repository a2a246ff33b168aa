"""Writing a space file block by block: the basis is never held whole.

:class:`SpaceWriter` opens the multi-layer EXR of :mod:`rendspace_photo.io.store` (through
:func:`~rendspace_photo.io.atomic.atomic_output`: a temporary file, fsync, rename) and takes the
basis in consecutive row blocks ``(N, rows, W, C)`` float32, in any block size. Each block is
rounded to half (or kept float), interleaved into the file's channel order in the same pass
(:func:`~rendspace_photo.io.halfconv.to_half_interleaved`), added to the cross-band Gram matrix
of the stored values (:class:`~rendspace_photo.gram.CrossGramSum`) and handed to OpenEXR, which
compresses its 32-scanline PIZ chunks on its own threads. Memory: the block, its interleaved
copy, and the Gram matrix (``(N·C)²`` float64: 1.6 MB for 150 RGB lights).

The Gram matrix is known only after the last block, but OpenEXR writes every header before the
first pixel, so it goes into a second, small part of the same file (``rendspace/gram``, written
after the basis; docs/file-format.md): its float64 values as pairs of uint32 pixels, lossless.
A failure at any point — a non-finite value, a value beyond the half range, a full disk —
removes the temporary file: nothing partial is left.
"""
from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from ..colourspaces import chromaticities, is_rgb_space
from ..errors import InputError, NonFiniteError, param
from ..gram import CrossGramSum
from ..space import HALF_MAX, HALF_RELATIVE_ERROR
from .atomic import atomic_output
from .oiio_files import oiio as _oiio

__all__ = ["SpaceWriter", "HEADER_KEY", "GRAM_PART", "BASIS_PART", "STORAGES", "EXR_THREADS",
           "COMPRESSIONS", "NEEDS_OPENEXR", "exr_buffer_bytes", "check_compression",
           "openexr_version"]

#: The string header attribute holding the space's JSON (:func:`rendspace_photo.io.store.header`).
HEADER_KEY = "rendspace/space"
#: EXR part names of the basis and of the stored Gram matrix.
BASIS_PART = "rendspace/basis"
GRAM_PART = "rendspace/gram"
STORAGES = ("half", "float")
#: OpenEXR's lossless compressions a space may be stored with: PIZ (the default), ZIP (16
#: lines a chunk), ZIPS and RLE (one line) and none — whose reads cost no decoding, for a
#: space read from a disk faster than PIZ decodes (about 0.3 GB/s of half values on this 2-core VM).
COMPRESSIONS = ("piz", "zip", "zips", "rle", "none", "zstd")
#: Compressions only some OpenEXR versions read and write: ``zstd`` (Zstandard with a byte
#: shuffle, one line a chunk) since OpenEXR 3.5 (2025); older readers (Nuke, Blender and
#: oiiotool built on OpenEXR ≤ 3.4) cannot open such a file, so it is never the default.
NEEDS_OPENEXR = {"zstd": (3, 5)}
#: OpenEXR's compression threads by default (one per core).
EXR_THREADS = os.cpu_count() or 1


def openexr_version() -> tuple[int, ...]:
    """The version of the OpenEXR library OpenImageIO was built with (``(3, 5, 2)``), from its
    ``library_list``; ``()`` when it does not say."""
    import re

    listing = str(_oiio().get_string_attribute("library_list"))
    m = re.search(r"openexr:OpenEXR (\d+)\.(\d+)(?:\.(\d+))?", listing)
    return tuple(int(g) for g in m.groups() if g is not None) if m else ()


def check_compression(compression: str) -> None:
    """Refuse a compression that is lossy, unknown, or that this OpenEXR cannot write (one
    :data:`NEEDS_OPENEXR` names: OpenImageIO would silently write another one instead)."""
    if compression not in COMPRESSIONS:
        raise InputError(f"unknown or lossy compression {compression!r}; valid: "
                         f"{', '.join(COMPRESSIONS)}")
    need = NEEDS_OPENEXR.get(compression)
    if need is not None and openexr_version() < need:
        have = ".".join(map(str, openexr_version())) or "unknown"
        raise InputError(f"compression {compression!r} needs OpenEXR "
                         f"{'.'.join(map(str, need))} or later; OpenImageIO here has {have}")


def exr_buffer_bytes(threads: int, chunk_bytes: int) -> int:
    """Bytes OpenEXR holds while writing with ``threads`` compression threads: two line
    buffers per thread (one without threads), each a 32-row chunk and its compressed copy.
    Measured: 32 lights × 384 px rows in half, 16 MiB more peak RSS with 2 threads than with
    none (tests/ingest/test_stream.py)."""
    return (4 * threads if threads > 0 else 2) * chunk_bytes


def _gram_spec(oiio, k: int, width: int, height: int):
    """The Gram part: ``k`` rows of ``2k`` uint32 (each float64 as its two little-endian
    words), on the basis part's display window (multi-part EXR files share one)."""
    spec = oiio.ImageSpec(2 * k, k, 1, oiio.UINT)
    spec.channelnames = ("F",)
    spec.full_x, spec.full_y, spec.full_width, spec.full_height = 0, 0, width, height
    spec.attribute("name", GRAM_PART)
    spec.attribute("compression", "zip")
    spec.attribute("rendspace/gram_layout", "n*C+c float64 as uint32 pairs, little-endian")
    return spec


class SpaceWriter:
    """A space file written row block by row block.

    Parameters
    ----------
    path : path-like
        Destination ``.exr`` (checked before any work: directory, name, existing file).
    meta : dict
        The ``rendspace/space`` header (:func:`rendspace_photo.io.store.header`): names,
        bands, lights, colour space, storage, provenance.
    shape : (N, H, W, C) tuple of int
    storage : {'half', 'float'}
    force : bool, optional
        Replace an existing file.
    gram : bool, optional
        Accumulate and store the cross-band Gram matrix (default True).
    allow_nonfinite : bool, optional
        Replace NaN/Inf by 0 (counted in :attr:`nonfinite_count`) instead of failing.
    threads : int, optional
        OpenEXR's compression threads (default :data:`EXR_THREADS`; 0: none, the least
        memory, :func:`exr_buffer_bytes`).
    compression : str, optional
        The basis part's compression, one of :data:`COMPRESSIONS` (default ``'piz'``; all are
        lossless).

    Use as a context manager; :meth:`write` the blocks top to bottom; the file appears when the
    ``with`` block ends without an error, with all ``H`` rows written.
    """

    def __init__(self, path, *, meta: dict, shape, storage: str = "half", force: bool = False,
                 gram: bool = True, allow_nonfinite: bool = False,
                 threads: int | None = None, compression: str = "piz"):
        if storage not in STORAGES:
            raise InputError(f"unknown storage {storage!r}; valid: {', '.join(STORAGES)}")
        check_compression(compression)
        self.compression = compression
        self.path = Path(path)
        if self.path.suffix.lower() != ".exr":
            raise InputError(f"a rendering space is stored as .exr, got {str(self.path)!r}")
        self.shape = tuple(int(s) for s in shape)
        self.storage = storage
        self.meta = meta
        self.force = force
        self.allow_nonfinite = allow_nonfinite
        self.threads = EXR_THREADS if threads is None else max(0, int(threads))
        N, _, _, C = self.shape
        self.gram: CrossGramSum | None = CrossGramSum(N * C) if gram else None
        self.rows_written = 0
        self.nonfinite_count = 0
        self._stats = {"max_abs": 0.0, "max_relative_error": 0.0,
                       "max_abs_error_below_2^-14": 0.0, "values_flushed_to_zero": 0}
        self._ctx: Any = None                 # the atomic_output context
        self._tmp: Path | None = None
        self._out: Any = None                 # the OpenImageIO ImageOutput
        self._pool: Any = None
        self._pending: Any = None

    # --- context ----------------------------------------------------------------------------
    def __enter__(self) -> SpaceWriter:
        oiio = _oiio()
        N, H, W, C = self.shape
        names, bands = self.meta["names"], self.meta["bands"]
        spec = oiio.ImageSpec(W, H, N * C, oiio.HALF if self.storage == "half" else oiio.FLOAT)
        spec.channelnames = tuple(f"{n}.{b}" for n in names for b in bands)
        # PIZ (lossless wavelet): on noisy photographic bases it wrote 1.9× faster than ZIP and
        # 12% smaller (4 lights × 1 MP half: 0.16 s / 12.1 MB against 0.30 s / 13.7 MB).
        spec.attribute("compression", self.compression)
        spec.attribute("name", BASIS_PART)
        spec.attribute("openexr:lineOrder", "increasingY")
        spec.attribute(HEADER_KEY, json.dumps(self.meta, sort_keys=True))
        if is_rgb_space(self.meta["colour_space"]):
            spec.attribute("chromaticities", "float[8]", chromaticities(self.meta["colour_space"]))
        specs = [spec] + ([_gram_spec(oiio, N * C, W, H)] if self.gram is not None else [])
        self._ctx = atomic_output(self.path, force=self.force)
        tmp = self._tmp = self._ctx.__enter__()
        try:
            oiio.attribute("exr_threads", self.threads if self.threads > 0 else -1)
            out = oiio.ImageOutput.create(str(tmp))
            if out is None or not out.open(str(tmp), tuple(specs)):
                msg = oiio.geterror() or (out.geterror() if out is not None else "")
                raise OSError(f"cannot write {str(self.path)!r}: {msg}")
            self._out = out
            from concurrent.futures import ThreadPoolExecutor

            self._pool = ThreadPoolExecutor(1, thread_name_prefix="exr-write")
        except BaseException as exc:
            self._ctx.__exit__(type(exc), exc, exc.__traceback__)
            raise
        return self

    def __exit__(self, exc_type, exc, tb):
        out = self._out
        try:
            try:
                self._wait()                  # the last block in flight
            except BaseException:
                if exc_type is None:
                    raise                     # otherwise the first error is the one to report
            finally:
                if self._pool is not None:
                    self._pool.shutdown(wait=True)
            if exc_type is None:
                if self.rows_written != self.shape[1]:
                    raise RuntimeError(f"{self.rows_written} of {self.shape[1]} rows written")
                if self.gram is not None:
                    self._write_gram(out)
            self._out = None
            if out is not None and not out.close() and exc_type is None:
                raise OSError(f"cannot write {str(self.path)!r}: {out.geterror()}")
        except BaseException as exc2:
            if self._out is not None:
                self._out.close()
                self._out = None
            self._ctx.__exit__(type(exc2), exc2, exc2.__traceback__)
            raise
        return self._ctx.__exit__(exc_type, exc, tb)

    # --- blocks -----------------------------------------------------------------------------
    def write(self, block: np.ndarray) -> None:
        """Write the next ``rows`` rows: ``block`` ``(N, rows, W, C)`` float32 (or float16 for
        half storage, written as it is).

        Raises
        ------
        NonFiniteError
            A NaN/Inf value (unless ``allow_nonfinite``).
        InputError
            A value beyond the half range in half storage.
        """
        N, H, W, C = self.shape
        rows = block.shape[1]
        if block.shape != (N, rows, W, C) or self.rows_written + rows > H:
            raise ValueError(f"block {block.shape} does not continue a {self.shape} basis at "
                             f"row {self.rows_written}")
        block = self._finite(block)
        if self.storage == "half" and block.dtype != np.float16:
            from .halfconv import to_half_interleaved

            inter, st = to_half_interleaved(block)
            self._add_stats(st)
        elif self.storage == "half":
            inter = np.ascontiguousarray(np.moveaxis(block, 0, 2).reshape(rows, W, N * C))
            # the largest magnitude from the bits (finite halves order as their magnitude bits;
            # numpy's float16 arithmetic is emulated, 10× slower)
            top = (block.view(np.uint16) & np.uint16(0x7FFF)).max(initial=0)
            self._add_stats({"max_abs": float(np.array(top, np.uint16).view(np.float16))})
        else:
            inter = np.ascontiguousarray(np.moveaxis(block.astype(np.float32, copy=False), 0, 2)
                                         .reshape(rows, W, N * C))
        if self._stats["max_abs"] > HALF_MAX and self.storage == "half":
            raise InputError(
                f"basis value {self._stats['max_abs']:.6g} exceeds the half-float maximum "
                f"{HALF_MAX:g}: save with {param('storage', 'float')}, or normalise the exposure "
                "to a smaller scale")
        if self.gram is not None:
            self.gram.add(inter.reshape(-1, N * C))
        y0 = self.rows_written
        self._wait()                        # one block in flight: its buffer, then this one
        self._pending = self._pool.submit(self._out.write_scanlines, y0, y0 + rows, 0, inter)
        self.rows_written += rows

    def _wait(self) -> None:
        """Wait for the block being compressed and written (OpenEXR releases the GIL: the next
        block's conversion and Gram run meanwhile)."""
        fut, self._pending = self._pending, None
        if fut is not None and not fut.result():
            raise OSError(f"cannot write {str(self.path)!r}: {self._out.geterror()}")

    def _finite(self, block: np.ndarray) -> np.ndarray:
        if block.dtype == np.float16:   # NaN/Inf: every exponent bit set (integer test, fast)
            exp = np.uint16(0x7C00)
            if not np.any((block.view(np.uint16) & exp) == exp):
                return block
        finite = np.isfinite(block)
        bad = int(block.size - np.count_nonzero(finite))
        if not bad:
            return block
        if not self.allow_nonfinite:
            N = block.shape[0]
            per = [int(block[n].size - np.count_nonzero(finite[n])) for n in range(N)]
            where = ", ".join(f"{self.meta['names'][n]}: {c}" for n, c in enumerate(per) if c)
            raise NonFiniteError(f"{bad} NaN/Inf value(s) in the basis ({where}); pass "
                                 f"{param('allow_nonfinite', True)} to replace them by 0")
        self.nonfinite_count += bad
        return np.where(finite, block, block.dtype.type(0))

    def _add_stats(self, st: dict) -> None:
        s = self._stats
        for k in ("max_abs", "max_relative_error", "max_abs_error_below_2^-14"):
            if k in st:
                s[k] = max(s[k], st[k])
        s["values_flushed_to_zero"] += st.get("values_flushed_to_zero", 0)

    def _write_gram(self, out) -> None:
        oiio = _oiio()
        N, H, W, C = self.shape
        k = N * C
        if not out.open(str(self._tmp), _gram_spec(oiio, k, W, H), "AppendSubimage"):
            raise OSError(f"cannot write {str(self.path)!r}: {out.geterror()}")
        assert self.gram is not None
        F = np.ascontiguousarray(self.gram.result(), "<f8")
        if not out.write_image(F.view("<u4").reshape(k, 2 * k, 1)):
            raise OSError(f"cannot write {str(self.path)!r}: {out.geterror()}")

    # --- results ----------------------------------------------------------------------------
    def report(self) -> dict:
        """``path``, ``storage``, ``bytes`` (after the ``with`` block), for half the measured
        rounding error, and ``nonfinite_replaced``."""
        rep: dict = {"path": str(self.path), "storage": self.storage,
                     "nonfinite_replaced": self.nonfinite_count}
        if self.path.exists():
            rep["bytes"] = self.path.stat().st_size
        if self.storage == "half":
            s = self._stats
            rep["half"] = {"relative_error_bound": HALF_RELATIVE_ERROR,
                           "max_relative_error": s["max_relative_error"],
                           "max_abs_error_below_2^-14": s["max_abs_error_below_2^-14"],
                           "values_flushed_to_zero": s["values_flushed_to_zero"]}
        return rep
