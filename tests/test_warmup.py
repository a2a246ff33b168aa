"""The numba cache lives in the user cache folder, and ``rendspace warmup`` leaves nothing to
compile for the commands (rendspace_photo/_numba_cache.py, rendspace_photo/warmup.py)."""
from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import rendspace_photo
from rendspace_photo import LightInfo, RenderingSpace, save_space
from tests.helpers import assert_clean_error

PKG = Path(rendspace_photo.__file__).resolve().parent
ROOT = PKG.parent
_CODE = ("import json, os, sys\n"
         "import rendspace_photo\n"
         "print(json.dumps(os.environ.get('NUMBA_CACHE_DIR')))\n")


def _env(**extra):
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT)] + sys.path)
    env.update(extra)
    return env


def _cache_dir_of(env) -> str | None:
    out = subprocess.run([sys.executable, "-c", _CODE], env=env, check=True,
                         capture_output=True, text=True).stdout
    return json.loads(out)


def _package_cache_files() -> set:
    return {str(p) for p in PKG.rglob("*.nb[ic]")}


def test_cache_dir_is_the_user_cache_unless_set(tmp_path):
    if sys.platform in ("win32", "darwin"):
        pytest.skip("the XDG folder is the Linux/BSD rule")
    assert _cache_dir_of(_env(XDG_CACHE_HOME=str(tmp_path))) == str(
        tmp_path / "rendspace_photo" / "numba")
    assert (tmp_path / "rendspace_photo" / "numba").is_dir()
    mine = tmp_path / "mine"
    assert _cache_dir_of(_env(XDG_CACHE_HOME=str(tmp_path), NUMBA_CACHE_DIR=str(mine))) == \
        str(mine)
    # a relative XDG_CACHE_HOME is invalid by the XDG spec: ~/.cache instead
    assert _cache_dir_of(_env(XDG_CACHE_HOME="relative")) == str(
        Path.home() / ".cache" / "rendspace_photo" / "numba")


def test_compiled_code_goes_to_the_user_cache_not_the_package(tmp_path):
    """A kernel compiled in a fresh cache folder writes there and nothing into the package."""
    before = _package_cache_files()
    code = ("import numpy as np\n"
            "from rendspace_photo.mix.encode import encode_rgba\n"
            "encode_rgba(np.zeros((4, 4, 3), np.float32), np.eye(3))\n")
    subprocess.run([sys.executable, "-c", code], env=_env(XDG_CACHE_HOME=str(tmp_path)),
                   check=True, capture_output=True)
    written = list((tmp_path / "rendspace_photo" / "numba").rglob("_display_kernel.codes_kernel*"))
    assert any(p.suffix == ".nbi" for p in written) and any(p.suffix == ".nbc" for p in written)
    assert _package_cache_files() <= before


def _checkout_cache(cache: Path) -> dict:
    """Files numba keeps for this checkout's sources (named after each source folder's path)."""
    out = {}
    for d in [p for p in PKG.rglob("*") if p.is_dir()] + [PKG]:
        sub = cache / f"{d.name}_{hashlib.sha1(str(d).encode()).hexdigest()}"
        for f in sub.glob("*"):
            st = f.stat()
            out[str(f)] = (st.st_size, st.st_mtime_ns)
    return out


@pytest.mark.slow
def test_after_warmup_the_commands_compile_nothing(tmp_path, cli):
    """After ``rendspace warmup`` the commands load cached code: no cache file is added or
    rewritten (numba rewrites a function's index when it compiles a new specialisation).
    The cache starts empty: a shared one already holds what earlier tests compiled."""
    cache = tmp_path / "numba-cache"
    env = _env(NUMBA_CACHE_DIR=str(cache))
    run = [sys.executable, "-c", "import sys; from rendspace_photo.cli import main; "
           "sys.exit(main(sys.argv[1:]))"]
    subprocess.run(run + ["warmup"], env=env, check=True, capture_output=True)
    rng = np.random.default_rng(5)
    # as large as the demo room's basis, so that the fit runs its compiled passes (a smaller
    # one is summed in numpy) on the chunks of a file, which are writable arrays
    imgs = rng.uniform(0.01, 0.5, (3, 360, 480, 3)).astype(np.float32)
    from rendspace_photo.inverse.normal import NUMPY_VALUES

    assert imgs.size >= NUMPY_VALUES
    sp = RenderingSpace(imgs, ["key", "fill", "amb"],
                        lights=[LightInfo(), LightInfo(), LightInfo(kind="ambient")])
    save_space(sp, tmp_path / "half.exr")
    save_space(sp, tmp_path / "float.exr", storage="float")
    from rendspace_photo.io.images import write_image

    write_image(tmp_path / "t.exr", np.tensordot([0.5, 1.0, 2.0], imgs, 1),
                colour_space="linear-srgb")
    before = _checkout_cache(cache)
    assert before, "warmup wrote nothing for this checkout"
    commands = []
    for s in ("half.exr", "float.exr"):
        sp_path = str(tmp_path / s)
        commands += [
            ["relight", sp_path, "--set", "key=3200K", "-o", str(tmp_path / f"{s}.png")],
            ["relight", sp_path, "--set", "key=0.5,1,2", "--set", "fill=2", "-o",
             str(tmp_path / f"{s}.exr")],
            ["relight", sp_path, "--set", "key=2", "-o", str(tmp_path / f"{s}.tif")],
            ["fit", sp_path, str(tmp_path / "t.exr"), "-o", str(tmp_path / f"{s}.json")],
            ["fit", sp_path, str(tmp_path / "t.exr"), "--mode", "rgb", "--robust", "huber",
             "-o", str(tmp_path / f"{s}.rgb.json")],
            ["fit", sp_path, str(tmp_path / "t.exr"), "--mode", "matrix", "-o",
             str(tmp_path / f"{s}.m.json")],
        ]
    for argv in commands:
        subprocess.run(run + argv, env=env, check=True, capture_output=True)
    after = _checkout_cache(cache)
    assert after == before, sorted(k for k in set(after) | set(before)
                                   if after.get(k) != before.get(k))


def test_warmup_refuses_an_unknown_group(cli):
    assert_clean_error(cli("warmup", "--only", "relight,nope"), contains="nope")
