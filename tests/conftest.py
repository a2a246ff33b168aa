"""Shared fixtures: small linear room renders, a CLI runner, a sun-capture space. The helpers
they use (and the tests import) are in tests/helpers.py."""
from __future__ import annotations

import os

import numpy as np
import pytest
from tests.helpers import CliResult, fib, sky_images, sky_scene, write_exr

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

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


@pytest.fixture
def sun_space(tmp_path, rng, cli):
    """A float space of 12 clear-sky sun captures of the analytic scene and one lamp, ingested
    by the CLI: (path, (directions, transport, sky))."""
    from rendspace_photo.daylight.sky import get_sky

    u, T = sky_scene(rng)
    caps = fib(12)
    sky = get_sky("clear")
    imgs = sky_images(u, T, caps, sky).reshape(12, 20, 20, 1).repeat(3, axis=3)
    args = []
    for i, (img, c) in enumerate(zip(imgs, caps)):
        write_exr(tmp_path / f"s{i}.exr", img)
        args += [f"--sun=s{i}={c[0]:.12f},{c[1]:.12f},{c[2]:.12f}"]
    lamp = write_exr(tmp_path / "lamp.exr", np.full((20, 20, 3), 0.25, np.float32))
    res = cli("ingest", *[tmp_path / f"s{i}.exr" for i in range(12)], lamp, *args,
              "--float", "-o", tmp_path / "sun.exr")
    assert res.code == 0, res.err
    return tmp_path / "sun.exr", (u, T, sky)
