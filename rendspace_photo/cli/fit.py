"""The ``fit`` command: module weights that match a target (paper §7), and ``--sun``."""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from ..errors import InputError, collect_warnings
from .common import emit, one_line, finite_json, json_default, parse_cloudiness

__all__ = ["add_parser", "run"]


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


def _write_json(path, obj, *, force):
    from ..io.atomic import atomic_output

    clean = finite_json(json.loads(json.dumps(obj, default=json_default)))
    with atomic_output(path, force=force) as tmp:
        tmp.write_text(json.dumps(clean, indent=2, allow_nan=False) + "\n", encoding="utf-8")


def _fit_targets(args, space, target, targets, outs):
    """``(label, TargetImage, output)`` per target, decoded one at a time."""
    from ..ingest.target import load_target, video_targets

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


def run(args) -> int:
    from ..ingest.raw import RAW_EXTENSIONS
    from ..inverse import fit, read_mask
    from ..io.atomic import check_not_input, check_output, output_group
    from ..io.store import load_space
    from ..io.video import is_video

    site = None
    if args.date is not None:
        if not args.sun:
            raise InputError("--date goes with --sun")
        if args.lat is None or args.lon is None or args.utc_offset is None:
            raise InputError("--date needs the site and zone: --lat, --lon and --utc-offset")
        from ..daylight import Site

        site = Site(latitude=args.lat, longitude=args.lon, elevation=args.elevation)
    if args.cloudiness is not None and not args.sun:
        raise InputError("--cloudiness goes with --sun")
    if args.exclude and args.sun:
        raise InputError("--exclude fits the other lights' weights; --sun recovers the sun from "
                         "every sun capture: use one or the other")
    cloudiness = parse_cloudiness(args.cloudiness, allow_fit=True)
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
    from ..colourspaces import is_rgb_space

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
                from ..inverse.sun import recover_sun, sun_times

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
        print(f"warning: {one_line(w)}", file=sys.stderr)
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
        emit(args, obj, text)
    else:
        summary = [{"target": obj["target"], "output": str(o),
                    "relative_residual": obj["relative_residual"]}
                   | ({"frame": obj["frame"], "time": obj["time"]} if video else {})
                   for o, obj, _ in written]
        emit(args, {"fits": summary},
              "\n".join(f"wrote {s['output']}: relative residual {s['relative_residual']:.3e}"
                        for s in summary))
    return 0


def _check_extra_formats(paths) -> None:
    """``--image``/``--residual``: a known image extension (before any work)."""
    from ..io.images import OUTPUT_FORMATS

    for p in paths:
        if p.suffix.lower() not in OUTPUT_FORMATS:
            raise InputError(f"unknown output format {p.suffix or '(none)'!r} for {str(p)!r}; "
                             f"use one of {', '.join(sorted(OUTPUT_FORMATS))}")


def _write_fit_images(args, res, colour_space) -> None:
    """``--image`` (the fitted image) and ``--residual`` (|r| in display files)."""
    import numpy as np

    from ..io.images import write_image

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


def add_parser(sub, parents) -> None:
    """Add the ``fit`` sub-command to ``sub`` (an argparse sub-parser action)."""
    s = sub.add_parser("fit", parents=parents, help="fit weights to a target image",
                       description="Least-squares module weights that make the basis match a "
                       "target (paper §7); FIT.json is a look file for 'relight --look'.")
    s.add_argument("space", metavar="SPACE.exr")
    s.add_argument("target", metavar="TARGET", help="image or camera RAW file, a directory of "
                   "them, or a video (MP4, MOV, AVI …): one fit per frame")
    s.add_argument("-o", "--output", required=True, metavar="FIT.json",
                   help="output file (a directory for a directory of targets or a video)")
    s.add_argument("--mode", default="scalar", choices=["scalar", "rgb", "matrix"])
    s.add_argument("--nonneg", action="store_true", help="weights ≥ 0")
    s.add_argument("--bounds", metavar="LO,HI", help="box bounds (use --bounds=-1,2 for "
                   "negative values)")
    s.add_argument("--ridge", type=float, default=0.0, metavar="LAMBDA",
                   help="ridge λ relative to the Gram's mean diagonal")
    s.add_argument("--mask", metavar="M.png", help="fit where white, ignore where black")
    s.add_argument("--robust", choices=["huber"], help="IRLS against outliers")
    s.add_argument("--exclude", action="append", metavar="NAME",
                   help="leave this light out of the basis (repeatable; leave-one-out "
                   "evaluation without re-ingesting); FIT.json gives it weight 0")
    s.add_argument("--image", metavar="OUT", help="also write the fitted image")
    s.add_argument("--residual", metavar="OUT", help="also write the residual (|r| for PNG)")
    s.add_argument("--sun", action="store_true", help="also recover the sun direction of a "
                   "space of sun captures (paper §7)")
    s.add_argument("--date", metavar="YYYY-MM-DD", help="with --sun: the day, to find the "
                   "time(s) that put the sun there")
    s.add_argument("--utc-offset", metavar="±HH:MM", help="the zone of --date")
    s.add_argument("--lat", type=float, help="site latitude [°] (with --date)")
    s.add_argument("--lon", type=float, help="site longitude [°] (with --date)")
    s.add_argument("--elevation", type=float, default=0.0, help="site elevation [m]")
    s.add_argument("--sky", default="clear", help="sky model of the steering (with --sun)")
    s.add_argument("--steering", default="sky", choices=["sky", "paper"],
                   help="with --sun: the steering model searched, sky-aware (default) or the "
                   "paper's eq. 11-12 of order --order")
    s.add_argument("--order", type=int, default=2, help="steering order K (with --sun "
                   "--steering paper)")
    s.add_argument("--basis", default="sh", choices=["sh", "monomial"])
    s.add_argument("--cloudiness", metavar="fit|B", help="with --sun: 'fit' to recover the "
                   "cloudiness too, or a fixed B in [0, 1] (0 clear, 1 overcast; default 0)")
    s.add_argument("--frame-step", type=int, metavar="N", help="video target: fit every N-th "
                   "frame (default 1)")
    s.add_argument("--max-frames", type=int, metavar="M", help="video target: at most M frames")
    s.add_argument("--force", action="store_true", help="replace existing outputs")
    s.set_defaults(func=run)
