"""Linear float → 8-bit display codes in one compiled pass, exact to the sRGB formula.

The view transform of :func:`rendspace_photo.display.to_display` — exposure, a 3×3 matrix to the
display's primaries, clipping counted then applied, the IEC 61966-2-1 transfer function — fused
with the quantisation ``round(255 · encode(v))`` that an 8-bit file stores. numpy and
colour-science do this as half a dozen float64 passes (1.04 s per 6 MP frame measured on the
development machine, issue 13); here it is one threaded pass over the pixels.

The transfer function is not evaluated per value: the code of ``v`` is looked up in a
65,536-entry table of the linear range (one step is at most 0.05 of a code) and then corrected
against the 255 exact code boundaries (the float32 ``v`` at which ``round(255 · encode(v))``
steps, found in float64), so the codes equal the float64 formula's for every float32 input,
not only to ±1 code (``tests/io/test_display_codes.py``).
"""
from __future__ import annotations

import numpy as np

from ..display import ClipReport, display_matrix
from ..errors import NonFiniteError

__all__ = ["display_codes", "encode_into", "code_boundaries", "srgb_encode", "LUT_SIZE",
           "SMALL_PIXELS"]

#: Entries of the linear-range lookup table.
LUT_SIZE = 65536
#: :func:`display_codes` encodes images of at most this many pixels in numpy
#: (:func:`_encode_numpy`, the same codes): a one-shot PNG of a small relight never imports
#: numba, whose import and cached code cost ~0.5 s per process (the startup bench rows).
SMALL_PIXELS = 1 << 21


def srgb_encode(x) -> np.ndarray:
    """IEC 61966-2-1 sRGB transfer function (inverse EOTF) of linear ``x`` in [0, 1], float64."""
    x = np.clip(np.asarray(x, dtype=np.float64), 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)


def _codes64(v) -> np.ndarray:
    """``round(255 · encode(v))`` in float64 (the reference the kernel reproduces)."""
    return np.round(255.0 * srgb_encode(v)).astype(np.int64)


_TABLES: tuple | None = None


def code_boundaries() -> tuple[np.ndarray, np.ndarray]:
    """The lookup table and the exact code boundaries.

    Returns
    -------
    lut : (LUT_SIZE,) ndarray of uint8
        Code of ``i / (LUT_SIZE − 1)``.
    edges : (257,) ndarray of float32
        ``edges[k]`` (1 ≤ k ≤ 255) is the smallest float32 ``v`` whose code is ``k``;
        ``edges[0] = −inf`` and ``edges[256] = +inf`` close the ends.
    """
    global _TABLES
    if _TABLES is None:
        lut = _codes64(np.arange(LUT_SIZE) / (LUT_SIZE - 1)).astype(np.uint8)
        k = np.arange(1, 256)
        # linear value of the half-way code (k − ½)/255 through the EOTF, then walked to the
        # first float32 whose float64 code reaches k (a few ulps either way)
        c = (k - 0.5) / 255.0
        lin = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
        e = lin.astype(np.float32)
        for _ in range(64):
            lo = _codes64(e.astype(np.float64)) >= k
            if not lo.any():
                break
            e = np.where(lo, np.nextafter(e, np.float32(-1)), e)
        for _ in range(64):
            hi = _codes64(e.astype(np.float64)) < k
            if not hi.any():
                break
            e = np.where(hi, np.nextafter(e, np.float32(2)), e)
        edges = np.concatenate([[-np.inf], e, [np.inf]]).astype(np.float32)
        _TABLES = lut, edges
    return _TABLES


def encode_into(pixels: np.ndarray, matrix, out: np.ndarray, *,
                compiled: bool = True) -> tuple[int, int, int]:
    """Display codes of linear pixels through a matrix, written into ``out``; nothing refused.

    Parameters
    ----------
    pixels : (P, 3) ndarray of float32, C-contiguous
    matrix : (3, 3) array_like
        Working space → display primaries, the exposure ``2^E`` multiplied in.
    out : (P, 3) or (P, 4) ndarray of uint8, C-contiguous
        Codes; a fourth column is set to 255 (opaque alpha, for RGBA canvases).

    compiled : bool, optional
        The compiled pass (default: the mixer and animations call this per frame); False: the
        same codes in numpy, without importing numba (:func:`display_codes` for small images).

    Returns
    -------
    over, under, nonfinite : int
        Pixels with any channel above 1 / below 0 before clipping, and pixels with a NaN/Inf
        channel (encoded as 0).
    """
    lut, edges = code_boundaries()
    M = np.ascontiguousarray(matrix, dtype=np.float32)
    if not compiled:
        return _encode_numpy(pixels, M, edges, out)
    from ._display_kernel import codes_kernel

    counts = np.zeros((max(1, min(64, pixels.shape[0] // 4096)), 3), np.int64)
    codes_kernel(pixels, M, lut, edges, out, counts)
    over, under, bad = (int(v) for v in counts.sum(axis=0))
    return over, under, bad


def _encode_numpy(pixels, M, edges, out) -> tuple[int, int, int]:
    """:func:`encode_into` in numpy, the kernel's arithmetic step for step: the float32 matrix
    product in the kernel's order, non-finite → 0, clipping, then the code ``q`` with
    ``edges[q] ≤ v < edges[q+1]`` (what the table lookup and its correction find)."""
    r, g, b = (pixels[:, c] for c in range(3))
    with np.errstate(invalid="ignore", over="ignore"):   # counted below, as in the kernel
        v = np.stack([(M[c, 0] * r + M[c, 1] * g) + M[c, 2] * b for c in range(3)], axis=1)
    nonfinite = ~np.isfinite(v)
    bad = int(np.count_nonzero(nonfinite.any(axis=1)))
    v[nonfinite] = 0.0
    over = int(np.count_nonzero((v > 1.0).any(axis=1)))
    under = int(np.count_nonzero((v < 0.0).any(axis=1)))
    np.clip(v, 0.0, 1.0, out=v)
    out[:, :3] = np.searchsorted(edges, v, side="right") - 1
    if out.shape[1] == 4:
        out[:, 3] = 255
    return over, under, bad


def display_codes(image, *, colour_space: str, display: str = "srgb", exposure: float = 0.0,
                  out: np.ndarray | None = None) -> tuple[np.ndarray, ClipReport]:
    """8-bit display codes of a linear image (what a PNG or JPEG stores).

    Parameters
    ----------
    image : (H, W, 3) array_like of float32, linear
        In the working colour space ``colour_space``.
    colour_space : str
        Working space of ``image`` (one with primaries).
    display : {'srgb', 'display-p3'}, optional
    exposure : float, optional
        Extra exposure [stops] applied before clipping.
    out : (H, W, 3) ndarray of uint8, optional
        Where to write the codes.

    Returns
    -------
    codes : (H, W, 3) ndarray of uint8
        ``round(255 · encode(clip(2^E · M · rgb, 0, 1)))``, M the matrix to the display's
        primaries (:func:`rendspace_photo.display.display_matrix`).
    report : ClipReport
        Pixels with any channel above 1 or below 0 before clipping.

    Raises
    ------
    NonFiniteError
        The image holds NaN or infinite values (after the matrix): nothing is returned.
    """
    from ..errors import InputError

    img = np.ascontiguousarray(image, dtype=np.float32)
    if img.ndim != 3 or img.shape[2] != 3:
        raise InputError(f"a display image needs 3 bands, got shape {img.shape}")
    M = (display_matrix(colour_space, display) * (2.0 ** float(exposure))).astype(np.float32)
    H, W = img.shape[:2]
    flat = img.reshape(-1, 3)
    if out is None:
        out = np.empty((H, W, 3), np.uint8)
    elif out.shape != (H, W, 3) or out.dtype != np.uint8 or not out.flags.c_contiguous:
        raise InputError(f"out must be a C-contiguous ({H}, {W}, 3) uint8 array")
    over, under, bad = encode_into(flat, M, out.reshape(-1, 3),
                                   compiled=flat.shape[0] > SMALL_PIXELS)
    if bad:
        raise NonFiniteError(f"the result has NaN/Inf values in {bad} pixel(s) of "
                             f"{flat.shape[0]} (weights or exposure beyond the float32 range?); "
                             "nothing written")
    n = flat.shape[0]
    return out, ClipReport(pixels=n, over=over, under=under, over_fraction=over / max(n, 1),
                           under_fraction=under / max(n, 1))
