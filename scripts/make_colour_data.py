"""Write the fixed colour-science results the package uses: rendspace_photo/colour_data.json
(the named tables) and rendspace_photo/colour_data_planckian.npy (the Planckian locus).

Run after a colour-science upgrade (``.venv/bin/python scripts/make_colour_data.py``);
``rendspace_photo/colour_data.py`` reads the files on first use, and
``tests/test_colour_data.py`` checks their values against colour-science, so a stale table fails
the tests rather than drifting.
"""
from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np

warnings.filterwarnings("ignore", message='"Matplotlib" related API features are not available')
import colour  # noqa: E402
from colour.temperature import CCT_to_uv_Ohno2013  # noqa: E402

OUT = Path(__file__).resolve().parents[1] / "rendspace_photo" / "colour_data.json"
LOCUS = OUT.with_name("colour_data_planckian.npy")
#: colour-science names of the working and display spaces (rendspace_photo.colourspaces).
SPACES = ("sRGB", "Display P3", "ITU-R BT.2020", "ACEScg", "ACES2065-1")
#: The Planckian locus table: equal steps in mired (1e6 / K) over KELVIN_RANGE.
KELVIN_RANGE = (1000.0, 25000.0)
N_PLANCK = 512


def planck_grid(n: int = N_PLANCK) -> np.ndarray:
    """The table's mireds, from 1e6/25000 to 1e6/1000, ``n`` equal steps."""
    return np.linspace(1e6 / KELVIN_RANGE[1], 1e6 / KELVIN_RANGE[0], n)


def planck_xy(kelvin) -> np.ndarray:
    """(n, 2) CIE 1931 xy of Planckian radiators (colour-science, Ohno 2013, D_uv = 0)."""
    k = np.atleast_1d(np.asarray(kelvin, np.float64))
    uv = CCT_to_uv_Ohno2013(np.stack([k, np.zeros_like(k)], axis=1))
    return np.asarray(colour.UCS_uv_to_xy(uv), np.float64).reshape(-1, 2)


def tables() -> dict:
    """The tables, as JSON-compatible values (floats written as ``repr``: exact round trips)."""
    table = colour.CCS_ILLUMINANTS["CIE 1931 2 Degree Standard Observer"]
    g = planck_grid()
    return {
        "colour_science": colour.__version__,
        "PRIMARIES": {n: np.asarray(colour.RGB_COLOURSPACES[n].primaries, np.float64).tolist()
                      for n in SPACES},
        "WHITEPOINTS": {n: np.asarray(colour.RGB_COLOURSPACES[n].whitepoint, np.float64).tolist()
                        for n in SPACES},
        "BRADFORD": np.asarray(colour.adaptation.CHROMATIC_ADAPTATION_TRANSFORMS["Bradford"],
                               np.float64).tolist(),
        "ILLUMINANTS_XY": {str(n): np.asarray(table[n], np.float64).tolist() for n in table},
        "PLANCKIAN_MIRED": [float(g[0]), float(g[-1]), int(len(g))],
    }


def dumps(data: dict) -> str:
    """JSON with one table entry per line (readable diffs after a colour-science upgrade)."""
    out = ["{"]
    items = list(data.items())
    for i, (key, value) in enumerate(items):
        end = "," if i < len(items) - 1 else ""
        if isinstance(value, dict):
            rows = [f"  {json.dumps(k)}: {json.dumps(v)}" for k, v in value.items()]
            out.append(f"{json.dumps(key)}: {{\n" + ",\n".join(rows) + f"\n}}{end}")
        else:
            out.append(f"{json.dumps(key)}: {json.dumps(value)}{end}")
    return "\n".join(out) + "\n}\n"


def main() -> None:
    data = tables()
    text = dumps(data)
    assert json.loads(text) == data   # floats round-trip exactly through repr
    OUT.write_text(text, encoding="utf-8")
    np.save(LOCUS, planck_xy(1e6 / planck_grid()), allow_pickle=False)   # (n, 2) float64
    print(f"wrote {OUT} and {LOCUS}")


if __name__ == "__main__":
    main()
