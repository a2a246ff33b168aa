"""Named linear colour spaces of a rendering space: primaries, white points, their matrices.

A rendering space records the name of its working colour space; every value in it is linear and
scene-referred. RGB spaces with known primaries convert colours given as chromaticities (a colour
temperature, a CIE illuminant) into their own RGB; ``camera`` and spectral bases cannot.

The primaries, white points and the Bradford matrix are colour-science's, stored as constants in
:mod:`rendspace_photo.colour_data` (tested equal to colour-science); the matrices are derived
from them here with colour-science's formulas (``normalised_primary_matrix``,
``matrix_chromatic_adaptation_VonKries``), so no command pays colour-science's import (seconds).
"""
from __future__ import annotations

import functools

import numpy as np

from . import colour_data   # its tables are read on first use, not at import
from .errors import InputError

__all__ = ["COLOUR_SPACES", "is_rgb_space", "colourspace", "primaries", "whitepoint",
           "chromaticities", "rgb_to_xyz", "xy_to_rgb", "xy_to_xyz", "luminance_weights",
           "srgb_to_working_matrix", "srgb_image_to", "srgb_eotf", "srgb_eotf_inverse",
           "chromaticities_matrix", "CHROMATICITY_TOLERANCE"]

#: Chromaticities within this of a working space's (per coordinate) are that space: files store
#: them as float32, and a rendspace EXR writes its own space's primaries.
CHROMATICITY_TOLERANCE = 1e-4

#: Working-space names and the colour-science colourspace each one maps to (``None``: no primaries).
COLOUR_SPACES: dict[str, str | None] = {
    "linear-srgb": "sRGB",          # linear Rec.709 / sRGB primaries, D65
    "linear-p3": "Display P3",      # linear Display P3 primaries, D65
    "linear-rec2020": "ITU-R BT.2020",
    "acescg": "ACEScg",             # AP1 primaries, ~D60
    "aces2065-1": "ACES2065-1",     # AP0 primaries
    "camera": None,                 # camera RGB, primaries unknown
    "spectral": None,               # N spectral bands
}


def _check(name: str) -> str:
    if name not in COLOUR_SPACES:
        raise InputError(
            f"unknown colour space {name!r}; valid: {', '.join(sorted(COLOUR_SPACES))}"
        )
    return name


def is_rgb_space(name: str) -> bool:
    """Whether ``name`` is a linear RGB space with known primaries."""
    return COLOUR_SPACES[_check(name)] is not None


def _primaried(name: str) -> str:
    key = COLOUR_SPACES[_check(name)]
    if key is None:
        raise InputError(
            f"colour space {name!r} has no known primaries: colour temperatures, illuminants and "
            "display encodings need an RGB space such as linear-srgb or acescg"
        )
    return key


def colourspace(name: str):
    """The :class:`colour.RGB_Colourspace` of a working-space name (imports colour-science).

    The package itself uses :func:`primaries`, :func:`whitepoint` and the matrices of this
    module, which need no colour-science import.

    Raises
    ------
    InputError
        For an unknown name, or a space without known primaries (``camera``, ``spectral``).
    """
    import colour

    return colour.RGB_COLOURSPACES[_primaried(name)]


def primaries(name: str) -> np.ndarray:
    """(3, 2) CIE 1931 xy of the R, G, B primaries of working space ``name``.

    Raises
    ------
    InputError
        For an unknown name, or a space without known primaries (``camera``, ``spectral``).
    """
    return np.array(colour_data.PRIMARIES[_primaried(name)], dtype=np.float64)


def whitepoint(name: str) -> np.ndarray:
    """(2,) CIE 1931 xy of the white point of working space ``name`` (errors as
    :func:`primaries`)."""
    return np.array(colour_data.WHITEPOINTS[_primaried(name)], dtype=np.float64)


def chromaticities(name: str) -> tuple[float, ...]:
    """The 8 floats of an OpenEXR ``chromaticities`` attribute: R, G, B, white (x, y) each."""
    return tuple(primaries(name).ravel().tolist() + whitepoint(name).tolist())


def xy_to_xyz(xy) -> np.ndarray:
    """CIE XYZ with ``Y = 1`` of a chromaticity ``(x, y)`` (``colour.xy_to_XYZ``), shape (3,)."""
    x, y = np.asarray(xy, dtype=np.float64)
    return np.array([x / y, 1.0, (1.0 - x - y) / y])


def srgb_to_working_matrix(name: str) -> np.ndarray:
    """(3, 3) linear sRGB → linear working space ``name``, Bradford-adapted from D65 to its white.

    The one conversion for everything that arrives in sRGB primaries (camera RGB through
    LibRaw's ``rgb_cam``, 8-bit frames and targets): a neutral stays neutral, as OCIO's ACES
    configurations treat sRGB inputs. Identity for ``linear-srgb``.

    Raises
    ------
    InputError
        For spaces without primaries (``camera``, ``spectral``).
    """
    if name == "linear-srgb":
        return np.eye(3)
    # From the primaries (see rgb_to_xyz), not colour-science's rounded tabulated matrices;
    # the von Kries adaptation as colour.adaptation.matrix_chromatic_adaptation_VonKries.
    cat = _bradford(xy_to_xyz(whitepoint("linear-srgb")), xy_to_xyz(whitepoint(name)))
    return np.linalg.solve(rgb_to_xyz(name), cat @ rgb_to_xyz("linear-srgb"))


def _bradford(xyz_src: np.ndarray, xyz_dst: np.ndarray) -> np.ndarray:
    """(3, 3) von Kries adaptation in Bradford cone space, white ``xyz_src`` → ``xyz_dst``
    (``colour.adaptation.matrix_chromatic_adaptation_VonKries``)."""
    M = np.array(colour_data.BRADFORD, dtype=np.float64)
    d = (M @ xyz_dst) / (M @ xyz_src)
    return np.matmul(np.matmul(np.linalg.inv(M), np.diag(d)), M)


def _npm(p: np.ndarray, w) -> np.ndarray:
    """RGB→XYZ of primaries ``p`` (3, 2) and white ``w`` (``colour.normalised_primary_matrix``,
    step for step)."""
    P = np.transpose(np.hstack([p, (1.0 - p[:, 0] - p[:, 1])[:, None]]))
    k = np.dot(np.linalg.inv(P), xy_to_xyz(w))
    return np.dot(P, np.diagflat(k))


def chromaticities_matrix(chromaticities, name: str) -> np.ndarray | None:
    """(3, 3) matrix from RGB with an EXR's ``chromaticities`` into working space ``name``.

    ``N_dst⁻¹ · CAT · N_src``, both RGB→XYZ matrices derived from primaries and white
    (:func:`rgb_to_xyz`'s formula), Bradford-adapted from the file's white to the working space's
    (as :func:`srgb_to_working_matrix`): what :func:`colour.matrix_RGB_to_RGB` gives for two
    colourspaces with derived matrices (tested equal), without importing colour-science.

    Parameters
    ----------
    chromaticities : sequence of 8 float
        ``Rx Ry Gx Gy Bx By Wx Wy`` (CIE 1931 xy), the OpenEXR attribute.
    name : str
        Working colour space (an RGB space with primaries).

    Returns
    -------
    (3, 3) ndarray of float64, or None
        None when the chromaticities are the working space's within
        :data:`CHROMATICITY_TOLERANCE` (nothing to convert).

    Raises
    ------
    InputError
        Malformed chromaticities (not 8 finite numbers, a zero-area gamut), or a working space
        without primaries.
    """
    c = np.asarray(chromaticities, dtype=np.float64)
    if c.shape != (8,) or not np.all(np.isfinite(c)):
        raise InputError(f"chromaticities must be 8 finite numbers, got {list(np.ravel(c))}")
    c = c.reshape(4, 2)
    (ax, ay), (bx, by) = c[1] - c[0], c[2] - c[0]
    area = ax * by - ay * bx
    if abs(area) < 1e-6 or c[3, 1] <= 0:
        raise InputError(f"chromaticities {c.ravel().tolist()} do not span a gamut with a white")
    if (np.allclose(c[:3], primaries(name), atol=CHROMATICITY_TOLERANCE, rtol=0)
            and np.allclose(c[3], whitepoint(name), atol=CHROMATICITY_TOLERANCE, rtol=0)):
        return None
    cat = _bradford(xy_to_xyz(c[3]), xy_to_xyz(whitepoint(name)))
    return np.linalg.inv(rgb_to_xyz(name)) @ cat @ _npm(c[:3], c[3])


def srgb_image_to(image: np.ndarray, name: str) -> np.ndarray:
    """A linear-sRGB ``(…, 3)`` float32 image in working space ``name`` (itself for linear-srgb),
    by :func:`srgb_to_working_matrix`."""
    if name == "linear-srgb":
        return image
    m = srgb_to_working_matrix(name).astype(np.float32)
    return (np.asarray(image, np.float32).reshape(-1, 3) @ m.T).reshape(np.shape(image))


def rgb_to_xyz(name: str) -> np.ndarray:
    """RGB→XYZ matrix (3, 3) of working space ``name``, derived from its primaries and white.

    Derived rather than tabulated: colour-science stores sRGB's XYZ→RGB as the rounded IEC
    matrix, whose product with the derived inverse misses the identity by ~4e-5.
    """
    return _rgb_to_xyz(_check(name)).copy()


@functools.lru_cache(maxsize=None)
def _rgb_to_xyz(name: str) -> np.ndarray:
    return _npm(primaries(name), whitepoint(name))


def xy_to_rgb(xy, name: str) -> np.ndarray:
    """Linear RGB of a chromaticity, scaled to unit luminance, in working space ``name``.

    No chromatic adaptation is applied: a 3200 K lamp in a D65 space stays warm, which is what a
    fixed camera white balance records.

    Parameters
    ----------
    xy : (2,) array_like
        CIE 1931 chromaticity coordinates.
    name : str
        Working colour space (see :data:`COLOUR_SPACES`).

    Returns
    -------
    (3,) ndarray of float64
        RGB with luminance ``Y = 1``.
    """
    return np.linalg.solve(_rgb_to_xyz(_check(name)), xy_to_xyz(xy))


def luminance_weights(name: str) -> np.ndarray:
    """The row of the RGB→XYZ matrix that gives luminance Y, shape (3,); equal thirds otherwise."""
    if not is_rgb_space(name):
        return np.full(3, 1.0 / 3.0)
    return rgb_to_xyz(name)[1]


def _spow(a, p):
    return np.sign(a) * np.power(np.abs(a), p)


def srgb_eotf(values) -> np.ndarray:
    """The sRGB EOTF (IEC 61966-2-1; ``colour.models.eotf_sRGB``) of normalised values in [0, 1].

    ``L = V / 12.92`` for ``V ≤ 12.92 · 0.0031308``, else ``((V + 0.055) / 1.055)^2.4``, in
    float64 (the power sign-preserving, as colour-science's ``spow``).

    Parameters
    ----------
    values : array_like of float
        Non-linear (display-referred) values, ``code / (2^bits − 1)``.

    Returns
    -------
    ndarray of float32, linear, sRGB primaries, same shape
    """
    v = np.asarray(values, dtype=np.float64)
    out = np.where(v <= 12.92 * 0.0031308, v / 12.92, _spow((v + 0.055) / 1.055, 2.4))
    return out.astype(np.float32)


def srgb_eotf_inverse(values) -> np.ndarray:
    """The sRGB encoding (IEC 61966-2-1; ``colour.cctf_encoding(…, function="sRGB")``).

    ``V = 12.92 L`` for ``L ≤ 0.0031308``, else ``1.055 L^(1/2.4) − 0.055``, computed in float64.

    Parameters
    ----------
    values : array_like of float
        Linear values (display output clips them to [0, 1] first).

    Returns
    -------
    ndarray of float32, display code values in [0, 1], same shape
    """
    v = np.asarray(values, dtype=np.float64)
    out = np.where(v <= 0.0031308, v * 12.92, 1.055 * _spow(v, 1.0 / 2.4) - 0.055)
    return out.astype(np.float32)
