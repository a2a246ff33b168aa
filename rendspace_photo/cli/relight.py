"""The ``relight`` command: one look → an image, or many looks of one load → ``DIR/``."""
from __future__ import annotations

from pathlib import Path

from ..errors import InputError
from .common import emit, parse_sets

__all__ = ["add_parser", "run"]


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
    from ..io.atomic import check_not_input, check_output
    from ..io.store import load_space
    from ..relight import load_look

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
    sets = parse_sets(args.set)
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


def run(args) -> int:
    from ..relight.output import relight_many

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
        emit(args, reps[0], texts[0])
    else:
        emit(args, {"outputs": reps, "space": str(args.space)}, "\n".join(texts))
    return 0


def add_parser(sub, parents) -> None:
    """Add the ``relight`` sub-command to ``sub`` (an argparse sub-parser action)."""
    s = sub.add_parser("relight", parents=parents, help="weighted sum of the basis → image",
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
    s.set_defaults(func=run)
