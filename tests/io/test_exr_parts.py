"""OpenEXR part headers and channel reads (rendspace_photo.io.exr_parts)."""
from __future__ import annotations

import tracemalloc

import numpy as np
import pytest

from rendspace_photo._fixtures.renderer_exr import Part, write_parts
from rendspace_photo.errors import FormatError
from rendspace_photo.io.exr_parts import read_part_channels, read_parts
from tests.helpers import write_exr


def test_headers_of_every_part(tmp_path, rng):
    p = write_parts(tmp_path / "m.exr", [
        Part(list("RGB"), rng.uniform(0, 1, (6, 8, 3)), name="a"),
        Part(["Z"], rng.uniform(0, 1, (3, 4, 1)), name="z", pixel="half", origin=(2, 1),
             display=(8, 6))], attributes={"chromaticities": (1, 0, 0, 1, 0, 0, 0.3, 0.3)})
    a, z = read_parts(p)
    assert (a.index, a.name, a.channels, a.data_window) == (0, "a", ("R", "G", "B"), (0, 0, 8, 6))
    assert z.data_window == (2, 1, 6, 4) and z.display_window == (0, 0, 8, 6)
    assert z.pixel_types == ("half",) and not z.deep
    assert z.chromaticities == pytest.approx((1, 0, 0, 1, 0, 0, 0.3, 0.3))


def test_channels_read_in_the_order_asked(tmp_path, rng):
    img = rng.uniform(0, 1, (5, 7, 3)).astype(np.float32)
    p = write_exr(tmp_path / "k.exr", img, channels=["k.R", "k.G", "k.B"])
    np.testing.assert_array_equal(read_part_channels(p, 0, ["k.B", "k.R"]), img[:, :, [2, 0]])
    with pytest.raises(FormatError, match="no channel"):
        read_part_channels(p, 0, ["k.A"])
    import OpenImageIO as oiio

    png = tmp_path / "x.png"
    assert oiio.ImageBuf(oiio.ImageSpec(4, 3, 3, oiio.UINT8)).write(str(png))
    with pytest.raises(FormatError, match="not an OpenEXR"):
        read_parts(png)


def test_one_layer_is_read_without_the_other_passes(tmp_path, rng):
    """Memory bound: reading 3 of 48 channels allocates about 3 channels, not 48."""
    H, W, C = 64, 64, 48
    chans = [f"p{i:02d}.{b}" for i in range(C // 3) for b in "BGR"]
    p = write_exr(tmp_path / "wide.exr", rng.uniform(0, 1, (H, W, C)).astype(np.float32),
                  channels=chans)
    tracemalloc.start()
    try:
        img = read_part_channels(p, 0, ["p07.R", "p07.G", "p07.B"])
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert img.shape == (H, W, 3)
    assert peak < 8 * H * W * 3 * 4, peak          # 8 layer-sized buffers, not 16 layers
