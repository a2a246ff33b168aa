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

__all__ = ["Exposure", "read_metadata", "resolve_exposure", "capture_time", "EXPOSURE_KEYS"]

#: Keys of a manifest ``exposure = {…}`` override.
EXPOSURE_KEYS = ("time", "f_number", "iso", "scale")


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

    @property
    def value(self) -> float:
        """Relative exposure [s] (``t·ISO/100/N²``, or ``scale``)."""
        if self.scale is not None:
            return float(self.scale)
        return self.time * self.iso / 100.0 / self.f_number ** 2

    def to_json(self) -> dict:
        return {"time": self.time, "f_number": self.f_number, "iso": self.iso,
                "scale": self.scale, "value": self.value, "source": self.source}


def _rational(v):
    if isinstance(v, tuple) and len(v) == 2:
        return v[0] / v[1] if v[1] else None
    if isinstance(v, (tuple, list)) and v:
        return _rational(v[0])
    try:
        return float(v)
    except (TypeError, ValueError):
        return None


def _pos(v):
    v = _rational(v)
    return v if v is not None and math.isfinite(v) and v > 0 else None


def _tiff_tags(path) -> dict:
    """EXIF/GPS values of a TIFF-based file (DNG, many RAWs), via tifffile; {} if not TIFF."""
    import tifffile

    out: dict = {}
    try:
        with tifffile.TiffFile(str(path)) as tf:
            tags = tf.pages[0].tags
            merged = {t.name: t.value for t in tags.values()}
            exif = merged.pop("ExifTag", None)
            if isinstance(exif, dict):
                merged.update(exif)
            gps = merged.pop("GPSTag", None)
    except (tifffile.TiffFileError, OSError, ValueError, IndexError, KeyError):
        return out
    out["exposure_time"] = _pos(merged.get("ExposureTime"))
    out["f_number"] = _pos(merged.get("FNumber"))
    out["iso"] = _pos(merged.get("ISOSpeedRatings", merged.get("PhotographicSensitivity")))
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
        "exposure_time": _pos(get.get("ExposureTime")),
        "f_number": _pos(get.get("FNumber")),
        "iso": _pos(get.get("Exif:PhotographicSensitivity", get.get("Exif:ISOSpeedRatings"))),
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
        longitude}`` [°]); any may be ``None``.
    """
    keys = ("exposure_time", "f_number", "iso", "datetime", "offset", "gps")
    if raw_meta is not None:
        tags = _tiff_tags(path)
        out = {k: tags.get(k) for k in keys}
        for k in ("exposure_time", "f_number", "iso"):
            if raw_meta.get(k) is not None:
                out[k] = raw_meta[k]
        if out["datetime"] is None and raw_meta.get("timestamp"):
            out["datetime"] = raw_meta["timestamp"]
        return out
    tags = _oiio_tags(path)
    return {k: tags.get(k) for k in keys}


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
    override = dict(override or {})
    unknown = sorted(set(override) - set(EXPOSURE_KEYS))
    if unknown:
        raise InputError(f"{str(path)!r}: unknown exposure key(s) {', '.join(unknown)}; valid: "
                         f"{', '.join(EXPOSURE_KEYS)}")
    for k, v in override.items():
        if not isinstance(v, (int, float)) or isinstance(v, bool) or not v > 0 \
                or not math.isfinite(v):
            raise InputError(f"{str(path)!r}: exposure {k} must be a positive number, got {v!r}")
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
