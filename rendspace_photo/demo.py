"""``rendspace demo``: the main job on the embedded synthetic room.

Renders (or reuses from the fixture cache) linear captures of a room lit by key, fill, rim and
lamp lights plus ambient, builds and saves the rendering space, writes relit looks — as shot,
one light removed, coloured lights, an evening mood — as PNG (and the as-shot one as EXR), the
look files themselves, and a labelled contact sheet; then checks the relit 'as shot' image against
a single-pass render of all lights on.

Then the photographer's path: the same room "photographed" as RAW files (synthetic DNGs with a
Bayer mosaic, noise and EXIF; every light frame also holds the ambient, each light at its own
shutter time, the key bracketed so that its longest frame clips), a TOML manifest naming them,
and the real ingest (decode, exposure normalisation, bracket merge, ambient subtraction) into a
second space, whose relit 'as shot' is checked against the render too.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .errors import InputError
from .io.atomic import atomic_output
from .io.images import write_image
from .io.store import load_space, save_space
from .relight import relight
from .relight.sheet import auto_exposure as _auto_exposure
from .relight.sheet import contact_sheet
from .space import LightInfo, RenderingSpace

__all__ = ["run_demo", "DEMO_LOOKS", "contact_sheet"]

#: The looks the demo writes (look-file ``weights`` objects).
DEMO_LOOKS: dict[str, dict] = {
    "as_shot": {},
    "key_removed": {"key": 0.0},
    "coloured": {"key": {"kelvin": 3200, "intensity": 1.5}, "fill": [0.25, 0.45, 1.0],
                 "rim": {"kelvin": 9000, "intensity": 2.0}, "lamp": {"illuminant": "A"}},
    "evening": {"key": 0.15, "fill": {"rgb": [0.3, 0.4, 0.9], "ev": -2}, "rim": 0.0,
                "lamp": {"kelvin": 2700, "intensity": 6.0}, "ambient": 0.5},
    "key_negative": {"key": -0.4, "fill": {"ev": 1}},
}


def run_demo(directory="demo_out", *, force: bool = False, width: int = 480, height: int = 360,
             progress=None) -> dict:
    """Run the demo, writing into ``directory`` (created if missing).

    Returns
    -------
    dict
        ``directory``, ``files`` (role → path), ``display_exposure`` [stops] and ``check``
        (errors of the relit 'as shot' image against the single-pass all-on render).
    """
    from .extras import requires_extra

    try:
        from rendspace_photo._fixtures import render_room   # imports the renderer (pyrender)
    except ImportError as exc:
        raise requires_extra(exc, "rendspace demo (it renders the synthetic room)") from None

    if not (16 <= width <= 4096 and 16 <= height <= 4096):
        raise InputError("demo size must be between 16 and 4096 pixels per side")
    say = progress or (lambda m: None)
    out = Path(directory)
    if out.exists() and not out.is_dir():
        raise InputError(f"{str(out)!r} exists and is not a directory")
    targets = (["space.exr", "as_shot.exr", "contact_sheet.png"] + [f"{k}.png" for k in DEMO_LOOKS]
               + [f"looks/{k}.json" for k in DEMO_LOOKS] + list(_CAPTURE_OUTPUTS))
    if out.is_dir() and not force:
        clash = [t for t in targets if (out / t).exists()]
        if clash:
            raise InputError(f"{str(out / clash[0])!r} exists (use --force to replace the demo)")
    out.mkdir(parents=True, exist_ok=True)

    say(f"rendering the synthetic room at {width}×{height} (cached after the first run)…")
    room = render_room(width=width, height=height)
    lights = [LightInfo(kind=k) for k in room.kinds]
    space = RenderingSpace(room.images, room.names, lights=lights, colour_space="linear-srgb",
                           provenance={"source": "rendspace_photo._fixtures.render_room",
                                       "params": room.params})
    files: dict[str, str] = {}
    rep = save_space(space, out / "space.exr", storage="half", force=force)
    files["space"] = str(out / "space.exr")
    exact = relight(space)  # float32 basis in memory, before half storage
    space = load_space(out / "space.exr")  # relight what a user has: the half-float file

    as_shot = relight(space)
    ev = _auto_exposure(as_shot, space.colour_space)
    looks_dir = out / "looks"
    looks_dir.mkdir(exist_ok=True)
    rendered = {}
    for name, weights in DEMO_LOOKS.items():
        say(f"look {name}")
        img = relight(space, weights)
        rendered[name] = img
        write_image(out / f"{name}.png", img, colour_space=space.colour_space, exposure=ev,
                    force=force)
        files[name] = str(out / f"{name}.png")
        with atomic_output(looks_dir / f"{name}.json", force=force) as tmp:
            tmp.write_text(json.dumps({"weights": weights, "exposure": 0.0}, indent=2))
    write_image(out / "as_shot.exr", as_shot, colour_space=space.colour_space, force=force)
    files["as_shot_exr"] = str(out / "as_shot.exr")

    scale = 2.0 ** ev
    tiles = [(f"{n} ({k})", space.images[i].astype(np.float32) * scale)
             for i, (n, k) in enumerate(zip(space.names, space.kinds))]
    tiles += [(f"look: {n}", img * scale) for n, img in rendered.items()]
    sheet = contact_sheet(tiles, columns=max(len(space.names), 5))
    write_image(out / "contact_sheet.png", sheet, colour_space=space.colour_space, force=force)
    files["contact_sheet"] = str(out / "contact_sheet.png")

    ref = room.all_on.astype(np.float64)
    top = float(np.abs(ref).max())
    err = np.abs(as_shot.astype(np.float64) - ref)
    check = {"reference": "single-pass render with every light on",
             "max_rel_error": float(err.max() / top),
             "rms_rel_error": float(np.sqrt(np.mean(err ** 2)) / top),
             "max_rel_error_float32_basis": float(np.abs(exact - ref).max() / top),
             "storage": rep["storage"],
             "half_relative_error_bound": rep.get("half", {}).get("relative_error_bound")}
    say("photographing the room as RAW files and ingesting them…")
    cap_files, check["captured"] = _photograph(out, room, exposure=ev, force=force)
    files.update(cap_files)
    return {"directory": str(out), "files": files, "display_exposure": ev, "check": check,
            "lights": list(space.names)}


#: Shutter times [s] of the photographed frames (f/8, ISO 100); the key is bracketed.
_SHUTTER = {"key": (1 / 250, 1 / 60, 1 / 15), "fill": (1 / 30,), "rim": (1 / 30,),
            "lamp": (1 / 30,), "ambient": (1 / 8,)}
_CAPTURE_OUTPUTS = ("captures/manifest.toml", "captured_space.exr", "captured_as_shot.png",
                    *(f"captures/{n}_{j}.dng" if len(t) > 1 else f"captures/{n}.dng"
                      for n, t in _SHUTTER.items() for j in range(len(t))))


def _photograph(out: Path, room, *, exposure: float, force: bool) -> tuple[dict, dict]:
    """RAW captures of the room, a manifest, the ingest, and the check of its relit result."""
    from rendspace_photo._fixtures.dng import REFERENCE_EXPOSURE, exposure_value, write_dng

    from .ingest import ingest, load_manifest

    cap = out / "captures"
    cap.mkdir(exist_ok=True)
    rng = np.random.default_rng(20261213)
    # Sensor full scale = the brightest pixel of all lights on at 1/60 s, f/8, ISO 100.
    k = 1.0 / float(room.all_on.max())
    amb = room.images[room.names.index("ambient")] * k
    lines = ['# written by rendspace demo: the room photographed one light at a time\n',
             '[space]\nreference = "fill"\nalign = "off"   # a fixed virtual camera\n']
    for name, img in zip(room.names, room.images):
        frame = img * k if name == "ambient" else img * k + amb   # the ambient is always there
        dngs = []
        for j, t in enumerate(_SHUTTER[name]):
            fn = f"{name}_{j}.dng" if len(_SHUTTER[name]) > 1 else f"{name}.dng"
            with atomic_output(cap / fn, force=force) as tmp:
                write_dng(tmp, frame, time=t, f_number=8.0, iso=100, rng=rng)
            dngs.append(fn)
        lines.append(f'\n[[light]]\nname = "{name}"\nfiles = {json.dumps(dngs)}\n'
                     + ('role = "ambient"\n' if name == "ambient" else ""))
    with atomic_output(cap / "manifest.toml", force=force) as tmp:
        tmp.write_text("".join(lines))
    space, rep = ingest(load_manifest(cap / "manifest.toml"))
    save_space(space, out / "captured_space.exr", force=force)
    as_shot = relight(space)
    # The space's unit is full scale at the reference (fill) exposure; the DNGs' at 1/60 s.
    unit = exposure_value(_SHUTTER["fill"][0], 8.0, 100) / REFERENCE_EXPOSURE
    truth = room.all_on.astype(np.float64) * k * unit
    lit = truth.mean(axis=2) > 0.02 * truth.mean(axis=2).max()
    diff = (as_shot.astype(np.float64) - truth).mean(axis=2)[lit] / truth.mean(axis=2)[lit]
    rel = np.abs(diff)
    write_image(out / "captured_as_shot.png", as_shot / unit / k, colour_space="linear-srgb",
                exposure=exposure, force=force)
    files = {"captures": str(cap / "manifest.toml"),
             "captured_space": str(out / "captured_space.exr"),
             "captured_as_shot": str(out / "captured_as_shot.png")}
    key = next(e for e in rep["lights"] if e["name"] == "key")
    return files, {"reference": "the single-pass render, in the ingested space's units",
                   "median_rel_error": float(np.median(rel)),
                   "median_signed_rel_error": float(np.median(diff)),
                   "p95_rel_error": float(np.percentile(rel, 95)),
                   "key_bracket_clipped_fraction": key["files"][-1]["clipped_fraction"],
                   "key_unrecovered_fraction": key["merge"]["unrecovered_fraction"],
                   "note": "noise-limited: the DNGs carry shot and read noise"}
