"""A weather file's hours as frames: a year (or part of one) relit hour by hour, with statistics.

``rendspace daylight SPACE --weather FILE --frames FIRST LAST STEP`` is :func:`select_hours`
(the rows), :func:`plan_year` (which rows become frames) and :func:`render_year` (the weights,
the frames, the video and the statistics table). The weights of every daylight hour are those of
:func:`~.annual.weather_weights`: exact daylight coefficients of the hour's Perez sky for a
sky-patch space, sky-aware steering (:mod:`.skymatch`) for a space of sun captures.

The frame set. Frame ``t`` is the ``t``-th selected hour, named by its hour of the year
(``hour_0001.png`` … ``hour_8760.png``), so the frames of a year are on one uniform time axis:

* **daylight hours** (:attr:`~.weather.Weather.sun_up`: the sun above the horizon at the middle
  of the hour and some irradiance measured) are lit by the hour's sky;
* **night hours** (``night='dark'``, the default) are frames too, lit only by the other
  (artificial) lights of ``weights`` — black without them. The sky's light is exactly zero
  then (no sun, no measured irradiance), so these frames and their statistics are exact, not
  missing. ``night='skip'`` leaves them out (no file; their statistics rows stay, marked);
* daylight hours for which the Perez model has **no valid sky** (``b ≥ 0``,
  :func:`~.annual.weather_weights` warns) are never frames: a black frame would be wrong.
  Their statistics are NaN.

Statistics. For a mask of pixel weights ``m`` (H, W) ≥ 0 — 1 inside, 0 outside, grey weighs,
as a fit's mask — every frame gives the weighted mean ``Σ m Y / Σ m`` and the minimum and
maximum of ``Y`` over ``m > 0``, where ``Y`` is the frame's luminance (the colour space's Y
row; the band mean for non-RGB spaces), in the frames' units. They are taken from the frames
themselves as they are written (float32, the same values as the files), so they cost one pass
over each frame and no memory beyond it; :func:`~.annual.hourly_statistics` is the same
statistic from the weights alone, without frames.

Memory. The weights are ``(T, N)`` float64 (8,760 × 145 is 10 MB); frames are computed in
groups within the budget (:func:`~.animate.day_frames`: a lazy space is streamed in row blocks)
and written by threads, at most a few frames alive at once, whatever ``T``.
"""
from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError, ShapeError, param
from .animate import (FRAME_BUDGET_BYTES, FRAME_FORMATS, MAX_FRAMES, check_day_output,
                      check_fps, fixed_weights, write_frames)

__all__ = ["select_hours", "plan_year", "YearPlan", "render_year", "YearResult",
           "rectangle_mask", "check_mask", "STATISTICS_FORMATS", "YEAR_VIDEO", "NIGHT_MODES"]

#: The video's name in the output directory.
YEAR_VIDEO = "year.mp4"
#: Statistics table formats, by suffix.
STATISTICS_FORMATS = (".csv", ".json")
#: What the night hours become (module docstring).
NIGHT_MODES = ("dark", "skip")
_DATE = re.compile(r"^(\d{1,2})-(\d{1,2})$")
_COLUMNS = ("hour_of_year", "time", "frame", "daylight", "sky", "zenith", "azimuth",
            "direct_normal", "diffuse_horizontal", "mean", "minimum", "maximum")


def _month_day(weather) -> np.ndarray:
    """(T,) month·100 + day of every row (from the rows' local times)."""
    return np.array([int(t[5:7]) * 100 + int(t[8:10]) for t in weather.times])


def _bound(weather, value, name: str, last: bool) -> int:
    """A range bound as a row: an hour of the year (1 … T) or a date ``MM-DD`` (its first or,
    for ``last``, its last hour in the file)."""
    if isinstance(value, (int, np.integer)) and not isinstance(value, bool):
        return weather.index(int(value))
    text = str(value).strip()
    if text.isdigit():
        return weather.index(int(text))
    m = _DATE.match(text)
    if m is None:
        raise InputError(f"{param(name)} must be an hour of the year (1 … {weather.hours}) or "
                         f"a date MM-DD, got {value!r}")
    md = int(m.group(1)) * 100 + int(m.group(2))
    hits = np.flatnonzero(_month_day(weather) == md)
    if not hits.size:
        raise InputError(f"{param(name)} {text}: no such date in {weather.source}")
    return int(hits[-1] if last else hits[0])


def select_hours(weather, first=None, last=None, step=1) -> np.ndarray:
    """Rows (0-based) of ``weather`` from ``first`` to ``last`` (both included) every ``step``
    hours.

    Parameters
    ----------
    weather : Weather
    first, last : int or str, optional
        An hour of the year (1 … ``weather.hours``) or a date ``MM-DD`` (``first``: that
        day's first hour; ``last``: its last); default the file's first and last hour.
    step : int or str, optional
        Hours between frames, ≥ 1 (``3`` or ``3h``).

    Returns
    -------
    (T,) ndarray of int64

    Raises
    ------
    InputError
        A bound outside the file or not a date in it, ``last`` before ``first``, a step that is
        not a positive whole number of hours, more than :data:`~.animate.MAX_FRAMES` hours.
    """
    r0 = 0 if first is None else _bound(weather, first, "first", last=False)
    r1 = weather.hours - 1 if last is None else _bound(weather, last, "last", last=True)
    text = str(step).strip().lower()
    text = text[:-1] if text.endswith("h") else text
    if isinstance(step, bool) or not text.isdigit() or int(text) < 1:
        raise InputError(f"{param('step')} must be a whole number of hours ≥ 1 (3 or 3h), got "
                         f"{step!r}")
    if r1 < r0:
        raise InputError(f"{param('last')} (hour {r1 + 1}) is before {param('first')} (hour "
                         f"{r0 + 1})")
    rows = np.arange(r0, r1 + 1, int(text), dtype=np.int64)
    if rows.size > MAX_FRAMES:
        raise InputError(f"{rows.size} hours selected; at most {MAX_FRAMES}")
    return rows


@dataclass(frozen=True)
class YearPlan:
    """The selected hours of a weather file and which of them become frames.

    Attributes
    ----------
    rows : (T,) ndarray of int64
        Selected rows (0-based).
    daylight : (T,) ndarray of bool
        The weather file's ``sun_up`` of each row.
    night : str
        ``'dark'`` or ``'skip'`` (module docstring).
    """

    rows: np.ndarray
    daylight: np.ndarray
    night: str

    def names(self, frame_format: str = "png") -> list[str]:
        """The frame file name of every selected hour (``hour_0001.png``)."""
        return [f"hour_{r + 1:04d}.{frame_format}" for r in self.rows]


def plan_year(weather, rows, *, night: str = "dark") -> YearPlan:
    """The frame set of ``rows`` of ``weather`` (module docstring).

    Raises
    ------
    InputError
        An unknown ``night``, or no daylight hour among ``rows``.
    """
    if night not in NIGHT_MODES:
        raise InputError(f"{param('night')} must be one of {', '.join(NIGHT_MODES)}, got "
                         f"{night!r}")
    rows = np.asarray(rows, dtype=np.int64)
    day = np.asarray(weather.sun_up, bool)[rows]
    if not day.any():
        raise InputError(f"no daylight hour among the {rows.size} selected hours "
                         f"{rows[0] + 1} … {rows[-1] + 1} (the sun is down or no irradiance "
                         "was measured)")
    return YearPlan(rows=rows, daylight=day, night=night)


def rectangle_mask(shape, x: int, y: int, width: int, height: int) -> np.ndarray:
    """A (H, W) float mask, 1 in the rectangle of columns ``x … x+width−1`` and rows
    ``y … y+height−1`` (pixels; x right, y down), 0 elsewhere.

    Raises
    ------
    InputError
        A rectangle that is empty or reaches outside the image.
    """
    H, W = (int(v) for v in shape)
    vals = (x, y, width, height)
    if not all(isinstance(v, (int, np.integer)) and not isinstance(v, bool) for v in vals):
        raise InputError(f"{param('rectangle')} takes whole pixels X,Y,W,H, got {vals}")
    if width < 1 or height < 1 or x < 0 or y < 0 or x + width > W or y + height > H:
        raise InputError(f"{param('rectangle')} {x},{y},{width},{height} (X,Y,W,H) is empty or "
                         f"outside the {W}×{H} image")
    m = np.zeros((H, W))
    m[y:y + height, x:x + width] = 1.0
    return m


def check_mask(mask, shape) -> np.ndarray:
    """``mask`` as (H, W) float64 weights ≥ 0 with at least one > 0, or an error."""
    m = np.asarray(mask, dtype=np.float64)
    if m.ndim == 3:
        m = m.mean(axis=2)
    if m.shape != tuple(shape):
        raise ShapeError("mask size differs from the space", expected=tuple(shape),
                         actual=m.shape)
    if not np.all(np.isfinite(m)) or m.min() < 0:
        raise InputError(f"{param('mask')} weights must be finite and ≥ 0")
    if not np.any(m > 0):
        raise InputError(f"{param('mask')} selects no pixel")
    return m


@dataclass
class YearResult:
    """What :func:`render_year` wrote and the statistics of every selected hour."""

    directory: Path
    frames: int
    video: Path | None
    statistics: Path | None
    seconds: float
    method: str
    table: list = field(default_factory=list)      # one dict per selected hour (_COLUMNS)
    clipped_frames: int = 0

    def to_json(self) -> dict:
        day = [r for r in self.table if r["daylight"]]
        return {"directory": str(self.directory), "frames": self.frames,
                "video": None if self.video is None else str(self.video),
                "statistics": None if self.statistics is None else str(self.statistics),
                "hours": len(self.table), "daylight_hours": len(day),
                "hours_without_sky": sum(1 for r in day if not r["sky"]),
                "method": self.method, "seconds": self.seconds,
                "frames_per_second": self.frames / self.seconds if self.seconds > 0 else None,
                "clipped_frames": self.clipped_frames}


def _luminance_row(space) -> np.ndarray:
    from ..colourspaces import is_rgb_space, luminance_weights

    C = space.n_bands
    if C == 3 and is_rgb_space(space.colour_space):
        return luminance_weights(space.colour_space).astype(np.float64)
    return np.full(C, 1.0 / C)


def _check_statistics_path(path, force: bool):
    from ..io.atomic import check_output

    if path is None:
        return None
    p = Path(path)
    if p.suffix.lower() not in STATISTICS_FORMATS:
        raise InputError(f"{param('statistics')} {str(p)!r}: a .csv or .json file")
    check_output(p, force=force)
    return p


def _write_table(path: Path, table: list, meta: dict, force: bool) -> None:
    import csv
    import io

    from ..io.atomic import atomic_output

    def cell(v):
        if isinstance(v, float):
            return "" if math.isnan(v) else f"{v:.9g}"
        return str(v).lower() if isinstance(v, bool) else str(v)

    if path.suffix.lower() == ".json":
        rows = [{k: (None if isinstance(v, float) and math.isnan(v) else v)
                 for k, v in r.items()} for r in table]
        text = json.dumps(meta | {"hours": rows}, indent=1, allow_nan=False) + "\n"
    else:
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(_COLUMNS)
        for r in table:
            w.writerow([cell(r[k]) for k in _COLUMNS])
        text = buf.getvalue()
    with atomic_output(path, force=force) as tmp:
        Path(tmp).write_text(text, encoding="utf-8")


def render_year(space, weather, plan: YearPlan, output_dir, *, statistics=None, mask=None,
                frame_format: str = "png", fps: float = 24.0, video: bool = True,
                units: str = "luminance", sky: str = "clear", degree: int | None = None,
                capture_sun_irradiance: float = 0.0, capture_zenith: float = 1.0, noise=None,
                weights=None, exposure: float = 0.0, display: str = "srgb",
                force: bool = False, threads: int | None = None,
                budget_bytes: int = FRAME_BUDGET_BYTES // 2) -> YearResult:
    """Frames of the hours of ``plan`` (and :data:`YEAR_VIDEO`), and their statistics table.

    Everything is checked before any work (output directory, frame names, statistics file,
    mask, display); the frames, the video and the table are written as one group — all or
    none. A frame with a non-finite value (basis × sky overflowing float32) abandons them all
    (:class:`~rendspace_photo.errors.NonFiniteError`).

    Parameters
    ----------
    space : RenderingSpace
        Sky-patch images (exact daylight coefficients) or sun captures (sky steering).
    weather : Weather
        :func:`~.weather.read_weather`.
    plan : YearPlan
        :func:`plan_year`.
    output_dir : path-like
        Directory of the frames (created if its parent exists).
    statistics : path-like, optional
        ``.csv`` or ``.json`` table: one row per selected hour (hour of year, local time, frame
        file, daylight, valid sky, sun zenith and azimuth [°], E_dn and E_dh [W m⁻²], mean,
        minimum and maximum luminance over the mask in the frames' units; NaN / empty where an
        hour has no frame).
    mask : (H, W) array_like, optional
        Pixel weights of the statistics (:func:`check_mask`; default every pixel).
    frame_format : {'png', 'exr', 'jpg', 'tif'}
    fps : float
        Video frame rate.
    video : bool
        Write :data:`YEAR_VIDEO`.
    units, sky, degree, capture_sun_irradiance, capture_zenith, noise :
        :func:`~.annual.weather_weights` (``degree`` default: its own).
    weights : mapping of str to weight, optional
        Other (artificial) lights, scalar, the same in every frame.
    exposure : float
        Global exposure [stops].
    display : {'srgb', 'display-p3'}
    force : bool
        Replace existing frames and table.
    threads : int, optional
        Frame writers.
    budget_bytes : int
        Float output computed per group of frames (:func:`~.animate.day_frames`; the memory
        budget bounds it too): the frames in memory at once, whatever the number of hours.

    Returns
    -------
    YearResult
    """
    from .annual import weather_weights

    if frame_format not in FRAME_FORMATS:
        raise InputError(f"unknown frame format {frame_format!r}; valid: "
                         f"{', '.join(FRAME_FORMATS)}")
    fps = check_fps(fps)
    sky_ok = np.zeros(plan.rows.size, bool)
    keep = plan.daylight | (plan.night == "dark")
    names = plan.names(frame_format)
    check_day_output(output_dir, [n for n, k in zip(names, keep) if k]
                     + ([YEAR_VIDEO] if video else []), force=force)
    table_path = _check_statistics_path(statistics, force)
    m = check_mask(np.ones(space.shape) if mask is None else mask, space.shape)
    if (video or frame_format != "exr") and space.n_bands != 3:
        raise InputError(f"a {space.n_bands}-band space cannot be shown on a display: write "
                         "EXR frames without a video")
    if video or frame_format != "exr":
        from ..display import display_matrix

        display_matrix(space.colour_space, display)    # refuses spaces without primaries
    fixed_weights(space, np.zeros((1, space.n_lights)), weights, exposure=exposure)   # early
    opts = {} if degree is None else {"degree": degree}
    day_rows = plan.rows[plan.daylight]
    ww = weather_weights(space, weather, day_rows, units=units, sky=sky,
                         capture_sun_irradiance=capture_sun_irradiance,
                         capture_zenith=capture_zenith, noise=noise, **opts)
    W = np.zeros((plan.rows.size, space.n_lights))
    W[plan.daylight] = ww.W
    sky_ok[plan.daylight] = ww.valid
    keep &= ~plan.daylight | sky_ok
    W = fixed_weights(space, W[keep], weights, exposure=exposure)
    frame_rows = np.flatnonzero(keep)
    y = _luminance_row(space)
    inside = m > 0
    mw = m[inside]
    stats = np.full((plan.rows.size, 3), np.nan)

    def on_frame(t, frame):
        Y = frame[inside].astype(np.float64) @ y
        stats[frame_rows[t]] = (float(mw @ Y) / float(mw.sum()), Y.min(), Y.max())

    table: list = []

    def finish():
        frame_names = dict(zip(frame_rows.tolist(), [names[i] for i in frame_rows]))
        for i, r in enumerate(plan.rows):
            table.append({"hour_of_year": int(r) + 1, "time": weather.times[r],
                          "frame": frame_names.get(i, ""), "daylight": bool(plan.daylight[i]),
                          "sky": bool(sky_ok[i]), "zenith": float(weather.zenith[r]),
                          "azimuth": float(weather.azimuth[r]),
                          "direct_normal": float(weather.direct_normal[r]),
                          "diffuse_horizontal": float(weather.diffuse_horizontal[r]),
                          "mean": float(stats[i, 0]), "minimum": float(stats[i, 1]),
                          "maximum": float(stats[i, 2])})
        if table_path is not None:
            meta = {"weather": weather.summary(), "method": ww.method, "units": units,
                    "statistic": "luminance Y of the frames over the mask (weighted mean, "
                                 "minimum and maximum where the mask is > 0)",
                    "mask_pixels": int(inside.sum()), "mask_weight": float(mw.sum()),
                    "exposure": float(exposure), "capture_zenith": float(capture_zenith),
                    "night": plan.night}
            _write_table(table_path, table, meta, force)

    frame_names = [names[i] for i in frame_rows] + ([YEAR_VIDEO] if video else [])
    clipped, secs = write_frames(space, W, output_dir, frame_names, frame_format=frame_format,
                                 fps=fps, video=video, display=display, force=force,
                                 threads=threads, budget_bytes=budget_bytes, on_frame=on_frame,
                                 finish=finish)
    out = Path(output_dir)
    return YearResult(directory=out, frames=int(frame_rows.size),
                      video=out / YEAR_VIDEO if video else None, statistics=table_path,
                      seconds=secs, method=ww.method, table=table, clipped_frames=clipped)
