"""Put a moving frame on the reference grid: one resampling of the original frame, or none.

Only a significant motion is resampled (:mod:`.significance`); a skipped alignment returns the
frame as it is, since resampling blurs (even Lanczos-4 attenuates the highest frequencies).
"""
from __future__ import annotations

import numpy as np

from ...errors import InputError
from .alignment import Alignment
from .frames import _as_frame, _cv2

__all__ = ["INTERPOLATIONS", "apply_alignment"]

#: Interpolators of :func:`apply_alignment` (OpenCV flags, by name).
INTERPOLATIONS = ("nearest", "linear", "cubic", "lanczos4")


def _interpolation_flag(name: str) -> int:
    cv2 = _cv2()
    flags = {"nearest": cv2.INTER_NEAREST, "linear": cv2.INTER_LINEAR, "cubic": cv2.INTER_CUBIC,
             "lanczos4": cv2.INTER_LANCZOS4}
    if name not in flags:
        raise InputError(f"unknown interpolation {name!r}; valid: {', '.join(INTERPOLATIONS)}")
    return flags[name]

def apply_alignment(image, alignment: Alignment, *, interpolation: str = "lanczos4"):
    """Resample a moving frame onto the reference grid, once, from the original frame.

    ``warped(p) = image(M · p)`` for every reference pixel ``p``, ``M = alignment.matrix``. A
    ``skipped`` alignment returns the frame as it is (a float32 copy): resampling would only blur.

    Parameters
    ----------
    image : (H, W) or (H, W, C) ndarray of float, linear
        The original moving frame (any number of channels), not an already-resampled one.
    alignment : Alignment
        From :func:`estimate_alignment` on this frame.
    interpolation : {"lanczos4", "cubic", "linear", "nearest"}, optional
        OpenCV interpolator. Lanczos-4 (8×8 taps) keeps detail best.

    Returns
    -------
    warped : (H, W, C) ndarray of float32, linear
        Not clamped: Lanczos and cubic ringing can give small negative values near edges, kept as
        honest results of the interpolation. Invalid pixels are set to 0.
    valid : (H, W) ndarray of bool
        False where ``M · p`` falls outside the moving frame's pixel-centre rectangle
        ``[0, W − 1] × [0, H − 1]`` (the pixel came from outside the frame) or where the result is
        not finite (a non-finite input pixel within the kernel's reach). Near the frame's edge the
        kernel's missing taps are filled by reflection (``BORDER_REFLECT_101``).
    """
    cv2 = _cv2()
    img = _as_frame(image, "image").astype(np.float32, copy=False)
    if not isinstance(alignment, Alignment):
        raise InputError(f"alignment must be an Alignment, got {type(alignment).__name__}")
    flag = _interpolation_flag(interpolation)
    h, w, c = img.shape
    if alignment.skipped:
        out = img.copy()
        valid = np.isfinite(out).all(axis=2)
        out[~valid] = 0.0
        return out, valid
    m = np.asarray(alignment.matrix, np.float64)
    affine = np.allclose(m[2], (0, 0, 1), rtol=0, atol=1e-12)
    flags = flag | cv2.WARP_INVERSE_MAP
    parts = []
    for i in range(0, c, 4):  # OpenCV warps at most 4 channels at a time
        chunk = np.ascontiguousarray(img[..., i:i + 4])
        if affine:
            o = cv2.warpAffine(chunk, m[:2], (w, h), flags=flags, borderMode=cv2.BORDER_REFLECT_101)
        else:
            o = cv2.warpPerspective(chunk, m, (w, h), flags=flags,
                                    borderMode=cv2.BORDER_REFLECT_101)
        parts.append(o.reshape(h, w, -1))
    out = np.concatenate(parts, axis=2)
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float64)
    q = np.tensordot(m, np.stack([xs, ys, np.ones_like(xs)]), axes=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        qx, qy = q[0] / q[2], q[1] / q[2]
    tol = 1e-9
    valid = ((q[2] > 0) & (qx >= -tol) & (qx <= w - 1 + tol) & (qy >= -tol) & (qy <= h - 1 + tol)
             & np.isfinite(out).all(axis=2))
    out[~valid] = 0.0
    return out, valid
