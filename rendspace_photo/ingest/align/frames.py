"""The frames alignment compares, and what every stage does with a motion matrix.

Checks of an input frame (:func:`_as_frame`), the points a motion is measured at (the frame's
corners and centre), the largest displacement and the rotation of a matrix, and the warp of a
moving image onto the reference grid that the estimate (:mod:`.estimate`) and its uncertainty
(:mod:`.significance`) both compare. The matrix convention is :mod:`.alignment`'s.
"""
from __future__ import annotations

import math

import numpy as np

from ...errors import InputError, ShapeError

__all__: list[str] = []   # the shared helpers of the align stages; nothing public

#: Side [px] of ECC's Gaussian pre-filter (``gaussFiltSize``).
ECC_GAUSS_SIZE = 5
#: Usable pixels a frame, an overlap or a fit needs at least (:mod:`.estimate` also asks for a
#: fraction of the frame, ``MIN_VALID_FRACTION``).
MIN_VALID_PIXELS = 256


def _cv2():
    import cv2

    return cv2

def _as_frame(image, what: str) -> np.ndarray:
    arr = np.asarray(image)
    if arr.ndim not in (2, 3) or arr.ndim == 3 and arr.shape[2] < 1:
        raise ShapeError(f"{what} must be an (H, W) or (H, W, C) image", expected="(H, W[, C])",
                         actual=arr.shape)
    if not np.issubdtype(arr.dtype, np.floating):
        raise InputError(f"{what} must hold linear floats, got dtype {arr.dtype} (decode and "
                         f"linearise integer-coded images first)")
    if min(arr.shape[:2]) < 16:
        raise ShapeError(f"{what} is too small to align", expected="at least 16×16 pixels",
                         actual=arr.shape)
    return arr if arr.ndim == 3 else arr[..., None]

def _points(box) -> np.ndarray:
    x0, y0, x1, y1 = box
    return np.array([[x0, y0, 1], [x1, y0, 1], [x0, y1, 1], [x1, y1, 1],
                     [(x0 + x1) / 2, (y0 + y1) / 2, 1]], np.float64).T

def _frame_box(shape):
    return (0.0, 0.0, shape[1] - 1.0, shape[0] - 1.0)

def _max_move(a, b, box) -> float:
    """Largest distance [px] between where ``a`` and ``b`` send a box's corners and centre."""
    pts = _points(box)
    pa, pb = a @ pts, b @ pts
    return float(np.max(np.hypot(*(pa[:2] / pa[2] - pb[:2] / pb[2]))))

def _rotation_deg(m) -> float:
    return math.degrees(math.atan2(m[1, 0] - m[0, 1], m[0, 0] + m[1, 1]))

def _warp_to_reference(mov_r, mov_ok, m):
    """Robust moving image (bilinear) and its usable mask (nearest) on the reference grid."""
    cv2 = _cv2()
    size = (mov_r.shape[1], mov_r.shape[0])
    inv = cv2.WARP_INVERSE_MAP
    ok_u8 = mov_ok.astype(np.uint8)
    if np.allclose(m[2], (0, 0, 1), rtol=0, atol=1e-12):
        warped = cv2.warpAffine(mov_r, m[:2], size, flags=cv2.INTER_LINEAR | inv)
        ok = cv2.warpAffine(ok_u8, m[:2], size, flags=cv2.INTER_NEAREST | inv)
    else:
        warped = cv2.warpPerspective(mov_r, m, size, flags=cv2.INTER_LINEAR | inv)
        ok = cv2.warpPerspective(ok_u8, m, size, flags=cv2.INTER_NEAREST | inv)
    return warped, ok.astype(bool)
