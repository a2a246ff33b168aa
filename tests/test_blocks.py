"""Row blocks and value chunks: the same values and chunk sequence in memory and lazily."""
from __future__ import annotations

import numpy as np
import pytest

from rendspace_photo import RenderingSpace, load_space
from rendspace_photo.blocks import block_rows, light_stats, row_blocks, value_chunks
from rendspace_photo.relight.kernel import tile_layout
from rendspace_photo.io.store import save_space


@pytest.fixture
def spaces(tmp_path):
    rng = np.random.default_rng(3)
    B = rng.random((5, 37, 41, 3)).astype(np.float32)
    p = tmp_path / "s.exr"
    save_space(RenderingSpace(B, list("abcde")), p, storage="float")
    return load_space(p, lazy=False), load_space(p)


def test_row_blocks_cover_the_image_as_stored(spaces):
    mem, lazy = spaces
    for rows in (1, 5, 37, 100):
        got = np.concatenate([b for _, _, b in row_blocks(lazy.basis, rows)], axis=1)
        np.testing.assert_array_equal(got, mem.images)
    sub = np.concatenate([b for _, _, b in row_blocks(lazy.basis, 8, lights=[3, 0])], axis=1)
    np.testing.assert_array_equal(sub, mem.images[[3, 0]])


@pytest.mark.parametrize("rows", [1, 3, 16])
def test_value_chunks_do_not_depend_on_the_blocks(spaces, rows):
    mem, lazy = spaces
    a = list(value_chunks(mem.basis, 1000))
    b = list(value_chunks(lazy.basis, 1000, rows=rows))
    assert [x.shape for x in a] == [x.shape for x in b]
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    sa, sb = light_stats(mem.basis), light_stats(lazy.basis, rows=rows)
    for k in ("max", "sum", "energy"):
        np.testing.assert_array_equal(sa[k], sb[k])
    flat = mem.images.reshape(5, -1, 3).astype(np.float64)
    np.testing.assert_allclose(sa["energy"], (flat ** 2).sum(axis=1), rtol=1e-12)


def test_block_rows_align_to_kernel_tiles(spaces):
    _, lazy = spaces
    tile, _ = tile_layout(3, 1)
    rows, aligned = block_rows(lazy.basis, 10 ** 9, align_values=tile)
    assert (rows, aligned) == (37, True)            # one block: the whole image
    # a lazy read's budget holds the decoder's chunk first, then the block's rows
    over = lazy.basis.read_overhead()
    rows, aligned = block_rows(lazy.basis, over + lazy.basis.row_bytes() * 3, align_values=tile)
    assert rows == 3 and not aligned                 # too small for a tile: unaligned rows
    rows, aligned = block_rows(lazy.basis, over + lazy.basis.row_bytes() * 35,
                               align_values=10 ** 6)
    assert rows == 32 and not aligned                # unaligned: whole PIZ chunks of 32 rows
    assert block_rows(lazy.basis, over, align_values=tile)[0] == 1   # the least: one row
    shape = (2, 5000, 64, 3)                         # 2048 px tiles = 32 rows of 64 px
    fake = np.zeros(shape, np.float16)
    rows, aligned = block_rows(fake, 2 * 64 * 3 * 2 * 100, align_values=tile)
    assert aligned and rows % 32 == 0 and rows * 64 * 3 % tile == 0 and rows <= 100
