"""Fixed colour-science results, stored so that no command imports colour-science.

The tables live in two package data files written by ``scripts/make_colour_data.py`` from
colour-science: ``colour_data.json``, the named tables (it records the colour-science version
under ``colour_science``), and ``colour_data_planckian.npy``, the (512, 2) float64 locus — a
numeric array, which numpy reads in a third of the time its JSON takes to parse.
``tests/test_colour_data.py`` checks every value against colour-science. Importing
colour-science takes seconds (it imports most of itself); each file is read once, on the first
use of one of its tables (a module ``__getattr__``), so a command that uses none reads neither
(docs/architecture.md has the figures).

* :data:`PRIMARIES`, :data:`WHITEPOINTS`: CIE 1931 xy of the RGB spaces the package
  names (``colour.RGB_COLOURSPACES``);
* :data:`BRADFORD`: the Bradford chromatic-adaptation matrix
  (``colour.adaptation.CHROMATIC_ADAPTATION_TRANSFORMS``);
* :data:`ILLUMINANTS_XY`: CIE 1931 2° xy of the named CIE illuminants
  (``colour.CCS_ILLUMINANTS``, in its order);
* :data:`PLANCKIAN_MIRED`, :data:`PLANCKIAN_XY`: CIE 1931 xy of the Planckian locus (Ohno 2013,
  ``D_uv = 0``) at 512 equal steps in mired from 40 (25000 K) to 1000 (1000 K);
  :func:`rendspace_photo.relight.weights.kelvin_xy` interpolates it (4-point Lagrange,
  error < 1e-9 in x and y).

Every value is a tuple (nested for pairs and rows) or a dict of them, exactly as the file's
floats (JSON keeps ``repr``, so float64 round-trips bit for bit).
"""
from __future__ import annotations

import json
import os

import numpy as np

__all__ = ["PRIMARIES", "WHITEPOINTS", "BRADFORD", "ILLUMINANTS_XY",
           "PLANCKIAN_MIRED", "PLANCKIAN_XY"]

# The tables' types. Declared, not assigned: until the first access the names are absent from
# the module, so that access reaches __getattr__ below.
#: colour-science colourspace name → ((x_R, y_R), (x_G, y_G), (x_B, y_B)).
PRIMARIES: dict[str, tuple[tuple[float, float], ...]]
#: colour-science colourspace name → (x, y) of its white point.
WHITEPOINTS: dict[str, tuple[float, float]]
#: XYZ → Bradford cone response (rows).
BRADFORD: tuple[tuple[float, float, float], ...]
#: Illuminant name (colour-science's spelling) → CIE 1931 2° (x, y).
ILLUMINANTS_XY: dict[str, tuple[float, float]]
#: (first, last, count) of the Planckian table's mireds (1e6 / K), equal steps.
PLANCKIAN_MIRED: tuple[float, float, int]
#: (x, y) of the Planckian locus at each mired of :data:`PLANCKIAN_MIRED`.
PLANCKIAN_XY: tuple[tuple[float, float], ...]

_HERE = os.path.dirname(os.path.abspath(__file__))
#: The data files, next to this module (package data: ``pyproject.toml`` ships them). Plain
#: paths, not ``importlib.resources``, whose import costs more than reading a file; the package
#: is never imported from a zip.
DATA_FILE = os.path.join(_HERE, "colour_data.json")
LOCUS_FILE = os.path.join(_HERE, "colour_data_planckian.npy")


def _load(name: str) -> dict:
    """The tables of the file that holds ``name``, by name."""
    if name == "PLANCKIAN_XY":
        locus = np.load(LOCUS_FILE, allow_pickle=False)
        return {name: tuple(map(tuple, locus.tolist()))}
    with open(DATA_FILE, encoding="utf-8") as f:
        data = json.load(f)
    # JSON lists → the tuples the tables had as constants, table by table (a generic recursive
    # conversion took as long as the parse)
    return {"PRIMARIES": {k: tuple(map(tuple, v)) for k, v in data["PRIMARIES"].items()},
            "WHITEPOINTS": {k: tuple(v) for k, v in data["WHITEPOINTS"].items()},
            "BRADFORD": tuple(map(tuple, data["BRADFORD"])),
            "ILLUMINANTS_XY": {k: tuple(v) for k, v in data["ILLUMINANTS_XY"].items()},
            "PLANCKIAN_MIRED": tuple(data["PLANCKIAN_MIRED"])}


def __getattr__(name: str):
    """A table, read from its file on the first access to any table of that file."""
    if name not in __all__:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    tables = _load(name)
    globals().update(tables)       # later accesses are plain module attributes
    return tables[name]


def __dir__():
    return sorted(set(globals()) | set(__all__))
