"""Start-up: a command imports only what it uses (docs/architecture.md, start-up).

Each command runs in a fresh interpreter; the test reads ``sys.modules`` afterwards. The table
says which heavy modules a command must *not* have imported, and why each one is heavy or
unneeded:

* ``numpy`` — ``--help`` parses arguments only;
* ``numba``/``llvmlite`` (≈0.3 s to import, as much again to load a cached kernel) — only
  commands that run a compiled kernel: ingest, mix, relight/daylight of bases above
  ``relight.small.SMALL_VALUES`` and fit of bases above ``inverse.normal.NUMPY_VALUES`` (the
  small test space here is summed in numpy); ``info`` reads the space and computes its Gram
  matrix with numpy;
  ``compress`` and the relight of a compressed space are numpy (BLAS) on a space this
  small;
* ``colour`` (colour-science, 2–3 s: it imports most of itself) — no command: primaries, white
  points, illuminants and the Planckian locus are stored constants (rendspace_photo.colour_data,
  tested against colour-science in tests/test_colour_data.py);
* ``cv2`` (OpenCV) — video and the day animation's MP4, response recovery, alignment: ingest,
  fit of a video, daylight --frames;
* ``rawpy`` — RAW decoding: ingest of RAW files, a RAW fit target;
* ``pvlib``/``pandas`` — sun positions: sun, plan, daylight --time, fit --sun --date;
* ``scipy.optimize`` — constrained fits (--nonneg, --bounds) and sun recovery;
* ``skimage`` — alignment (ingest --align);
* ``dask``/``distributed`` (the ``cluster`` extra) — only with ``--scheduler``.

``scipy.linalg`` comes with numba only: its CPU target imports it (BLAS check of
``numba.np.arraymath``) when it loads any compiled kernel; a plain fit of a small space uses
neither.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rendspace_photo import LightInfo, RenderingSpace, save_space

ROOT = Path(__file__).resolve().parents[1]
_NEVER = ["colour", "cv2", "rawpy", "pvlib", "pandas", "skimage", "scipy.optimize", "dask",
          "distributed"]
#: command → modules it must not import.
FORBIDDEN = {
    "help": _NEVER + ["numpy", "numba", "llvmlite", "scipy", "OpenImageIO"],
    "version": _NEVER + ["numpy", "numba", "llvmlite", "scipy", "OpenImageIO"],
    "info": _NEVER + ["numba", "llvmlite", "scipy"],
    "info_demo": _NEVER + ["numba", "llvmlite", "scipy"],   # the demo room's size (the goal's)
    "relight_kelvin_png": _NEVER + ["numba", "llvmlite", "scipy"],
    "relight_illuminant_exr": _NEVER + ["numba", "llvmlite", "scipy"],
    "fit_scalar": _NEVER + ["numba", "llvmlite", "scipy"],
    # the factorisation and the compressed relight are numpy (BLAS), a small one too
    "compress": _NEVER + ["numba", "llvmlite", "scipy"],
    "relight_compressed_png": _NEVER + ["numba", "llvmlite", "scipy"],
}


@pytest.fixture(scope="module")
def space_file(tmp_path_factory):
    d = tmp_path_factory.mktemp("startup")
    rng = np.random.default_rng(3)
    imgs = rng.uniform(0.01, 0.4, (3, 24, 32, 3)).astype(np.float32)
    sp = RenderingSpace(imgs, ["key", "fill", "amb"],
                        lights=[LightInfo(), LightInfo(), LightInfo(kind="ambient")])
    save_space(sp, d / "space.exr")
    from rendspace_photo.io.images import write_image

    write_image(d / "target.exr", np.tensordot([0.5, 1.0, 2.0], imgs, 1),
                colour_space="linear-srgb")
    from rendspace_photo import load_space
    from rendspace_photo.io.compressor import compress_space

    compress_space(load_space(d / "space.exr"), d / "small.exr", rank=3)
    demo = rng.uniform(0.01, 0.4, (5, 360, 480, 3)).astype(np.float32)   # 2.6 M values
    save_space(RenderingSpace(demo, ["key", "fill", "rim", "lamp", "ambient"]), d / "demo.exr")
    return d


def _modules_after(argv, tmp_path) -> set:
    out = tmp_path / "modules.json"
    code = ("import json, sys\n"
            "from rendspace_photo.cli import main\n"
            "try:\n"
            f"    rc = main({argv!r})\n"
            "except SystemExit as e:\n"
            "    rc = e.code\n"
            f"open({str(out)!r}, 'w').write(json.dumps([rc, sorted(sys.modules)]))\n")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT)] + sys.path)}
    subprocess.run([sys.executable, "-c", code], check=True, env=env, capture_output=True,
                   cwd=tmp_path)
    rc, mods = json.loads(out.read_text())
    assert rc in (0, None), rc
    return set(mods)


def _argv(case, d, tmp_path):
    sp = str(d / "space.exr")
    return {
        "help": ["--help"],
        "version": ["--version"],
        "info": ["info", sp],
        "info_demo": ["info", str(d / "demo.exr")],
        "relight_kelvin_png": ["relight", sp, "--set", "key=3200K", "-o",
                               str(tmp_path / "x.png")],
        "relight_illuminant_exr": ["relight", sp, "--set", "key=D50*2", "--set", "fill=0.5",
                                   "-o", str(tmp_path / "x.exr")],
        "fit_scalar": ["fit", sp, str(d / "target.exr"), "-o", str(tmp_path / "FIT.json")],
        "compress": ["compress", sp, "-o", str(tmp_path / "c.exr"), "--rank", "2"],
        "relight_compressed_png": ["relight", str(d / "small.exr"), "--set", "key=3200K", "-o",
                                   str(tmp_path / "x.png")],
    }[case]


@pytest.mark.parametrize("case", sorted(FORBIDDEN))
def test_command_imports_only_what_it_uses(case, space_file, tmp_path):
    mods = _modules_after(_argv(case, space_file, tmp_path), tmp_path)
    bad = [m for m in FORBIDDEN[case] if m in mods]
    assert not bad, f"{case} imported {bad}"
    if case.startswith("relight") or case.startswith("fit"):
        assert (tmp_path / ("FIT.json" if case.startswith("fit") else
                            "x.png" if "png" in case else "x.exr")).is_file()
    if case.startswith("fit"):           # the table is not vacuous: the fit did run
        assert "rendspace_photo.inverse.normal" in mods
    if case == "compress":
        assert (tmp_path / "c.exr").is_file()
    if case.startswith("info"):
        assert "OpenImageIO" in mods and "rendspace_photo.io.store" in mods


def test_import_of_the_package_is_light():
    code = ("import json, sys, rendspace_photo\n"
            "from rendspace_photo import relight, load_space, RenderingSpace\n"
            "print(json.dumps(sorted(sys.modules)))")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT)] + sys.path)}
    mods = set(json.loads(subprocess.run([sys.executable, "-c", code], check=True, env=env,
                                         capture_output=True, text=True).stdout))
    assert not [m for m in ["colour", "cv2", "rawpy", "pvlib", "scipy.optimize"] if m in mods]
