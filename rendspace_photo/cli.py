"""``rendspace`` command line: one library call per command.

Results go to stdout (``--json`` for machine-readable output), progress and warnings to stderr.
Errors are one line ``error: …`` on stderr with exit status 2 for bad input or usage and 1 for
anything else; ``--debug`` shows the traceback instead.
"""
from __future__ import annotations

import argparse
import errno
import json
import sys
import time
from pathlib import Path

from .cli_common import emit as _emit
from .cli_common import end_bar as _end_bar
from .cli_common import error_line, option_namer
from .cli_common import one_line as _one_line
from .cli_common import parse_sets as _parse_sets
from .cli_common import parse_vector as _parse_vector
from .cli_common import progress as _progress
from .errors import InputError, RendspaceError, collect_warnings

__all__ = ["main", "build_parser"]


class _UsageError(InputError):
    pass


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit status 2 through main()
        raise _UsageError(f"{message} (see '{self.prog} --help')")


# --- commands -------------------------------------------------------------------------------
#: Ingest options of files given on the command line (a manifest has its own defaults).
_INGEST_DEFAULTS = {"colour_space": "linear-srgb", "align": "off"}


def _globs(values) -> tuple[str, ...]:
    return tuple(g.strip() for v in values or () for g in v.split(",") if g.strip())


def _layer_line(ly: dict) -> str:
    use = (f"light {ly['light']!r}" if ly["light"] else "the frame" if ly["frame"]
           else f"excluded ({ly['kind']})")
    bands = ",".join(c.rpartition(".")[2] for c in ly["channels"])
    return (f"    {ly['name']}: {use}; {ly['reason']}; part {ly['part']}, channels {bands}, "
            f"{'/'.join(ly['pixel_types'])}")


def _cmd_ingest_list(args) -> int:
    from .ingest.layers import describe_file

    if not args.files or args.manifest or args.output:
        raise _UsageError("--list takes input files only (no --manifest, no -o)")
    files = [describe_file(f) for f in args.files]
    lines = []
    for d in files:
        if d["format"] != "openexr":
            lines.append(f"{d['path']}: {d['format']}, {d['width']}×{d['height']}, "
                         f"{d['pixel_type']}, channels {','.join(d['channels'])}: one frame")
            continue
        lines.append(f"{d['path']}: OpenEXR, {len(d['parts'])} part(s)"
                     + (", DEEP: refused (flatten it first)" if d["deep"] else "")
                     + (f"; lights: {', '.join(d['default'])}" if d["default"]
                        else f"; one frame (layer {d['frame']})" if d["frame"] else ""))
        for pt in d["parts"]:
            dw, fw = pt["data_window"], pt["display_window"]
            lines.append(f"  part {pt['index']}" + (f" {pt['name']!r}" if pt["name"] else "")
                         + f": data window {dw[0]},{dw[1]}–{dw[2]},{dw[3]}, display window "
                         f"{fw[0]},{fw[1]}–{fw[2]},{fw[3]}, {'/'.join(pt['pixel_types'])}"
                         + (", deep" if pt["deep"] else "")
                         + ("" if pt["chromaticities"] is None else ", chromaticities "
                            + " ".join(f"{v:.4g}" for v in pt["chromaticities"])))
        lines += [_layer_line(ly) for ly in d["layers"]]
    _emit(args, {"files": files}, "\n".join(lines))
    return 0


def _cmd_ingest(args) -> int:
    from .ingest import ingest, load_manifest, plan_from_args
    from .io.atomic import check_not_input, check_output
    from .io.store import save_space

    if args.list:
        return _cmd_ingest_list(args)
    if not args.output:
        raise _UsageError("the following arguments are required: -o/--output")
    if Path(args.output).suffix.lower() != ".exr":
        raise InputError(f"a rendering space is stored as .exr, got {args.output!r}")
    if bool(args.manifest) == bool(args.files):
        raise _UsageError("give input files or --manifest M.toml (one of them)")
    check_output(args.output, force=args.force)
    options = {k: v for k, v in (
        ("colour_space", args.colour_space), ("align", args.align),
        ("align_threshold_px", args.align_threshold), ("white_balance", args.white_balance),
        ("response", args.response), ("half_size", args.half_size or None),
        ("flicker", args.flicker or None), ("subtract_ambient", args.subtract_ambient or None),
        ("sky_patches", args.sky_patches), ("camera_matrix", args.camera_matrix),
        ("reference", args.reference)) if v is not None}
    if "white_balance" in options and "," in options["white_balance"]:
        options["white_balance"] = tuple(_parse_vector(options["white_balance"],
                                                       "--white-balance"))
    if "camera_matrix" in options:
        try:
            options["camera_matrix"] = [float(v) for v in options["camera_matrix"].split(",")]
        except ValueError:
            raise InputError(f"--camera-matrix expects 9 numbers M11,M12,…,M33, got "
                             f"{options['camera_matrix']!r}") from None
    if "response" in options:
        from .ingest.transfer import parse_response

        options["response"] = parse_response(options["response"])
    if args.manifest:
        if args.ambient or args.sun:
            raise _UsageError("--ambient and --sun go into the manifest (role, sun) with "
                              "--manifest")
        if args.layers or args.exclude_layers:
            raise _UsageError("--layers and --exclude-layers go into the manifest ([space] "
                              "layers, exclude_layers) with --manifest")
        plan = load_manifest(args.manifest)
        for k, v in options.items():  # command-line options override the manifest's [space]
            setattr(plan, k, v)
        plan.validate()
    else:
        suns = {}
        for item in args.sun or ():
            name, sep, vec = item.partition("=")
            if not sep:
                raise InputError(f"--sun expects NAME=X,Y,Z, got {item!r}")
            suns[name.strip()] = _parse_vector(vec, f"--sun {name.strip()}")
        plan = plan_from_args(args.files, ambient=args.ambient or (), suns=suns,
                              layers=_globs(args.layers),
                              exclude_layers=_globs(args.exclude_layers),
                              **{**_INGEST_DEFAULTS, **options})
        plan.validate()
    inputs = [p for li in plan.lights for p in li.files]
    if isinstance(plan.response, Path):
        inputs.append(plan.response)
    if args.manifest:
        inputs.append(Path(args.manifest))
    check_not_input(args.output, inputs)
    t0 = time.perf_counter()
    with collect_warnings() as warned:
        space, report = ingest(plan, allow_nonfinite=args.allow_nonfinite,
                               progress=_progress(args.json or len(inputs) < 2))
        t = time.perf_counter()
        rep = save_space(space, args.output, storage="float" if args.float else "half",
                         force=args.force)
        report["seconds"]["write"] = time.perf_counter() - t
    for w in warned:
        print(f"warning: {_one_line(w)}", file=sys.stderr)
    result = {"output": str(args.output), "lights": list(space.names), "kinds": list(space.kinds),
              "width": space.shape[1], "height": space.shape[0], "bands": list(space.bands),
              "colour_space": space.colour_space, "nonfinite_replaced": space.nonfinite_count,
              "seconds": time.perf_counter() - t0, "stages": report["seconds"],
              "reference": report["reference"], "reference_exposure": report["reference_exposure"],
              "alignment_reference": report["alignment_reference"],
              "white_balance": report["white_balance"], "response": report["response"],
              "light_reports": report["lights"], "warnings": warned,
              "canvas": report["canvas"], "exr_left_out": report["exr_left_out"],
              **{k: v for k, v in rep.items() if k != "path"}}
    text = (f"wrote {args.output}: {space.n_lights} lights ({', '.join(space.names)}), "
            f"{space.shape[1]}×{space.shape[0]}, {rep['storage']}")
    if "half" in rep:
        text += f", half max relative error {rep['half']['max_relative_error']:.2e}"
    if space.nonfinite_count:
        text += f", {space.nonfinite_count} NaN/Inf values replaced by 0"
    aligned = [e["name"] for e in report["lights"]
               if e.get("alignment") and not e["alignment"].get("reference")
               and not e["alignment"].get("skipped")]
    if plan.align != "off":
        text += (f"; aligned {len(aligned)} of {space.n_lights - 1} frames to "
                 f"{report['alignment_reference']}")
        motions = [_motion_text(e["name"], e["alignment"]) for e in report["lights"]
                   if e.get("alignment") and not e["alignment"].get("reference")]
        if motions:
            text += "; motion ± uncertainty: " + ", ".join(motions)
    brackets = [e["name"] for e in report["lights"] if "merge" in e]
    if brackets:
        text += f"; merged brackets: {', '.join(brackets)}"
    left = [ly for lys in report["exr_left_out"].values() for ly in lys]
    if left:
        kinds = sorted({ly["kind"] for ly in left})
        text += (f"; {len(left)} EXR layer(s) left out ({', '.join(kinds)}; "
                 "'rendspace ingest --list' says why)")
    converted = sorted({f["path"] for e in report["lights"] for f in e["files"]
                        if f.get("chromaticities", {}).get("converted")})
    if converted:
        text += (f"; chromaticities of {len(converted)} file(s) converted to "
                 f"{space.colour_space}")
    canvas = report.get("canvas")
    if canvas and canvas["placed"]:
        text += (f"; EXR frames placed on their display window {canvas['width']}×"
                 f"{canvas['height']} at {canvas['window'][0]},{canvas['window'][1]} ("
                 + ", ".join(f"{p['light']}: {100 * p['padded_fraction']:.1f}% zero-padded"
                             + (f", {p['cropped_px']} px cropped" if p["cropped_px"] else "")
                             for p in canvas["placed"]) + ")")
    _emit(args, result, text)
    return 0


def _motion_text(name: str, al: dict) -> str:
    """``key 0.058 ± 0.055 px (not significant)``: one frame's alignment for the text report."""
    sigma = al["uncertainty_px"]
    verdict = "resampled" if not al["skipped"] else al["reason"].split(":")[0]
    return (f"{name} {al['shift_px']:.3g} ± {'∞' if sigma is None else f'{sigma:.2g}'} px "
            f"({verdict}{', fallback' if al['fallback'] else ''})")


def _cmd_info(args) -> int:
    from .analysis import space_report
    from .io.store import load_space

    space = load_space(args.space, allow_nonfinite=True)
    rep = space_report(space)
    rep["path"] = str(args.space)
    lines = [f"{args.space}: {rep['n_lights']} lights, {rep['width']}×{rep['height']} px, "
             f"bands {','.join(rep['bands'])}, {rep['colour_space']} (linear), {rep['storage']}"]
    lines.append(f"{'light':<16} {'kind':<8} {'energy':>7} {'max':>10}  mean per band")
    for li in rep["lights"]:
        mean = ", ".join(f"{x:.4g}" for x in li["mean"])
        flag = "  DEAD" if li["dead"] else ""
        lines.append(f"{li['name']:<16} {li['kind']:<8} {100 * li['energy_share']:6.1f}% "
                     f"{li['max']:10.4g}  {mean}{flag}")
    lines.append(f"rank {rep['rank']} of {rep['n_lights']}, condition number "
                 f"{rep['condition']:.3g} (column-scaled)")
    if rep["dead"]:
        lines.append(f"dead (all ~0): {', '.join(rep['dead'])}")
    for d in rep["near_duplicates"]:
        lines.append(f"near-duplicate: {d['a']} ~ {d['b']} (cosine {d['cosine']:.6f})")
    _emit(args, rep, "\n".join(lines))
    return 0


def _relight_outputs(args) -> tuple[list[Path], Path | None, bool]:
    """The output file of each look: ``-o FILE`` for one look, ``-o DIR/`` for any number
    (``DIR/<look stem>.<--format>``); the directory to create, if any; whether it is a batch."""
    looks = [Path(p) for p in args.look or ()]
    out = Path(args.output)
    try:
        is_dir = out.is_dir()
    except OSError:             # a name too long for the file system: check_output says so
        is_dir = False
    batch = str(args.output).endswith(("/", "\\")) or is_dir or len(looks) > 1
    if not batch:
        if args.format is not None:
            raise InputError("--format goes with -o DIR/ (the extension of -o says the format)")
        return [out], None, False
    if not looks:
        raise InputError("-o DIR/ writes one file per --look; give at least one --look")
    if not is_dir and out.exists():
        raise InputError(f"with several --look, -o is a directory; {str(out)!r} is a file")
    if not is_dir and not (out.parent if str(out.parent) else Path(".")).is_dir():
        raise InputError(f"output directory {str(out.parent)!r} does not exist")
    stems = [p.stem for p in looks]
    twins = sorted({t for t in stems if stems.count(t) > 1})
    if twins:
        raise InputError(f"looks {', '.join(twins)} have the same name and would write the same "
                         f"file in {str(out)!r}; rename one")
    ext = "." + (args.format or "exr")
    return [out / f"{t}{ext}" for t in stems], (None if is_dir else out), True


def _relight_jobs(args, outputs) -> tuple:
    """Validate the outputs and looks, load the space once: the space and one job per look."""
    from .io.atomic import check_not_input, check_output
    from .io.store import load_space
    from .relight import load_look

    for o in outputs:
        check_output(o, force=args.force)
    is_exr = outputs[0].suffix.lower() == ".exr"
    if args.half and not is_exr:
        raise InputError("--half applies to EXR output only")
    if args.display is not None and is_exr:
        raise InputError("--display applies to PNG/JPEG/TIFF output; EXR stays linear")
    inputs = [args.space] + list(args.look or ())
    for o in outputs:
        check_not_input(o, inputs)
    looks = [load_look(p) for p in args.look] if args.look else [None]
    space = load_space(args.space)
    sets = _parse_sets(args.set)
    jobs = []
    for o, look in zip(outputs, looks):
        weights = dict(look.weights) if look else {}
        weights.update(sets)
        if args.only is not None:
            only = args.only.split(",")
        else:
            only = list(look.only) if look and look.only else None
        jobs.append({"path": o, "weights": weights, "only": only,
                     "exposure": (look.exposure if look else 0.0) + args.exposure,
                     "output_matrix": look.output_matrix if look else None,
                     "output_colour_space": look.output_colour_space if look else None})
    return space, jobs


def _cmd_relight(args) -> int:
    from .relight.output import relight_many

    outputs, new_dir, batch = _relight_outputs(args)
    if new_dir is not None:
        new_dir.mkdir()
    try:
        space, jobs = _relight_jobs(args, outputs)
        reps = relight_many(space, jobs, half=args.half, display=args.display or "srgb",
                            force=args.force, source=str(args.space))
    except BaseException:
        if new_dir is not None and not any(new_dir.iterdir()):
            new_dir.rmdir()     # the folder this command made goes with its outputs
        raise
    texts = []
    for rep, job, look_path in zip(reps, jobs, args.look or [None]):
        rep.update({"space": str(args.space), "weights": dict(job["weights"]),
                    "only": job["only"], "look": None if look_path is None else str(look_path)})
        text = f"wrote {rep['path']} ({rep['format']}, {rep['width']}×{rep['height']}"
        if rep.get("clipped"):
            c = rep["clipped"]
            text += (f", {c['display']}" if "display" in c else f", {rep['display']}")
            text += (f"; clipped: {100 * c['over_fraction']:.2f}% over, "
                     f"{100 * c['under_fraction']:.2f}% under")
        texts.append(text + f") in {rep['relight_seconds'] * 1000:.1f} ms")
    if not batch:
        _emit(args, reps[0], texts[0])
    else:
        _emit(args, {"outputs": reps, "space": str(args.space)}, "\n".join(texts))
    return 0


def _cmd_sheet(args) -> int:
    from .io.atomic import check_not_input, check_output
    from .io.images import write_image
    from .io.store import load_space
    from .relight import load_look
    from .relight.sheet import space_sheet

    out = Path(args.output)
    if out.suffix.lower() not in (".png", ".jpg", ".jpeg", ".tif", ".tiff"):
        raise InputError(f"a contact sheet is a display image: -o must be .png, .jpg or .tif, "
                         f"got {args.output!r}")
    check_output(out, force=args.force)
    check_not_input(out, [args.space, *(args.look or ())])
    looks = [(Path(p).stem, load_look(p)) for p in args.look or ()]
    space = load_space(args.space)
    sheet, info = space_sheet(space, looks, tile_width=args.tile_width, exposure=args.exposure,
                              columns=args.columns, progress=_progress(args.json))
    _end_bar()
    rep = write_image(out, sheet, colour_space=space.colour_space, display=args.display,
                      force=args.force, metadata={"rendspace/source": str(args.space)})
    rep.update(info, space=str(args.space),
               note="display-encoded preview of linear data (one exposure for every tile)")
    text = (f"wrote {out}: {len(info['tiles'])} tiles ({space.n_lights} lights alone, "
            f"{len(looks)} looks) of {info['tile_size'][0]}×{info['tile_size'][1]} px, a "
            f"{args.display} preview of linear data at exposure {info['exposure']:+.2f} EV "
            f"({info['exposure_source']})")
    _emit(args, rep, text)
    return 0


def _cmd_mix(args) -> int:
    import ipaddress
    import math

    from .mix import open_session, serve

    if not 0 <= args.port <= 65535:
        raise InputError(f"--port must be in 0…65535, got {args.port}")
    try:
        ipaddress.ip_address(args.host)
    except ValueError:
        if args.host != "localhost":
            raise InputError(f"--host must be an IP address or localhost, got {args.host!r}") \
                from None
    site = None
    if not math.isfinite(args.elevation):
        raise InputError(f"--elevation must be a finite number of metres, got {args.elevation}")
    if (args.lat is None) != (args.lon is None):
        raise InputError("--lat and --lon go together")
    if args.lat is not None:
        from .daylight import Site

        s = Site(latitude=args.lat, longitude=args.lon, elevation=args.elevation)
        site = {"latitude": s.latitude, "longitude": s.longitude, "elevation": s.elevation}
    folder = Path(args.dir)
    if not folder.is_dir():
        raise InputError(f"--dir {args.dir!r} is not a folder")
    session = open_session(args.space, look_path=args.look, folder=folder, site=site)

    def ready(server):
        if args.json:
            print(json.dumps({"url": server.url}), flush=True)
        else:
            print(f"serving {server.url}", flush=True)
            print(f"mix: {session.space.n_lights} lights, {session.pyramid.n_levels} preview "
                  f"levels; Save/Export write into {session.folder}; Ctrl-C stops",
                  file=sys.stderr, flush=True)
        if not args.no_browser:
            import webbrowser

            webbrowser.open(server.url)

    serve(session, host=args.host, port=args.port, on_ready=ready)
    print("mix: stopped", file=sys.stderr, flush=True)
    return 0


def _later(name):
    """A command implemented in :mod:`rendspace_photo.cli_science`, imported when it runs."""
    def run(args):
        from . import cli_science

        return getattr(cli_science, name)(args)
    return run


def _cmd_demo(args) -> int:
    from .demo import run_demo

    result = run_demo(args.output, force=args.force, width=args.width, height=args.height,
                      progress=None if args.json else (lambda m: print(m, file=sys.stderr)))
    text = "\n".join([f"demo written to {result['directory']}:"]
                     + [f"  {k:<14} {v}" for k, v in result["files"].items()]
                     + [f"  relit 'as shot' vs a single-pass render of all lights on: max error "
                        f"{result['check']['max_rel_error']:.2e} of the image max from the half "
                        f"file, {result['check']['max_rel_error_float32_basis']:.2e} from the "
                        "float32 basis",
                        f"  the same room photographed as RAW files and ingested: median error "
                        f"{100 * result['check']['captured']['median_rel_error']:.2f}% (bias "
                        f"{100 * result['check']['captured']['median_signed_rel_error']:+.3f}%; "
                        "sensor noise)"])
    _emit(args, result, text)
    return 0


def _cmd_bench(args) -> int:
    from .bench import run_bench, format_bench

    result = run_bench(quick=args.quick, lights=args.lights, megapixels=args.megapixels,
                       repeats=args.repeats,
                       progress=None if args.json else (lambda m: print(m, file=sys.stderr)))
    _emit(args, result, format_bench(result))
    return 0


def _cmd_warmup(args) -> int:
    from .warmup import GROUPS, warmup

    groups = [g.strip() for g in args.only.split(",")] if args.only else GROUPS
    result = warmup(groups,
                    progress=None if args.json else (lambda m: print(m, file=sys.stderr)))
    text = (f"compiled kernels in {result['total_seconds']:.1f} s, cached in "
            f"{result['cache_dir'] or 'numba default (beside the sources)'}: "
            + ", ".join(f"{k} {v:.1f} s" for k, v in result["seconds"].items()))
    _emit(args, result, text)
    return 0


# --- parser ---------------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    # --json/--debug work before or after the command: the sub-parsers' copies default to
    # SUPPRESS so they do not overwrite a value the main parser already set.
    common = _Parser(add_help=False)
    common.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                        help="show tracebacks")
    common.add_argument("--json", action="store_true", default=argparse.SUPPRESS,
                        help="machine-readable output on stdout")
    common.add_argument("--memory", metavar="SIZE", default=argparse.SUPPRESS,
                        help="memory budget, e.g. 4G or 512M (default $RENDSPACE_MEMORY, else a "
                             "quarter of RAM): spaces are streamed in blocks within it, and a "
                             "job that cannot fit is refused before it starts")

    from . import __version__

    p = _Parser(prog="rendspace", description="Relight a photographed scene after the fact.")
    p.add_argument("--debug", action="store_true", help="show tracebacks")
    p.add_argument("--json", action="store_true", help="machine-readable output on stdout")
    p.add_argument("--version", action="version", version=f"rendspace {__version__}")
    sub = p.add_subparsers(dest="command", parser_class=_Parser, metavar="COMMAND")

    s = sub.add_parser("ingest", parents=[common], help="captures → a rendering space EXR",
                       description="Build a rendering space: RAW, EXR, TIFF, PNG or JPEG frames, "
                       "one light per file (the same NAME= on several files makes a bracket), "
                       "or a TOML manifest. Frames are linearised, exposure-normalised, merged "
                       "and aligned.")
    s.add_argument("files", nargs="*", metavar="[NAME=]FILE")
    s.add_argument("-o", "--output", default=None, metavar="SPACE.exr")
    s.add_argument("--list", action="store_true",
                   help="list every part and layer of the files (light, or excluded and why), "
                   "their channels, pixel types and windows; write nothing")
    s.add_argument("--layers", action="append", metavar="GLOB[,GLOB]",
                   help="EXR layers to use as lights (globs on the names --list shows; default: "
                   "the renderer's light groups, else every plain colour layer)")
    s.add_argument("--exclude-layers", action="append", metavar="GLOB[,GLOB]",
                   help="EXR layers to leave out (globs)")
    s.add_argument("--manifest", metavar="M.toml", help="read the lights from a TOML manifest")
    s.add_argument("--float", action="store_true", help="store float32 (default half)")
    s.add_argument("--ambient", action="append", metavar="NAME", help="mark an ambient frame")
    s.add_argument("--subtract-ambient", action="store_true",
                   help="subtract the ambient frame from every light frame")
    s.add_argument("--sun", action="append", metavar="NAME=X,Y,Z",
                   help="mark a sun capture and its sun direction (x east, y north, z up)")
    s.add_argument("--colour-space", default=None,
                   help="working space (RAW and 8-bit files are converted into it; linear "
                   "files are in it already): linear-srgb (default), acescg, …, camera")
    s.add_argument("--white-balance", default=None, metavar="daylight|camera|R,G,B",
                   help="RAW white balance shared by every frame (default daylight)")
    s.add_argument("--reference", default=None, metavar="NAME",
                   help="exposure, white-balance and alignment reference (default: the first "
                   "light; for alignment the most broadly lit light)")
    from .ingest.manifest import ALIGN_MODES

    s.add_argument("--align", default=None, choices=list(ALIGN_MODES),
                   help="register frames to the reference (default: off for files, the "
                   "manifest's align, 'auto', with --manifest)")
    s.add_argument("--align-threshold", type=float, default=None, metavar="PX",
                   help="motion below this is not resampled (default 0.1 px: below what "
                   "alignment can measure)")
    s.add_argument("--response", default=None, metavar="srgb|linear|rec709|gamma:G|CURVE.json",
                   help="how 8- and 16-bit files are linearised: a transfer function or a "
                   "response-curve file (default: recovered from an 8-bit bracket, else srgb)")
    s.add_argument("--camera-matrix", default=None, metavar="M11,M12,…,M33",
                   help="camera RGB → CIE XYZ (D65), 9 numbers row by row, for RAW frames "
                   "(replaces LibRaw's; needed for a camera LibRaw has no matrix for, which "
                   "otherwise decodes in camera space with a warning)")
    s.add_argument("--flicker", action="store_true",
                   help="correct exposure flicker between the frames of a bracket")
    s.add_argument("--half-size", action="store_true", help="RAW half-size decode (preview)")
    s.add_argument("--sky-patches", default=None, metavar="tregenza|reinhart:N",
                   help="the inputs are one rendered image per sky patch, in patch order "
                   "(daylight coefficients: 'rendspace daylight' then gives exact skies)")
    s.add_argument("--allow-nonfinite", action="store_true",
                   help="replace NaN/Inf by 0 and count them instead of refusing")
    s.add_argument("--force", action="store_true", help="replace an existing output")
    s.set_defaults(func=_cmd_ingest)

    s = sub.add_parser("info", parents=[common], help="describe a rendering space",
                       description="Lights, size, bands, energy, dead and duplicate lights, rank.")
    s.add_argument("space", metavar="SPACE.exr")
    s.set_defaults(func=_cmd_info)

    s = sub.add_parser("relight", parents=[common], help="weighted sum of the basis → image",
                       description="Relight: every light keeps weight 1 unless set; "
                       "VALUE is 1.5, 0.5,0.4,0.3, 3200K, +1ev, D65, or factors joined by '*'.")
    s.add_argument("space", metavar="SPACE.exr")
    s.add_argument("-o", "--output", required=True, metavar="OUT.(exr|png|jpg|tif)|DIR/",
                   help="the image; a directory for one file per --look (DIR/<look>.<format>)")
    s.add_argument("--set", action="append", metavar="NAME=VALUE", help="weight of one light")
    s.add_argument("--look", action="append", metavar="LOOK.json",
                   help='{"weights": {...}} file; repeat it with -o DIR/ for several looks of '
                   "one load of the space, written all or none")
    s.add_argument("--format", default=None, choices=["exr", "png", "jpg", "tif"],
                   help="file type of the looks in -o DIR/ (default exr, linear)")
    s.add_argument("--only", metavar="N1,N2", help="keep only these lights")
    s.add_argument("--exposure", type=float, default=0.0, metavar="EV",
                   help="global exposure in stops (use --exposure=-1 for negatives)")
    s.add_argument("--half", action="store_true", help="EXR output as half floats")
    s.add_argument("--display", default=None, choices=["srgb", "display-p3"],
                   help="display encoding of PNG/JPEG/TIFF output (default srgb)")
    s.add_argument("--force", action="store_true", help="replace an existing output")
    s.set_defaults(func=_cmd_relight)

    s = sub.add_parser("sheet", parents=[common], help="contact sheet of the lights and looks",
                       description="One image of every light alone and every --look, labelled: "
                       "a display-encoded preview of the linear data, every tile at one "
                       "exposure (default: the all-lights-on image's 99.5th percentile at 0.9).")
    s.add_argument("space", metavar="SPACE.exr")
    s.add_argument("-o", "--output", required=True, metavar="SHEET.(png|jpg|tif)")
    s.add_argument("--look", action="append", metavar="LOOK.json", help="add a look's tile "
                   "(repeatable)")
    s.add_argument("--tile-width", type=int, default=320, metavar="PX",
                   help="tile width (default 320; smaller frames are not enlarged)")
    s.add_argument("--columns", type=int, default=None, help="tiles per row")
    s.add_argument("--exposure", type=float, default=None, metavar="EV",
                   help="display exposure of every tile (default: automatic, reported)")
    s.add_argument("--display", default="srgb", choices=["srgb", "display-p3"])
    s.add_argument("--force", action="store_true", help="replace an existing output")
    s.set_defaults(func=_cmd_sheet)

    s = sub.add_parser("mix", parents=[common], help="live light mixer in the browser",
                       description="Serve a page that relights the space live (sliders per "
                       "light, exposure, display, daylight controls for sun and sky-patch "
                       "spaces); Save look and Export write into --dir. Binds loopback unless "
                       "--host says otherwise.")
    s.add_argument("space", metavar="SPACE.exr")
    s.add_argument("--look", metavar="LOOK.json", help="start from a look file or FIT.json")
    s.add_argument("--port", type=int, default=0, help="TCP port (default 0: a free one)")
    s.add_argument("--host", default="127.0.0.1", help="bind address (default 127.0.0.1)")
    s.add_argument("--dir", default=".", metavar="DIR",
                   help="the folder Save look and Export write into (default: here)")
    s.add_argument("--lat", type=float, help="site latitude [°] for the daylight controls")
    s.add_argument("--lon", type=float, help="site longitude [°]")
    s.add_argument("--elevation", type=float, default=0.0, help="site elevation [m]")
    s.add_argument("--no-browser", action="store_true", help="do not open a browser")
    s.set_defaults(func=_cmd_mix)

    s = sub.add_parser("fit", parents=[common], help="fit weights to a target image",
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
    s.set_defaults(func=_later("cmd_fit"))

    s = sub.add_parser("sun", parents=[common], help="sun position for a site and time",
                       description="Apparent sun zenith, azimuth (clockwise from north) and the "
                       "direction towards the sun (x east, y north, z up), NREL SPA via pvlib.")
    s.add_argument("--lat", type=float, required=True, help="latitude [°], north positive")
    s.add_argument("--lon", type=float, required=True, help="longitude [°], east positive")
    s.add_argument("--time", action="append", required=True, metavar="ISO",
                   help="ISO 8601 time with UTC offset (repeatable)")
    s.add_argument("--elevation", type=float, default=0.0, help="site elevation [m]")
    s.add_argument("--pressure", type=float, default=None, help="air pressure [hPa] "
                   "(default: standard atmosphere at the elevation)")
    s.add_argument("--temperature", type=float, default=12.0, help="air temperature [°C]")
    s.add_argument("--delta-t", type=float, default=None,
                   help="TT − UT1 [s] (default: from the date, pvlib's calculate_deltat)")
    s.set_defaults(func=_later("cmd_sun"))

    s = sub.add_parser("daylight", parents=[common],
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
                   "in spherical harmonics; 'paper' is eq. 11-12 of order --order (the default "
                   "with --frames)")
    s.add_argument("--degree", type=int, default=8, help="SH degree of --method sky")
    s.add_argument("--noise", default=None, metavar="SIGMA|estimate",
                   help="the captures' noise per value (image units): --method sky sets its "
                   "ridge by it (default: estimated with the prior); --method paper keeps the "
                   "rank that minimises the expected error (default: the fixed tolerance)")
    s.add_argument("--order", type=int, default=2, help="steering order K (--method paper)")
    s.add_argument("--basis", default="sh", choices=["sh", "monomial"])
    s.add_argument("--frames", nargs=3, metavar=("START", "END", "STEP"),
                   help="a day animation: ISO times with offsets and a step in minutes (15, "
                   "15m, 1h); -o is then a directory of frames plus day.mp4")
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
    s.add_argument("--frame-format", default="png", choices=["png", "exr", "jpg", "tif"])
    s.add_argument("--fps", type=float, default=12.0, help="MP4 frame rate")
    s.add_argument("--set", action="append", metavar="NAME=VALUE",
                   help="mix in an artificial light")
    s.add_argument("--exposure", type=float, default=0.0, metavar="EV")
    s.add_argument("--force", action="store_true", help="replace an existing output")
    s.set_defaults(func=_later("cmd_daylight"))

    s = sub.add_parser("plan", parents=[common], help="when to photograph sun captures",
                       description="Choose capture times on a date (range) whose sun directions "
                       "steer best to every sun of the same dates (minimax Lebesgue constant of "
                       "the steering; NREL SPA via pvlib).")
    s.add_argument("--lat", type=float, required=True, help="latitude [°], north positive")
    s.add_argument("--lon", type=float, required=True, help="longitude [°], east positive")
    s.add_argument("--elevation", type=float, default=0.0, help="site elevation [m]")
    s.add_argument("--date", required=True, metavar="YYYY-MM-DD", help="first day (local)")
    s.add_argument("--until", metavar="YYYY-MM-DD", help="last day (default: --date)")
    s.add_argument("--utc-offset", metavar="±HH:MM", help="fixed zone of the dates and times")
    s.add_argument("--tz", metavar="NAME", help="IANA zone instead (Europe/Paris; follows DST)")
    s.add_argument("--order", type=int, default=2, help="steering order K")
    s.add_argument("--count", type=int, default=None, help="captures (default (K+1)² + 1)")
    s.add_argument("--min-altitude", type=float, default=5.0, metavar="DEG",
                   help="lowest sun elevation for captures and targets [°]")
    s.add_argument("--step", type=float, default=10.0, metavar="MIN",
                   help="time grid of candidates and targets [min]")
    s.add_argument("--sky", default="clear", help="sky model of the sky-error estimate")
    s.set_defaults(func=_later("cmd_plan"))

    s = sub.add_parser("demo", parents=[common], help="the main job on the synthetic room",
                       description="Render (or reuse) synthetic captures of a room, build the "
                       "space, write relit looks and a contact sheet.")
    s.add_argument("-o", "--output", default="demo_out", metavar="DIR")
    s.add_argument("--width", type=int, default=480)
    s.add_argument("--height", type=int, default=360)
    s.add_argument("--force", action="store_true", help="replace existing demo files")
    s.set_defaults(func=_cmd_demo)

    s = sub.add_parser("bench", parents=[common], help="run time against error",
                       description="Run time against error for every capability: relight "
                       "against numpy, OpenCV, OpenImageIO and the memory-read bound; fits "
                       "against numpy lstsq and scipy NNLS; sun recovery against noise; "
                       "steering and daylight coefficients against the dome truth; the capture "
                       "planner against naive spreads; ingest against LibRaw's own decode; "
                       "alignment's resampling of static and moved frames; a weather year's "
                       "hourly statistics against a relight loop.")
    s.add_argument("--quick", action="store_true", help="small sizes (CI)")
    s.add_argument("--lights", type=int, default=None, help="basis size N (default 16)")
    s.add_argument("--megapixels", type=float, default=None, help="image size (default 4)")
    s.add_argument("--repeats", type=int, default=None, help="timing repeats (best is kept)")
    s.set_defaults(func=_cmd_bench)

    s = sub.add_parser("warmup", parents=[common], help="compile the kernels once (set-up)",
                       description="Compile every numba kernel the commands use, on tiny "
                       "inputs, into the user cache (NUMBA_CACHE_DIR, default "
                       "~/.cache/rendspace_photo/numba), so no command pays the compilation; "
                       "'make setup' runs it. A second run only loads the cache.")
    s.add_argument("--only", metavar="G1,G2", help="groups: relight, store, fit, mix, ingest "
                   "(default all)")
    s.set_defaults(func=_cmd_warmup)
    return p


def _check_option_values(argv) -> None:
    """Refuse ``--opt=--``: argparse turns that value into an empty list (found by fuzzing)."""
    for a in argv:
        if a == "--":
            return
        opt, sep, value = a.partition("=")
        if a.startswith("-") and sep and value == "--":
            raise _UsageError(f"option {opt} has no value ('--' is not one)")


def main(argv=None) -> int:
    """Entry point of the ``rendspace`` console script; returns the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv
    import warnings

    def _show(message, category, filename, lineno, file=None, line=None):
        print(f"warning: {_one_line(message)}", file=sys.stderr)

    warnings.showwarning = _show
    parser = build_parser()
    args = None
    try:
        _check_option_values(argv)
        args = parser.parse_args(argv)
        if not getattr(args, "command", None):
            raise _UsageError("a command is required: ingest, info, relight, sheet, mix, fit, "
                              "sun, plan, daylight, demo, bench or warmup (see 'rendspace "
                              "--help')")
        from .budget import memory_limit

        with memory_limit(getattr(args, "memory", None)):
            return int(args.func(args) or 0)
    except InputError as exc:
        if debug:
            raise
        _end_bar()
        option = option_namer(parser, getattr(args, "command", None))
        print(f"error: {error_line(exc, option)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `rendspace info … | head`: the reader left, nothing to report
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except OSError as exc:
        if debug:
            raise
        _end_bar()
        print(f"error: {_one_line(exc)}", file=sys.stderr)
        # a path longer than the file system takes is the user's input, found while validating
        return 2 if exc.errno == errno.ENAMETOOLONG else 1
    except (RendspaceError, MemoryError) as exc:
        if debug:
            raise
        _end_bar()
        option = option_namer(parser, getattr(args, "command", None))
        print(f"error: {error_line(exc, option)}", file=sys.stderr)
        return 1
    except Exception as exc:  # a bug: say so in one line, the traceback is behind --debug
        if debug:
            raise
        _end_bar()
        print(f"error: internal error ({type(exc).__name__}: {_one_line(exc)}); rerun with "
              "--debug", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
