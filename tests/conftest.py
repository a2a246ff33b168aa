"""Shared fixtures: small linear room renders, a CLI runner, file helpers, tolerances."""
from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

#: One tolerance per kind of check.
RTOL_FLOAT32_SUM = 1e-5      # float32 weighted sums of ≤ 16 lights vs float64
RTOL_RENDER = 1e-5           # sum of single-light renders vs the single-pass all-on render
HALF_REL = 2.0 ** -11        # half-float storage rounding (relative, normal range)


@pytest.fixture(scope="session")
def room():
    """The synthetic room at 64×48: one linear float render per light, and the all-on render."""
    from rendspace_photo._fixtures import render_room

    return render_room(width=64, height=48)


@pytest.fixture(scope="session")
def room_space(room):
    from rendspace_photo import LightInfo, RenderingSpace

    return RenderingSpace(room.images, room.names, lights=[LightInfo(kind=k) for k in room.kinds])


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


def sha(path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def snapshot(root) -> dict:
    """Every file under ``root`` with its sha256: equal snapshots mean nothing written or
    changed."""
    return {str(p.relative_to(root)): sha(p) for p in sorted(Path(root).rglob("*")) if p.is_file()}


def assert_untouched(root, before: dict) -> None:
    """No file created, removed or changed under ``root`` since ``before``, no partial file."""
    after = snapshot(root)
    assert not [p for p in after if ".partial" in p], after
    assert after == before, (sorted(set(after) ^ set(before)), "files created, removed or changed")


class CliResult:
    def __init__(self, code, out, err):
        self.code, self.out, self.err = code, out, err


@pytest.fixture
def cli(capsys):
    """Run ``rendspace`` in-process; returns exit code, stdout, stderr."""
    from rendspace_photo.cli import main

    def run(*argv):
        capsys.readouterr()
        code = main([str(a) for a in argv])
        out, err = capsys.readouterr()
        return CliResult(code, out, err)
    return run


def assert_clean_error(res, *, contains: str | None = None):
    """The error contract: exit 2, one line 'error: …' on stderr, no traceback."""
    assert res.code == 2, (res.code, res.err)
    lines = [ln for ln in res.err.splitlines() if ln.strip()]
    assert len(lines) == 1, res.err
    assert lines[0].startswith("error: "), res.err
    assert "Traceback" not in res.err
    if contains is not None:
        assert contains.lower() in lines[0].lower(), lines[0]


def read_pixels(path):
    """Pixels (H, W, C) in the file's own type, and the format, channels and attributes."""
    import OpenImageIO as oiio

    inp = oiio.ImageInput.open(str(path))
    assert inp is not None, oiio.geterror()
    try:
        spec = inp.spec()
        data = inp.read_image(0, 0, 0, spec.nchannels, spec.format)
        info = {"format": str(spec.format), "channels": list(spec.channelnames),
                "attrs": {a.name: a.value for a in spec.extra_attribs}}
    finally:
        inp.close()
    return np.asarray(data).reshape(spec.height, spec.width, spec.nchannels), info


def write_exr(path, img, *, channels=None, pixel="float"):
    """Write an (H, W, C) float image as a plain EXR (test inputs)."""
    import OpenImageIO as oiio

    img = np.asarray(img, np.float32)
    H, W, C = img.shape
    spec = oiio.ImageSpec(W, H, C, oiio.HALF if pixel == "half" else oiio.FLOAT)
    if channels is not None:
        spec.channelnames = tuple(channels)
    out = oiio.ImageOutput.create(str(path))
    assert out.open(str(path), spec)
    assert out.write_image(img)
    out.close()
    return Path(path)
