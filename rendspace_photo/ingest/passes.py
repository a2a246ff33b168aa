"""What each layer of a renderer's EXR is: a light group, the beauty, a shading component, or data.

A rendering space needs one image per light, each additive (paper §3: the relit image is a
weighted sum of the basis). A renderer's EXR holds those images — the light groups — beside
passes that are not light at all (IDs, depth, normals, albedo) or are light split another way
(diffuse/specular components, the beauty, which is the sum of the groups). The layers are told
apart by each renderer's naming (docs/renderers.md):

========== ======================================== ==========================================
renderer   light group layers                       beauty
========== ======================================== ==========================================
Blender    ``<ViewLayer>.Combined_<group>``          ``<ViewLayer>.Combined``
V-Ray      ``VRayLightMix_<light>``, ``LightMix_…``   ``R, G, B`` (unprefixed)
Arnold     ``RGBA_<group>``                          ``R, G, B`` or ``RGBA``
Karma      ``C_<tag>`` (split per LPE tag)           ``R, G, B`` or ``C``
RenderMan  ``beauty_<group>``, ``Ci_<group>``        ``R, G, B``, ``beauty`` or ``Ci``
plain      ``<name>`` (any other colour layer)       —
========== ======================================== ==========================================

Layers are grouped from channel names ``<layer>.<band>``; bands ``R G B A`` (also ``r g b a`` and
``red green blue alpha``) make a colour layer, a lone ``Y`` a luminance layer; anything else
(``X Y Z``, ``U V``, a lone ``Z``) is data whatever it is called. Unprefixed channels of a part
belong to the part's name in a multi-part file, else to the beauty (listed as ``beauty``).
"""
from __future__ import annotations

import re
from dataclasses import dataclass

from ..io.exr_parts import ExrPart

__all__ = ["Layer", "KINDS", "group_layers", "classify", "BEAUTY_NAME"]

#: The kinds of layer: only ``light`` (and ``plain``) layers become lights by default.
KINDS = ("light", "plain", "beauty", "component", "data")
#: The listing name of a file's unprefixed R, G, B channels.
BEAUTY_NAME = "beauty"

_BAND = {"r": "R", "red": "R", "g": "G", "green": "G", "b": "B", "blue": "B", "a": "A",
         "alpha": "A"}


@dataclass(frozen=True)
class Layer:
    """One layer of an EXR part and what it is."""

    name: str                      # listing name: '<prefix>' as in the file, or 'beauty'
    part: int
    channels: tuple[str, ...]      # every channel of the layer, as in the file
    read: tuple[str, ...]          # the channels that make the image: R, G, B (or Y)
    pixel_types: tuple[str, ...]
    kind: str                      # one of KINDS
    renderer: str | None           # naming recognised: blender, vray, arnold, karma, renderman
    group: str | None              # the light (group) name the renderer gave, for light layers
    reason: str                    # why it is (or is not) a light

    @property
    def luminance(self) -> bool:
        """A single ``Y`` channel (achromatic)."""
        return len(self.read) == 1

    def to_json(self) -> dict:
        return {"name": self.name, "part": self.part, "channels": list(self.channels),
                "pixel_types": sorted(set(self.pixel_types)), "kind": self.kind,
                "renderer": self.renderer, "group": self.group, "reason": self.reason}


_GROUPS = (  # (renderer, pattern of the last name component); the group is named (?P<g>)
    ("blender", re.compile(r"^Combined_(?P<g>.+)$")),
    ("vray", re.compile(r"^(?:VRay)?LightMix_(?P<g>.+)$", re.IGNORECASE)),
    ("arnold", re.compile(r"^RGBA_(?P<g>.+)$")),
    ("karma", re.compile(r"^C_(?P<g>.+)$")),
    ("renderman", re.compile(r"^(?:beauty|Ci)_(?P<g>.+)$")),
)
_BEAUTY = {"", "combined", "rgba", "rgb", "c", "ci", "beauty", "vraydenoiser", "denoised"}
_DATA_PATTERNS = (  # (what, pattern of the lower-cased last name component)
    ("an ID pass (object/material IDs, mattes)",
     r"(index(ob|ma)|id|.*[_ ]id|object_?id|material_?id|render_?id|vray(object|mtl|render)id"
     r"|multimatte.*|puzzle_?matte.*|.*wire_?colou?r|.*coverage|.*matte)"),
    ("depth", r"(z|depth|z_?depth|vrayzdepth|mist|.*depth)"),
    ("motion vectors", r"(vector|motion_?vectors?|mv|.*velocity|motion)"),
    ("normals", r"(n|nn|ng|.*normals?)"),
    ("positions", r"(p|pref|pw|p_?world|.*position.*)"),
    ("albedo (reflectance, not light)",
     r"(.*albedo|diffcol|glosscol|transcol|volumecol|subsurfacecol|.*filter)"),
    ("texture coordinates", r"(uv|uvw|st|vrayuvw)"),
    ("alpha or opacity", r"(a|alpha|opacity|.*_opacity|vrayalpha)"),
    ("ambient occlusion (a shadowing factor)", r"(ao|.*occlusion)"),
    ("a shadow matte (a factor, not light)", r"(shadow|shadows|shadow_?matte|vray\w*shadows?"
                                             r"|shadow[_ ]?catcher)"),
    ("render statistics", r"(cputime|raycount|.*sample_?rate|.*variance.*|.*noise_?level"
                          r"|heatmap|debug.*|denoising (depth|data))"),
)
_DATA = tuple((what, re.compile(f"^(?:{pat})$")) for what, pat in _DATA_PATTERNS)
_COMPONENT = re.compile(
    r"^(vray.*|(diff|gloss|trans|volume|subsurface)(dir|ind)|emit|env|environment|direct"
    r"|indirect|emission|background|noisy image|lightselect.*|light_?select.*"
    r"|(combined|direct|indirect|raw|total)?_?(diffuse|specular|glossy\w*|coat|transmission"
    r"|transmitted\w*|sss|subsurface|volume|sheen|reflection|refraction|lighting|gi|caustics"
    r"|self_?illum\w*|emission|lightsources|visiblelights|global_?illumination)(_.*)?)$")


def _band(channel: str) -> str:
    last = channel.rpartition(".")[2]
    return _BAND.get(last.lower(), last)


def _own_channels(names: list[str]) -> set[str]:
    """Which unprefixed channels of a part form its own image: R, G, B, A; else Y (and A);
    else all of them (a data image such as X, Y, Z)."""
    bands = {c: _band(c) for c in names}
    if {"R", "G", "B"} <= set(bands.values()):
        return {c for c, b in bands.items() if b in ("R", "G", "B", "A")}
    if "Y" in bands.values() and not {"X", "Z"} & set(bands.values()):
        return {c for c, b in bands.items() if b in ("Y", "A", "RY", "BY")}
    return set(names)


def group_layers(parts: list[ExrPart]) -> list[tuple[str, int, tuple[str, ...], tuple[str, ...]]]:
    """Channels of each part grouped into layers: ``(name, part, channels, pixel types)``.

    Unprefixed channels of a named part of a multi-part file are the part's layer, named after
    the part. Elsewhere R, G, B, A (else a lone Y) are the beauty (:data:`BEAUTY_NAME`) and any
    other unprefixed channel (``Z``, ``ID``) is a layer of its own. Layer names that repeat
    across parts are qualified with the part's name (``part/layer``).
    """
    out = []
    multi = len(parts) > 1
    for part in parts:
        plain = [c for c in part.channels if "." not in c]
        own = set(plain) if multi and part.name else _own_channels(plain)
        own_name = part.name if multi and part.name else BEAUTY_NAME
        groups: dict[str, list[int]] = {}
        for i, ch in enumerate(part.channels):
            prefix, dot, last = ch.rpartition(".")
            if not dot:
                prefix = own_name if ch in own else last
            groups.setdefault(prefix, []).append(i)
        for name, idx in groups.items():
            out.append((name, part.index, tuple(part.channels[i] for i in idx),
                        tuple(part.pixel_types[i] for i in idx)))
    counts: dict[str, int] = {}
    for name, *_ in out:
        counts[name] = counts.get(name, 0) + 1
    parts_by = {p.index: p for p in parts}
    return [((f"{parts_by[pi].name or pi}/{n}" if counts[n] > 1 else n), pi, ch, ty)
            for n, pi, ch, ty in out]


def _colour_channels(channels) -> tuple[str, ...] | None:
    """The R, G, B channels of a layer (in that order), a lone Y, or None."""
    by: dict[str, str] = {}                  # band → the first channel of it
    for c in channels:
        by.setdefault(_band(c), c)
    if all(b in by for b in "RGB"):
        return (by["R"], by["G"], by["B"])
    bands = set(by) - {"A"}
    if bands == {"Y"}:
        return (by["Y"],)
    return None


def classify(name: str, part: int, channels, pixel_types, *,
             cryptomatte_names=()) -> Layer:
    """What a layer is, from its name, channels and pixel types (see the module doc)."""
    channels, pixel_types = tuple(channels), tuple(pixel_types)
    last = name.rpartition("/")[2].rpartition(".")[2]
    low = last.lower()
    read = _colour_channels(channels) or ()

    def make(kind, reason, renderer=None, group=None):
        return Layer(name, part, channels, read, pixel_types, kind, renderer, group, reason)

    prefix = name.rpartition("/")[2]
    if any(prefix.startswith(c) for c in cryptomatte_names) or "crypto" in low:
        return make("data", "ID data (Cryptomatte): hashes stored as floats, not light")
    if any(t not in ("half", "float", "double") for t in pixel_types):
        return make("data", f"integer channels ({', '.join(sorted(set(pixel_types)))}): IDs, "
                            "not light")
    for what, pat in _DATA:
        if pat.match(low) and not (low == "a" and read):
            return make("data", f"{what}: not additive light")
    if not read and {"RY", "BY"} & {_band(c) for c in channels}:
        return make("data", "a luminance/chroma image (Y, RY, BY, chroma subsampled): convert "
                            "it to R, G, B first")
    if not read:
        bands = ", ".join(dict.fromkeys(_band(c) for c in channels))
        return make("data", f"channels {bands} are neither R, G, B nor a lone Y: data, not light")
    for renderer, pat in _GROUPS:
        m = pat.match(last)
        if m:
            return make("light", f"{renderer} light group", renderer, m.group("g"))
    if low in _BEAUTY:
        return make("beauty", "the beauty: the sum of all lights (select it explicitly to use "
                              "it as one light)")
    if _COMPONENT.match(low):
        return make("component", "a shading component (sums with the others to the beauty), "
                                 "not one light's contribution")
    if "." in name.rpartition("/")[2]:
        return make("component", "a nested pass of unknown kind (a shader AOV?); select it "
                                 "explicitly if it is one light's contribution")
    return make("plain", "a colour layer: one light per layer", None, last)
