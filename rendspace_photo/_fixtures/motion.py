"""Frames moved by a known sub-pixel transform, as ground truth for frame alignment.

A handheld or bumped camera moves between the one-light-per-frame captures. This module makes that
motion synthetically: it warps a rendered linear frame by a known transform, so an aligner's
estimate can be checked against the truth.

Truth convention
----------------
A transform is a 3×3 float64 matrix ``M`` that maps **reference** pixel coordinates to **moving**
pixel coordinates, in homogeneous form ``(x', y', w')ᵀ = M · (x, y, 1)ᵀ`` and ``(x'/w', y'/w')``.
Coordinates are x to the right, y down, and the centre of the pixel at row ``r``, column ``c`` is
``(x, y) = (c, r)`` (integers at pixel centres, as OpenCV uses them). The moving frame satisfies

.. math:: \\text{moving}(M\\,p) = \\text{reference}(p),

so warping the moving frame by *sampling it at* ``M · p`` for every reference pixel ``p`` puts it
back on the reference grid. This is the convention of OpenCV's ``findTransformECC`` (template =
reference, input = moving) and of :class:`rendspace_photo.ingest.align.Alignment`.

How a pair is made (:func:`moved_pair`)
---------------------------------------
Both frames are rendered with identical geometry (e.g.
:func:`rendspace_photo._fixtures.render_room`, one
light each). Optionally both are multiplied by the same albedo texture (the room's surfaces are
plain colours; a textured scene is what real photographs of a room look like, and multiplying the
radiance by a per-pixel albedo factor is exactly what a texture painted on the surfaces does for a
diffuse scene seen from the fixed camera). Both are then blurred by the same small Gaussian point
spread function, which makes the frames band-limited — the renders are not anti-aliased, and a
band-limited frame is one a high-quality interpolator resamples faithfully. The second frame is then
warped by the transform with Lanczos-4 interpolation, and both frames are cropped by ``margin``
pixels on every side, so every pixel of the moving frame holds real scene content (none comes from
outside the render). Optional Gaussian noise is added last, independently per frame.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "MovedPair",
    "albedo_texture",
    "affine_matrix",
    "corner_error_px",
    "euclidean_matrix",
    "moved_pair",
    "warp_frame",
]


@dataclass(frozen=True)
class MovedPair:
    """A reference frame, a moving frame and the true transform between them.

    Attributes
    ----------
    reference, moving : (H, W, C) ndarray of float32, linear
        The two frames (cropped, textured, blurred and noised alike).
    matrix : (3, 3) ndarray of float64
        True transform, reference pixel coordinates → moving pixel coordinates (module docstring).
    """

    reference: np.ndarray
    moving: np.ndarray
    matrix: np.ndarray


def euclidean_matrix(*, angle_deg: float = 0.0, shift=(0.0, 0.0), centre=(0.0, 0.0)) -> np.ndarray:
    """Rotation by ``angle_deg`` about ``centre`` followed by a shift, as a 3×3 matrix.

    Parameters
    ----------
    angle_deg : float, optional
        Rotation [°]; positive turns the x axis towards +y (clockwise as displayed, y down).
    shift : (2,) float, optional
        ``(dx, dy)`` [px] added after the rotation.
    centre : (2,) float, optional
        ``(x, y)`` [px] of the fixed point of the rotation, e.g. ``((W - 1) / 2, (H - 1) / 2)``.

    Returns
    -------
    (3, 3) ndarray of float64
    """
    a = np.deg2rad(angle_deg)
    lin = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    return affine_matrix(lin, shift=shift, centre=centre)


def affine_matrix(linear, *, shift=(0.0, 0.0), centre=(0.0, 0.0)) -> np.ndarray:
    """``p ↦ linear · (p − centre) + centre + shift`` as a 3×3 matrix.

    Parameters
    ----------
    linear : (2, 2) array_like
        Linear part (rotation, scale, shear).
    shift : (2,) float, optional
        ``(dx, dy)`` [px].
    centre : (2,) float, optional
        ``(x, y)`` [px] that ``linear`` keeps fixed.
    """
    lin = np.asarray(linear, np.float64).reshape(2, 2)
    c = np.asarray(centre, np.float64).reshape(2)
    m = np.eye(3)
    m[:2, :2] = lin
    m[:2, 2] = c + np.asarray(shift, np.float64).reshape(2) - lin @ c
    return m


def corner_error_px(estimate, truth, shape) -> float:
    """Largest distance [px] between where two transforms send the four corners and the centre.

    Parameters
    ----------
    estimate, truth : (3, 3) array_like
        Transforms in the module's convention.
    shape : tuple of int
        ``(H, W, ...)`` of the reference frame.
    """
    h, w = shape[:2]
    pts = np.array([[0, 0, 1], [w - 1, 0, 1], [0, h - 1, 1], [w - 1, h - 1, 1],
                    [(w - 1) / 2, (h - 1) / 2, 1]], np.float64).T
    a = np.asarray(estimate, np.float64) @ pts
    b = np.asarray(truth, np.float64) @ pts
    return float(np.max(np.hypot(*(a[:2] / a[2] - b[:2] / b[2]))))


def albedo_texture(shape, *, seed: int = 0, contrast: float = 0.35,
                   scales_px=(1.5, 4.0, 12.0)) -> np.ndarray:
    """A smooth random grey albedo factor, band-limited so it resamples faithfully.

    Parameters
    ----------
    shape : tuple of int
        ``(H, W)`` [px].
    seed : int, optional
        Seed of :func:`numpy.random.default_rng`.
    contrast : float, optional
        Standard deviation of the log-albedo (natural log).
    scales_px : sequence of float, optional
        Gaussian widths (σ [px]) of the noise octaves, summed with equal variance.

    Returns
    -------
    (H, W, 1) ndarray of float32
        Positive factors with geometric mean 0.6 (broadcasts over colour channels).
    """
    from scipy.ndimage import gaussian_filter

    rng = np.random.default_rng(seed)
    h, w = shape[:2]
    log_a = np.zeros((h, w))
    for s in scales_px:
        octave = gaussian_filter(rng.standard_normal((h, w)), s, mode="wrap")
        log_a += octave / octave.std()
    log_a *= contrast / log_a.std()
    return (0.6 * np.exp(log_a))[..., None].astype(np.float32)


def warp_frame(image, matrix, *, border: str = "reflect") -> np.ndarray:
    """Resample a frame so that it becomes the *moving* frame of ``matrix`` (Lanczos-4).

    Returns ``moving`` with ``moving(matrix · p) = image(p)``, i.e. it samples ``image`` at
    ``matrix⁻¹ · q`` for every output pixel ``q``.

    Parameters
    ----------
    image : (H, W) or (H, W, C) ndarray of float, linear
        Frame on the reference grid; C ≤ 4.
    matrix : (3, 3) array_like
        Reference → moving transform (module docstring); a last row ``(0, 0, 1)`` is affine.
    border : {"reflect", "zero"}, optional
        What is sampled outside ``image`` (crop it away with a margin in tests).

    Returns
    -------
    ndarray of float32, same shape as ``image``
        Linear, unclamped (Lanczos ringing can give small negative values).
    """
    import cv2

    img = np.asarray(image, np.float32)
    m = np.asarray(matrix, np.float64)
    inv = np.linalg.inv(m)
    flags = cv2.INTER_LANCZOS4 | cv2.WARP_INVERSE_MAP
    mode = cv2.BORDER_REFLECT_101 if border == "reflect" else cv2.BORDER_CONSTANT
    size = (img.shape[1], img.shape[0])
    if np.allclose(m[2], (0.0, 0.0, 1.0), rtol=0.0, atol=1e-15):
        out = cv2.warpAffine(img, inv[:2], size, flags=flags, borderMode=mode, borderValue=0)
    else:
        out = cv2.warpPerspective(img, inv, size, flags=flags, borderMode=mode, borderValue=0)
    return out.reshape(img.shape)


def moved_pair(reference, moving, matrix, *, margin: int = 16, texture=None,
               psf_sigma: float = 0.8, noise_sigma: float = 0.0, seed: int = 0) -> MovedPair:
    """Make a (reference, moving) pair whose true motion is ``matrix``.

    Parameters
    ----------
    reference, moving : (H, W, C) ndarray of float32, linear
        Two renders with identical geometry (e.g. lit by different lights). ``moving`` is warped.
    matrix : (3, 3) array_like
        True transform in the coordinates of the **cropped** frames (module docstring).
    margin : int, optional
        Pixels cropped from every side after warping; must exceed the motion at the borders so that
        no moving pixel comes from outside the render.
    texture : (H, W, 1) or (H, W, C) ndarray, optional
        Albedo factor multiplied into both frames before blurring and warping (e.g.
        :func:`albedo_texture`); ``None`` leaves the frames untextured.
    psf_sigma : float, optional
        σ [px] of the Gaussian blur applied to both frames before warping; 0 disables it.
    noise_sigma : float, optional
        Standard deviation of additive Gaussian noise, as a fraction of each frame's 99th
        percentile, added after warping and cropping.
    seed : int, optional
        Seed of the noise.

    Returns
    -------
    MovedPair
        Frames of shape ``(H − 2·margin, W − 2·margin, C)``.
    """
    import cv2

    ref: np.ndarray = np.asarray(reference, np.float32)
    mov: np.ndarray = np.asarray(moving, np.float32)
    if ref.shape != mov.shape:
        raise ValueError(f"frames differ in shape: {ref.shape} vs {mov.shape}")
    if texture is not None:
        ref = ref * texture
        mov = mov * texture
    if psf_sigma > 0:
        ref = cv2.GaussianBlur(ref, (0, 0), psf_sigma, borderType=cv2.BORDER_REFLECT_101)
        mov = cv2.GaussianBlur(mov, (0, 0), psf_sigma, borderType=cv2.BORDER_REFLECT_101)
        ref, mov = ref.reshape(reference.shape), mov.reshape(reference.shape)
    m = np.asarray(matrix, np.float64)
    t = np.array([[1.0, 0, margin], [0, 1.0, margin], [0, 0, 1.0]])
    full = t @ m @ np.linalg.inv(t)  # the same motion in the coordinates of the uncropped render
    mov = warp_frame(mov, full)
    crop = (slice(margin, ref.shape[0] - margin), slice(margin, ref.shape[1] - margin))
    ref, mov = ref[crop].copy(), mov[crop].copy()
    if noise_sigma > 0:
        rng = np.random.default_rng(seed)
        for frame in (ref, mov):
            frame += (noise_sigma * np.percentile(frame, 99)
                      * rng.standard_normal(frame.shape)).astype(np.float32)
    return MovedPair(reference=ref, moving=mov, matrix=m)
