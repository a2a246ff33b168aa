"""The ``ingest`` command: captures → a rendering space EXR (and ``--list``: what a file holds)."""
from __future__ import annotations

import sys
import time
from pathlib import Path

from ..errors import InputError, collect_warnings
from .common import emit, one_line, parse_vector, UsageError

#: ``--compression``'s choices: :data:`rendspace_photo.io.writer.COMPRESSIONS`, spelt out so that
#: building the parser imports no writer (tests/ingest/test_inplace.py checks they agree).
COMPRESSION_CHOICES = ("piz", "zip", "zips", "rle", "none", "zstd")

__all__ = ["add_parser", "run"]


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


def _list_files(args) -> int:
    from ..ingest.layers import describe_file

    if not args.files or args.manifest or args.output:
        raise UsageError("--list takes input files only (no --manifest, no -o)")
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
    emit(args, {"files": files}, "\n".join(lines))
    return 0


def run(args) -> int:
    from ..ingest import ingest_to_file, load_manifest, plan_from_args
    from ..io.atomic import check_not_input, check_output

    if args.list:
        return _list_files(args)
    if not args.output:
        raise UsageError("the following arguments are required: -o/--output")
    if Path(args.output).suffix.lower() != ".exr":
        raise InputError(f"a rendering space is stored as .exr, got {args.output!r}")
    if bool(args.manifest) == bool(args.files):
        raise UsageError("give input files or --manifest M.toml (one of them)")
    check_output(args.output, force=args.force)
    options = {k: v for k, v in (
        ("colour_space", args.colour_space), ("align", args.align),
        ("align_threshold_px", args.align_threshold), ("white_balance", args.white_balance),
        ("response", args.response), ("half_size", args.half_size or None),
        ("flicker", args.flicker or None), ("subtract_ambient", args.subtract_ambient or None),
        ("sky_patches", args.sky_patches), ("camera_matrix", args.camera_matrix),
        ("reference", args.reference)) if v is not None}
    if "white_balance" in options and "," in options["white_balance"]:
        options["white_balance"] = tuple(parse_vector(options["white_balance"],
                                                       "--white-balance"))
    if "camera_matrix" in options:
        try:
            options["camera_matrix"] = [float(v) for v in options["camera_matrix"].split(",")]
        except ValueError:
            raise InputError(f"--camera-matrix expects 9 numbers M11,M12,…,M33, got "
                             f"{options['camera_matrix']!r}") from None
    if "response" in options:
        from ..ingest.transfer import parse_response

        options["response"] = parse_response(options["response"])
    if args.manifest:
        if args.ambient or args.sun:
            raise UsageError("--ambient and --sun go into the manifest (role, sun) with "
                              "--manifest")
        if args.layers or args.exclude_layers:
            raise UsageError("--layers and --exclude-layers go into the manifest ([space] "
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
            suns[name.strip()] = parse_vector(vec, f"--sun {name.strip()}")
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
    bar = args.progress.reporter(args.json or len(inputs) < 2)
    with collect_warnings() as warned:
        space, report = ingest_to_file(plan, args.output,
                                       storage="float" if args.float else "half",
                                       force=args.force, allow_nonfinite=args.allow_nonfinite,
                                       progress=bar, compression=args.compression)
    rep = report["write"]
    nonfinite = rep.pop("nonfinite_replaced")
    for w in warned:
        print(f"warning: {one_line(w)}", file=sys.stderr)
    result = {"output": str(args.output), "lights": list(space.names), "kinds": list(space.kinds),
              "width": space.shape[1], "height": space.shape[0], "bands": list(space.bands),
              "colour_space": space.colour_space, "nonfinite_replaced": nonfinite,
              "seconds": time.perf_counter() - t0, "stages": report["seconds"],
              "reference": report["reference"], "reference_exposure": report["reference_exposure"],
              "alignment_reference": report["alignment_reference"],
              "white_balance": report["white_balance"], "response": report["response"],
              "light_reports": report["lights"], "warnings": warned,
              "canvas": report["canvas"], "exr_left_out": report["exr_left_out"],
              "memory": report["memory"], **{k: v for k, v in rep.items() if k != "path"}}
    text = (f"wrote {args.output}: {space.n_lights} lights ({', '.join(space.names)}), "
            f"{space.shape[1]}×{space.shape[0]}, {rep['storage']}")
    if "half" in rep:
        text += f", half max relative error {rep['half']['max_relative_error']:.2e}"
    if nonfinite:
        text += f", {nonfinite} NaN/Inf values replaced by 0"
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
    emit(args, result, text)
    return 0


def _motion_text(name: str, al: dict) -> str:
    """``key 0.058 ± 0.055 px (not significant)``: one frame's alignment for the text report."""
    sigma = al["uncertainty_px"]
    verdict = "resampled" if not al["skipped"] else al["reason"].split(":")[0]
    return (f"{name} {al['shift_px']:.3g} ± {'∞' if sigma is None else f'{sigma:.2g}'} px "
            f"({verdict}{', fallback' if al['fallback'] else ''})")


def add_parser(sub, parents) -> None:
    """Add the ``ingest`` sub-command to ``sub`` (an argparse sub-parser action)."""
    s = sub.add_parser("ingest", parents=parents, help="captures → a rendering space EXR",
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
    s.add_argument("--compression", default="piz", choices=COMPRESSION_CHOICES,
                   help="the space file's lossless compression (default piz, the smallest file "
                        "every OpenEXR reads; zstd reads twice as fast but needs OpenEXR 3.5+; "
                        "rle and none write fastest, at 1.4-2x the size)")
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
    from ..ingest.manifest import ALIGN_MODES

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
    s.set_defaults(func=run)
