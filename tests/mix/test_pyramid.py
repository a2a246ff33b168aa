"""The preview pyramid: its filter, its levels, and that a mixed level is the reduced relight."""
import numpy as np
import pytest

from rendspace_photo import RenderingSpace, relight
from rendspace_photo.mix.pyramid import (MIN_LEVEL_SIZE, Pyramid, _reduce, downsample, level_for,
                                         level_shapes)
from tests.helpers import HALF_REL


@pytest.mark.parametrize("shape", [(8, 6, 3), (7, 5, 3), (1, 1, 3), (9, 1, 2), (2, 11, 1)])
@pytest.mark.parametrize("dtype", [np.float32, np.float16])
def test_kernel_is_the_reference_filter_bit_for_bit(rng, shape, dtype):
    img = (rng.random(shape) * 4 - 1).astype(dtype)
    out, peak = _reduce(img)
    np.testing.assert_array_equal(out, downsample(img))
    assert peak == np.max(np.abs(img.astype(np.float32)))


def test_downsample_means_blocks_and_replicates_edges():
    img = np.arange(5 * 3, dtype=np.float32).reshape(5, 3, 1)
    out = downsample(img)[:, :, 0]
    assert out.shape == (3, 2)
    assert out[0, 0] == np.mean(img[0:2, 0:2])
    assert out[0, 1] == np.mean(img[0:2, 2])          # last column: its own two pixels
    assert out[2, 1] == img[4, 2, 0]                   # corner of an odd image: itself


def test_level_shapes_and_choice():
    shapes = level_shapes(4000, 6000)
    assert shapes[0] == (4000, 6000) and shapes[1] == (2000, 3000)
    assert max(shapes[-1]) <= MIN_LEVEL_SIZE < max(shapes[-2])
    assert level_shapes(48, 64) == [(48, 64)]
    n = len(shapes)
    assert level_for(6000, 1500, n) == 2               # 4 image px per screen px
    assert level_for(6000, 1499, n) == 2
    assert level_for(6000, 1501, n) == 1               # never fewer pixels than the screen
    assert level_for(500, 1500, n) == 0                # zoomed in past 1:1
    assert level_for(6000, 1, n) == n - 1


@pytest.mark.slow
def test_mixed_level_equals_reduced_full_relight(rng):
    """Light adds linearly and the box mean is linear: Σ W B^(k) = reduce^k(Σ W B), to the
    half rounding of the level (2⁻¹¹ relative for non-negative weights and bases)."""
    imgs = rng.random((6, 203, 150, 3)).astype(np.float16)
    sp = RenderingSpace(imgs, [f"l{i}" for i in range(6)])
    pyr = Pyramid(sp.images)
    w = {"l0": 2.0, "l1": [0.5, 1.0, 2.0], "l2": {"kelvin": 3200, "intensity": 1.5},
         "l3": 0.0, "l4": {"matrix": [[0.9, 0.1, 0], [0, 1, 0], [0.05, 0, 0.95]]}}
    from rendspace_photo.relight import resolve_for, weighted_sum

    W = resolve_for(sp, w)
    ref = relight(sp, w)
    for k in range(pyr.n_levels):
        mixed = weighted_sum(*pyr.region(k)[:1], W)
        rel = np.abs(mixed - ref) / np.abs(ref)
        assert rel.max() <= HALF_REL * 1.05 + 1e-6, (k, rel.max())
        ref = downsample(ref)


def test_regions_are_the_level_cropped_and_cached(rng):
    imgs = rng.random((3, 130, 70, 3)).astype(np.float32)
    pyr = Pyramid(imgs)
    block, act = pyr.region(1, [5, 7, 20, 30])
    np.testing.assert_array_equal(block, pyr.levels[1][:, 7:37, 5:25])
    assert block.flags.c_contiguous and act.shape[0] == 3
    assert pyr.region(1, [5, 7, 20, 30])[0] is block
    full, _ = pyr.region(0)
    assert full is imgs
    np.testing.assert_array_equal(pyr.light_max, np.abs(imgs).reshape(3, -1).max(axis=1))
    small = Pyramid(-imgs[:, :40, :30])                  # one level: no reduction
    assert small.n_levels == 1
    np.testing.assert_array_equal(small.light_max, imgs[:, :40, :30].reshape(3, -1).max(axis=1))


def test_region_cache_is_bounded_in_bytes(rng, monkeypatch):
    from rendspace_photo.mix import pyramid as pm

    pyr = Pyramid(rng.random((2, 200, 200, 3)).astype(np.float16))
    one = 2 * 50 * 50 * 3 * 2                          # bytes of one 50×50 region copy
    monkeypatch.setattr(pm, "REGION_CACHE_BYTES", 2 * one)
    for i in range(4):
        pyr.region(0, [i, 0, 50, 50])
    assert len(pyr._regions) == 3                        # the newest and two more, by bytes
    assert [k[1] for k in pyr._order] == [1, 2, 3]
    pyr.region(0)                  # the whole level: itself, no copy, but still the byte bound
    assert [k[1] for k in pyr._order] == [2, 3, 0] and pyr._regions[pyr._order[-1]][0] is \
        pyr.levels[0]


@pytest.mark.parametrize("level,region,needle", [
    (-1, None, "level"), (9, None, "level"), (True, None, "level"), (1.0, None, "level"),
    (0, [0, 0, 0, 5], "outside"), (0, [60, 0, 20, 5], "outside"), (0, [0, 0, 5], "region"),
    (0, [0, 0, 5.5, 5], "region"), (0, "0,0,5,5", "region"),
])
def test_bad_regions_are_refused(rng, level, region, needle):
    from rendspace_photo.errors import InputError

    pyr = Pyramid(rng.random((1, 40, 70, 3)).astype(np.float32))
    with pytest.raises(InputError, match=needle):
        pyr.region(level, region)
