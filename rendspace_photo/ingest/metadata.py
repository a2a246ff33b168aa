"""Capture metadata: exposure (time, f-number, ISO), capture time and GPS, from EXIF.

Sources, in order: the manifest's per-file override, LibRaw (``rawpy``'s ``other``: shutter,
aperture, ISO, naive timestamp), the TIFF/EXIF tags of TIFF-based RAWs such as DNG (tifffile:
ISO, DateTimeOriginal, OffsetTimeOriginal, GPS), and OpenImageIO's EXIF attributes for
EXR/TIFF/PNG/JPEG. LibRaw reports 0 for an ISO it did not find: that is *missing*, not 100.

Exposure normalisation (scene-referred scale): the signal is proportional to radiance times

.. math:: E = t \\cdot \\frac{S}{100} \\cdot \\frac{1}{N^2}

(``t`` exposure time [s], ``S`` ISO, ``N`` f-number), so ``signal · E_ref / E`` is the value the
frame would have had at the reference exposure ``E_ref``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from datetime import datetime, timedelta, timezone
from pathlib import Path

from ..errors import FormatError, InputError
from ..errors import warn

__all__ = ["Exposure", "read_metadata", "resolve_exposure", "resolve_exposures", "capture_time",
           "EXPOSURE_KEYS", "PLAUSIBLE"]

#: Keys of a manifest ``exposure = {…}`` override.
EXPOSURE_KEYS = ("time", "f_number", "iso", "scale")
#: Values of the metadata taken as real (inclusive ranges); anything else is a placeholder:
#: exposure time [s] from 1 µs to a day, f-number from f/0.5 to f/512, ISO from 1 to 10⁷.
PLAUSIBLE = {"exposure_time": (1e-6, 86400.0), "f_number": (0.5, 512.0), "iso": (1.0, 1e7)}
#: EXIF names of the exposure fields, for messages.
_EXIF = {"time": "ExposureTime", "f_number": "FNumber", "iso": "ISO"}
_META_KEY = {"time": "exposure_time", "f_number": "f_number", "iso": "iso"}
#: Neutral values of fields assumed equal across a set (they cancel in E_ref / E).
_NEUTRAL = {"time": 1.0, "f_number": 1.0, "iso": 100.0}


@dataclass(frozen=True)
class Exposure:
    """Exposure of one frame: ``value = t · ISO/100 / N²`` [s], or ``scale`` given directly.

    ``scale`` (a manifest override) replaces the EXIF triple for files without metadata: the
    relative exposure is then ``value = scale`` in the same units.
    """

    time: float | None = None
    f_number: float | None = None
    iso: float | None = None
    scale: float | None = None
    source: str = "exif"
    assumed: tuple = ()

    @property
    def value(self) -> float:
        """Relative exposure [s] (``t·ISO/100/N²``, or ``scale``); a field in ``assumed`` (missing
        in every frame of the set, so equal for all) counts with its neutral value (1 s, f/1,
        ISO 100), which cancels in ``E_ref / E``."""
        if self.scale is not None:
            return float(self.scale)
        t, n, iso = (_NEUTRAL[k] if getattr(self, k) is None else getattr(self, k)
                     for k in ("time", "f_number", "iso"))
        return t * iso / 100.0 / n ** 2

    def to_json(self) -> dict:
        return {"time": self.time, "f_number": self.f_number, "iso": self.iso,
                "scale": self.scale, "value": self.value, "source": self.source,
                "assumed": list(self.assumed)}


def _rational(v):
    if isinstance(v, tuple) and len(v) == 2:
        return v[0] / v[1] if v[1] else None
    if isinstance(v, (tuple, list)) and v:
        return _rational(v[0])
    try:
        return float(v)
    except (TypeError, ValueError):
        return None


def _exposure_fields(get: dict, names: dict) -> dict:
    """``exposure_time``, ``f_number``, ``iso`` from tags (``names``: key → tag names), the
    implausible ones as ``None`` and listed in ``placeholders`` with the value found."""
    out: dict = {"placeholders": {}}
    for key, tags in names.items():
        raw = next((get[t] for t in tags if get.get(t) is not None), None)
        v = None if raw is None else _rational(raw)
        lo, hi = PLAUSIBLE[key]
        if v is not None and math.isfinite(v) and lo <= v <= hi:
            out[key] = v
        else:
            out[key] = None
            if raw is not None:
                out["placeholders"][key] = v if v is None or math.isfinite(v) else str(v)
    return out


def _tiff_tags(path) -> dict:
    """EXIF/GPS values of a TIFF-based file (DNG, many RAWs), via tifffile; {} if not TIFF."""
    import tifffile

    out: dict = {}
    try:
        with tifffile.TiffFile(str(path)) as tf:
            page = tf.pages[0]
            assert isinstance(page, tifffile.TiffPage)   # tifffile reads page 0 as a TiffPage
            tags = page.tags
            merged = {t.name: t.value for t in tags.values()}
            exif = merged.pop("ExifTag", None)
            if isinstance(exif, dict):
                merged.update(exif)
            gps = merged.pop("GPSTag", None)
    except (tifffile.TiffFileError, OSError, ValueError, IndexError, KeyError):
        return out
    out.update(_exposure_fields(merged, {"exposure_time": ("ExposureTime",),
                                         "f_number": ("FNumber",),
                                         "iso": ("ISOSpeedRatings", "PhotographicSensitivity")}))
    out["datetime"] = merged.get("DateTimeOriginal") or merged.get("DateTime")
    out["offset"] = merged.get("OffsetTimeOriginal")
    if isinstance(gps, dict):
        out["gps"] = _gps(gps.get("GPSLatitude"), gps.get("GPSLatitudeRef"),
                          gps.get("GPSLongitude"), gps.get("GPSLongitudeRef"))
    return out


def _gps(lat, lat_ref, lon, lon_ref):
    def deg(v):
        if v is None:
            return None
        vals = list(v)
        if len(vals) == 6:  # tifffile gives rationals flattened
            vals = [vals[0] / vals[1], vals[2] / vals[3], vals[4] / vals[5]]
        vals = [float(x) for x in vals] + [0.0] * (3 - len(vals))
        return vals[0] + vals[1] / 60 + vals[2] / 3600

    la, lo = deg(lat), deg(lon)
    if la is None or lo is None:
        return None
    if str(lat_ref).upper().startswith("S"):
        la = -la
    if str(lon_ref).upper().startswith("W"):
        lo = -lo
    return {"latitude": la, "longitude": lo}


def _oiio_tags(path) -> dict:
    from ..io.oiio_files import open_input

    inp = open_input(Path(path))
    try:
        spec = inp.spec()
        get = {a.name: a.value for a in spec.extra_attribs}
    finally:
        inp.close()
    return {
        **_exposure_fields(get, {"exposure_time": ("ExposureTime",), "f_number": ("FNumber",),
                                 "iso": ("Exif:PhotographicSensitivity",
                                         "Exif:ISOSpeedRatings")}),
        "datetime": get.get("Exif:DateTimeOriginal") or get.get("DateTime"),
        "offset": get.get("Exif:OffsetTimeOriginal"),
        "gps": _gps(get.get("GPS:Latitude"), get.get("GPS:LatitudeRef"),
                    get.get("GPS:Longitude"), get.get("GPS:LongitudeRef")),
    }


def read_metadata(path, *, raw_meta: dict | None = None) -> dict:
    """Exposure, time and GPS of one file.

    Parameters
    ----------
    path : path-like
    raw_meta : dict, optional
        :attr:`RawFrame.meta` of the decoded file (LibRaw's values, preferred where present).

    Returns
    -------
    dict
        ``exposure_time`` [s], ``f_number``, ``iso``, ``datetime`` (EXIF text
        ``YYYY:MM:DD HH:MM:SS`` or ISO), ``offset`` (``±HH:MM``), ``gps`` (``{latitude,
        longitude}`` [°]); any may be ``None``. ``placeholders``: the exposure fields the file
        holds with an implausible value (zero, negative, outside :data:`PLAUSIBLE`), which are
        ``None`` above.
    """
    keys = ("exposure_time", "f_number", "iso", "datetime", "offset", "gps")
    if raw_meta is not None:
        tags = _tiff_tags(path)
        out: dict = {k: tags.get(k) for k in keys}
        out["placeholders"] = dict(tags.get("placeholders", {}))
        for k in ("exposure_time", "f_number", "iso"):
            v = raw_meta.get(k)
            if v is None or k in out["placeholders"]:
                continue    # LibRaw's value derived from a placeholder tag is no better
            lo, hi = PLAUSIBLE[k]
            if lo <= v <= hi:
                out[k] = v
            else:
                out[k] = None
                out["placeholders"][k] = v
        if out["datetime"] is None and raw_meta.get("timestamp"):
            out["datetime"] = raw_meta["timestamp"]
        return out
    tags = _oiio_tags(path)
    return {**{k: tags.get(k) for k in keys}, "placeholders": tags.get("placeholders", {})}


def _check_override(path, override) -> dict:
    override = dict(override or {})
    unknown = sorted(set(override) - set(EXPOSURE_KEYS))
    if unknown:
        raise InputError(f"{str(path)!r}: unknown exposure key(s) {', '.join(unknown)}; valid: "
                         f"{', '.join(EXPOSURE_KEYS)}")
    for k, v in override.items():
        if not isinstance(v, (int, float)) or isinstance(v, bool) or not v > 0 \
                or not math.isfinite(v):
            raise InputError(f"{str(path)!r}: exposure {k} must be a positive number, got {v!r}")
    return override


def _fields(meta: dict, override: dict) -> dict:
    fields = {k: meta.get(m) for k, m in _META_KEY.items()}
    fields.update({k: float(v) for k, v in override.items()})
    return fields


def _placeholder_note(items) -> str:
    notes = [f"{Path(path).name}: {_EXIF[k]} {v!r}" for _, path, meta, _ in items
             for m, v in (meta.get("placeholders") or {}).items()
             for k in _META_KEY if _META_KEY[k] == m]
    return (" (placeholders, taken as missing: " + ", ".join(notes[:4])
            + (" …" if len(notes) > 4 else "") + ")") if notes else ""


def _names(items, limit=4) -> str:
    names = [Path(path).name for _, path, _, _ in items]
    return ", ".join(names[:limit]) + (f" and {len(names) - limit} more" if len(names) > limit
                                       else "")


def resolve_exposures(frames, *, brackets=(), linear=()) -> dict:
    """The exposures of a whole set of frames, resolved together.

    Parameters
    ----------
    frames : sequence of (key, path, meta, override)
        Every frame of the set: a hashable key, its path (for messages), its metadata
        (:func:`read_metadata`, ``{}`` for a file without any) and its manifest override.
    brackets : collection of keys
        Frames that belong to a bracket (their exposures must be known to merge them).
    linear : collection of keys
        Linear float frames (EXR, float TIFF, layers: renders), for which no exposure data is the
        rule: a set of them alone ingests as equal exposures without a warning.

    Returns
    -------
    dict
        ``key → Exposure``, or ``key → None`` for every frame when no frame has exposure data
        (equal exposures: the frames keep their values as read).

    Raises
    ------
    InputError
        A field known for some frames and missing for others (the message names both groups and
        the placeholders found); manifest scales mixed with frames without exposure data; a
        bracket without exposure data; bad overrides.
    """
    frames = list(frames)
    out: dict = {}
    plain = []
    for key, path, meta, override in frames:
        ov = _check_override(path, override)
        if "scale" in ov:
            out[key] = resolve_exposure(path, meta, ov)
        else:
            plain.append((key, path, meta, _fields(meta, ov), len(ov)))
    if not plain:
        return out
    items = [(k, p, m, None) for k, p, m, _, _ in plain]
    missing_everywhere = []
    for f in ("time", "f_number", "iso"):
        known = [it for it, (_, _, _, fl, _) in zip(items, plain) if fl[f] is not None]
        lacking = [it for it, (_, _, _, fl, _) in zip(items, plain) if fl[f] is None]
        if known and lacking:
            raise InputError(
                f"{_EXIF[f]} is known for {len(known)} of {len(items)} frames ({_names(known)}) "
                f"but missing for {len(lacking)} ({_names(lacking)})"
                f"{_placeholder_note(lacking)}: frames without it cannot be put on the others' "
                f"scale; give it in the manifest (exposure = {{ {f} = … }}) for those frames")
        if lacking:
            missing_everywhere.append(f)
    if len(missing_everywhere) == 3:
        if out:
            raise InputError(f"{len(out)} frame(s) have a manifest exposure scale but "
                             f"{_names(items)} no exposure data: give each frame one or none")
        in_bracket = [it for it in items if it[0] in set(brackets)]
        if in_bracket:
            raise InputError(f"{str(in_bracket[0][1])!r}: a bracket needs the exposure of each "
                             f"frame: no ExposureTime, FNumber or ISO in any frame"
                             f"{_placeholder_note(in_bracket)}; give them in the manifest: "
                             "exposure = { time = …, f_number = …, iso = … }")
        if len(items) > 1 and any(it[0] not in set(linear) for it in items):
            warn(f"no frame has exposure data (ExposureTime, FNumber, ISO)"
                 f"{_placeholder_note(items)}: the {len(items)} frames are ingested as equal "
                 "exposures, with their values as read")
        return {**out, **{it[0]: None for it in items}}
    if missing_everywhere and len(items) > 1:
        warn(f"{', '.join(_EXIF[f] for f in missing_everywhere)} missing in every frame"
             f"{_placeholder_note(items)}: assumed equal for all {len(items)} frames")
    for key, path, meta, fl, n_override in plain:
        source = ("exif" if n_override == 0 else "manifest" if n_override == 3
                  else "exif+manifest")
        out[key] = Exposure(time=fl["time"], f_number=fl["f_number"], iso=fl["iso"],
                            source=source, assumed=tuple(missing_everywhere))
    return out


def resolve_exposure(path, meta: dict, override: dict | None = None, *,
                     required: bool = True) -> Exposure | None:
    """The exposure of a frame: the override's fields first, then the file's metadata.

    Parameters
    ----------
    path : path-like
        For messages.
    meta : dict
        From :func:`read_metadata`.
    override : dict, optional
        ``{"time", "f_number", "iso"}`` (any subset, filling or replacing EXIF) or
        ``{"scale": s}`` (the relative exposure itself).
    required : bool, optional
        Raise when a field is missing; otherwise return ``None``.

    Raises
    ------
    InputError
        Unknown override keys, non-positive values, or (``required``) a missing field — the
        message names the file and the field.
    """
    override = _check_override(path, override)
    if "scale" in override:
        if len(override) > 1:
            raise InputError(f"{str(path)!r}: exposure scale replaces time/f_number/iso; give "
                             "one or the other")
        return Exposure(scale=float(override["scale"]), source="manifest")
    fields = {"time": meta.get("exposure_time"), "f_number": meta.get("f_number"),
              "iso": meta.get("iso")}
    source = "exif"
    for k, v in override.items():
        fields[k] = float(v)
        source = "manifest" if len(override) == 3 else "exif+manifest"
    missing = [k for k, v in fields.items() if v is None]
    if missing:
        if not required:
            return None
        exif = {"time": "ExposureTime", "f_number": "FNumber", "iso": "ISO"}
        raise InputError(
            f"{str(path)!r}: no {', '.join(exif[k] for k in missing)} in its metadata; give it in "
            f"the manifest: exposure = {{ {', '.join(f'{k} = …' for k in missing)} }}")
    return Exposure(time=fields["time"], f_number=fields["f_number"], iso=fields["iso"],
                    source=source)


def capture_time(meta: dict, *, path=None) -> datetime | None:
    """Time-zone-aware capture time from EXIF DateTimeOriginal + OffsetTimeOriginal.

    Returns ``None`` when the file has no time; raises :class:`InputError` when it has a time
    but no offset (a naive local time cannot place the sun).
    """
    text = meta.get("datetime")
    if not text:
        return None
    text = str(text).strip()
    try:
        dt = (datetime.strptime(text[:19], "%Y:%m:%d %H:%M:%S") if ":" in text[:10]
              else datetime.fromisoformat(text))
    except ValueError:
        raise FormatError(f"{str(path)!r}: unreadable capture time {text!r}") from None
    if dt.tzinfo is not None:
        return dt
    off = meta.get("offset")
    if not off:
        raise InputError(f"{str(path)!r}: its capture time {text} has no time zone "
                         "(OffsetTimeOriginal); give sun = { time = \"…+HH:MM\" } in the manifest")
    try:
        sign = -1 if str(off).strip().startswith("-") else 1
        hh, mm = str(off).strip().lstrip("+-").split(":")
        tz = timezone(sign * timedelta(hours=int(hh), minutes=int(mm)))
    except ValueError:
        raise FormatError(f"{str(path)!r}: unreadable OffsetTimeOriginal {off!r}") from None
    return dt.replace(tzinfo=tz)
