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


@pytest.mark.parametrize("rows", [1, 16])
def test_light_stats_sum_the_gram_in_the_same_pass(spaces, rows):
    """``gram=True``: the lights' Gram from the statistics' chunks, the same in memory and
    lazily, equal to :func:`gram_matrix` to float64 rounding; the statistics unchanged."""
    from rendspace_photo.gram import gram_matrix

    mem, lazy = spaces
    sa, sb = light_stats(mem.basis, gram=True), light_stats(lazy.basis, rows=rows, gram=True)
    np.testing.assert_array_equal(sa["gram"], sb["gram"])
    np.testing.assert_allclose(sa["gram"], gram_matrix(mem.basis), rtol=1e-12)
    plain = light_stats(mem.basis)
    assert "gram" not in plain
    for k in ("max", "sum", "energy"):
        np.testing.assert_array_equal(sa[k], plain[k])


def test_info_of_a_space_without_a_gram_reads_it_once(tmp_path, monkeypatch):
    """``space_report`` of a file that stores no Gram: the statistics and the Gram in one
    streamed pass (before: two reads of every row), the same report as in memory."""
    from rendspace_photo.analysis import space_report
    from rendspace_photo.io import lazy as lazy_mod
    from rendspace_photo.io.store import header
    from rendspace_photo.io.writer import SpaceWriter

    rng = np.random.default_rng(8)
    B = rng.random((4, 40, 30, 3)).astype(np.float16)
    p = tmp_path / "nogram.exr"
    meta = header(RenderingSpace(np.zeros((4, 1, 1, 3), np.float32), list("abcd")), "half")
    with SpaceWriter(p, meta=meta, shape=B.shape, gram=False) as w:
        w.write(B)
    reads = []
    real = lazy_mod.LazyBasis.read_rows

    def counted(self, y0, y1, *a, **k):
        reads.append(y1 - y0)
        return real(self, y0, y1, *a, **k)


    sp = load_space(p)
    assert sp.derived.get("gram_stored") is None
    monkeypatch.setattr(lazy_mod.LazyBasis, "read_rows", counted)
    rep = space_report(sp)
    assert sum(reads) == 40                        # every row once
    ref = space_report(RenderingSpace(B, list("abcd")))
    assert rep["rank"] == ref["rank"] == 4
    np.testing.assert_allclose(rep["condition"], ref["condition"], rtol=1e-9)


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
