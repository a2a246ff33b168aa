"""The rendering space: a basis of linear images of one static scene, one per light (paper §3–§5).

:class:`RenderingSpace` holds data only — the ``(N, H, W, C)`` basis, the light names in order,
per-light metadata, the colour space and provenance — and validates it at construction.
Relighting, fitting and steering are functions that take a space (or plain arrays).
"""
from __future__ import annotations

import re
import unicodedata
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from .colourspaces import COLOUR_SPACES, is_rgb_space
from .directions import unit_vectors
from .errors import InputError, NonFiniteError, ShapeError, param

__all__ = ["RenderingSpace", "LightInfo", "LIGHT_KINDS", "HALF_MAX", "HALF_RELATIVE_ERROR"]

#: Kinds of basis element.
LIGHT_KINDS = ("light", "ambient", "sun")
#: Largest finite binary16 value.
HALF_MAX = 65504.0
#: Relative rounding error of half storage for normal values (2⁻¹¹, round to nearest).
HALF_RELATIVE_ERROR = 2.0 ** -11
_NAME_RE = re.compile(r"^[^.\s][^.]*$")


@dataclass(frozen=True)
class LightInfo:
    """Metadata of one basis element.

    Parameters
    ----------
    kind : {'light', 'ambient', 'sun'}
        ``light``: one artificial light; ``ambient``: what is there with every light off;
        ``sun``: a daylight capture at a known sun direction.
    direction : (3,) tuple of float, optional
        For suns: unit vector towards the sun in the scene frame (x east, y north, z up).
    time : str, optional
        For suns: ISO 8601 time with its UTC offset.
    extra : dict, optional
        Free-form JSON-serialisable metadata (exposure used, source files, …).
    """

    kind: str = "light"
    direction: tuple[float, float, float] | None = None
    time: str | None = None
    extra: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.kind not in LIGHT_KINDS:
            raise InputError(f"unknown light kind {self.kind!r}; valid: {', '.join(LIGHT_KINDS)}")
        if self.direction is not None:
            d = unit_vectors(self.direction, single=True)
            object.__setattr__(self, "direction", tuple(float(x) for x in d))
        if self.kind != "sun" and (self.direction is not None or self.time is not None):
            raise InputError(f"only 'sun' lights carry a direction or time (kind {self.kind!r})")

    def to_json(self) -> dict:
        """JSON-serialisable form (inverse of :meth:`from_json`)."""
        out: dict = {"kind": self.kind}
        if self.direction is not None:
            out["direction"] = list(self.direction)
        if self.time is not None:
            out["time"] = self.time
        if self.extra:
            out["extra"] = self.extra
        return out

    @classmethod
    def from_json(cls, obj) -> LightInfo:
        """Build from the JSON form; unknown keys are an error."""
        if isinstance(obj, LightInfo):
            return obj
        if not isinstance(obj, Mapping):
            raise InputError(f"light metadata must be an object, got {obj!r}")
        unknown = set(obj) - {"kind", "direction", "time", "extra"}
        if unknown:
            raise InputError(f"unknown light metadata key(s): {', '.join(sorted(unknown))}")
        d = obj.get("direction")
        return cls(kind=obj.get("kind", "light"), direction=None if d is None else tuple(d),
                   time=obj.get("time"), extra=dict(obj.get("extra", {})))


def _check_name(name, what: str) -> str:
    if not isinstance(name, str):
        raise InputError(f"{what} must be a string, got {name!r}")
    if not name or not _NAME_RE.match(name) or name != name.strip() or any(
        unicodedata.category(ch).startswith("C") for ch in name
    ):
        raise InputError(
            f"invalid {what} {name!r}: it must be non-empty, contain no '.' (the EXR layer "
            "separator) or control characters, and not start or end with white space"
        )
    return name


def _unique(names, what: str) -> tuple[str, ...]:
    names = tuple(_check_name(n, what) for n in names)
    counts = Counter(names)
    dups = [n for n, k in counts.items() if k > 1]
    if dups:
        raise InputError(f"duplicate {what}(s): {', '.join(sorted(set(dups)))}")
    return names


class RenderingSpace:
    """A basis of ``N`` linear images of one static scene.

    Parameters
    ----------
    images : (N, H, W, C) array_like of float32 or float16
        Linear, scene-referred, exposure-normalised basis images. float64 input is converted to
        float32 (an error if a value overflows); integer input is refused (it would need a
        scale). The array is used without a copy when it is already float32/float16 and
        C-contiguous; the space exposes it read-only, and the caller must not change it
        afterwards (derived data such as the tile-activity map is cached).
    names : sequence of str
        Unique light names, in basis order. No ``.`` (the EXR layer separator).
    lights : sequence of LightInfo or mapping, optional
        Per-light metadata, default ``kind='light'`` for all.
    kinds : sequence of str, optional
        Shorthand for ``lights`` when only kinds are known.
    colour_space : str, optional
        Working colour space (see :data:`rendspace_photo.colourspaces.COLOUR_SPACES`), always
        linear. Default ``'linear-srgb'`` for 3 bands, ``'spectral'`` otherwise.
    bands : sequence of str, optional
        Band (channel) names, default ``('R', 'G', 'B')`` for 3 bands, ``('b0', …)`` otherwise.
    provenance : mapping, optional
        JSON-serialisable record of where the basis came from.
    allow_nonfinite : bool, optional
        If False (default) NaN/Inf values are an error; if True they are replaced by 0 and
        counted in :attr:`nonfinite_count`.

    Raises
    ------
    ShapeError, NonFiniteError, InputError
        On invalid shapes, dtypes, names or metadata.
    """

    def __init__(self, images, names: Sequence[str], *, lights=None, kinds=None,
                 colour_space: str | None = None, bands=None, provenance=None,
                 allow_nonfinite: bool = False):
        self._lazy = images if hasattr(images, "read_rows") else None
        arr = _LazyView(images) if self._lazy is not None else np.asarray(images)
        if arr.ndim != 4:
            raise ShapeError("basis images must be (N, H, W, C)", expected="(N, H, W, C)",
                             actual=arr.shape)
        if arr.dtype.kind not in "f":
            raise ShapeError("basis images must be floating point (linear values); integers "
                             "would need a scale", expected="float32|float16",
                             actual=str(arr.dtype))
        if self._lazy is not None and arr.dtype not in (np.float16, np.float32):
            raise ShapeError("a lazy basis must be float16 or float32",
                             expected="float32|float16", actual=str(arr.dtype))
        if isinstance(arr, np.ndarray) and (arr.dtype == np.float64 or arr.dtype.itemsize > 4):
            with np.errstate(over="ignore"):
                arr32 = arr.astype(np.float32)
            if np.isinf(arr32).sum() > np.isinf(arr).sum():
                raise InputError("basis values overflow float32")
            arr = arr32
        N, H, W, C = arr.shape
        if min(N, H, W, C) == 0:
            raise ShapeError("basis must hold at least one light, pixel and band",
                             expected="(N≥1, H≥1, W≥1, C≥1)", actual=arr.shape)
        names = tuple(names) if not isinstance(names, str) else (names,)
        if len(names) != N:
            raise ShapeError("one name per basis image is needed", expected=N, actual=len(names))
        self._names = _unique(names, "light name")

        if lights is not None and kinds is not None:
            raise InputError("give lights or kinds, not both")
        if kinds is not None:
            lights = [LightInfo(kind=k) for k in kinds]
        lights = [LightInfo() for _ in range(N)] if lights is None else list(lights)
        if len(lights) != N:
            raise ShapeError("one metadata entry per light is needed", expected=N,
                             actual=len(lights))
        self._lights = tuple(LightInfo.from_json(x) for x in lights)

        if bands is None:
            bands = ("R", "G", "B") if C == 3 else tuple(f"b{i}" for i in range(C))
        bands = tuple(bands)
        if len(bands) != C:
            raise ShapeError("one band name per channel is needed", expected=C, actual=len(bands))
        self._bands = _unique(bands, "band name")
        if colour_space is None:
            colour_space = "linear-srgb" if C == 3 else "spectral"
        if colour_space not in COLOUR_SPACES:
            raise InputError(f"unknown colour space {colour_space!r}; valid: "
                             f"{', '.join(sorted(COLOUR_SPACES))}")
        if (is_rgb_space(colour_space) or colour_space == "camera") and C != 3:
            raise InputError(f"colour space {colour_space!r} needs 3 bands, the basis has {C}")
        self._colour_space = colour_space
        self._provenance = dict(provenance or {})
        self._derived: dict = {}
        self._shape = tuple(int(v) for v in arr.shape)
        self._dtype = np.dtype(arr.dtype)
        self._allow_nonfinite = bool(allow_nonfinite)
        if self._lazy is not None:   # opened, not read: blocks are checked as they are read
            self.nonfinite_count = 0
            self._images = None
            return
        self._images = self._validated(arr)

    def _validated(self, arr) -> np.ndarray:
        N = arr.shape[0]
        allow_nonfinite = self._allow_nonfinite
        arr = np.ascontiguousarray(arr)
        finite = np.isfinite(arr)
        bad = int(arr.size - np.count_nonzero(finite))
        if bad:
            if not allow_nonfinite:
                per = [int(arr[n].size - np.count_nonzero(finite[n])) for n in range(N)]
                where = ", ".join(f"{self._names[n]}: {c}" for n, c in enumerate(per) if c)
                raise NonFiniteError(f"{bad} NaN/Inf value(s) in the basis ({where}); pass "
                                     f"{param('allow_nonfinite', True)} to replace them by 0")
            arr = np.where(finite, arr, arr.dtype.type(0))
        del finite
        self.nonfinite_count = bad
        arr = arr.view()  # a read-only view: the caller's array keeps its own flags
        arr.flags.writeable = False
        return arr

    # --- data -------------------------------------------------------------------------------
    @property
    def images(self) -> np.ndarray:
        """(N, H, W, C) read-only ndarray of float32 or float16: the basis, as stored.

        For a space opened lazily (``load_space``), the first access reads the whole basis
        from the file — :meth:`nbytes` bytes, refused with an InputError when that exceeds the
        memory budget (:mod:`rendspace_photo.budget`) — and keeps it; the streaming functions
        (relight, fit, info, daylight, the mixer) read :attr:`basis` in blocks instead.
        """
        if self._images is None:
            assert self._lazy is not None, "the constructor keeps the images or a lazy basis"
            from .budget import current_budget, format_bytes

            budget = current_budget()
            if self.nbytes() > budget:
                raise InputError(
                    f"reading the whole basis ({format_bytes(self.nbytes())}) exceeds the memory "
                    f"budget ({format_bytes(budget)}); the streaming functions (relight, fit, "
                    f"info, daylight) need no more than a block, or raise the budget "
                    f"({param('memory')}, RENDSPACE_MEMORY)")
            self._images = self._validated(self._lazy.read_all(check_finite=False))
        return self._images

    @property
    def basis(self):
        """The basis for streaming passes (:mod:`rendspace_photo.blocks`): the in-memory array,
        or — for a space opened lazily and not read whole yet — the lazy basis, which reads row
        blocks on demand (:class:`rendspace_photo.io.lazy.LazyBasis`)."""
        return self._images if self._images is not None else self._lazy

    @property
    def is_lazy(self) -> bool:
        """True while the basis is read on demand (see :attr:`images`)."""
        return self._images is None

    @property
    def names(self) -> tuple[str, ...]:
        """Light names in basis order."""
        return self._names

    @property
    def lights(self) -> tuple[LightInfo, ...]:
        """Per-light metadata in basis order."""
        return self._lights

    @property
    def kinds(self) -> tuple[str, ...]:
        """Per-light kind (``light``, ``ambient`` or ``sun``)."""
        return tuple(x.kind for x in self._lights)

    @property
    def bands(self) -> tuple[str, ...]:
        """Band (channel) names."""
        return self._bands

    @property
    def colour_space(self) -> str:
        """Name of the linear working colour space."""
        return self._colour_space

    @property
    def derived(self) -> dict:
        """Cache of data derived from the (read-only) basis alone, filled by the functions that
        need it: ``tile_activity`` (relight's tile-activity map) and ``gram`` (the fit's Gram
        matrices per mode, from the file or one pass). Nothing that depends on other arguments
        goes here; a new space starts empty."""
        return self._derived

    @property
    def provenance(self) -> dict:
        """Where the basis came from (a copy)."""
        return dict(self._provenance)

    @property
    def n_lights(self) -> int:
        return self._shape[0]

    @property
    def shape(self) -> tuple[int, int]:
        """Image size ``(H, W)`` [px]."""
        return self._shape[1], self._shape[2]

    @property
    def n_bands(self) -> int:
        return self._shape[3]

    @property
    def storage(self) -> str:
        """``'half'`` or ``'float'``: the dtype the basis is held in."""
        return "half" if self._dtype == np.float16 else "float"

    def index(self, name: str) -> int:
        """Position of light ``name`` in the basis."""
        try:
            return self._names.index(name)
        except ValueError:
            raise InputError(f"unknown light {name!r}; lights: {', '.join(self._names)}") from None

    def metadata(self) -> dict:
        """Everything but the pixels, JSON-serialisable (what the EXR header stores)."""
        return {
            "names": list(self._names),
            "lights": [x.to_json() for x in self._lights],
            "colour_space": self._colour_space,
            "linear": True,
            "bands": list(self._bands),
            "provenance": self._provenance,
        }

    def __repr__(self) -> str:
        H, W = self.shape
        return (f"RenderingSpace({self.n_lights} lights {list(self._names)}, {W}×{H} px, "
                f"{self.n_bands} bands {self._colour_space}, {self.storage})")

    def nbytes(self) -> int:
        """Bytes of the basis in memory (``N·H·W·C·itemsize``), read or not."""
        return int(np.prod(self._shape)) * self._dtype.itemsize



class _LazyView:
    """Shape and dtype of a lazy basis, for the constructor's checks (no pixels)."""

    def __init__(self, lazy):
        self.shape = tuple(int(v) for v in lazy.shape)
        self.ndim = len(self.shape)
        self.dtype = np.dtype(lazy.dtype)
