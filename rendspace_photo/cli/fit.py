"""The ``fit`` command: module weights that match a target (paper §7), and ``--sun``."""
from __future__ import annotations

import json
import sys
from pathlib import Path

from ..errors import InputError
from .common import (add_scheduler, emit, finite_json, json_default, one_line,
                     parse_cloudiness)

__all__ = ["add_parser", "run"]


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


def _sun_mask(mask, tgt):
    """The fit's pixel mask with a RAW target's clipped pixels left out (for --sun)."""
    if tgt.clipped is None:
        return mask
    keep = (~tgt.clipped).astype(float)
    return keep if mask is None else mask * keep


def _sun(args, space, mask, cloudiness, site):
    """``--sun``: the sun of each target, after its fit (``fit_many``'s ``also``)."""
    from ..inverse.sun import recover_sun, sun_times

    def also(tgt, res) -> dict:
        sf = recover_sun(space, tgt.image, sky=args.sky, order=args.order, basis=args.basis,
                         mask=_sun_mask(mask, tgt), cloudiness=cloudiness, method=args.steering)
        if site is not None:
            sf.times = sun_times(sf.direction, args.date, site, utc_offset=args.utc_offset,
                                 uncertainty_deg=sf.uncertainty_deg)
        return {"sun": sf.to_json() | {"weights": sf.weights, "sky": args.sky,
                                       "steering": args.steering, "order": args.order,
                                       "basis": args.basis},
                "warnings": sf.warnings}
    return also


def run(args) -> int:
    from ..ingest.target import directory_targets, iter_targets, video_response, video_targets
    from ..inverse import fit_many, read_mask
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
    if not video and args.response is not None:
        raise InputError("--response takes a video target (an image target is decoded as the "
                         "space's own frames were)")
    if args.frame_step is not None and args.frame_step < 1:
        raise InputError(f"--frame-step must be ≥ 1, got {args.frame_step}")
    if args.max_frames is not None and args.max_frames < 1:
        raise InputError(f"--max-frames must be ≥ 1, got {args.max_frames}")
    response = video_response(args.response)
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
    targets: list[Path] = []
    if video:
        outs: list[Path] = []
    elif many:
        targets = directory_targets(target)
        outs = [outdir / f"{t.stem}.fit.json" for t in targets]
    else:
        targets, outs = [target], [Path(args.output)]
    extra = [Path(p) for p in (args.image, args.residual) if p]
    inputs = [args.space, target, *targets] + ([args.mask] if args.mask else [])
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
    source = (video_targets(target, colour_space=space.colour_space, step=args.frame_step or 1,
                            max_frames=args.max_frames, response=response) if video else
              iter_targets(targets, colour_space=space.colour_space,
                           provenance=space.provenance))
    batch = fit_many(space, source, mode=args.mode, nonneg=args.nonneg, bounds=bounds,
                     ridge=args.ridge, mask=mask, robust=args.robust,
                     leave_out=args.exclude or (),
                     also=_sun(args, space, mask, cloudiness, site) if args.sun else None,
                     keep_targets=not many)
    results: list[tuple] = []
    for i, f in enumerate(batch.fits):
        obj = f.result.to_json()
        if f.extra is not None:
            obj["sun"] = f.extra["sun"]
            obj["warnings"] = obj["warnings"] + f.extra["warnings"]
        t = target if video else targets[i]
        obj.update({"space": str(args.space), "target": str(t), "seconds": f.seconds})
        if video:
            assert f.info is not None           # a video frame's decode
            obj.update({"frame": f.info["frame"], "time": f.info["time"]})
            o = outdir / f"frame_{f.info['frame']:06d}.fit.json"
        else:
            o = outs[i]
        results.append((t, o, obj, f.result if not many else None))
    if video:  # the frames are known only now: refuse any clash before writing one of them
        for _, o, _, _ in results:
            check_output(o, force=args.force)
    # every target fitted: only now write (a bad target leaves no outputs behind)
    for w in batch.warnings:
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
                print(f"warning: {Path(t).name}: {w}", file=sys.stderr)
        return
    counts: dict = {}
    for _, _, obj, _ in results:
        for w in obj["warnings"]:
            counts[w] = counts.get(w, 0) + 1
    name = Path(results[0][0]).name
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
    s.add_argument("--response", metavar="R", help="video target: decode the frames with srgb, "
                   "rec709 (scene light), linear, gamma:G or a response-curve FILE.json instead "
                   "of the BT.1886 EOTF (gamma 2.4)")
    s.add_argument("--force", action="store_true", help="replace existing outputs")
    add_scheduler(s)
    s.set_defaults(func=run)
