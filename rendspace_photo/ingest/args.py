"""CLI-style light arguments → an :class:`~.manifest.IngestPlan` (the plan of an ingest).

``[NAME=]FILE`` arguments name the lights (a bracket is several files with one ``NAME=``);
a multi-layer EXR given as a plain path becomes one light per light-group layer.
"""
from __future__ import annotations

import re
from collections.abc import Sequence
from pathlib import Path

from ..errors import InputError, param
from .manifest import IngestPlan, LightPlan

__all__ = ["parse_light_args", "plan_from_args", "light_name_of"]

_NAME_ARG = re.compile(r"^([^=/\\]+)=(.+)$")


def parse_light_args(args: Sequence[str]) -> list[tuple[str, str]]:
    """``[NAME=]FILE`` arguments → ``(name, path)`` pairs; a plain path is named by its stem
    (made valid by :func:`light_name_of`).

    An argument that names an existing file is a plain path even if it contains ``=``.
    """
    out = []
    for a in args:
        m = _NAME_ARG.match(a)
        if m and not Path(a).exists():
            out.append((m.group(1), m.group(2)))
        else:
            out.append((light_name_of(Path(a).stem), a))
    return out


def plan_from_args(args: Sequence[str], *, ambient: Sequence[str] = (), suns=None,
                   layers: Sequence[str] = (), exclude_layers: Sequence[str] = (),
                   **options) -> IngestPlan:
    """An :class:`IngestPlan` from CLI-style ``[NAME=]FILE`` arguments.

    Files given the same explicit ``NAME=`` form one bracket; plain paths with the same stem are
    an error (a bracket must be named); a stem with dots gives a name with ``_`` for them. A
    multi-layer EXR given as a plain path becomes one light per light layer (``NAME=`` prefixes
    the layer names as ``NAME-layer``); ``layers``/``exclude_layers`` are globs that choose them
    (:func:`rendspace_photo.ingest.layers.light_layers`).
    """
    from .layers import is_exr, light_layers

    lights: dict[str, LightPlan] = {}
    order: list[str] = []
    stems: set[str] = set()
    notes: list[str] = []
    derived: dict[str, str] = {}
    layers, exclude_layers = tuple(layers), tuple(exclude_layers)
    for a in args:
        m = _NAME_ARG.match(a)
        prefix, path = (m.group(1), m.group(2)) if m and not Path(a).exists() else (None, a)
        named = prefix is not None                  # NAME=FILE (not a file with '=' in its name)
        found = {}
        if Path(path).is_file() and is_exr(path):
            found = light_layers(path, layers=layers, exclude_layers=exclude_layers)
        if found:
            for lname, ref in found.items():
                full = f"{prefix}-{lname}" if named else lname
                if full in lights:
                    raise InputError(f"duplicate light name(s) {full}: layers of two files clash; "
                                     "name the files (A=FILE B=FILE) to prefix their layers "
                                     "(A-Key, B-Key)")
                lights[full] = LightPlan(name=full, files=[Path(path)], layer=ref)
                order.append(full)
            continue
        name = prefix if prefix is not None else light_name_of(Path(a).stem)
        if not named and name != Path(a).stem:
            derived[name] = Path(a).stem
            notes.append(f"light {name!r} named from the file stem {Path(a).stem!r} (light "
                         "names hold no '.', ',' or '='; name it with NAME=FILE)")
        if name in lights:
            if not named or name in stems:
                raise InputError(f"duplicate light name(s) {name}: name files with NAME=FILE "
                                 "(the same NAME= on several files makes them one bracket)")
            if lights[name].layer is not None:
                raise InputError(f"duplicate light name(s) {name}: a layer cannot be bracketed")
            lights[name].files.append(Path(path))
            lights[name].exposures.append(None)
        else:
            if not named:
                stems.add(name)
            lights[name] = LightPlan(name=name, files=[Path(path)])
            order.append(name)
    suns = dict(suns or {})
    for flag, given in ((param("ambient"), list(ambient)), (param("suns"), list(suns))):
        unknown = [a for a in given if a not in lights]
        if unknown:
            raise InputError(f"{flag} names unknown light(s) {', '.join(unknown)}; lights: "
                             f"{', '.join(order)}")
    both = sorted(set(ambient) & set(suns))
    if both:
        raise InputError(f"{', '.join(both)}: a frame is ambient or a sun capture, not both")
    for n in ambient:
        lights[n].role = "ambient"
    for n, d in suns.items():
        lights[n].role = "sun"
        lights[n].sun = {"direction": tuple(d)}
    plan = IngestPlan(lights=[lights[n] for n in order], layers=layers,
                      exclude_layers=exclude_layers, notes=notes, **options)
    plan.derived_names = derived
    return plan


def light_name_of(stem: str) -> str:
    """A valid light name from a file stem: ``.`` (the EXR layer separator), ``,`` and ``=``
    (the command line's separators) and control characters become ``_``; ``cat.0`` → ``cat_0``,
    ``render.0001`` → ``render_0001``."""
    import unicodedata

    out = "".join("_" if ch in ".,=" or unicodedata.category(ch).startswith("C") else ch
                  for ch in stem).strip()
    return out or "_"
