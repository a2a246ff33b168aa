"""Synthetic RAW captures: DNG files written from linear renders, with known truth.

A capture is the scene radiance (linear Rec.709/sRGB primaries, D65) seen through a simulated
camera: a colour matrix (``COLOR_MATRIX``, DNG ColorMatrix1 = XYZ → camera, D65 calibration), an
exposure ``E = t · (ISO/100) / N²``, a gain (``FULL_SCALE_RADIANCE``: the radiance that fills the
sensor at E = 1/(60·64), i.e. 1/60 s, f/8, ISO 100), an RGGB Bayer mosaic, black and white
levels, Poisson–Gaussian noise and clipping. The file is a plain DNG written with tifffile alone
(see ``shared/notes/raw.md``): a uint16 CFA plane and the DNG/EXIF tags LibRaw needs.

Truth convention: the camera signal as a fraction of full scale is

.. math:: f = \\mathrm{clip}\\left(\\frac{E}{E_0}\\,\\frac{C\\,\\rho}{\\rho_{fs}}, 0, 1\\right),
   \\qquad C = \\operatorname{rownorm}(M_{XYZ\\to cam}\\,M_{sRGB\\to XYZ})

so that white (1, 1, 1) at full scale gives equal camera channels after the daylight white
balance LibRaw derives from the matrix, and a decode with that white balance and LibRaw's
``rgb_cam`` returns ``ρ · (E/E0) / ρ_fs`` in sRGB primaries.
"""
from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime
from fractions import Fraction
from pathlib import Path

import numpy as np

__all__ = ["COLOR_MATRIX", "FULL_SCALE_RADIANCE", "REFERENCE_EXPOSURE", "CameraModel",
           "exposure_value", "camera_signal", "write_dng"]

#: DNG ColorMatrix1 (XYZ → camera RGB) of the simulated camera, D65 calibration; the values are
#: of the size real cameras have (off-diagonal crosstalk, a weak blue channel).
COLOR_MATRIX = np.array([[0.80, -0.20, -0.05],
                         [-0.40, 1.20, 0.15],
                         [-0.05, 0.10, 0.60]])
#: Exposure (t · ISO/100 / N²) the gain refers to: 1/60 s, f/8, ISO 100.
REFERENCE_EXPOSURE = (1 / 60) / 64.0
#: Radiance (sRGB-linear units of the render) that reaches full scale at REFERENCE_EXPOSURE.
FULL_SCALE_RADIANCE = 1.0


@dataclass(frozen=True)
class CameraModel:
    """The simulated camera: levels, noise and the 2×2 CFA (0 = R, 1 = G, 2 = B)."""

    black: int = 512
    white: int = 15000
    full_well: float = 20000.0      # electrons at full scale (shot noise)
    read_noise: float = 2.0         # counts, Gaussian
    cfa: tuple = (0, 1, 1, 2)       # RGGB
    color_matrix: tuple = tuple(COLOR_MATRIX.ravel())
    saturation: int | None = None   # counts where the sensor clips, if below the white level

    def camera_from_srgb(self) -> np.ndarray:
        """(3, 3) linear sRGB → camera RGB signal, scaled so the green row sums to 1."""
        import colour

        m = np.asarray(self.color_matrix, float).reshape(3, 3)
        srgb = colour.RGB_COLOURSPACES["sRGB"]
        cam = m @ srgb.matrix_RGB_to_XYZ
        # LibRaw's daylight multipliers are 1/rowsum (green = 1) and its rgb_cam inverts the
        # row-normalised matrix, so a decode returns the radiance when the green row sums to 1.
        return cam / cam[1].sum()

    def white_balance_raw(self) -> np.ndarray:
        """Daylight white-balance multipliers (R, G, B), green = 1, as LibRaw derives them."""
        import colour

        m = np.asarray(self.color_matrix, float).reshape(3, 3)
        s = (m @ colour.RGB_COLOURSPACES["sRGB"].matrix_RGB_to_XYZ).sum(axis=1)
        return s[1] / s


def exposure_value(time: float, f_number: float, iso: float) -> float:
    """Relative exposure ``t · (ISO/100) / N²`` [s]."""
    return float(time) * float(iso) / 100.0 / float(f_number) ** 2


def camera_signal(radiance, *, time, f_number, iso, camera: CameraModel = CameraModel()):
    """Noise-free camera RGB signal as a fraction of full scale (unclipped), (H, W, 3) float64."""
    e = exposure_value(time, f_number, iso) / REFERENCE_EXPOSURE
    cam = np.asarray(radiance, float) @ camera.camera_from_srgb().T
    return cam * (e / FULL_SCALE_RADIANCE)


def _rational(v: float, max_den: int = 1_000_000) -> tuple[int, int]:
    f = Fraction(float(v)).limit_denominator(max_den)
    return f.numerator, f.denominator


def write_dng(path, radiance, *, time: float, f_number: float = 8.0, iso: float = 100.0,
              camera: CameraModel = CameraModel(), rng=None, noise: bool = True,
              timestamp: datetime | None = None, iso_tag: bool = True,
              exif_values: dict | None = None, color_matrix: bool = True) -> dict:
    """Write one synthetic RAW capture of ``radiance`` as a DNG.

    Parameters
    ----------
    path : path-like
        Output ``.dng``.
    radiance : (H, W, 3) array_like, linear sRGB primaries
        Scene radiance; H and W must be even (one whole CFA tile per 2×2).
    time, f_number, iso : float
        Exposure time [s], f-number, ISO; written as EXIF ExposureTime, FNumber and
        ISOSpeedRatings (LibRaw ignores the last in a DNG's main IFD; tifffile reads it).
    camera : CameraModel, optional
    rng : numpy.random.Generator, optional
        Noise source (required when ``noise``).
    noise : bool, optional
        Poisson shot noise (``camera.full_well`` electrons at full scale) plus Gaussian read noise.
    timestamp : datetime, optional
        Written as DateTime/DateTimeOriginal, with OffsetTimeOriginal if it is time-zone aware.
    iso_tag : bool, optional
        Leave ISOSpeedRatings out when False (a file with missing metadata).
    exif_values : dict, optional
        Values written instead of the true ones, ``{"ExposureTime": v, "FNumber": v,
        "ISOSpeedRatings": v}`` (``None`` leaves the tag out): placeholders such as 0, as
        cameras without the data write them. The signal still follows ``time``/``f_number``/``iso``.
    color_matrix : bool, optional
        Leave ColorMatrix1 and CalibrationIlluminant1 out when False (a camera LibRaw holds
        no matrix for).

    Returns
    -------
    dict
        ``signal`` (H, W, 3) float64 fraction of full scale before clipping and noise,
        ``cfa`` (H, W) uint16 written, ``clipped`` (H, W) bool photosites at the white level
        (or at ``camera.saturation``).
    """
    import tifffile

    rad = np.asarray(radiance, float)
    H, W = rad.shape[:2]
    if rad.ndim != 3 or rad.shape[2] != 3 or H % 2 or W % 2:
        raise ValueError(f"radiance must be (H, W, 3) with even H, W, got {rad.shape}")
    sig = camera_signal(rad, time=time, f_number=f_number, iso=iso, camera=camera)
    plane = np.empty((H, W))
    for k, c in enumerate(camera.cfa):
        dy, dx = divmod(k, 2)
        plane[dy::2, dx::2] = sig[dy::2, dx::2, c]
    rng_span = camera.white - camera.black
    if noise:
        if rng is None:
            raise ValueError("noise needs an rng")
        electrons = rng.poisson(np.clip(plane, 0, 2) * camera.full_well)
        plane = (electrons / camera.full_well
                 + rng.normal(0, camera.read_noise / rng_span, plane.shape))
    top = camera.white if camera.saturation is None else min(camera.white, camera.saturation)
    counts = np.clip(np.rint(camera.black + plane * rng_span), 0, top)
    cfa = counts.astype(np.uint16)
    neutral = 1.0 / camera.white_balance_raw()
    cm = np.asarray(camera.color_matrix, float)
    tags: list = [
        (50706, "B", 4, (1, 4, 0, 0), True),                       # DNGVersion
        (50708, "s", 0, "Rendspace Synthetic Camera", True),       # UniqueCameraModel
        (271, "s", 0, "Rendspace", True),                          # Make
        (272, "s", 0, "Synthetic", True),                          # Model
        (33421, "H", 2, (2, 2), True),                             # CFARepeatPatternDim
        (33422, "B", 4, tuple(camera.cfa), True),                  # CFAPattern
        (50714, "H", 1, (camera.black,), True),                    # BlackLevel
        (50717, "H", 1, (camera.white,), True),                    # WhiteLevel
        (50721, 10, 9, tuple(x for v in cm for x in _rational(v, 10000)), True),  # ColorMatrix1
        (50778, "H", 1, (21,), True),                              # CalibrationIlluminant1 D65
        # AsShotNeutral
        (50728, 5, 3, tuple(x for v in neutral for x in _rational(v, 100000)), True),
        (33434, 5, 1, _rational(time), True),                      # ExposureTime
        (33437, 5, 1, _rational(f_number, 100), True),             # FNumber
    ]
    if iso_tag:
        tags.append((34855, "H", 1, (int(round(iso)),), True))     # ISOSpeedRatings
    for name, v in (exif_values or {}).items():
        code = {"ExposureTime": 33434, "FNumber": 33437, "ISOSpeedRatings": 34855}[name]
        tags = [t for t in tags if t[0] != code]
        if v is not None:
            tags.append((code, "H", 1, (int(v),), True) if code == 34855 else
                        (code, 10 if v < 0 else 5, 1, (0, 1) if v == 0 else _rational(v), True))
    if not color_matrix:
        tags = [t for t in tags if t[0] not in (50721, 50778)]
    if timestamp is not None:
        stamp = timestamp.strftime("%Y:%m:%d %H:%M:%S")
        tags += [(306, "s", 0, stamp, True), (36867, "s", 0, stamp, True)]
        off = timestamp.utcoffset()
        if off is not None:
            minutes = int(off.total_seconds() // 60)
            sign = "+" if minutes >= 0 else "-"
            tags.append((36881, "s", 0, f"{sign}{abs(minutes) // 60:02d}:{abs(minutes) % 60:02d}",
                         True))                                    # OffsetTimeOriginal
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    tifffile.imwrite(str(path), cfa, photometric=32803, extratags=tags)
    return {"signal": sig, "cfa": cfa, "clipped": cfa >= top}
