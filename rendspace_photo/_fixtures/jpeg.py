"""Exposure brackets with known ground truth, for response recovery and HDR merging.

Two kinds of bracket are made from a linear radiance image (e.g. ``render_room(...).all_on``):

*Display-referred* brackets (:func:`display_bracket`) pass the exposure
``X = gain · radiance · t`` of each frame through a KNOWN camera response
(:class:`CameraResponse`) and quantise to 8-bit codes, as a camera's JPEG engine does;
:func:`write_bracket` stores them as JPEG or PNG through OpenImageIO with the EXIF
``ExposureTime``. The truth inverse response (:meth:`CameraResponse.table`) and the truth
radiance come with them.

*Linear* brackets (:func:`linear_bracket`) model a RAW sensor: the signal of frame ``k`` as a
fraction of full scale is ``level = clip(radiance · e_k + noise, 0, 1)`` and the frame, exposure
normalised to the common scene-referred scale, is ``level / e_k`` — so clipped pixels read too
dark, as they do in a real camera.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = [
    "CameraResponse",
    "DEFAULT_RESPONSE",
    "DisplayBracket",
    "LinearBracket",
    "display_bracket",
    "linear_bracket",
    "write_bracket",
]

#: The code every channel of :class:`CameraResponse` maps exposure 1 to (the camera is white
#: balanced at mid grey: a neutral exposure of 1 gives R = G = B = 128).
MID_CODE = 128


@dataclass(frozen=True)
class CameraResponse:
    """A smooth, monotone, per-channel camera response: a gamma curve with a soft shoulder.

    .. math::  v_c(X) = \\frac{u}{(1 + u^{n_c})^{1/n_c}}, \\qquad u = (s_c X)^{1/\\gamma_c}

    ``v`` is the normalised code (code / 255), ``X`` the exposure (radiance × time × gain);
    ``s_c`` is chosen so that ``v_c(1) = 128/255`` in every channel, so neutral exposure 1 is
    encoded as neutral code 128 and the inverse response is 1 at code 128 in every channel.

    Parameters
    ----------
    gamma : (3,) float
        Per-channel power of the toe (R, G, B); > 0.
    shoulder : (3,) float
        Per-channel sharpness ``n`` of the shoulder; larger is a harder knee.
    """

    gamma: tuple[float, float, float] = (2.0, 2.2, 2.5)
    shoulder: tuple[float, float, float] = (2.5, 3.0, 4.0)

    def _params(self):
        g = np.asarray(self.gamma, np.float64)
        n = np.asarray(self.shoulder, np.float64)
        m = MID_CODE / 255.0
        u0 = m / (1.0 - m ** n) ** (1.0 / n)
        return g, n, u0 ** g

    def encode(self, exposure) -> np.ndarray:
        """Normalised codes ``v`` in [0, 1) of exposures (..., 3) ≥ 0 (float64, unquantised)."""
        g, n, s = self._params()
        u = (s * np.maximum(np.asarray(exposure, np.float64), 0.0)) ** (1.0 / g)
        return u / (1.0 + u ** n) ** (1.0 / n)

    def decode(self, v) -> np.ndarray:
        """Exposure of normalised codes ``v`` (..., 3) in [0, 1): inverse of :meth:`encode`."""
        g, n, s = self._params()
        v = np.asarray(v, np.float64)
        u = v / (1.0 - v ** n) ** (1.0 / n)
        return u ** g / s

    def table(self) -> np.ndarray:
        """(256, 3) float64: truth exposure of each code 0…255 (code 255 taken at 254.5/255).

        Equals 1 at code 128 in every channel, like
        :class:`rendspace_photo.ingest.response.ResponseCurve`.
        """
        codes = np.minimum(np.arange(256, dtype=np.float64), 254.5) / 255.0
        return self.decode(np.repeat(codes[:, None], 3, axis=1))


DEFAULT_RESPONSE = CameraResponse()


@dataclass
class DisplayBracket:
    """8-bit frames of one scene through a known response.

    Attributes
    ----------
    codes : list of (H, W, 3) ndarray of uint8
        One frame per exposure time, RGB order.
    exposure_times : (N,) ndarray of float64
        [s].
    radiance : (H, W, 3) ndarray of float32, linear
        Truth radiance; ``X = gain · radiance · t``.
    gain : float
    response : CameraResponse
    """

    codes: list
    exposure_times: np.ndarray
    radiance: np.ndarray
    gain: float
    response: CameraResponse


def display_bracket(radiance, exposure_times, *, response: CameraResponse = DEFAULT_RESPONSE,
                    gain: float = 1.0, noise: float = 0.0, seed: int = 0) -> DisplayBracket:
    """Encode ``radiance`` at each exposure time through ``response`` to 8-bit codes.

    Parameters
    ----------
    radiance : (H, W, 3) array_like, linear, ≥ 0
    exposure_times : sequence of float
        [s], > 0.
    response : CameraResponse, optional
    gain : float, optional
        Exposure per unit radiance and second.
    noise : float, optional
        Relative standard deviation of Gaussian noise on the exposure (photon-noise stand-in).
    seed : int, optional
    """
    rad = np.asarray(radiance, np.float32)
    times = np.asarray(exposure_times, np.float64)
    rng = np.random.default_rng(seed)
    codes = []
    for t in times:
        x = rad.astype(np.float64) * (gain * t)
        if noise:
            x = x * (1.0 + noise * rng.standard_normal(x.shape))
        v = response.encode(x)
        codes.append(np.clip(np.round(v * 255.0), 0, 255).astype(np.uint8))
    return DisplayBracket(codes=codes, exposure_times=times, radiance=rad, gain=float(gain),
                          response=response)


def write_bracket(directory, bracket: DisplayBracket, *, ext: str = ".jpg", quality: int = 95,
                  stem: str = "frame") -> list[Path]:
    """Write each frame of ``bracket`` as ``{stem}_{k}{ext}`` with EXIF ``ExposureTime``
    (and a fixed FNumber 8, ISO 100).

    JPEG is written at ``quality`` with 4:4:4 chroma (no subsampling); PNG is lossless.
    """
    import OpenImageIO as oiio

    d = Path(directory)
    paths = []
    for k, (img, t) in enumerate(zip(bracket.codes, bracket.exposure_times)):
        p = d / f"{stem}_{k}{ext}"
        H, W, _ = img.shape
        spec = oiio.ImageSpec(W, H, 3, oiio.UINT8)
        spec.attribute("ExposureTime", float(t))
        spec.attribute("FNumber", 8.0)                       # fixed aperture and ISO, as a
        spec.attribute("Exif:PhotographicSensitivity", 100)  # camera records them
        spec.attribute("oiio:ColorSpace", "sRGB")
        if ext.lower() in (".jpg", ".jpeg"):
            spec.attribute("Compression", f"jpeg:{int(quality)}")
            spec.attribute("jpeg:subsampling", "4:4:4")
        out = oiio.ImageOutput.create(str(p))
        if out is None or not out.open(str(p), spec):
            raise OSError(f"cannot write {p}: {oiio.geterror()}")
        ok = out.write_image(np.ascontiguousarray(img))
        out.close()
        if not ok:
            raise OSError(f"cannot write {p}: {oiio.geterror()}")
        paths.append(p)
    return paths


@dataclass
class LinearBracket:
    """Linear (RAW-like) frames of one scene, exposure-normalised, with their sensor levels.

    Attributes
    ----------
    frames : list of (H, W, 3) ndarray of float32, linear
        ``levels[k] / exposures[k]``: the common scene-referred scale (truth: ``radiance``).
    levels : list of (H, W, 3) ndarray of float32
        Signal as a fraction of full scale, clipped to [0, 1].
    exposures : (N,) ndarray of float64
        Relative exposure of each frame (level per unit radiance).
    radiance : (H, W, 3) ndarray of float32
        Truth.
    clipped : list of (H, W) ndarray of bool
        Truth clipping: any channel's noiseless signal reached full scale.
    """

    frames: list
    levels: list
    exposures: np.ndarray
    radiance: np.ndarray
    clipped: list = field(repr=False)


def linear_bracket(radiance, exposures, *, full_well: float | None = None,
                   read_noise: float = 0.0, seed: int = 0) -> LinearBracket:
    """Simulate a linear sensor bracket with clipping and optional shot/read noise.

    Parameters
    ----------
    radiance : (H, W, C) array_like, linear, ≥ 0
    exposures : sequence of float
        Relative exposure ``e_k``: the level of unit radiance (> 0).
    full_well : float, optional
        Electrons at full scale: shot noise of variance ``level / full_well`` (in full-scale
        units). None: no shot noise.
    read_noise : float, optional
        Standard deviation of additive read noise [fraction of full scale].
    seed : int, optional
    """
    rad = np.asarray(radiance, np.float32)
    e = np.asarray(exposures, np.float64)
    rng = np.random.default_rng(seed)
    frames, levels, clipped = [], [], []
    for ek in e:
        s = rad.astype(np.float64) * ek
        clipped.append((s >= 1.0).any(axis=-1))
        var = np.zeros_like(s)
        if full_well:
            var += s / full_well
        if read_noise:
            var += read_noise ** 2
        if full_well or read_noise:
            s = s + np.sqrt(var) * rng.standard_normal(s.shape)
        lev = np.clip(s, 0.0, 1.0).astype(np.float32)
        levels.append(lev)
        frames.append((lev / np.float32(ek)).astype(np.float32))
    return LinearBracket(frames=frames, levels=levels, exposures=e, radiance=rad, clipped=clipped)
