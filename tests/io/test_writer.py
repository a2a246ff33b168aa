"""SpaceWriter's compressions: every one is lossless, and a space written with it streams the
same basis, bit for bit (the lazy reader follows each compression's chunk height)."""
from __future__ import annotations

import numpy as np
import pytest

from rendspace_photo import RenderingSpace, load_space, relight
from rendspace_photo.budget import memory_limit
from rendspace_photo.errors import InputError
from rendspace_photo.io.store import header
from rendspace_photo.io.writer import COMPRESSIONS, SpaceWriter


def _write(path, basis, compression):
    N, H, W, C = basis.shape
    names = [f"l{n}" for n in range(N)]
    meta = header(RenderingSpace(basis[:, :1, :1], names), "half")
    with SpaceWriter(path, meta=meta, shape=basis.shape, compression=compression) as out:
        for y0 in range(0, H, 7):                  # blocks across chunk boundaries
            out.write(basis[:, y0:y0 + 7])


@pytest.mark.parametrize("compression", COMPRESSIONS)
def test_every_compression_streams_the_same_basis(tmp_path, compression):
    rng = np.random.default_rng(3)
    basis = rng.uniform(0, 2, (12, 400, 200, 3)).astype(np.float16).astype(np.float32)
    _write(tmp_path / "s.exr", basis, compression)
    whole = load_space(tmp_path / "s.exr", lazy=False)
    assert np.array_equal(whole.images, basis)       # lossless: the half values come back
    lazy = load_space(tmp_path / "s.exr")
    w = {"l0": 0.5, "l1": 2.0, "l2": 1.0, "l4": 3.0}
    with memory_limit("4M"):              # 5.8 MB of half basis: several blocks of rows
        got = relight(lazy, w)
    assert np.array_equal(got, relight(whole, w))


def test_a_lossy_compression_is_refused_before_work(tmp_path):
    basis = np.ones((1, 4, 4, 3), np.float32)
    with pytest.raises(InputError, match="dwaa"):
        _write(tmp_path / "s.exr", basis, "dwaa")
    assert not list(tmp_path.iterdir())


def test_a_space_beyond_the_whole_image_limit_streams(tmp_path, monkeypatch):
    """OpenImageIO 3 refuses to open a file of more pixels than min(32 GiB, RAM): a space larger
    than RAM. Space files are opened to be streamed, without that limit; any other file read
    whole keeps it (here lowered to 1 KiB, so that a small file stands for a large one)."""
    import rendspace_photo.io.oiio_files as oiio_files
    from rendspace_photo.errors import FormatError
    from rendspace_photo.io.images import read_linear

    basis = np.random.default_rng(4).uniform(0, 1, (2, 16, 16, 3)).astype(np.float32)
    _write(tmp_path / "s.exr", basis, "piz")
    monkeypatch.setattr(oiio_files, "whole_image_limit", lambda: 1024)
    space = load_space(tmp_path / "s.exr")                   # 3 KiB of pixels: streamed
    assert np.array_equal(relight(space, {"l0": 1.0, "l1": 1.0}),
                          (basis[0].astype(np.float16).astype(np.float32)
                           + basis[1].astype(np.float16).astype(np.float32)))
    with pytest.raises(FormatError, match="exceed the 0 MiB an image read whole may have"):
        read_linear(tmp_path / "s.exr")
