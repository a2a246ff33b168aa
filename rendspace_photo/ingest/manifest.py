"""The ingest plan: what to read for each light, and how — from a TOML manifest or the CLI.

A manifest (``rendspace ingest --manifest M.toml``)::

    [space]
    reference = "key"            # exposure, white-balance and alignment reference (default: the
                                 # first light; for alignment the most broadly lit one)
    colour_space = "linear-srgb" # working space: linear-srgb, acescg, …, or camera
    white_balance = "daylight"   # daylight | camera (the reference's as-shot) | [r, g, b]
    align = "auto"               # off | auto | translation | euclidean | affine | homography
    subtract_ambient = true      # subtract role="ambient" frames from the light frames
    flicker = false              # robust gain correction between the frames of a bracket
    response = "curve.json"      # 8/16-bit decoding: srgb | linear | rec709 | gamma:G | a
                                 # response-curve file (default: recovered from an 8-bit
                                 # bracket, else srgb)
    half_size = false            # RAW half-size preview decode
    layers = ["*Combined_*"]     # EXR layers to use as lights (globs; default: light groups)
    exclude_layers = ["*Env*"]   # EXR layers to leave out (globs)
    camera_matrix = [[0.41, 0.36, 0.18], [0.21, 0.72, 0.07], [0.02, 0.12, 0.95]]
                                 # camera RGB → XYZ (D65), for cameras LibRaw has no matrix for

    [site]                       # for sun captures given by time
    latitude = 48.85
    longitude = 2.35

    [[light]]
    name = "key"
    files = ["key_-2.dng", "key_0.dng", "key_+2.dng"]   # several files: a bracket
    [[light]]
    name = "lamp"
    files = ["lamp.jpg"]
    exposure = { time = 0.01, f_number = 8.0, iso = 100 }  # fill or replace EXIF
    [[light]]
    name = "cg"
    files = ["render.exr"]       # a multi-layer EXR: one light per layer, named cg-<layer>
    [[light]]
    name = "sky"
    files = ["render.exr"]
    layer = "Combined_Sky"       # one layer of it (the beauty is layer "beauty")
    [[light]]
    name = "noon"
    files = ["noon.dng"]
    role = "sun"
    sun = { time = "2026-06-21T12:00:00+02:00" }    # or { direction = [x, y, z] }

Relative paths are relative to the manifest's folder. Unknown keys, missing files, duplicate
names and wrong types are errors that name the key and the file.
"""
from __future__ import annotations

import tomllib
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import TYPE_CHECKING

from ..errors import FormatError, InputError, param

if TYPE_CHECKING:                        # layers is imported where EXRs are read, not here
    from .layers import LayerRef

__all__ = ["LightPlan", "IngestPlan", "load_manifest", "check_light_name", "ALIGN_MODES", "ROLES",
           "RESERVED_NAME_CHARS"]

ROLES = ("light", "ambient", "sun")
ALIGN_MODES = ("off", "auto", "translation", "euclidean", "affine", "homography")
_SPACE_KEYS = {"reference", "colour_space", "white_balance", "align", "subtract_ambient",
               "flicker", "response", "half_size", "align_threshold_px", "sky_patches",
               "layers", "exclude_layers", "camera_matrix"}
_SITE_KEYS = {"latitude", "longitude", "elevation", "pressure", "temperature"}
_LIGHT_KEYS = {"name", "files", "file", "role", "exposure", "sun", "layer"}
_SUN_KEYS = {"time", "direction"}


@dataclass
class LightPlan:
    """One light of the space: its files (several = a bracket), role, overrides and sun."""

    name: str
    files: list[Path]
    role: str = "light"
    exposures: list[dict | None] = field(default_factory=list)   # one override per file
    sun: dict | None = None          # {"time": …} or {"direction": (x, y, z)}
    layer: LayerRef | None = None    # one layer of a multi-layer EXR

    def __post_init__(self):
        if not self.exposures:
            self.exposures = [None] * len(self.files)


#: Characters a light name may not hold: the command line's grammar (``--set NAME=VALUE``,
#: ``--only A,B``, ``NAME=FILE``) splits on ``,`` and ``=``, and ``.`` separates an EXR layer's
#: name from its channel's, so such a light could not be addressed or stored.
RESERVED_NAME_CHARS = ",=."


def check_light_name(name) -> str:
    """Refuse a light name the command line could not address later.

    Raises
    ------
    InputError
        An empty name, one with leading or trailing white space, or one holding ``,``, ``=``
        or ``.``.
    """
    if not isinstance(name, str) or not name.strip():
        raise InputError(f"light name {name!r} is empty")
    if name != name.strip():
        raise InputError(f"light name {name!r} has leading or trailing white space")
    bad = sorted({c for c in name if c in RESERVED_NAME_CHARS or not c.isprintable()})
    if bad:
        raise InputError(f"light name {name!r} holds {' '.join(map(repr, bad))}: light names "
                         "may not contain ',' or '=' ('rendspace relight --only/--set' split "
                         "on them) or '.' (the EXR layer separator)")
    return name


def _check_no_repeat(li) -> None:
    """The same file twice in one light (bracket) is a mistake, not two exposures."""
    seen: dict = {}
    for f in li.files:
        p = Path(f)
        key = p.resolve()
        if key in seen:
            raise InputError(f"light {li.name!r}: file {str(p)!r} appears twice (as "
                             f"{str(seen[key])!r}); a bracket needs different frames")
        seen[key] = p


@dataclass
class IngestPlan:
    """Everything :func:`rendspace_photo.ingest.ingest` needs."""

    lights: list[LightPlan]
    reference: str | None = None
    colour_space: str = "linear-srgb"
    white_balance: str | Sequence[float] = "daylight"   # 'daylight' | 'camera' | (r, g, b)
    align: str = "off"
    align_threshold_px: float = 0.1
    subtract_ambient: bool = False
    flicker: bool = False
    response: object = None                  # None | Path (a curve file) | transfer.Transfer
    half_size: bool = False
    site: dict | None = None
    sky_patches: str | None = None           # the lights are sky patches, in patch order
    notes: list[str] = field(default_factory=list)  # how names were derived, said by ingest
    layers: tuple[str, ...] = ()             # EXR layer globs chosen as lights
    exclude_layers: tuple[str, ...] = ()     # EXR layer globs left out
    camera_matrix: object = None             # (3, 3) camera RGB → XYZ (D65), for RAW frames
    derived_names: dict = field(default_factory=dict)   # light name → the file stem it came from
    source: str = "cli"

    def validate(self) -> None:
        """Check names, roles, files and options (before any pixel is read)."""
        if not self.lights:
            raise InputError("no input files")
        names = [li.name for li in self.lights]
        dups = sorted(n for n, count in Counter(names).items() if count > 1)
        if dups:
            raise InputError(f"duplicate light name(s) {', '.join(dups)}: give each light one "
                             "name (several files of one light form a bracket)")
        for li in self.lights:
            check_light_name(li.name)
            if li.role not in ROLES:
                raise InputError(f"light {li.name!r}: unknown role {li.role!r}; valid: "
                                 f"{', '.join(ROLES)}")
            if not li.files:
                raise InputError(f"light {li.name!r} has no files")
            if len(li.exposures) != len(li.files):
                raise InputError(f"light {li.name!r}: {len(li.exposures)} exposure overrides for "
                                 f"{len(li.files)} files")
            for f in li.files:
                if Path(f).is_dir():
                    raise InputError(f"light {li.name!r}: {str(f)!r} is a directory, not a file")
                if not Path(f).is_file():
                    raise InputError(f"light {li.name!r}: file {str(f)!r} does not exist")
            _check_no_repeat(li)
            if li.sun is not None and li.role != "sun":
                raise InputError(f"light {li.name!r} has a sun entry but role {li.role!r}; use "
                                 "role = \"sun\"")
        if self.reference is not None and self.reference not in names:
            raise InputError(f"reference {self.reference!r} is not a light; lights: "
                             f"{', '.join(names)}")
        wb = self.white_balance
        if isinstance(wb, str):
            if wb not in ("daylight", "camera"):
                raise InputError(f"unknown white balance {wb!r}; valid: daylight, camera or "
                                 "three multipliers R,G,B")
        elif len(tuple(wb)) != 3 or not all(float(v) > 0 for v in wb):
            raise InputError(f"white-balance multipliers must be three positive numbers, got "
                             f"{list(wb)}")
        if self.align not in ALIGN_MODES:
            raise InputError(f"unknown alignment {self.align!r}; valid: {', '.join(ALIGN_MODES)}")
        if self.camera_matrix is not None:
            from .raw import check_camera_matrix

            self.camera_matrix = tuple(map(tuple, check_camera_matrix(self.camera_matrix)))
            if self.colour_space == "camera":
                raise InputError("a camera matrix converts camera RGB to a working space; it "
                                 "has no use with colour space 'camera'")
        if self.response is not None:
            from .transfer import parse_response

            self.response = parse_response(self.response)
        if self.sky_patches is not None:
            from ..daylight.patches import get_subdivision

            sub = get_subdivision(self.sky_patches)
            if len(self.lights) != sub.n_patches:
                raise InputError(f"{param('sky_patches')} {sub.name}: {sub.n_patches} patch "
                                 f"images are needed, got {len(self.lights)} lights")
            odd = [li.name for li in self.lights if li.role != "light" or len(li.files) > 1]
            if odd:
                raise InputError(f"sky patches are single rendered frames of role 'light': "
                                 f"{', '.join(odd[:3])}")
        if self.subtract_ambient and not any(li.role == "ambient" for li in self.lights):
            raise InputError("subtract_ambient needs a light with role \"ambient\"")

    @property
    def reference_name(self) -> str:
        return self.reference or self.lights[0].name


def _check_keys(table: dict, allowed: set, where: str, path) -> None:
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise InputError(f"{str(path)!r}: unknown key(s) {', '.join(unknown)} in {where}; valid: "
                         f"{', '.join(sorted(allowed))}")


def _typed(value, types, what, path):
    types = types if isinstance(types, tuple) else (types,)
    if not isinstance(value, types) or (isinstance(value, bool) and bool not in types):
        raise InputError(f"{str(path)!r}: {what} has the wrong type ({type(value).__name__})")
    return value


def _layer_ref(paths, layer: str, where: str, path):
    from .layers import find_layer

    if len(paths) != 1 or not paths[0].is_file():
        raise InputError(f"{str(path)!r}: {where} layer needs exactly one existing EXR file")
    return find_layer(paths[0], layer)


def _globs(space: dict, key: str, path) -> tuple[str, ...]:
    value = space.get(key, [])
    value = [value] if isinstance(value, str) else value
    if not isinstance(value, list) or not all(isinstance(v, str) and v for v in value):
        raise InputError(f"{str(path)!r}: [space] {key} must be a glob or a list of globs")
    return tuple(value)


def _expand_layers(lights: list, include, exclude) -> list:
    """A light whose one file is a multi-layer EXR (and no ``layer``) → one light per layer,
    named ``<name>-<layer light name>``."""
    from .layers import light_layers

    out = []
    for li in lights:
        if li.layer is None and len(li.files) == 1 and li.files[0].is_file():
            found = light_layers(li.files[0], layers=include, exclude_layers=exclude)
            if found:
                if li.role == "sun":
                    raise InputError(f"light {li.name!r}: a sun capture is one frame, and "
                                     f"{str(li.files[0])!r} has {len(found)} light layers; "
                                     "choose one with layer = …")
                out += [LightPlan(name=f"{li.name}-{n}", files=list(li.files), role=li.role,
                                  exposures=list(li.exposures), layer=ref)
                        for n, ref in found.items()]
                continue
        out.append(li)
    return out


def _camera_matrix(value, path):
    if value is None:
        return None
    flat = value
    if isinstance(value, list) and all(isinstance(r, list) for r in value):
        flat = [v for r in value for v in r]
    if not (isinstance(flat, list) and all(isinstance(v, (int, float))
                                           and not isinstance(v, bool) for v in flat)):
        raise InputError(f"{str(path)!r}: [space] camera_matrix must be 3 rows of 3 numbers "
                         "(camera RGB → XYZ)")
    from .raw import check_camera_matrix

    try:
        return tuple(map(tuple, check_camera_matrix(value)))
    except InputError as exc:
        raise InputError(f"{str(path)!r}: [space] {exc}") from None


def _response(value: str, base: Path, path):
    from .transfer import parse_response

    try:
        return parse_response(value, base=base)
    except InputError as exc:
        raise InputError(f"{str(path)!r}: [space] {exc}") from None


def load_manifest(path) -> IngestPlan:
    """Read and validate a TOML manifest.

    Raises
    ------
    FormatError
        Missing or unparsable file.
    InputError
        Unknown keys, wrong types, missing files, duplicate names, bad roles or modes.
    """
    p = Path(path)
    if not p.is_file():
        raise FormatError(f"manifest {str(p)!r}: no such file")
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise FormatError(f"manifest {str(p)!r} is not valid TOML: {exc}") from None
    _check_keys(data, {"space", "site", "light"}, "the top level", p)
    base = p.parent
    space = _typed(data.get("space", {}), dict, "[space]", p)
    _check_keys(space, _SPACE_KEYS, "[space]", p)
    site = data.get("site")
    if site is not None:
        _typed(site, dict, "[site]", p)
        _check_keys(site, _SITE_KEYS, "[site]", p)
        for k in ("latitude", "longitude"):
            if k not in site:
                raise InputError(f"{str(p)!r}: [site] needs {k}")
        for k, v in site.items():
            _typed(v, (int, float), f"[site] {k}", p)
    lights_raw = _typed(data.get("light", []), list, "[[light]]", p)
    if not lights_raw:
        raise InputError(f"{str(p)!r}: no [[light]] entries")
    lights = []
    for i, li in enumerate(lights_raw):
        where = f"[[light]] #{i + 1}"
        _typed(li, dict, where, p)
        _check_keys(li, _LIGHT_KEYS, where, p)
        if "name" not in li:
            raise InputError(f"{str(p)!r}: {where} has no name")
        name = _typed(li["name"], str, f"{where} name", p)
        where = f"light {name!r}"
        if "file" in li and "files" in li:
            raise InputError(f"{str(p)!r}: {where} has both file and files")
        files = li.get("files", li.get("file"))
        if files is None:
            raise InputError(f"{str(p)!r}: {where} has no files")
        files = [files] if isinstance(files, str) else _typed(files, list, f"{where} files", p)
        paths = [base / _typed(f, str, f"{where} files", p) for f in files]
        exp = li.get("exposure")
        exposures: list[dict | None]
        if exp is None:
            exposures = [None] * len(paths)
        elif isinstance(exp, dict):
            exposures = [dict(exp)] * len(paths)
        elif isinstance(exp, list) and all(isinstance(e, dict) for e in exp):
            if len(exp) != len(paths):
                raise InputError(f"{str(p)!r}: {where} has {len(exp)} exposure tables for "
                                 f"{len(paths)} files")
            exposures = [dict(e) for e in exp]
        else:
            raise InputError(f"{str(p)!r}: {where} exposure must be a table or a list of tables")
        sun = li.get("sun")
        if sun is not None:
            _typed(sun, dict, f"{where} sun", p)
            _check_keys(sun, _SUN_KEYS, f"{where} sun", p)
            if len(sun) != 1:
                raise InputError(f"{str(p)!r}: {where} sun needs exactly one of time, direction")
            d = sun.get("direction")
            if "direction" in sun and not (
                    isinstance(d, list) and len(d) == 3
                    and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in d)):
                raise InputError(f"{str(p)!r}: {where} sun direction must be three numbers "
                                 "[x, y, z]")
            if "time" in sun and not isinstance(sun["time"], (str, datetime)):
                raise InputError(f"{str(p)!r}: {where} sun time must be an ISO 8601 string or a "
                                 "TOML datetime")
        role = li.get("role", "sun" if sun is not None else "light")
        layer = None
        if "layer" in li:
            layer = _layer_ref(paths, _typed(li["layer"], str, f"{where} layer", p), where, p)
        lights.append(LightPlan(name=name, files=paths, role=_typed(role, str, f"{where} role", p),
                                exposures=exposures, sun=sun, layer=layer))
    wb = space.get("white_balance", "daylight")
    numbers = isinstance(wb, list) and len(wb) == 3 and all(
        isinstance(v, (int, float)) and not isinstance(v, bool) for v in wb)
    if not (numbers or wb in ("daylight", "camera")):
        raise InputError(f"{str(p)!r}: white_balance must be \"daylight\", \"camera\" or "
                         f"[r, g, b], got {wb!r}")
    if numbers:
        wb = tuple(float(v) for v in wb)
    response = space.get("response")
    include, exclude = _globs(space, "layers", p), _globs(space, "exclude_layers", p)
    plan = IngestPlan(
        lights=_expand_layers(lights, include, exclude), layers=include, exclude_layers=exclude,
        reference=space.get("reference"),
        colour_space=_typed(space.get("colour_space", "linear-srgb"), str, "colour_space", p),
        white_balance=wb,
        align=_typed(space.get("align", "auto"), str, "align", p),
        align_threshold_px=float(_typed(space.get("align_threshold_px", 0.1), (int, float),
                                        "align_threshold_px", p)),
        subtract_ambient=_typed(space.get("subtract_ambient",
                                          any(li.role == "ambient" for li in lights)), bool,
                                "subtract_ambient", p),
        flicker=_typed(space.get("flicker", False), bool, "flicker", p),
        response=None if response is None else _response(_typed(response, str, "response", p),
                                                         base, p),
        half_size=_typed(space.get("half_size", False), bool, "half_size", p),
        camera_matrix=_camera_matrix(space.get("camera_matrix"), p),
        sky_patches=(None if space.get("sky_patches") is None
                     else _typed(space["sky_patches"], str, "sky_patches", p)),
        site=site, source=str(p))
    plan.validate()
    return plan
