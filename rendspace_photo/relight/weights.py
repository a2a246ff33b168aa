"""Module weights: parse, validate and expand per-light weights to matrices (paper §5.3).

A rendering space over the ring of matrices: each light's weight is a scalar, an RGB triple, a
3×3 colour matrix or an M×N spectral matrix. Every form is expanded to an ``(M, C)`` matrix that
maps the light's ``C`` bands to the ``M`` output bands, so the relit image is

.. math::

    I = 2^{E} \\sum_n W_n \\, B_n \\qquad \\text{(paper eq. 4, with module weights } W_n\\text{)}

where :math:`E` is the global exposure in stops.

Accepted forms of one weight (a look file's ``"weights"`` values)::

    1.5                                   scalar (negative removes light)
    [0.5, 0.4, 0.3]                       one factor per band (C values)
    {"matrix": [[...], ...]}              (M, C) matrix: colour crosstalk or spectral → RGB
    {"kelvin": 3200, "intensity": 2.0}    colour temperature, unit luminance × intensity
    {"illuminant": "A"}                   CIE illuminant chromaticity, unit luminance
    {"rgb": [...], "ev": -1}              any of scale/rgb/matrix/kelvin/illuminant, with
                                          optional "intensity" (factor) and "ev" (stops)
"""
from __future__ import annotations

import functools
import math
import re
from collections.abc import Mapping, Sequence

import numpy as np

from .. import colour_data   # its tables are read on first use, not at import
from ..colourspaces import xy_to_rgb
from ..errors import WeightError, param

__all__ = [
    "parse_value",
    "weight_matrix",
    "resolve_weights",
    "kelvin_xy",
    "illuminant_xy",
    "KELVIN_RANGE",
]

#: Colour temperatures accepted, [K] (Ohno 2013 Planckian locus is tabulated over this range).
KELVIN_RANGE = (1000.0, 25000.0)

_COLOUR_KEYS = ("scale", "rgb", "matrix", "kelvin", "illuminant")
_MODIFIER_KEYS = ("intensity", "ev")


def kelvin_xy(kelvin: float) -> np.ndarray:
    """CIE 1931 xy of a Planckian radiator at ``kelvin`` [K] (colour-science's Ohno 2013).

    Interpolated (4-point Lagrange, in mired) in the table
    :data:`rendspace_photo.colour_data.PLANCKIAN_XY` of colour-science's values: within 1e-9 of
    ``colour.temperature.CCT_to_uv_Ohno2013`` (tested), ~10⁴× below float32 resolution, without
    importing colour-science.
    """
    k = float(kelvin)
    if not (KELVIN_RANGE[0] <= k <= KELVIN_RANGE[1]):
        raise WeightError(
            f"colour temperature {k:g} K is outside {KELVIN_RANGE[0]:g}–{KELVIN_RANGE[1]:g} K"
        )
    return _planck_xy(1e6 / k)


@functools.lru_cache(maxsize=1)
def _planck_table() -> np.ndarray:
    return np.array(colour_data.PLANCKIAN_XY, dtype=np.float64)


def _planck_xy(mired: float) -> np.ndarray:
    first, last, n = colour_data.PLANCKIAN_MIRED
    h = (last - first) / (n - 1)
    i = min(max(int(math.floor((mired - first) / h)) - 1, 0), n - 4)
    x = first + h * np.arange(i, i + 4)
    lag = np.array([np.prod([(mired - x[j]) / (x[m] - x[j]) for j in range(4) if j != m])
                    for m in range(4)])
    return lag @ _planck_table()[i:i + 4]


@functools.lru_cache(maxsize=1)
def _illuminant_names() -> dict[str, str]:
    """Lower-case illuminant name → colour-science's spelling (matched case-insensitively)."""
    return {k.lower(): k for k in colour_data.ILLUMINANTS_XY}


def illuminant_xy(name: str) -> np.ndarray:
    """CIE 1931 xy of a named CIE illuminant (``"A"``, ``"D50"``, ``"D65"``, ``"FL2"``, …).

    The names and values of ``colour.CCS_ILLUMINANTS["CIE 1931 2 Degree Standard Observer"]``
    (stored in :data:`rendspace_photo.colour_data.ILLUMINANTS_XY`, tested equal).
    """
    table = colour_data.ILLUMINANTS_XY
    key = _illuminant_names().get(str(name).lower())
    if key is not None:
        return np.array(table[key], dtype=np.float64)
    common = [k for k in ("A", "D50", "D55", "D65", "D75", "E", "FL2", "FL11") if k in table]
    raise WeightError(
        f"unknown CIE illuminant {name!r}; e.g. {', '.join(common)} "
        f"({len(table)} names, those of colour.CCS_ILLUMINANTS)"
    )


_NUMBER = r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?"


#: Spellings of non-finite numbers that would otherwise read as an illuminant name.
_NON_FINITE = re.compile(r"[+-]?(?:nan|inf|infinity)", re.IGNORECASE)


def _parse_token(token: str, value: str) -> dict:
    t = token.strip()
    if _NON_FINITE.fullmatch(t):
        raise WeightError(f"weight value {value!r} must be a finite number")
    if re.fullmatch(_NUMBER, t):
        return {"intensity": float(t)}
    m = re.fullmatch(rf"({_NUMBER})\s*[kK]", t)
    if m:
        return {"kelvin": float(m.group(1))}
    m = re.fullmatch(rf"({_NUMBER})\s*(?:ev|EV|Ev|stops?)", t)
    if m:
        return {"ev": float(m.group(1))}
    if "," in t:
        parts = t.split(",")
        if all(re.fullmatch(_NUMBER, p.strip()) for p in parts):
            return {"rgb": [float(p) for p in parts]}
    if re.fullmatch(r"[A-Za-z][A-Za-z0-9.]*", t):
        illuminant_xy(t)  # validates the name
        return {"illuminant": t}
    raise WeightError(
        f"malformed weight value {value!r}: expected a number (1.5), a triple (0.5,0.4,0.3), "
        "a colour temperature (3200K), stops (+1ev), a CIE illuminant (D65), "
        "or several joined by '*'"
    )


def parse_value(value: str) -> dict | float:
    """Parse a command-line weight VALUE into the look-file form.

    Parameters
    ----------
    value : str
        ``1.5``, ``0.5,0.4,0.3``, ``3200K``, ``+1ev``, ``D65``, or tokens joined by ``*`` such as
        ``3200K*2`` (colour temperature at twice unit luminance) or ``0.5,0.4,0.3*-1ev``.

    Returns
    -------
    float or dict
        A plain float for a lone number, else a weight object (see module docstring).
    """
    text = str(value).strip()
    if not text:
        raise WeightError("empty weight value")
    tokens = text.split("*")
    if any(not tok.strip() for tok in tokens):
        raise WeightError(f"malformed weight value {value!r}: empty factor around '*'")
    spec: dict = {}
    for tok in tokens:
        part = _parse_token(tok, value)
        for key, val in part.items():
            if key in spec and key in ("intensity", "ev"):
                spec[key] = spec[key] * val if key == "intensity" else spec[key] + val
            elif key in spec or (key in _COLOUR_KEYS and any(k in spec for k in _COLOUR_KEYS)):
                raise WeightError(f"malformed weight value {value!r}: more than one colour given")
            else:
                spec[key] = val
    if set(spec) == {"intensity"}:
        return spec["intensity"]
    return spec


def _finite_number(x, what: str) -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float, np.integer, np.floating)):
        raise WeightError(f"{what} must be a number, got {x!r}")
    v = float(x)
    if not math.isfinite(v):
        raise WeightError(f"{what} must be finite, got {v}")
    return v


def _matrix(rows, what: str) -> np.ndarray:
    if isinstance(rows, np.ndarray):
        rows = rows.tolist()
    if not isinstance(rows, Sequence) or isinstance(rows, str) or not rows:
        raise WeightError(f"{what} must be a non-empty list of rows")
    out = []
    for r in rows:
        if not isinstance(r, Sequence) or isinstance(r, str) or not r:
            raise WeightError(f"{what} must be a list of rows of numbers")
        out.append([_finite_number(x, what) for x in r])
    if len({len(r) for r in out}) != 1:
        raise WeightError(f"{what} has rows of different lengths")
    return np.asarray(out, dtype=np.float64)


def weight_matrix(spec, *, n_bands: int, colour_space: str, name: str = "?") -> np.ndarray:
    """Expand one weight to its ``(M, C)`` matrix.

    Parameters
    ----------
    spec : float, sequence of float, or mapping
        One weight in any form of the module docstring.
    n_bands : int
        ``C``, the number of bands of the basis images.
    colour_space : str
        The space's working colour space (needed for ``kelvin`` and ``illuminant``).
    name : str, optional
        Light name, used in error messages.

    Returns
    -------
    (M, C) ndarray of float64
        ``M = C`` for every form except an explicit non-square ``matrix``.
    """
    what = f"weight of light {name!r}"
    C = n_bands
    if isinstance(spec, np.ndarray):
        spec = spec.tolist()
    if isinstance(spec, Mapping):
        unknown = set(spec) - set(_COLOUR_KEYS) - set(_MODIFIER_KEYS)
        if unknown:
            raise WeightError(
                f"{what}: unknown key(s) {', '.join(sorted(map(str, unknown)))}; valid: "
                f"{', '.join(_COLOUR_KEYS + _MODIFIER_KEYS)}"
            )
        colours = [k for k in _COLOUR_KEYS if k in spec]
        if len(colours) > 1:
            raise WeightError(f"{what}: give only one of {', '.join(colours)}")
        factor = 1.0
        if "intensity" in spec:
            factor *= _finite_number(spec["intensity"], f"{what}: intensity")
        if "ev" in spec:
            ev = _finite_number(spec["ev"], f"{what}: ev")
            if abs(ev) > 64:
                raise WeightError(f"{what}: ev {ev:g} is outside ±64 stops")
            factor *= 2.0 ** ev
        kind = colours[0] if colours else "scale"
        if kind == "scale":
            base = _finite_number(spec.get("scale", 1.0), f"{what}: scale") * np.eye(C)
        elif kind == "rgb":
            rgb = spec["rgb"]
            if isinstance(rgb, Mapping) or not isinstance(rgb, (Sequence, np.ndarray)) or \
                    isinstance(rgb, str):
                raise WeightError(f"{what}: rgb must be a list of {C} numbers")
            base = weight_matrix(rgb, n_bands=C, colour_space=colour_space, name=name)
        elif kind == "matrix":
            base = _matrix(spec["matrix"], f"{what}: matrix")
            if base.shape[1] != C:
                raise WeightError(
                    f"{what}: matrix has {base.shape[1]} columns but the space has {C} bands"
                )
        else:
            if C != 3:
                raise WeightError(f"{what}: {kind} needs an RGB space, this one has {C} bands")
            xy = (kelvin_xy(_finite_number(spec["kelvin"], f"{what}: kelvin"))
                  if kind == "kelvin" else illuminant_xy(spec["illuminant"]))
            try:
                base = np.diag(xy_to_rgb(xy, colour_space))
            except Exception as exc:  # InputError from colourspaces
                raise WeightError(f"{what}: {exc}") from None
        return factor * base
    if isinstance(spec, Sequence) and not isinstance(spec, str):
        vals = [_finite_number(x, what) for x in spec]
        if len(vals) != C:
            raise WeightError(f"{what}: {len(vals)} values given but the space has {C} bands")
        return np.diag(np.asarray(vals, dtype=np.float64))
    return _finite_number(spec, what) * np.eye(C)


def resolve_weights(
    weights: Mapping | None,
    names: Sequence[str],
    *,
    n_bands: int,
    colour_space: str,
    only: Sequence[str] | None = None,
    exposure: float = 0.0,
    output_matrix=None,
) -> np.ndarray:
    """Expand a weights mapping to the stacked ``(N, M, C)`` matrices of every light.

    Parameters
    ----------
    weights : mapping of str to weight, or None
        Per-light weights (see module docstring). Lights not mentioned keep weight 1 (the scene
        as shot) unless ``only`` is given, in which case they are off.
    names : sequence of str
        The space's light names, in order.
    n_bands : int
        ``C``.
    colour_space : str
        Working colour space of the space.
    only : sequence of str, optional
        Lights to keep; every other light gets weight 0.
    exposure : float, optional
        Global exposure [EV, stops]; every matrix is multiplied by ``2**exposure``.
    output_matrix : (M, C) array_like, optional
        Applied after every light's weight, ``W_n ← output_matrix @ W_n`` (e.g. spectral → XYZ).

    Returns
    -------
    (N, M, C) ndarray of float64
    """
    weights = {} if weights is None else weights
    if not isinstance(weights, Mapping):
        raise WeightError("weights must be a mapping of light name to weight")
    index = {n: i for i, n in enumerate(names)}

    def _known(n, where):
        if n not in index:
            import difflib

            near = difflib.get_close_matches(str(n), list(names), n=1)
            hint = f" (did you mean {near[0]!r}?)" if near else ""
            raise WeightError(
                f"unknown light {n!r} in {where}{hint}; lights: {', '.join(names)}"
            )

    for n in weights:
        _known(n, param("weights"))
    keep = None
    if only is not None:
        only = list(only)
        if not only:
            raise WeightError(f"{param('only')} needs at least one light name")
        if any(not str(n).strip() for n in only):
            raise WeightError(f"{param('only')} has an empty light name in "
                              f"{','.join(map(str, only))!r}")
        if len(set(only)) != len(only):
            raise WeightError(f"{param('only')} names a light twice")
        for n in only:
            _known(n, param("only"))
        keep = set(only)
        stray = [n for n in weights if n not in keep]
        if stray:
            raise WeightError(
                f"light(s) {', '.join(stray)} given a weight but not listed in "
                f"{param('only')}")
    ev = _finite_number(exposure, "exposure")
    if abs(ev) > 64:
        raise WeightError(f"exposure {ev:g} EV is outside ±64 stops")

    mats = []
    for n in names:
        if n in weights:
            mats.append(weight_matrix(weights[n], n_bands=n_bands, colour_space=colour_space,
                                      name=n))
        elif keep is not None and n not in keep:
            mats.append(np.zeros((n_bands, n_bands)))
        else:
            mats.append(np.eye(n_bands))
    rows = {m.shape[0] for m in mats}
    if len(rows) != 1:
        raise WeightError(
            "weights map to different numbers of output bands "
            f"({sorted(rows)}): give every light a matrix with the same number of rows, "
            "or use output_matrix"
        )
    W = np.stack(mats)
    if output_matrix is not None:
        om = _matrix(output_matrix, "output_matrix")
        if om.shape[1] != W.shape[1]:
            raise WeightError(
                f"output_matrix has {om.shape[1]} columns but the weights give {W.shape[1]} bands"
            )
        W = np.einsum("mk,nkc->nmc", om, W)
    W = W * (2.0 ** ev)
    _check_float32_range(W, names)
    return W


#: Largest weight magnitude the float32 kernel takes (a product with a basis value of 1).
FLOAT32_MAX = float(np.finfo(np.float32).max)


def _check_float32_range(W, names) -> None:
    """Refuse weights (with the exposure applied) that do not fit float32: they give Inf/NaN."""
    peak = np.max(np.abs(W), axis=(1, 2)) if W.size else np.zeros(0)
    over = [n for n, v in zip(names, peak) if not v <= FLOAT32_MAX]
    if over:
        raise WeightError(f"weight of light(s) {', '.join(map(repr, over[:3]))} times the "
                          f"exposure reaches {float(np.max(peak)):.3g}, beyond the float32 "
                          f"range ({FLOAT32_MAX:.3g}): the result would overflow")
