"""A mixing session: one rendering space, its preview pyramid, and every request the page makes.

No HTTP here (see :mod:`.server`): each method takes the JSON objects the page sends, validates
them completely before any work, and returns JSON-ready results or raises an
:class:`~rendspace_photo.errors.InputError` subclass (the server's 4xx).

The page's state is a *look* (:mod:`rendspace_photo.relight.look`) with every light named, so
what the page shows, what **Save look** writes and what ``rendspace relight --look`` computes
are the same weights resolved by the same code (:func:`rendspace_photo.relight.resolve_for`).
The live mix is ``Σ_n W_n B_n^{(k)}`` over level ``k`` of the pyramid, linear float32; exposure
``2^E`` and the display transform come after (:func:`.encode.encode_rgba`).
"""
from __future__ import annotations

import json
import math
import threading
import time
from pathlib import Path

import numpy as np

from ..budget import require
from ..errors import InputError, OutputExistsError, WeightError
from ..relight.look import Look, parse_look
from .encode import encode_rgba
from .compressed import CompressedPyramid
from .pyramid import Pyramid

__all__ = ["MixSession", "PathOutsideError", "DISPLAYS", "VIEWS", "THUMB_SIZE"]

#: Displays the page offers (the same names as ``rendspace relight --display``).
DISPLAYS = ("srgb", "display-p3")
#: What the picture shows: the current mix, or the scene as shot (every weight 1).
VIEWS = ("mix", "as-shot")
#: Frame encodings: exact RGBA8 codes, JPEG (quality :data:`JPEG_QUALITY`, for frames while a
#: slider moves: a tenth of the bytes), or the linear float32 mix itself.
FRAME_FORMATS = ("rgba8", "jpeg", "f32")
JPEG_QUALITY = 90
#: The thumbnails' larger side [px].
THUMB_SIZE = 96
_FLOAT32_MAX = float(np.finfo(np.float32).max)
_EXPORT_FORMATS = (".exr", ".png", ".jpg", ".jpeg", ".tif", ".tiff")


class PathOutsideError(InputError):
    """A file name that leaves the folder the mixer may write to (HTTP 403)."""


def _luminance_row(colour_space: str, n_bands: int) -> np.ndarray:
    from ..colourspaces import is_rgb_space, rgb_to_xyz

    if n_bands == 3 and is_rgb_space(colour_space):
        return rgb_to_xyz(colour_space)[1]
    return np.full(n_bands, 1.0 / n_bands)


class MixSession:
    """The server side of ``rendspace mix`` for one space.

    Parameters
    ----------
    space : RenderingSpace
        An RGB space (3 bands with known primaries).
    path : path-like
        Where it was read from (never written to).
    folder : path-like
        The only folder Save and Export may write into.
    look : Look, optional
        The look the page starts with (default: as shot, every weight 1).
    site : dict, optional
        ``latitude``, ``longitude``, ``elevation`` for the daylight controls (default: the
        ``[site]`` of the ingest manifest, recorded in the space's provenance).
    look_mixer : dict, optional
        The ``mixer`` section of a look the mixer saved (its daylight settings).
    """

    def __init__(self, space, *, path, folder, look: Look | None = None, site=None,
                 look_mixer: dict | None = None):
        from ..colourspaces import is_rgb_space

        if space.n_bands != 3 or not is_rgb_space(space.colour_space):
            raise InputError(f"the mixer shows RGB spaces; this one has {space.n_bands} band(s) "
                             f"in {space.colour_space!r} (relight it with an output_matrix to "
                             "an RGB space instead)")
        self.space = space
        self.path = Path(path)
        self.folder = Path(folder).resolve()
        if not self.folder.is_dir():
            raise InputError(f"output folder {str(folder)!r} does not exist")
        t0 = time.perf_counter()
        #: The factors of a compressed space (``space.compressed``): the pyramid holds its
        #: components and every mix projects the weights per tile (:mod:`.compressed`).
        self.compressed = space.compressed
        self.pyramid: Pyramid | CompressedPyramid = (
            Pyramid(space.basis) if self.compressed is None else CompressedPyramid(self.compressed))
        self.pyramid_seconds = time.perf_counter() - t0
        # numba's parallel kernels, one caller at a time (its workqueue threading layer, the
        # fallback without OpenMP or TBB, aborts when two threads enter a parallel region)
        self._lock = threading.RLock()
        self._display: dict = {}
        self.luminance = _luminance_row(space.colour_space, 3)
        # Per-light band means (for each light's share of the image) and maxima (for the
        # overflow bound), from the finest level of at most ~0.25 MP.
        k = next((i for i, (h, w) in enumerate(self.pyramid.shapes) if h * w <= 1 << 18),
                 self.pyramid.n_levels - 1)
        self.means = self.pyramid.light_means(k)
        self.light_max = self.pyramid.light_max
        recorded = space.provenance.get("site")      # an ingest manifest's [site]
        self.site = dict(site) if site else (dict(recorded) if isinstance(recorded, dict)
                                             else None)
        sun_idx = [i for i, kd in enumerate(space.kinds) if kd == "sun"]
        from ..daylight.coefficients import has_patch_lights

        self.patch_names = ([n for n, li in zip(space.names, space.lights) if "patch" in li.extra]
                            if has_patch_lights(space) else [])
        self.sun_names = [space.names[i] for i in sun_idx]
        self.initial = self.normalise(look) if look is not None else self.as_shot()
        if look_mixer is not None:
            self.initial["mixer"] = look_mixer
        self.look_given = look is not None

    # --- looks ---------------------------------------------------------------------------------
    def as_shot(self) -> dict:
        """The look with every light at weight 1."""
        return {"weights": {n: 1.0 for n in self.space.names}, "exposure": 0.0}

    def normalise(self, look: Look) -> dict:
        """A look with every light named: ``only`` turned into zeros, missing lights at 1."""
        self.matrices(look)                      # validates against the space
        w = {}
        for n in self.space.names:
            if look.only is not None and n not in look.only:
                w[n] = 0.0
            else:
                w[n] = look.weights.get(n, 1.0)
        out = {"weights": w, "exposure": look.exposure}
        if look.output_matrix is not None:
            out["output_matrix"] = look.output_matrix
        if look.output_colour_space is not None:
            out["output_colour_space"] = look.output_colour_space
        return out

    def parse(self, obj, *, source: str = "look") -> Look:
        """Validate a look object sent by the page (or read from a file)."""
        return parse_look(obj, source=source)

    def matrices(self, look: Look) -> np.ndarray:
        """``(N, 3, 3)`` weights of ``look`` without its exposure, checked against overflow."""
        from ..relight import resolve_for

        if not abs(look.exposure) <= 64:    # the same limit as resolve_weights
            raise WeightError(f"exposure {look.exposure:g} EV is outside ±64 stops")
        W = resolve_for(self.space, look.weights, only=look.only, exposure=0.0,
                        output_matrix=look.output_matrix)
        if W.shape[1] != 3:
            raise WeightError(f"the look gives {W.shape[1]} output bands; the mixer shows 3")
        bound = float(np.sum(np.max(np.abs(W), axis=(1, 2)) * 3.0 * self.light_max))
        bound *= 2.0 ** look.exposure
        if not math.isfinite(bound) or bound > _FLOAT32_MAX:
            raise WeightError(f"the weights can reach {bound:.3g}, beyond float32's "
                              f"{_FLOAT32_MAX:.3g}: lower them or the exposure")
        return W

    def representable(self, W: np.ndarray) -> dict | None:
        """For a compressed space, refuse weights its kept rank cannot represent within the
        stated error (a :class:`~rendspace_photo.errors.WeightError`, the page's 400), as
        ``relight`` does (:func:`rendspace_photo.io.compressed.check_weights`); the bound."""
        if self.compressed is None:
            return None
        from ..io.compressed import check_weights

        return check_weights(self.compressed, W)

    def resolve(self, obj) -> dict:
        """The page's look → the matrices WebGL mixes with, the display matrix and shares."""
        look = self.parse(obj)
        W = self.matrices(look)
        self.representable(W)
        display = obj.get("display", "srgb") if isinstance(obj, dict) else "srgb"
        return {"matrices": W.astype(np.float32).reshape(len(W), 9).tolist(),
                "display_matrix": self.display_matrix(self._out_cs(look), display).tolist(),
                "exposure_scale": 2.0 ** look.exposure, "shares": self.shares(W)}

    def shares(self, W: np.ndarray) -> list | None:
        """Each light's signed share of the image's luminance (None when it is ~0)."""
        contrib = np.einsum("c,nmc,nc->n", self.luminance, W, self.means)
        total = float(np.sum(contrib))
        scale = float(np.sum(np.abs(contrib)))
        if not scale > 0 or abs(total) <= 1e-9 * scale:
            return None
        return (contrib / total).tolist()

    def _out_cs(self, look: Look) -> str:
        return look.output_colour_space or self.space.colour_space

    def display_matrix(self, colour_space: str, display: str) -> np.ndarray:
        if display not in DISPLAYS:
            raise InputError(f"unknown display {display!r}; valid: {', '.join(DISPLAYS)}")
        key = (colour_space, display)
        if key not in self._display:
            from ..display import display_matrix as _display_matrix

            self._display[key] = np.asarray(_display_matrix(colour_space, display), np.float64)
        return self._display[key]

    # --- pictures ------------------------------------------------------------------------------
    def describe(self) -> dict:
        """What the page needs to build itself."""
        sp = self.space
        kind = "patches" if self.patch_names else ("sun" if self.sun_names else None)
        from ..daylight.sky import SKY_NAMES

        return {
            "path": str(self.path), "names": list(sp.names), "kinds": list(sp.kinds),
            "width": sp.shape[1], "height": sp.shape[0], "colour_space": sp.colour_space,
            "storage": sp.storage, "levels": [{"width": w, "height": h}
                                              for h, w in self.pyramid.shapes],
            "daylight": {"kind": kind, "sun_lights": self.sun_names,
                         "patch_lights": self.patch_names, "skies": list(SKY_NAMES),
                         "max_order": max(1, math.isqrt(len(self.sun_names)) - 1),
                         "site": self.site},
            "look": self.initial, "look_from_file": self.look_given,
            "displays": list(DISPLAYS), "folder": str(self.folder),
            "thumbnail": self.thumb_shape(),
            "compressed": (None if self.compressed is None
                           else {"max_rank": int(self.compressed.kmax),
                                 "slots": self._factor_slots()}),
        }

    def _factor_slots(self) -> list[int]:
        """Per level, the most slots the WebGL factors of a region can take (the page's upload
        gate counts them: :meth:`factors`)."""
        pyr = self.pyramid
        assert isinstance(pyr, CompressedPyramid)
        return [pyr.max_slots(lv) for lv in range(pyr.n_levels)]

    def thumb_shape(self) -> dict:
        k = next((i for i, (h, w) in enumerate(self.pyramid.shapes) if max(h, w) <= THUMB_SIZE),
                 self.pyramid.n_levels - 1)
        h, w = self.pyramid.shapes[k]
        return {"level": k, "width": w, "height": h}

    def thumbnails(self) -> bytes:
        """RGBA8 thumbnails of every light, each exposed so its 99.5th percentile is 0.9."""
        t = self.thumb_shape()
        lv = self.pyramid.light_images(t["level"])
        M = self.display_matrix(self.space.colour_space, "srgb")
        out = []
        for n in range(self.space.n_lights):
            y = lv[n] @ self.luminance
            p = float(np.percentile(np.abs(y), 99.5))
            scale = 0.9 / p if p > 0 else 1.0
            with self._lock:
                rgba, _ = encode_rgba(lv[n], M * scale)
            out.append(rgba)
        return np.stack(out).tobytes()

    def mix(self, look: Look, *, level: int, region=None, view: str = "mix",
            weights: np.ndarray | None = None) -> np.ndarray:
        """The linear mix ``Σ W_n B_n`` of a level region, before exposure: (h, w, 3) float32.

        ``weights`` are ``look``'s resolved matrices when the caller has them already.
        """
        from ..relight import weighted_sum

        if view not in VIEWS:
            raise InputError(f"unknown view {view!r}; valid: {', '.join(VIEWS)}")
        W = self.matrices(look) if weights is None else weights
        if view == "as-shot":
            W = np.broadcast_to(np.eye(3), W.shape)
        with self._lock:
            if isinstance(self.pyramid, CompressedPyramid):
                return self.pyramid.mix(level, region, W)
            block, act = self.pyramid.region(level, region)
            return weighted_sum(block, W, activity=act)

    def frame(self, obj) -> tuple[bytes, dict]:
        """One picture for the page: ``obj`` is the look plus ``level``, ``region``, ``view``,
        ``display`` and ``format`` (``rgba8``, ``jpeg``, or ``f32`` for the linear mix)."""
        if not isinstance(obj, dict):
            raise InputError("a frame request is a JSON object")
        look = self.parse(obj)
        fmt = obj.get("format", "rgba8")
        if fmt not in FRAME_FORMATS:
            raise InputError(f"unknown format {fmt!r}; valid: {', '.join(FRAME_FORMATS)}")
        display = obj.get("display", "srgb")
        M = self.display_matrix(self._out_cs(look), display)    # validated before the work
        t0 = time.perf_counter()
        level, x, y, w, h = self.pyramid.check_region(obj.get("level", 0), obj.get("region"))
        W = self.matrices(look)
        view = obj.get("view", "mix")
        checked = self.representable(W) if view == "mix" else None
        img = self.mix(look, level=level, region=[x, y, w, h], view=obj.get("view", "mix"),
                       weights=W)
        t_mix = time.perf_counter() - t0
        info = {"level": level, "region": [x, y, w, h], "mix_ms": 1e3 * t_mix}
        if checked is not None:
            info["error_bound"] = checked["relative_error_bound"]
        if fmt == "f32":
            bad = int(np.count_nonzero(~np.isfinite(img)))
            if bad:
                raise WeightError(f"the mix has {bad} non-finite values")
            return img.tobytes(), info
        with self._lock:
            rgba, counts = encode_rgba(img, M * 2.0 ** look.exposure)
        if counts["nonfinite"]:
            raise WeightError(f"the mix has {counts['nonfinite']} non-finite pixels")
        payload = _jpeg(rgba) if fmt == "jpeg" else rgba.tobytes()
        info.update({"clipped": (counts["over"] + counts["under"]) / counts["pixels"],
                     "over": counts["over"] / counts["pixels"],
                     "under": counts["under"] / counts["pixels"],
                     "shares": self.shares(W if obj.get("view", "mix") == "mix" else
                                           np.broadcast_to(np.eye(3), W.shape)),
                     "total_ms": 1e3 * (time.perf_counter() - t0)})
        return payload, info

    def basis(self, level: int, region=None) -> tuple[bytes | bytearray, dict]:
        """The WebGL path's basis of a level region: half-float bytes ``(N, h, w, 3)``, or for a
        compressed space its factors (:meth:`factors`)."""
        if isinstance(self.pyramid, CompressedPyramid):
            return self.factors(level, region)          # it checks the region itself
        level, x, y, w, h = self.pyramid.check_region(level, region)
        with self._lock:
            block, _ = self.pyramid.region(level, [x, y, w, h])
        data = block if block.dtype == np.float16 else block.astype(np.float16)
        return np.ascontiguousarray(data).tobytes(), {"level": level, "region": [x, y, w, h]}

    def factors(self, level: int, region) -> tuple[bytearray, dict]:
        """A compressed space's level region as the WebGL path draws it: the components and the
        factors ``V_t`` of the tiles it meets, not the ``N`` light images.

        A level row holds pieces of one tile, or of several where the reduction has merged
        tiles' rows (:mod:`.compressed`). The pieces are packed into ``slots``: each slot holds
        at most one piece per row (interval colouring, first slot free), so the stack is
        ``slots × k`` layers (``k`` the region's largest rank), layer ``s·k + j`` holding
        component ``j`` of the slot's pieces and zeros elsewhere. The page projects the light
        weights per tile, ``W'_t = V_tᵀ W``, and sums ``W'_{t(s, row), j} · layer(s·k + j)``
        over the slots and components.

        Returns
        -------
        bytearray
            The stack ``(slots·k, h, w, 3)`` as the pieces are held (float16 at levels ≥ 1 and
            for a half file, else float32: never rounded here), zero-padded to a multiple of 4
            bytes, then ``V`` ``(tiles, N, k)`` float32 (zero beyond a tile's rank), C-ordered.
        dict
            ``level``, ``region``, ``compressed: True``, ``dtype`` (the stack's), ``k``,
            ``slots``, ``tiles`` (how many) and ``pieces``: ``[tile (0 … tiles − 1), slot,
            first row, rows]`` each.
        """
        pyr = self.pyramid
        if not isinstance(pyr, CompressedPyramid):
            raise InputError("this space is not compressed: it has no factors")
        level, x, y, w, h = pyr.check_region(level, region)
        with self._lock:
            parts = pyr.region(level, [x, y, w, h])
        ts = sorted({t for t, _, _, _ in parts})
        local = {t: i for i, t in enumerate(ts)}
        k = max((U.shape[0] for _, _, U, _ in parts), default=0)
        ends: list[int] = []                      # per slot: the end row of its last piece
        pieces: list[tuple[int, int, int, int, np.ndarray]] = []
        for t, r0, U, _ in sorted(parts, key=lambda p: (p[1], p[0])):
            slot = next((s for s, e in enumerate(ends) if e <= r0), len(ends))
            if slot == len(ends):
                ends.append(0)
            ends[slot] = r0 + U.shape[1]
            pieces.append((local[t], slot, int(r0), int(U.shape[1]), U))
        slots = len(ends)
        N, C = self.space.n_lights, 3
        half = all(U.dtype == np.float16 for *_, U in pieces)
        dtype = np.dtype(np.float16 if half else np.float32)
        n_stack = slots * k * h * w * C
        at = -(-n_stack * dtype.itemsize // 4) * 4          # V's offset: 4-byte aligned
        total = at + 4 * len(ts) * N * k
        require(f"the WebGL factors of level {level} ({slots * k} layers of {w}×{h} px)",
                total, 0, held_name="them")
        buf = bytearray(total)                 # zeros; the stack and V are written in place
        stack = np.frombuffer(buf, dtype, n_stack).reshape(slots * k, h, w, C)
        for _, slot, r0, rows, U in pieces:
            stack[slot * k:slot * k + U.shape[0], r0:r0 + rows] = U
        V = np.frombuffer(buf, np.float32, len(ts) * N * k, at).reshape(len(ts), N, k)
        for t, i in local.items():
            Vt = self.compressed.V[t]
            V[i, :, :Vt.shape[1]] = Vt
        del stack, V                           # the buffer is handed out
        info = {"level": level, "region": [x, y, w, h], "compressed": True,
                "dtype": dtype.name, "k": k, "slots": slots, "tiles": len(ts),
                "pieces": [[i, slot, r0, rows] for i, slot, r0, rows, _ in pieces]}
        return buf, info

    # --- daylight ------------------------------------------------------------------------------
    def daylight(self, obj) -> dict:
        """Weights of the sun captures (steering, paper eq. 11) or of the sky patches (daylight
        coefficients) for a sun given by ``time`` + ``site``, or ``direction``.

        ``obj``: ``time`` (ISO 8601 with offset) with ``latitude``/``longitude``[/``elevation``],
        or ``direction`` [x, y, z]; ``sky``, ``cloudiness``, ``order`` and, for patches,
        ``sun_irradiance``.
        """
        from ..daylight import Site, daylight_weights, sun_position
        from ..daylight.relight import check_cloudiness
        from ..daylight.sun import unit_direction

        if not isinstance(obj, dict):
            raise InputError("a daylight request is a JSON object")
        if not (self.sun_names or self.patch_names):
            raise InputError("this space has neither sun captures nor sky patches")
        sky = obj.get("sky", "clear")
        if not isinstance(sky, str):
            raise InputError("sky must be a name such as clear, overcast or cie:7")
        cloud = check_cloudiness(obj.get("cloudiness", 0.0))
        order = obj.get("order", 2)
        if isinstance(order, bool) or not isinstance(order, int) or not 1 <= order <= 8:
            raise InputError(f"order must be an integer in 1…8, got {order!r}")
        if "direction" in obj:
            d = obj["direction"]
            if (not isinstance(d, list)
                    or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in d)):
                raise InputError("direction must be [x, y, z]")
            s = unit_direction(d, "direction")
            sun = {"direction": s.tolist(), "above_horizon": bool(s[2] > 0)}
        else:
            given = {k: obj.get(k) for k in ("latitude", "longitude", "elevation")}
            if given["latitude"] is None or given["longitude"] is None:
                raise InputError("the sun needs a time and the site's latitude and longitude")
            for k, v in given.items():
                if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float))):
                    raise InputError(f"site {k} must be a number")
            site = Site(latitude=float(given["latitude"]), longitude=float(given["longitude"]),
                        elevation=float(given["elevation"] or 0.0))
            if not isinstance(obj.get("time"), str):
                raise InputError("time must be an ISO 8601 string with a UTC offset")
            sun = sun_position([obj["time"]], site).to_json()[0]
            s = np.asarray(sun["direction"], dtype=np.float64)
        names = self.patch_names or self.sun_names
        result: dict = {"sun": sun, "names": names, "warnings": []}
        if not sun["above_horizon"]:
            result["weights"] = {n: 0.0 for n in names}
            result["warnings"].append("the sun is below the horizon: daylight is off")
            return result
        if self.patch_names:
            from ..daylight.coefficients import coefficient_matrix

            e = obj.get("sun_irradiance", 0.0)
            if isinstance(e, bool) or not isinstance(e, (int, float)) or not (
                    math.isfinite(e) and e >= 0):
                raise InputError("sun_irradiance must be a finite number ≥ 0")
            W = coefficient_matrix(self.space, sky, [s], cloudiness=cloud, sun_irradiance=e)[0]
            result["weights"] = {n: float(W[self.space.index(n)]) for n in self.patch_names}
            result["method"] = "daylight coefficients"
        else:
            dw = daylight_weights(self.space, s, sky=sky, order=order, cloudiness=cloud)
            result["weights"] = dict(dw.weights)
            result["warnings"] += list(dw.warnings)
            result["steering"] = {"rank": dw.design["rank"], "needed": dw.design["needed"],
                                  "outside_span": dw.outside_span, "order": order}
            result["method"] = "steering (paper eq. 11)"
        return result

    # --- files ---------------------------------------------------------------------------------
    def _target(self, name, suffixes) -> Path:
        if not isinstance(name, str) or not name.strip():
            raise InputError("a file name is required")
        p = Path(name)
        full = (p if p.is_absolute() else self.folder / p).resolve()
        if full != self.folder and self.folder not in full.parents:
            raise PathOutsideError(f"{name!r} is outside the folder the mixer writes to "
                                   f"({self.folder})")
        if full.suffix.lower() not in suffixes:
            raise InputError(f"{name!r}: the file name must end in {', '.join(suffixes)}")
        if not full.parent.is_dir():
            raise InputError(f"folder {str(full.parent)!r} does not exist")
        if full.is_dir():
            raise InputError(f"{name!r} is a folder")
        if full == self.path.resolve():
            raise InputError(f"{name!r} is the space itself")
        return full

    @staticmethod
    def _overwrite(obj) -> bool:
        ow = obj.get("overwrite", False)
        if not isinstance(ow, bool):
            raise InputError("overwrite must be true or false")
        return ow

    def save(self, obj) -> dict:
        """Write ``obj["look"]`` as a look file ``obj["name"]`` in the folder (atomic)."""
        from ..io.atomic import atomic_output

        if not isinstance(obj, dict) or not isinstance(obj.get("look"), dict):
            raise InputError("a save request is {\"name\": …, \"look\": {…}}")
        look_obj = obj["look"]
        self.matrices(self.parse(look_obj))
        full = self._target(obj.get("name"), (".json",))
        overwrite = self._overwrite(obj)
        if full.exists() and not overwrite:
            raise OutputExistsError(f"{full.name!r} exists; confirm to replace it")
        text = json.dumps(look_obj, indent=2, allow_nan=False) + "\n"
        with atomic_output(full, force=overwrite) as tmp:
            tmp.write_text(text, encoding="utf-8")
        return {"path": str(full), "bytes": full.stat().st_size}

    def export(self, obj) -> dict:
        """Full-resolution relight of ``obj["look"]`` with the exact kernel, written to
        ``obj["name"]`` (EXR float or ``half``, PNG, JPEG, TIFF with ``display``)."""
        from ..relight.output import relight_to_file

        if not isinstance(obj, dict) or not isinstance(obj.get("look"), dict):
            raise InputError("an export request is {\"name\": …, \"look\": {…}}")
        look = self.parse(obj["look"])
        self.matrices(look)
        full = self._target(obj.get("name"), _EXPORT_FORMATS)
        overwrite = self._overwrite(obj)
        half = obj.get("half", False)
        display = obj.get("display", "srgb")
        if not isinstance(half, bool):
            raise InputError("half must be true or false")
        if display not in DISPLAYS:
            raise InputError(f"unknown display {display!r}; valid: {', '.join(DISPLAYS)}")
        if half and full.suffix.lower() != ".exr":
            raise InputError("half applies to EXR output only")
        if full.exists() and not overwrite:
            raise OutputExistsError(f"{full.name!r} exists; confirm to replace it")
        with self._lock:
            rep = relight_to_file(self.space, full, weights=look.weights, only=look.only,
                                  exposure=look.exposure, output_matrix=look.output_matrix,
                                  output_colour_space=look.output_colour_space, half=half,
                                  display=display, force=overwrite, source=str(self.path))
        return rep

    def open_look(self, obj) -> dict:
        """A look (or FIT.json) given as text by the page → the page's normalised look."""
        from ..relight.look import read_look_text

        if not isinstance(obj, dict) or not isinstance(obj.get("text"), str):
            raise InputError("an open request is {\"text\": \"…the look file…\"}")
        parsed = read_look_text(obj["text"], constants=False)
        look = self.parse(parsed, source="look file")
        out = self.normalise(look)
        if isinstance(parsed.get("mixer"), dict):
            out["mixer"] = parsed["mixer"]
        return out


def _jpeg(rgba: np.ndarray) -> bytes:
    """JPEG bytes of an (H, W, 4) RGBA8 frame (OpenCV's libjpeg-turbo)."""
    import cv2

    ok, buf = cv2.imencode(".jpg", cv2.cvtColor(rgba, cv2.COLOR_RGBA2BGR),
                           [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
    if not ok:
        raise RuntimeError("OpenCV could not encode the frame as JPEG")
    return buf.tobytes()
