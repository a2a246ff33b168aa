"""The frame spool: in memory or on an unlinked scratch file, the same rows back."""
from __future__ import annotations

import numpy as np
import pytest

from rendspace_photo.ingest.spool import FrameSpool


@pytest.mark.parametrize("on_file", [False, True])
def test_frames_come_back_by_rows_and_blocks(tmp_path, rng, on_file):
    frames = [rng.random((7, 5, 3), dtype=np.float32) for _ in range(4)]
    with FrameSpool(4, (7, 5, 3), directory=tmp_path if on_file else None) as sp:
        assert sp.in_memory is not on_file
        for i, f in enumerate(frames):
            sp.put(i, f)
        assert list(tmp_path.iterdir()) == []     # the scratch file has no name
        np.testing.assert_array_equal(sp.block(2, 6), np.stack(frames)[:, 2:6])
        np.testing.assert_array_equal(sp.rows(3, 0, 1), frames[3][:1])
        sp.put(1, frames[0])                      # a resampled frame replaces its slot
        np.testing.assert_array_equal(sp.get(1), frames[0])
        np.testing.assert_array_equal(sp.get(2), frames[2])
        with pytest.raises(ValueError, match="spool of"):
            sp.put(0, frames[0][:6])
    assert list(tmp_path.iterdir()) == []


def test_a_spool_on_file_has_no_stack(tmp_path):
    with FrameSpool(1, (2, 2, 3), directory=tmp_path) as sp, pytest.raises(ValueError):
        sp.stack
