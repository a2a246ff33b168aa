"""Display-referred output: view transforms and a report of what was clipped.

The relit image is linear and scene-referred in the space's working colour space. For a display
file it is converted (3×3 matrix, no chromatic adaptation: both displays are D65) to the
display's primaries, clipped to [0, 1] — the clipped fraction is reported, never hidden — and
encoded with the display's transfer function:

* ``srgb``: sRGB primaries, IEC 61966-2-1 piecewise transfer (as ``colour.cctf_encoding``);
* ``display-p3``: Display P3 primaries, the same sRGB transfer function.

Primaries and the transfer function come from :mod:`rendspace_photo.colourspaces` (colour-science's
values and formulas, stored as constants and tested equal), so no colour-science import.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from .colourspaces import COLOUR_SPACES, is_rgb_space, rgb_to_xyz, srgb_eotf_inverse
from .errors import InputError

__all__ = ["DISPLAYS", "OIIO_COLOUR_SPACE", "ClipReport", "to_display", "display_matrix"]

#: Display name → (working-space name of its primaries, transfer function name).
DISPLAYS = {"srgb": ("linear-srgb", "sRGB"), "display-p3": ("linear-p3", "sRGB")}
#: Transfer function name → encoder of linear [0, 1] values (float64 inside, float32 out).
_ENCODERS = {"sRGB": srgb_eotf_inverse}
#: Display name → OpenImageIO colour-space name written into the file (it reads back as
#: ``srgb_rec709_scene`` / ``srgb_p3d65_scene``).
OIIO_COLOUR_SPACE = {"srgb": "sRGB Encoded Rec.709 (sRGB)", "display-p3": "sRGB Encoded P3-D65"}


@dataclass(frozen=True)
class ClipReport:
    """Pixels that did not fit the display range (any channel), as counts and fractions."""

    pixels: int
    over: int
    under: int
    over_fraction: float
    under_fraction: float

    def to_json(self) -> dict:
        return asdict(self)


def display_matrix(colour_space: str, display: str = "srgb") -> np.ndarray:
    """(3, 3) matrix from linear ``colour_space`` to the linear primaries of ``display``
    (no chromatic adaptation: both displays are D65; see the module docstring)."""
    if display not in DISPLAYS:
        raise InputError(f"unknown display {display!r}; valid: {', '.join(DISPLAYS)}")
    if not is_rgb_space(colour_space):
        raise InputError(f"a {colour_space!r} image cannot be shown on a display without known "
                         "primaries: write EXR, or relight with an output_matrix to an RGB space")
    dst = DISPLAYS[display][0]
    if COLOUR_SPACES[colour_space] == COLOUR_SPACES[dst]:
        return np.eye(3)
    # Both matrices from primaries and white points (see colourspaces.rgb_to_xyz: mixing the
    # tabulated sRGB matrix with a derived one maps white to 1.00013, counted as over-range).
    M = np.linalg.solve(rgb_to_xyz(dst), rgb_to_xyz(colour_space))
    M[np.abs(M) < 1e-12] = 0.0  # shared primaries (sRGB/P3 blue): exact zeros, not -6e-17
    return M



def to_display(image, *, colour_space: str, display: str = "srgb",
               exposure: float = 0.0) -> tuple[np.ndarray, ClipReport]:
    """Encode a linear image for a display.

    Parameters
    ----------
    image : (H, W, 3) array_like, linear
        In working colour space ``colour_space``.
    colour_space : str
        Working space of ``image``.
    display : {'srgb', 'display-p3'}, optional
    exposure : float, optional
        Extra exposure [stops] applied before clipping.

    Returns
    -------
    encoded : (H, W, 3) ndarray of float32 in [0, 1]
        Non-linear display code values, before quantisation.
    report : ClipReport
    """
    img = np.asarray(image, dtype=np.float32)
    if img.ndim != 3 or img.shape[2] != 3:
        raise InputError(f"a display image needs 3 bands, got shape {img.shape}")
    M = display_matrix(colour_space, display) * (2.0 ** float(exposure))
    lin = img.reshape(-1, 3) @ M.T.astype(np.float32)
    over = int(np.count_nonzero(np.any(lin > 1.0, axis=1)))
    under = int(np.count_nonzero(np.any(lin < 0.0, axis=1)))
    n = lin.shape[0]
    np.clip(lin, 0.0, 1.0, out=lin)
    enc = _ENCODERS[DISPLAYS[display][1]](lin)
    report = ClipReport(pixels=n, over=over, under=under, over_fraction=over / n,
                        under_fraction=under / n)
    return enc.reshape(img.shape), report
