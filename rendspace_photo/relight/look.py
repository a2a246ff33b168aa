"""Look files: a JSON object whose ``"weights"`` maps light names to module weights.

.. code-block:: json

    {"weights": {"key": 1.0, "fill": [0.5, 0.4, 0.3],
                 "rim": {"matrix": [[1, 0, 0], [0, 0.9, 0], [0, 0, 0.8]]},
                 "warm": {"kelvin": 3200, "intensity": 2.0}},
     "exposure": -0.5}

Recognised top-level keys: ``weights`` (required), ``exposure`` (stops), ``only`` (list of
light names to keep), ``output_matrix`` (an (M, C) matrix applied after every weight) and
``output_colour_space``. Any other top-level key is metadata (a fit result records its residual
there) and is ignored. Duplicate keys anywhere are an error.
"""
from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import FormatError, WeightError

__all__ = ["Look", "load_look", "parse_look", "read_look_text", "read_look_file"]


@dataclass(frozen=True)
class Look:
    """A parsed look: what :func:`rendspace_photo.relight` needs besides the space."""

    weights: dict = field(default_factory=dict)
    exposure: float = 0.0
    only: tuple[str, ...] | None = None
    output_matrix: list | None = None
    output_colour_space: str | None = None


def _no_duplicates(pairs):
    out = {}
    for k, v in pairs:
        if k in out:
            raise WeightError(f"duplicate key {k!r} in look file")
        out[k] = v
    return out


def parse_look(obj, *, source: str = "look") -> Look:
    """Validate the top level of a look object (weights are checked against a space later)."""
    if not isinstance(obj, Mapping):
        raise WeightError(f"{source}: a look must be a JSON object with a 'weights' object")
    if "weights" not in obj:
        raise WeightError(f"{source}: missing 'weights' object")
    w = obj["weights"]
    if not isinstance(w, Mapping):
        raise WeightError(f"{source}: 'weights' must be an object mapping light names to weights")
    exposure = obj.get("exposure", 0.0)
    if isinstance(exposure, bool) or not isinstance(exposure, (int, float)):
        raise WeightError(f"{source}: 'exposure' must be a number of stops")
    only = obj.get("only")
    if only is not None:
        if not isinstance(only, list) or not all(isinstance(x, str) for x in only):
            raise WeightError(f"{source}: 'only' must be a list of light names")
        only = tuple(only)
    ocs = obj.get("output_colour_space")
    if ocs is not None and not isinstance(ocs, str):
        raise WeightError(f"{source}: 'output_colour_space' must be a colour space name")
    return Look(weights=dict(w), exposure=float(exposure), only=only,
                output_matrix=obj.get("output_matrix"), output_colour_space=ocs)


def read_look_text(text: str, *, source: str = "look file", constants: bool = True):
    """The JSON of a look (any top level: :func:`parse_look` checks it), duplicate keys refused.

    ``constants=False`` refuses JSON's non-standard ``NaN``/``Infinity`` here; otherwise they
    reach the weight checks, which refuse them as not finite.
    """
    def refuse(name):
        raise WeightError(f"{source}: {name} is not a number a look may hold")

    try:
        return json.loads(text, object_pairs_hook=_no_duplicates,
                          parse_constant=None if constants else refuse)
    except json.JSONDecodeError as exc:
        raise WeightError(f"{source} is not valid JSON: {exc}") from None


def read_look_file(path):
    """The JSON of a look file (:func:`read_look_text`), with the file's errors said clearly."""
    p = Path(path)
    if p.is_dir():
        raise FormatError(f"look file {str(p)!r} is a directory, not a file")
    if not p.is_file():
        raise FormatError(f"look file {str(p)!r} does not exist")
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise FormatError(f"cannot read look file {str(p)!r}: {exc}") from None
    return read_look_text(text, source=f"look file {str(p)!r}")


def load_look(path) -> Look:
    """Read and validate a look file."""
    return parse_look(read_look_file(path), source=f"look file {str(Path(path))!r}")
