"""The ``fit``, ``sun``, ``daylight`` and ``plan`` commands (inverse problems and natural light)."""
from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

from .cli_common import emit as _emit
from .cli_common import finite_json as _finite_json
from .cli_common import json_default as _json_default
from .cli_common import one_line as _one_line
from .cli_common import parse_sets as _parse_sets
from .cli_common import parse_vector as _parse_vector
from .cli_common import progress as _progress
from .errors import InputError, collect_warnings

__all__ = ["cmd_fit", "cmd_sun", "cmd_daylight", "cmd_plan"]


#: Image files a directory of targets contributes (camera RAW files too, see ingest.raw).
_TARGET_EXTS = (".exr", ".tif", ".tiff", ".png", ".jpg", ".jpeg")

def _parse_bounds(text):
    if text is None:
        return None
    parts = text.split(",")
    if len(parts) != 2:
        raise InputError(f"--bounds expects LO,HI, got {text!r}")
    try:
        lo, hi = (float(p) for p in parts)
    except ValueError:
        raise InputError(f"--bounds expects two numbers LO,HI, got {text!r}") from None
    if lo > hi:
        raise InputError(f"--bounds needs LO ≤ HI, got {lo:g} > {hi:g}")
    return lo, hi


def _parse_cloudiness(text, *, allow_fit=False):
    """``--cloudiness`` text: ``fit`` where fitting is offered, else the library's check."""
    from .daylight.relight import check_cloudiness

    if text is None:
        return None
    t = str(text).strip().lower()
    if allow_fit and t == "fit":
        return "fit"
    try:
        value = float(t)
    except ValueError:
        if allow_fit:
            raise InputError(f"--cloudiness expects fit or a number in [0, 1], got {text!r}"
                             ) from None
        value = text     # refused by the library's check, with its reason
    return check_cloudiness(value)


def _other_lights(set_args, sky_weights, why: str) -> dict:
    """``--set`` weights for the lights the sky does not weight; a clash is refused."""
    sets = _parse_sets(set_args)
    clash = [k for k in sets if k in sky_weights]
    if clash:
        raise InputError(f"{', '.join(clash[:3])}: {why}, --set takes the other lights")
    return sets


def _write_json(path, obj, *, force):
    from .io.atomic import atomic_output

    clean = _finite_json(json.loads(json.dumps(obj, default=_json_default)))
    with atomic_output(path, force=force) as tmp:
        tmp.write_text(json.dumps(clean, indent=2, allow_nan=False) + "\n", encoding="utf-8")


def _fit_targets(args, space, target, targets, outs):
    """``(label, TargetImage, output)`` per target, decoded one at a time."""
    from .ingest.target import load_target, video_targets

    if targets is None:  # a video: its frames, named by their index in the file
        outdir = Path(args.output)
        for tgt in video_targets(target, colour_space=space.colour_space,
                                 step=args.frame_step or 1, max_frames=args.max_frames):
            yield target, tgt, outdir / f"frame_{tgt.info['frame']:06d}.fit.json"
        return
    for t, o in zip(targets, outs):
        yield t, load_target(t, colour_space=space.colour_space,
                             provenance=space.provenance), o


def _sun_mask(mask, tgt):
    """The fit's pixel mask with a RAW target's clipped pixels left out (for --sun)."""
    if tgt.clipped is None:
        return mask
    keep = (~tgt.clipped).astype(float)
    return keep if mask is None else mask * keep


def cmd_fit(args) -> int:
    from .ingest.rawext import RAW_EXTENSIONS
    from .inverse import fit, read_mask
    from .io.atomic import check_not_input, check_output, output_group
    from .io.store import load_space
    from .io.video import is_video

    site = None
    if args.date is not None:
        if not args.sun:
            raise InputError("--date goes with --sun")
        if args.lat is None or args.lon is None or args.utc_offset is None:
            raise InputError("--date needs the site and zone: --lat, --lon and --utc-offset")
        from .daylight import Site

        site = Site(latitude=args.lat, longitude=args.lon, elevation=args.elevation)
    if args.cloudiness is not None and not args.sun:
        raise InputError("--cloudiness goes with --sun")
    if args.exclude and args.sun:
        raise InputError("--exclude fits the other lights' weights; --sun recovers the sun from "
                         "every sun capture: use one or the other")
    cloudiness = _parse_cloudiness(args.cloudiness, allow_fit=True)
    bounds = _parse_bounds(args.bounds)
    if args.ridge < 0:
        raise InputError(f"--ridge must be ≥ 0, got {args.ridge:g}")
    target = Path(args.target)
    video = is_video(target) and not target.is_dir()
    if not video and (args.frame_step is not None or args.max_frames is not None):
        raise InputError("--frame-step and --max-frames take a video target")
    if args.frame_step is not None and args.frame_step < 1:
        raise InputError(f"--frame-step must be ≥ 1, got {args.frame_step}")
    if args.max_frames is not None and args.max_frames < 1:
        raise InputError(f"--max-frames must be ≥ 1, got {args.max_frames}")
    many = target.is_dir() or video
    if video and not target.is_file():
        raise InputError(f"target {str(target)!r} does not exist")
    if many:
        outdir = Path(args.output)
        if outdir.exists() and not outdir.is_dir():
            raise InputError(f"with {'a video target' if video else 'a directory of targets'}, "
                             f"-o is a directory; {str(outdir)!r} is a file")
        if not outdir.is_dir():
            raise InputError(f"with {'a video target' if video else 'a directory of targets'}, "
                             "-o must be an existing directory")
        if args.image or args.residual:
            raise InputError("--image/--residual take a single target")
    if video:
        targets, outs = None, []
    elif many:
        exts = _TARGET_EXTS + RAW_EXTENSIONS
        targets = sorted(p for p in target.iterdir() if p.suffix.lower() in exts)
        if not targets:
            raise InputError(f"no image files ({', '.join(_TARGET_EXTS)} or camera RAW) in "
                             f"{str(target)!r}")
        outs = [outdir / f"{t.stem}.fit.json" for t in targets]
        stems = [t.stem for t in targets]
        twins = sorted({s for s in stems if stems.count(s) > 1})
        if twins:
            raise InputError(f"targets {', '.join(twins)} appear with several extensions and "
                             "would write the same <stem>.fit.json")
    else:
        targets, outs = [target], [Path(args.output)]
    extra = [Path(p) for p in (args.image, args.residual) if p]
    inputs = [args.space, target, *(targets or [])] + ([args.mask] if args.mask else [])
    for o in outs + extra:
        check_output(o, force=args.force)
        check_not_input(o, inputs)
    if not many and outs[0].suffix.lower() != ".json":
        raise InputError(f"FIT.json is a JSON look file: -o must end in .json, got "
                         f"{args.output!r} (the fitted image goes to --image)")
    _check_extra_formats(extra)
    space = load_space(args.space)
    unknown = [n for n in args.exclude or () if n not in space.names]
    if unknown:
        raise InputError(f"--exclude names unknown light(s) {', '.join(unknown)}; lights: "
                         f"{', '.join(space.names)}")
    from .colourspaces import is_rgb_space

    if len({Path(o).resolve() for o in outs + extra}) != len(outs + extra):
        raise InputError("-o, --image and --residual must be different files")
    for p in extra:  # refuse before anything is written
        ext = p.suffix.lower()
        if ext != ".exr" and not is_rgb_space(space.colour_space):
            raise InputError(f"a {space.colour_space!r} image cannot be written as "
                             f"{p.suffix}: write EXR")
    mask = None if args.mask is None else read_mask(args.mask)
    results: list[tuple] = []
    with collect_warnings() as file_warnings:   # the reader's (a truncated video)
        for t, tgt, o in _fit_targets(args, space, target, targets, outs):
            t0 = time.perf_counter()
            res = fit(space, tgt, mode=args.mode, nonneg=args.nonneg, bounds=bounds,
                      ridge=args.ridge, mask=mask, robust=args.robust,
                      leave_out=args.exclude or ())
            obj = res.to_json()
            if args.sun:
                from .inverse.sun import recover_sun, sun_times

                sf = recover_sun(space, tgt.image, sky=args.sky, order=args.order, basis=args.basis,
                                 mask=_sun_mask(mask, tgt), cloudiness=cloudiness,
                                 method=args.steering)
                if site is not None:
                    sf.times = sun_times(sf.direction, args.date, site, utc_offset=args.utc_offset,
                                         uncertainty_deg=sf.uncertainty_deg)
                obj["sun"] = sf.to_json() | {"weights": sf.weights, "sky": args.sky,
                                             "steering": args.steering, "order": args.order,
                                             "basis": args.basis}
                obj["warnings"] = obj["warnings"] + sf.warnings
            secs = time.perf_counter() - t0
            obj.update({"space": str(args.space), "target": str(t), "seconds": secs})
            if video:
                obj.update({"frame": tgt.info["frame"], "time": tgt.info["time"]})
            del tgt
            results.append((t, o, obj, res if not many else None))
    if video:  # the frames are known only now: refuse any clash before writing one of them
        for _, o, _, _ in results:
            check_output(o, force=args.force)
    # every target fitted: only now write (a bad target leaves no outputs behind)
    for w in file_warnings:
        print(f"warning: {_one_line(w)}", file=sys.stderr)
    with output_group():  # FIT.json files, --image and --residual: all or none
        for t, o, obj, _ in results:
            _write_json(o, obj, force=args.force)
        if not many:
            _write_fit_images(args, results[0][3], space.colour_space)
    _print_fit_warnings(results, video)
    written = [(o, obj, res) for _, o, obj, res in results]
    if not many:
        o, obj, res = written[0]
        text = (f"wrote {o}: {args.mode} fit, relative residual {obj['relative_residual']:.3e}, "
                f"RMS {obj['residual_rms']:.4g}, rank {obj['rank']}, condition "
                f"{obj['condition']:.3g} ({obj['solver']}) in {obj['seconds'] * 1000:.0f} ms")
        if "sun" in obj:
            sun = obj["sun"]
            text += (f"\nsun: zenith {sun['zenith']:.3f}°, azimuth {sun['azimuth']:.3f}° "
                     f"(± {sun['uncertainty_deg']:.3f}°), direction "
                     f"({', '.join(f'{v:+.5f}' for v in sun['direction'])})")
            if sun["cloudiness_fitted"]:
                text += f", cloudiness {sun['cloudiness']:.3f}"
                if sun["cloudiness_uncertainty"] is not None:
                    text += f" (± {sun['cloudiness_uncertainty']:.3f})"
            for tm in sun["times"]:
                text += f"\n  at {tm['time']} (mismatch {tm['mismatch_deg']:.3f}°)"
        _emit(args, obj, text)
    else:
        summary = [{"target": obj["target"], "output": str(o),
                    "relative_residual": obj["relative_residual"]}
                   | ({"frame": obj["frame"], "time": obj["time"]} if video else {})
                   for o, obj, _ in written]
        _emit(args, {"fits": summary},
              "\n".join(f"wrote {s['output']}: relative residual {s['relative_residual']:.3e}"
                        for s in summary))
    return 0


def _check_extra_formats(paths) -> None:
    """``--image``/``--residual``: a known image extension (before any work)."""
    from .io.images import OUTPUT_FORMATS

    for p in paths:
        if p.suffix.lower() not in OUTPUT_FORMATS:
            raise InputError(f"unknown output format {p.suffix or '(none)'!r} for {str(p)!r}; "
                             f"use one of {', '.join(sorted(OUTPUT_FORMATS))}")


def _write_fit_images(args, res, colour_space) -> None:
    """``--image`` (the fitted image) and ``--residual`` (|r| in display files)."""
    import numpy as np

    from .io.images import write_image

    if args.image:
        write_image(args.image, res.image, colour_space=colour_space, force=args.force)
    if args.residual:
        r = res.residual
        if Path(args.residual).suffix.lower() != ".exr":
            r = np.abs(r)  # display files show |r|
        write_image(args.residual, r, colour_space=colour_space, force=args.force)


def _print_fit_warnings(results, video):
    """``warning: TARGET: …`` per target; a video's frames share one line per distinct warning."""
    if not video:
        for t, _, obj, _ in results:
            for w in obj["warnings"]:
                print(f"warning: {t.name}: {w}", file=sys.stderr)
        return
    counts: dict = {}
    for _, _, obj, _ in results:
        for w in obj["warnings"]:
            counts[w] = counts.get(w, 0) + 1
    name = results[0][0].name
    for w, k in counts.items():
        print(f"warning: {name}: {w} ({k} of {len(results)} frames)", file=sys.stderr)


def cmd_sun(args) -> int:
    from .daylight import Site, sun_position

    site = Site(latitude=args.lat, longitude=args.lon, elevation=args.elevation,
                pressure=args.pressure, temperature=args.temperature)
    pos = sun_position(args.time, site, delta_t=args.delta_t).to_json()
    lines = []
    for p in pos:
        d = ", ".join(f"{v:+.6f}" for v in p["direction"])
        note = "" if p["above_horizon"] else "  (below the horizon)"
        lines.append(f"{p['time']}: zenith {p['zenith']:.5f}°, azimuth {p['azimuth']:.5f}°, "
                     f"direction ({d}){note}")
    _emit(args, pos[0] if len(pos) == 1 else {"positions": pos}, "\n".join(lines))
    return 0


def cmd_daylight(args) -> int:
    from .daylight import Site, daylight_weights, direction_from_angles, sun_position
    from .daylight.sun import check_angles, unit_direction
    from .io.atomic import check_not_input, check_output
    from .io.images import write_image
    from .io.store import load_space
    from .relight import relight

    cloudiness = _parse_cloudiness(args.cloudiness)
    _check_sun_irradiance(args.sun_irradiance)
    if args.weather is not None or args.hour_of_year is not None:
        return _weather_frame(args, cloudiness)
    if args.frames is not None:
        if args.method == "sky":
            raise InputError("--frames steers by --method paper (the day animation has no sky "
                             "method yet)")
        return _day_animation(args, cloudiness)
    method = args.method or "sky"
    given = [args.direction is not None, args.time is not None,
             args.zenith is not None or args.azimuth is not None]
    if sum(given) != 1:
        raise InputError("give the sun as one of --direction X,Y,Z, --time ISO (with --lat and "
                         "--lon), or --zenith Z --azimuth A")
    check_output(args.output, force=args.force)
    check_not_input(args.output, [args.space])
    if args.direction is not None:
        s = unit_direction(_parse_vector(args.direction, "--direction"),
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
    from .daylight.coefficients import has_patch_lights

    _check_patch_options(args, has_patch_lights(space), method)
    if has_patch_lights(space):
        return _daylight_coefficients(args, space, s, sun, cloudiness)
    dw = daylight_weights(space, s, sky=args.sky, order=args.order, basis=args.basis,
                          cloudiness=cloudiness, method=method, degree=args.degree,
                          sun_irradiance=args.sun_irradiance, noise=args.noise)
    sets = _parse_sets(args.set)
    steered = [k for k in sets if k in dw.weights]
    if steered:
        raise InputError(f"{', '.join(steered)}: sun captures are steered, --set takes the "
                         "artificial lights")
    weights = {**dw.weights, **sets}
    only = list(weights)
    for w in dw.warnings:
        print(f"warning: {w}", file=sys.stderr)
    image = relight(space, weights, only=only, exposure=args.exposure)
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
    _emit(args, rep, text)
    return 0


def _weather_frame(args, cloudiness) -> int:
    """``daylight --weather FILE --hour-of-year N``: one hour of a weather file's Perez sky."""
    import numpy as np

    from .daylight.annual import weather_weights
    from .daylight.coefficients import has_patch_lights
    from .daylight.weather import read_weather
    from .io.atomic import check_not_input, check_output
    from .io.images import write_image
    from .io.store import load_space
    from .relight import relight

    if args.weather is None or args.hour_of_year is None:
        raise InputError("--weather FILE and --hour-of-year N go together")
    if args.frames is not None:
        raise InputError("--weather with --frames is not built yet: relight the hours one by "
                         "one (--hour-of-year), or use daylight.annual for a year's statistics")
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
    patches = has_patch_lights(space)
    if patches and args.sun_irradiance:
        raise InputError("--sun-irradiance: with --weather the sun's irradiance comes from "
                         "the weather file")
    if args.noise is not None:
        args.noise = _parse_noise(args.noise)
        if patches:
            raise InputError("--noise goes with a space of sun captures (daylight "
                             "coefficients are exact)")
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
    _emit(args, rep, text)
    return 0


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

    from .daylight.coefficients import coefficient_matrix
    from .io.images import write_image
    from .relight import relight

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
    _emit(args, rep, text)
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


def _day_animation(args, cloudiness) -> int:
    """``daylight --frames START END STEP``: PNG/EXR frames and an MP4 of a day."""
    from .daylight import Site
    from .daylight.animate import MAX_FPS, check_day_output, plan_day, render_day
    from .io.store import load_space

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
    res = render_day(space, plan, args.output, frame_format=args.frame_format, fps=args.fps,
                     sky=args.sky, order=args.order, basis=args.basis, cloudiness=cloudiness,
                     sun_irradiance=args.sun_irradiance, weights=_parse_sets(args.set),
                     exposure=args.exposure, force=args.force)
    for w in res.warnings:
        print(f"warning: {w}", file=sys.stderr)
    rep = res.to_json() | {"sky": args.sky, "cloudiness": cloudiness}
    _emit(args, rep, f"wrote {res.frames} frames and {res.video} into {res.directory} "
                     f"({len(res.skipped)} times below the horizon skipped)")
    return 0


def cmd_plan(args) -> int:
    """``plan``: capture times that steer best over a date range."""
    from .daylight import Site
    from .daylight.plan import parse_zone, plan_captures

    zone = parse_zone(utc_offset=args.utc_offset, tz=args.tz)
    site = Site(latitude=args.lat, longitude=args.lon, elevation=args.elevation)
    t0 = time.perf_counter()
    plan = plan_captures(site, args.date, until=args.until, zone=zone, order=args.order,
                         count=args.count, min_altitude=args.min_altitude,
                         step_minutes=args.step, sky=args.sky, progress=_progress(args.json))
    rep = plan.to_json() | {"seconds": time.perf_counter() - t0}
    for w in plan.warnings:
        print(f"warning: {w}", file=sys.stderr)
    q, b, dsg = plan.quality, plan.baseline, plan.quality["design"]
    lines = [f"{len(plan.times)} captures for order {plan.order} on {plan.dates[0]}"
             + (f" … {plan.dates[1]}" if plan.dates[1] != plan.dates[0] else "")
             + f" ({plan.candidates} daylight times, {plan.targets} target suns of rank "
             f"{plan.target_rank}):"]
    for c in rep["captures"]:
        d = ", ".join(f"{v:+.4f}" for v in c["direction"])
        lines.append(f"  {c['time']}  zenith {c['zenith']:6.2f}°  azimuth {c['azimuth']:6.2f}°  "
                     f"direction ({d})")
    lines.append(f"design rank {dsg['rank']}/{dsg['needed']}, condition {dsg['condition']:.3g}; "
                 f"at the targets: Lebesgue max {q['lebesgue_max']:.3g}, noise gain max "
                 f"{q['noise_gain_max']:.3g} (median {q['noise_gain_median']:.3g}), outside span "
                 f"max {q['outside_span_max']:.2e}, sky error worst "
                 f"{100 * q['sky_error_worst']:.1f}% "
                 f"(median {100 * q['sky_error_median']:.1f}%)")
    if "lebesgue_max" in b:
        lines.append(f"uniform in time instead: condition {b['design']['condition']:.3g}, "
                     f"Lebesgue max {b['lebesgue_max']:.3g}, noise gain max "
                     f"{b['noise_gain_max']:.3g}, sky error worst "
                     f"{100 * b['sky_error_worst']:.1f}% "
                     f"(median {100 * b['sky_error_median']:.1f}%)")
    _emit(args, rep, "\n".join(lines))
    return 0
