"""The one direction check (rendspace_photo.directions)."""
import numpy as np
import pytest

from rendspace_photo.directions import unit_vectors
from rendspace_photo.errors import InputError


@pytest.mark.parametrize("bad, needle", [
    ([0, 0, 0], "zero vector"), ([np.nan, 0, 1], "finite"), ([np.inf, 0, 1], "finite"),
    ([1, 0], "shape (2,)"), ([[1, 0, 0], [0, 0, 0]], "zero vector"), (5.0, "shape ()"),
    (np.zeros((0, 3)), "shape (0, 3)"),
])
def test_bad_directions_are_refused(bad, needle):
    with pytest.raises(InputError, match="finite non-zero 3-vector") as info:
        unit_vectors(bad)
    assert needle in str(info.value)


def test_single_refuses_a_stack():
    with pytest.raises(InputError, match=r"shape \(1, 3\)"):
        unit_vectors([[0, 0, 1]], single=True)


@pytest.mark.parametrize("d", [[1e-320, 0, 0], [1e300, 1e300, 0], [3, 4, 12], [-2e-200, 1e-200, 0]])
def test_extreme_magnitudes_normalise_without_overflow(d):
    u = unit_vectors(d)
    ref = np.asarray(d, float) / np.max(np.abs(d))
    np.testing.assert_allclose(u, ref / np.linalg.norm(ref), rtol=0, atol=2e-16)
    assert abs(np.linalg.norm(u) - 1) < 4e-16


def test_unit_vectors_are_kept_bit_for_bit_and_stacks_keep_their_shape():
    rng = np.random.default_rng(3)
    v = rng.normal(size=(4, 5, 3))
    v /= np.linalg.norm(v, axis=-1, keepdims=True)
    u = unit_vectors(v)
    assert u.shape == v.shape and np.array_equal(u, v)
    w = unit_vectors(2.5 * v)
    np.testing.assert_allclose(w, v, rtol=0, atol=4e-16)
