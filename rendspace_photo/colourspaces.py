"""Named linear colour spaces of a rendering space, backed by colour-science.

A rendering space records the name of its working colour space; every value in it is linear and
scene-referred. RGB spaces with known primaries convert colours given as chromaticities (a colour
temperature, a CIE illuminant) into their own RGB; ``camera`` and spectral bases cannot.
"""
from __future__ import annotations

import functools

import numpy as np

from .errors import InputError

__all__ = ["COLOUR_SPACES", "is_rgb_space", "colourspace", "rgb_to_xyz", "xy_to_rgb",
           "luminance_weights", "srgb_to_working_matrix", "srgb_image_to", "srgb_eotf",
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


def colourspace(name: str):
    """The :class:`colour.RGB_Colourspace` of a working-space name.

    Raises
    ------
    InputError
        For an unknown name, or a space without known primaries (``camera``, ``spectral``).
    """
    import colour

    key = COLOUR_SPACES[_check(name)]
    if key is None:
        raise InputError(
            f"colour space {name!r} has no known primaries: colour temperatures, illuminants and "
            "display encodings need an RGB space such as linear-srgb or acescg"
        )
    return colour.RGB_COLOURSPACES[key]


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
    import colour

    if name == "linear-srgb":
        return np.eye(3)
    # From the primaries (see rgb_to_xyz), not colour-science's rounded tabulated matrices.
    w_src = colour.xy_to_XYZ(colourspace("linear-srgb").whitepoint)
    w_dst = colour.xy_to_XYZ(colourspace(name).whitepoint)
    cat = colour.adaptation.matrix_chromatic_adaptation_VonKries(w_src, w_dst,
                                                                 transform="Bradford")
    return np.linalg.solve(rgb_to_xyz(name), cat @ rgb_to_xyz("linear-srgb"))


def chromaticities_matrix(chromaticities, name: str) -> np.ndarray | None:
    """(3, 3) matrix from RGB with an EXR's ``chromaticities`` into working space ``name``.

    A :class:`colour.RGB_Colourspace` is built from the file's primaries and white, and
    :func:`colour.matrix_RGB_to_RGB` gives the matrix, Bradford-adapted from the file's white to
    the working space's (as :func:`srgb_to_working_matrix`); both spaces use matrices derived
    from their primaries.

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
    import colour

    c = np.asarray(chromaticities, dtype=np.float64)
    if c.shape != (8,) or not np.all(np.isfinite(c)):
        raise InputError(f"chromaticities must be 8 finite numbers, got {list(np.ravel(c))}")
    c = c.reshape(4, 2)
    (ax, ay), (bx, by) = c[1] - c[0], c[2] - c[0]
    area = ax * by - ay * bx
    if abs(area) < 1e-6 or c[3, 1] <= 0:
        raise InputError(f"chromaticities {c.ravel().tolist()} do not span a gamut with a white")
    dst = colourspace(name)
    if (np.allclose(c[:3], dst.primaries, atol=CHROMATICITY_TOLERANCE, rtol=0)
            and np.allclose(c[3], dst.whitepoint, atol=CHROMATICITY_TOLERANCE, rtol=0)):
        return None
    src = colour.RGB_Colourspace("file chromaticities", c[:3], c[3],
                                 use_derived_matrix_RGB_to_XYZ=True,
                                 use_derived_matrix_XYZ_to_RGB=True)
    dst = colour.RGB_Colourspace(name, dst.primaries, dst.whitepoint,
                                 use_derived_matrix_RGB_to_XYZ=True,
                                 use_derived_matrix_XYZ_to_RGB=True)
    return np.asarray(colour.matrix_RGB_to_RGB(src, dst, chromatic_adaptation_transform="Bradford"),
                      dtype=np.float64)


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
    import colour

    cs = colourspace(name)
    return np.asarray(colour.normalised_primary_matrix(cs.primaries, cs.whitepoint),
                      dtype=np.float64)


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
    x, y = np.asarray(xy, dtype=np.float64)
    XYZ = np.array([x / y, 1.0, (1.0 - x - y) / y])  # Y = 1 (colour.xy_to_XYZ, tested equal)
    return np.linalg.solve(_rgb_to_xyz(_check(name)), XYZ)


def luminance_weights(name: str) -> np.ndarray:
    """The row of the RGB→XYZ matrix that gives luminance Y, shape (3,); equal thirds otherwise."""
    if not is_rgb_space(name):
        return np.full(3, 1.0 / 3.0)
    return rgb_to_xyz(name)[1]


def srgb_eotf(values) -> np.ndarray:
    """The sRGB EOTF (IEC 61966-2-1, via colour-science) of normalised values in [0, 1].

    Parameters
    ----------
    values : array_like of float
        Non-linear (display-referred) values, ``code / (2^bits − 1)``.

    Returns
    -------
    ndarray of float32, linear, sRGB primaries, same shape
    """
    import colour

    return np.asarray(colour.models.eotf_sRGB(np.asarray(values, dtype=np.float64)),
                      dtype=np.float32)
