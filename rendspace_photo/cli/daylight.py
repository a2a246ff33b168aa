"""The ``daylight`` command: steered sun captures or sky patches for a sun, an hour, a day."""
from __future__ import annotations

import math
import sys

from ..errors import InputError
from .common import add_scheduler, emit, parse_sets, parse_vector, parse_cloudiness

__all__ = ["add_parser", "run"]


def _other_lights(set_args, sky_weights, why: str) -> dict:
    """``--set`` weights for the lights the sky does not weight; a clash is refused."""
    sets = parse_sets(set_args)
    clash = [k for k in sets if k in sky_weights]
    if clash:
        raise InputError(f"{', '.join(clash[:3])}: {why}, --set takes the other lights")
    return sets


def run(args) -> int:
    from ..daylight import Site, daylight_weights, direction_from_angles, sun_position
    from ..daylight.sun import check_angles, unit_direction
    from ..io.atomic import check_not_input, check_output
    from ..io.images import write_image
    from ..io.store import load_space
    from ..relight import relight

    cloudiness = parse_cloudiness(args.cloudiness)
    _check_sun_irradiance(args.sun_irradiance)
    if args.weather is not None or args.hour_of_year is not None:
        return _weather_frame(args, cloudiness)
    _no_statistics_options(args)
    method = args.method or "sky"
    if args.frames is not None:
        return _day_animation(args, cloudiness, method)
    given = [args.direction is not None, args.time is not None,
             args.zenith is not None or args.azimuth is not None]
    if sum(given) != 1:
        raise InputError("give the sun as one of --direction X,Y,Z, --time ISO (with --lat and "
                         "--lon), or --zenith Z --azimuth A")
    check_output(args.output, force=args.force)
    check_not_input(args.output, [args.space])
    if args.direction is not None:
        s = unit_direction(parse_vector(args.direction, "--direction"),
                           "--direction").tolist()
        sun = {"direction": s}
    elif args.time is not None:
        if args.lat is None or args.lon is None:
            raise InputError("--time needs the site: --lat and --lon")
        pos = sun_position([args.time], Site(latitude=args.lat, longitude=args.lon,
                                             elevation=args.elevation)).to_json()[0]
        s = pos["direction"]
        sun = pos
    else:
        if args.zenith is None or args.azimuth is None:
            raise InputError("--zenith and --azimuth go together")
        check_angles(args.zenith, args.azimuth)
        s = direction_from_angles(args.zenith, args.azimuth).tolist()
        sun = {"zenith": args.zenith, "azimuth": args.azimuth, "direction": s}
    space = load_space(args.space)
    from ..daylight.coefficients import has_patch_lights

    _check_patch_options(args, has_patch_lights(space), method)
    if has_patch_lights(space):
        return _daylight_coefficients(args, space, s, sun, cloudiness)
    dw = daylight_weights(space, s, sky=args.sky, order=args.order, basis=args.basis,
                          cloudiness=cloudiness, method=method, degree=args.degree,
                          sun_irradiance=args.sun_irradiance, noise=args.noise)
    sets = _other_lights(args.set, dw.weights, "sun captures are steered")
    weights = {**dw.weights, **sets}
    only = list(weights)
    image = relight(space, weights, only=only, exposure=args.exposure)
    for w in dw.warnings:       # after the checks of relight: a refused run prints one error
        print(f"warning: {w}", file=sys.stderr)
    rep = write_image(args.output, image, colour_space=space.colour_space, force=args.force)
    rep.update({"sun": sun, "method": dw.method, "steering": dw.design, "sky": dw.sky,
                "cloudiness": dw.cloudiness, "outside_span": dw.outside_span, "weights": weights,
                "warnings": list(dw.warnings)})
    if dw.method == "sky":
        how = (f"sky steering (SH degree {dw.design['degree']}, w_l = (1+l)^-"
               f"{dw.design['power']:g}, noise {dw.design['noise_rms']:.2e}), sky mismatch "
               f"{dw.outside_span:.2e}")
    else:
        how = (f"order {dw.design['order']} ({dw.design['basis']}), rank "
               f"{dw.design['rank']}/{dw.design['needed']}, outside span {dw.outside_span:.2e}")
    text = (f"wrote {args.output}: sun at ({', '.join(f'{v:+.4f}' for v in dw.direction)}), "
            f"{dw.sky} sky{f', cloudiness {dw.cloudiness:g}' if dw.cloudiness else ''}, {how}")
    emit(args, rep, text)
    return 0


def _weather_frame(args, cloudiness) -> int:
    """``daylight --weather FILE --hour-of-year N``: one hour of a weather file's Perez sky."""
    import numpy as np

    from ..daylight.annual import weather_weights
    from ..daylight.weather import read_weather
    from ..io.atomic import check_not_input, check_output
    from ..io.images import write_image
    from ..io.store import load_space
    from ..relight import relight

    if args.weather is not None and args.frames is not None:
        if args.hour_of_year is not None:
            raise InputError("--hour-of-year or --frames: one hour or a range of them, not both")
        _check_weather_options(args, cloudiness)
        return _weather_year(args)
    if args.weather is None or args.hour_of_year is None:
        raise InputError("--weather FILE and --hour-of-year N (or --frames) go together")
    _check_weather_options(args, cloudiness)
    _no_statistics_options(args)
    check_output(args.output, force=args.force)
    check_not_input(args.output, [args.space, args.weather])
    weather = read_weather(args.weather)
    row = weather.index(args.hour_of_year)
    if not weather.sun_up[row]:
        raise InputError(f"hour {args.hour_of_year} ({weather.times[row]}) has no daylight: "
                         f"sun zenith {weather.zenith[row]:.1f}°, direct normal "
                         f"{weather.direct_normal[row]:g} W/m², diffuse horizontal "
                         f"{weather.diffuse_horizontal[row]:g} W/m²")
    space = load_space(args.space)
    patches = _weather_space_options(args, space)
    ww = weather_weights(space, weather, [row], units=args.units, sky=args.sky,
                         degree=args.degree, capture_sun_irradiance=args.sun_irradiance,
                         capture_zenith=args.capture_zenith,
                         noise=None if args.noise == "estimate" else args.noise)
    if not ww.valid[0]:
        raise InputError(f"hour {args.hour_of_year}: the Perez model has no valid sky for "
                         f"ε {weather.epsilon[row]:.3g}, Δ {weather.delta[row]:.3g}")
    sky = ww.skies[0]
    weights = {n: float(w) for n, w in zip(space.names, ww.W[0]) if w != 0.0}
    weights.update(_other_lights(args.set, weights, "weighted by the weather's sky"))
    if sky.limited:
        print(f"warning: Perez {' and '.join(sky.limited)} limited to the model's range",
              file=sys.stderr)
    image = relight(space, weights, only=list(weights), exposure=args.exposure)
    if not np.all(np.isfinite(image)):
        raise InputError("the relit image holds non-finite values (basis × sky overflows "
                         "float32): nothing written")
    rep = write_image(args.output, image, colour_space=space.colour_space, force=args.force)
    unit = "cd/m²" if args.units == "luminance" else "W/m²/sr"
    rep.update({"weather": weather.summary(), "hour_of_year": args.hour_of_year,
                "time": weather.times[row], "sun": {"zenith": float(weather.zenith[row]),
                                                    "azimuth": float(weather.azimuth[row]),
                                                    "direction": list(sky.sun)},
                "direct_normal": float(weather.direct_normal[row]),
                "diffuse_horizontal": float(weather.diffuse_horizontal[row]),
                "sky": sky.to_json(), "method": ww.method, "steering": ww.steering,
                "capture_zenith": args.capture_zenith, "weights": weights,
                "warnings": [f"{k} limited" for k in sky.limited]})
    how = ("daylight coefficients (exact for this sky)" if patches
           else f"sky steering (SH degree {ww.steering['degree']}), frames per "
                f"{args.capture_zenith:g} {unit} of the captured zenith")
    text = (f"wrote {args.output}: {weather.location or 'site'} hour {args.hour_of_year} "
            f"({weather.times[row]}), sun zenith {weather.zenith[row]:.1f}°, Perez ε "
            f"{sky.epsilon:.3f}, Δ {sky.delta:.3f}, diffuse horizontal "
            f"{sky.diffuse_horizontal:.4g} {'lx' if args.units == 'luminance' else 'W/m²'}, "
            f"{how}")
    emit(args, rep, text)
    return 0


def _check_weather_options(args, cloudiness) -> None:
    """What the weather file decides is refused beside ``--weather``."""
    given = [o for o, v in (("--direction", args.direction), ("--time", args.time),
                            ("--zenith", args.zenith), ("--azimuth", args.azimuth))
             if v is not None]
    if given:
        raise InputError(f"{', '.join(given)}: with --weather the sun comes from the weather "
                         "file")
    if cloudiness:
        raise InputError("--cloudiness: with --weather the sky comes from the weather file "
                         "(its Perez sky)")
    if args.method == "paper":
        raise InputError("--weather steers by --method sky (the paper's steering has no "
                         "weather-driven sky)")
    if not (math.isfinite(args.capture_zenith) and args.capture_zenith > 0):
        raise InputError(f"--capture-zenith must be a finite number > 0, got "
                         f"{args.capture_zenith:g}")


def _no_statistics_options(args) -> None:
    """The options of ``--weather --frames`` are refused elsewhere rather than ignored."""
    given = [o for o, v in (("--statistics", args.statistics), ("--mask", args.mask),
                            ("--rectangle", args.rectangle), ("--night", args.night))
             if v is not None]
    if given:
        raise InputError(f"{', '.join(given)}: with --weather FILE --frames FIRST LAST STEP "
                         "only (a weather file's hours)")


def _parse_rectangle(text) -> tuple[int, int, int, int]:
    """``--rectangle X,Y,W,H``: whole pixels."""
    parts = str(text).split(",")
    try:
        vals = tuple(int(p) for p in parts)
    except ValueError:
        vals = ()
    if len(vals) != 4:
        raise InputError(f"--rectangle takes whole pixels X,Y,W,H, got {text!r}")
    return vals


def _weather_year(args) -> int:
    """``daylight --weather FILE --frames FIRST LAST STEP``: the hours as frames + statistics."""
    from ..daylight.weather import read_weather
    from ..daylight.year import plan_year, rectangle_mask, render_year, select_hours
    from ..inverse import read_mask
    from ..io.atomic import check_not_input
    from ..io.store import load_space

    if args.mask is not None and args.rectangle is not None:
        raise InputError("--mask or --rectangle: one of them sets the statistics' pixels")
    if (args.mask is not None or args.rectangle is not None) and args.statistics is None:
        raise InputError(f"{'--mask' if args.mask is not None else '--rectangle'} sets the "
                         "pixels of the statistics: give --statistics FILE.csv|FILE.json")
    rect = None if args.rectangle is None else _parse_rectangle(args.rectangle)
    inputs = [args.space, args.weather] + ([args.mask] if args.mask is not None else [])
    check_not_input(args.output, inputs)
    if args.statistics is not None:
        check_not_input(args.statistics, inputs)
    weather = read_weather(args.weather)
    try:
        rows = select_hours(weather, args.frames[0], args.frames[1], args.frames[2])
    except InputError as exc:
        raise InputError(f"--frames FIRST LAST STEP: {exc}") from None
    plan = plan_year(weather, rows, night=args.night or "dark")
    space = load_space(args.space)
    _weather_space_options(args, space)
    mask = (read_mask(args.mask) if args.mask is not None
            else None if rect is None else rectangle_mask(space.shape, *rect))
    res = render_year(space, weather, plan, args.output, statistics=args.statistics, mask=mask,
                      frame_format=args.frame_format, fps=args.fps, units=args.units,
                      sky=args.sky, degree=args.degree,
                      capture_sun_irradiance=args.sun_irradiance,
                      capture_zenith=args.capture_zenith,
                      noise=None if args.noise == "estimate" else args.noise,
                      weights=parse_sets(args.set), exposure=args.exposure, force=args.force)
    rep = res.to_json() | {"weather": weather.summary(), "night": plan.night,
                           "units": args.units, "capture_zenith": args.capture_zenith}
    skipped = len(res.table) - res.frames
    emit(args, rep, f"wrote {res.frames} frames{f' and {res.video}' if res.video else ''} into "
                    f"{res.directory} ({len(res.table)} hours of {weather.location or 'site'}, "
                    f"{rep['daylight_hours']} with daylight, {res.method}"
                    f"{f', {skipped} without a frame' if skipped else ''})"
                    + (f"; statistics in {res.statistics}" if res.statistics else ""))
    return 0


def _weather_space_options(args, space) -> bool:
    """``--weather``'s checks of the options against the space; True for a sky-patch space."""
    from ..daylight.coefficients import has_patch_lights

    patches = has_patch_lights(space)
    if patches and args.sun_irradiance:
        raise InputError("--sun-irradiance: with --weather the sun's irradiance comes from "
                         "the weather file")
    if args.noise is not None:
        args.noise = _parse_noise(args.noise)
        if patches:
            raise InputError("--noise goes with a space of sun captures (daylight "
                             "coefficients are exact)")
    return patches


def _check_sun_irradiance(value) -> None:
    if not (math.isfinite(value) and value >= 0):
        raise InputError(f"--sun-irradiance must be a finite number ≥ 0, got {value:g}")


def _check_patch_options(args, patches: bool, method: str = "paper") -> None:
    """Options of sky-patch spaces are refused on others rather than ignored."""
    if not patches and args.sun_irradiance and method != "sky":
        raise InputError("--sun-irradiance applies to a space of sky-patch images (ingest "
                         "--sky-patches) or to --method sky; --method paper has no sun disc")
    noise = getattr(args, "noise", None)
    if noise is not None:
        args.noise = _parse_noise(noise)
        if patches:
            raise InputError("--noise goes with a space of sun captures (daylight coefficients "
                             "are exact)")


def _parse_noise(text):
    """``--noise``: a finite number ≥ 0 or ``estimate``."""
    if str(text).strip().lower() == "estimate":
        return "estimate"
    try:
        v = float(text)
    except ValueError:
        v = float("nan")
    if not (math.isfinite(v) and v >= 0):
        raise InputError(f"--noise must be a finite number ≥ 0 or 'estimate', got {text!r}")
    return v


def _daylight_coefficients(args, space, s, sun, cloudiness) -> int:
    """``daylight`` on a space of sky-patch images: the exact image (Tregenza/Reinhart)."""
    import numpy as np

    from ..daylight.coefficients import coefficient_matrix
    from ..io.images import write_image
    from ..relight import relight

    if float(np.asarray(s, float)[2]) <= 0:
        raise InputError(f"the sun {list(np.round(s, 4))} is below the horizon")
    W = coefficient_matrix(space, args.sky, [s], cloudiness=cloudiness,
                           sun_irradiance=args.sun_irradiance)[0]
    patches = [n for n, info in zip(space.names, space.lights) if "patch" in info.extra]
    weights = {n: float(W[space.index(n)]) for n in patches}
    weights.update(_other_lights(args.set, weights, "sky patches are weighted by the sky"))
    image = relight(space, weights, only=list(weights), exposure=args.exposure)
    rep = write_image(args.output, image, colour_space=space.colour_space, force=args.force)
    sub = space.lights[space.index(patches[0])].extra.get("subdivision", "tregenza")
    rep.update({"sun": sun, "method": "daylight coefficients", "subdivision": sub,
                "patches": len(patches), "sky": args.sky, "cloudiness": cloudiness,
                "sun_irradiance": args.sun_irradiance, "weights": weights, "warnings": []})
    text = (f"wrote {args.output}: sun at ({', '.join(f'{v:+.4f}' for v in s)}), {args.sky} "
            f"sky{f', cloudiness {cloudiness:g}' if cloudiness else ''}, daylight coefficients "
            f"over {len(patches)} {sub} patches (exact for this sky)")
    emit(args, rep, text)
    return 0


def _parse_step(text) -> float:
    """``--frames`` STEP: minutes (``15``, ``15m``) or hours (``1h``)."""
    t = str(text).strip().lower()
    scale = 60.0 if t.endswith("h") else 1.0
    t = t.rstrip("hm").rstrip("mi")
    try:
        v = float(t) * scale
    except ValueError:
        v = float("nan")
    if not v > 0 or v != v:
        raise InputError(f"--frames STEP must be a positive number of minutes (15, 15m, 1h), "
                         f"got {text!r}")
    return v


def _day_animation(args, cloudiness, method: str) -> int:
    """``daylight --frames START END STEP``: PNG/EXR frames and an MP4 of a day."""
    from ..daylight import Site
    from ..daylight.animate import MAX_FPS, check_day_output, plan_day, render_day
    from ..io.store import load_space

    if args.direction is not None or args.time is not None or args.zenith is not None:
        raise InputError("--frames replaces --direction/--time/--zenith")
    if args.lat is None or args.lon is None:
        raise InputError("--frames needs the site: --lat and --lon")
    if not (math.isfinite(args.fps) and 0 < args.fps <= MAX_FPS):
        raise InputError(f"--fps must be a number in (0, {MAX_FPS:g}], got {args.fps:g}")
    step = _parse_step(args.frames[2])
    site = Site(latitude=args.lat, longitude=args.lon, elevation=args.elevation)
    try:
        plan = plan_day(args.frames[0], args.frames[1], step, site=site)
    except InputError as exc:
        msg = str(exc).replace("the end of the animation is before its start",
                               "--frames END is before START")
        raise type(exc)(msg.replace("the animation would make", "--frames would make")) from None
    check_day_output(args.output, plan.names(args.frame_format), force=args.force)
    space = load_space(args.space)
    from ..daylight.coefficients import has_patch_lights

    _check_patch_options(args, has_patch_lights(space), method)
    res = render_day(space, plan, args.output, frame_format=args.frame_format, fps=args.fps,
                     sky=args.sky, order=args.order, basis=args.basis, cloudiness=cloudiness,
                     sun_irradiance=args.sun_irradiance, weights=parse_sets(args.set),
                     exposure=args.exposure, force=args.force, method=method,
                     degree=args.degree, noise=args.noise)
    for w in res.warnings:
        print(f"warning: {w}", file=sys.stderr)
    rep = res.to_json() | {"sky": args.sky, "cloudiness": cloudiness}
    emit(args, rep, f"wrote {res.frames} frames and {res.video} into {res.directory} "
                     f"({len(res.skipped)} times below the horizon skipped; {rep['method']})")
    return 0


def add_parser(sub, parents) -> None:
    """Add the ``daylight`` sub-command to ``sub`` (an argparse sub-parser action)."""
    s = sub.add_parser("daylight", parents=parents,
                       help="daylight for a sun: steered sun captures or sky patches",
                       description="Relight a space of sun captures for another sun direction "
                       "(paper eq. 11), or a space of sky-patch images (ingest --sky-patches) "
                       "by its daylight coefficients: artificial lights stay off unless set "
                       "with --set.")
    s.add_argument("space", metavar="SPACE.exr")
    s.add_argument("-o", "--output", required=True, metavar="OUT.(exr|png|jpg|tif)")
    s.add_argument("--direction", metavar="X,Y,Z", help="towards the sun, x east, y north, z up "
                   "(use --direction=-0.3,0.2,0.9 for negative values)")
    s.add_argument("--time", metavar="ISO", help="ISO 8601 time with UTC offset")
    s.add_argument("--lat", type=float, help="site latitude [°] (with --time)")
    s.add_argument("--lon", type=float, help="site longitude [°] (with --time)")
    s.add_argument("--elevation", type=float, default=0.0, help="site elevation [m]")
    s.add_argument("--zenith", type=float, help="sun zenith angle [°]")
    s.add_argument("--azimuth", type=float, help="sun azimuth [°], clockwise from north")
    s.add_argument("--sky", default="clear", help="clear, overcast or cie:1 … cie:15 (its L1 "
                   "normalises the captures)")
    s.add_argument("--method", default=None, choices=["sky", "paper"],
                   help="steering: 'sky' (default) matches the captured skies to the target sky "
                   "in spherical harmonics (also for --frames); 'paper' is eq. 11-12 of order "
                   "--order")
    s.add_argument("--degree", type=int, default=8, help="SH degree of --method sky")
    s.add_argument("--noise", default=None, metavar="SIGMA|estimate",
                   help="the captures' noise per value (image units): --method sky sets its "
                   "ridge by it (default: estimated with the prior); --method paper keeps the "
                   "rank that minimises the expected error (default: the fixed tolerance)")
    s.add_argument("--order", type=int, default=2, help="steering order K (--method paper)")
    s.add_argument("--basis", default="sh", choices=["sh", "monomial"])
    s.add_argument("--frames", nargs=3, metavar=("START", "END", "STEP"),
                   help="a day animation: ISO times with offsets and a step in minutes (15, "
                   "15m, 1h); -o is then a directory of frames plus day.mp4. With --weather: "
                   "hours of the year or MM-DD dates and a step in hours (1 8760 1, 06-01 "
                   "06-30 3h): frames hour_NNNN plus year.mp4")
    s.add_argument("--cloudiness", metavar="B", default="0", help="partly cloudy sky (paper "
                   "§6.7): 0 clear (default) … 1 overcast, a linear blend of the steering")
    s.add_argument("--sun-irradiance", type=float, default=0.0, metavar="E",
                   help="direct sun: for spaces of sky-patch images, normal irradiance in the "
                   "sky's units × sr added to the sun's patch; for --method sky, the sun's disc "
                   "in the captures and the target")
    s.add_argument("--weather", metavar="FILE.epw|FILE.csv", help="a weather file (EPW or "
                   "TMY3): the sun and the Perez all-weather sky of --hour-of-year")
    s.add_argument("--hour-of-year", type=int, metavar="N", help="row N (1 … 8760) of "
                   "--weather: hour 1 is January 1st, 00:00-01:00 local standard time")
    s.add_argument("--units", default="luminance", choices=["luminance", "radiance"],
                   help="--weather skies in cd/m² (sun in lx) or W/m²/sr (sun in W/m²)")
    s.add_argument("--capture-zenith", type=float, default=1.0, metavar="L",
                   help="--weather, sun captures: the captured skies' zenith radiance in "
                   "--units (scales the frame to the captures' units)")
    s.add_argument("--night", default=None, choices=["dark", "skip"],
                   help="--weather --frames: night hours are frames of the --set lights only "
                   "('dark', default) or left out ('skip')")
    s.add_argument("--statistics", metavar="FILE.csv|FILE.json", help="--weather --frames: "
                   "per-hour luminance mean, minimum and maximum over the mask")
    s.add_argument("--mask", metavar="M.png|M.exr", help="--statistics pixels: white counts, "
                   "black not, grey weighs (the space's size)")
    s.add_argument("--rectangle", metavar="X,Y,W,H", help="--statistics pixels: a rectangle "
                   "(x right, y down) instead of --mask")
    s.add_argument("--frame-format", default="png", choices=["png", "exr", "jpg", "tif"])
    s.add_argument("--fps", type=float, default=12.0, help="MP4 frame rate")
    s.add_argument("--set", action="append", metavar="NAME=VALUE",
                   help="mix in an artificial light")
    s.add_argument("--exposure", type=float, default=0.0, metavar="EV")
    s.add_argument("--force", action="store_true", help="replace an existing output")
    add_scheduler(s)
    s.set_defaults(func=run)
