"""The public API of the package: names exported at the top level and the relight entry point."""
from __future__ import annotations

import numpy as np
import pytest

import rendspace_photo


def test_all_is_pinned():
    assert sorted(rendspace_photo.__all__) == sorted([
        "RenderingSpace", "LightInfo", "load_space", "save_space", "relight", "RendspaceError",
        "InputError", "__version__"])
    for name in rendspace_photo.__all__:
        assert hasattr(rendspace_photo, name), name


def test_version():
    from importlib.metadata import version

    assert isinstance(rendspace_photo.__version__, str)
    assert rendspace_photo.__version__ == version("rendspace_photo")


def test_error_hierarchy():
    from rendspace_photo import errors

    assert issubclass(rendspace_photo.InputError, rendspace_photo.RendspaceError)
    assert issubclass(rendspace_photo.InputError, ValueError)
    for name in errors.__all__:
        cls = getattr(errors, name)
        if name in ("param", "render", "warn", "collect_warnings"):   # functions, not classes
            continue
        if name == "RendspaceWarning":  # the one warning category, not an error
            assert (issubclass(cls, UserWarning)
                    and not issubclass(cls, rendspace_photo.RendspaceError))
            continue
        assert issubclass(cls, rendspace_photo.RendspaceError)
    assert rendspace_photo.InputError is errors.InputError


@pytest.mark.parametrize("dtype", [np.float32, np.float16])
def test_relight_returns_float32_image(rng, dtype):
    imgs = rng.uniform(0.1, 1, (3, 8, 12, 3)).astype(dtype)
    space = rendspace_photo.RenderingSpace(imgs, ["key", "fill", "amb"])
    out = rendspace_photo.relight(space, {"key": 0.5, "fill": [1, 2, 3]})
    assert isinstance(out, np.ndarray)
    assert out.shape == (8, 12, 3) and out.dtype == np.float32
    ref = (0.5 * imgs[0].astype(np.float64) + imgs[1] * np.array([1.0, 2, 3]) + imgs[2])
    np.testing.assert_allclose(out, ref, rtol=1e-5)


def test_relight_defaults_to_as_shot(rng):
    imgs = rng.uniform(0.1, 1, (2, 8, 12, 5)).astype(np.float32)
    space = rendspace_photo.RenderingSpace(imgs, ["a", "b"])
    out = rendspace_photo.relight(space)
    assert out.shape == (8, 12, 5) and out.dtype == np.float32
    np.testing.assert_allclose(out, imgs.astype(np.float64).sum(axis=0), rtol=1e-5)


def test_relight_unknown_light_is_input_error(rng):
    space = rendspace_photo.RenderingSpace(
        rng.uniform(0, 1, (1, 4, 4, 3)).astype(np.float32), ["key"])
    with pytest.raises(rendspace_photo.InputError, match="unknown light 'nope'"):
        rendspace_photo.relight(space, {"nope": 1})


def test_save_load_round_trip_through_top_level(tmp_path, rng):
    imgs = rng.uniform(0, 1, (2, 4, 6, 3)).astype(np.float32)
    space = rendspace_photo.RenderingSpace(
        imgs, ["b", "a"], lights=[rendspace_photo.LightInfo(kind="ambient"),
                                  rendspace_photo.LightInfo()])
    rendspace_photo.save_space(space, tmp_path / "s.exr", storage="float")
    back = rendspace_photo.load_space(tmp_path / "s.exr")
    assert back.names == ("b", "a") and back.kinds == ("ambient", "light")
    np.testing.assert_array_equal(back.images, imgs)


def test_relight_is_the_subpackage_and_calling_it_relights(rng):
    """``rendspace_photo.relight`` never hides the subpackage: it is the subpackage, callable."""
    import importlib

    import rendspace_photo.relight.kernel as kernel
    from rendspace_photo import relight

    sub = importlib.import_module("rendspace_photo.relight")
    assert relight is sub and rendspace_photo.relight is sub
    assert relight.kernel is kernel and relight.weighted_sum is kernel.weighted_sum
    space = rendspace_photo.RenderingSpace(rng.uniform(0, 1, (2, 4, 6, 3)).astype(np.float32),
                                           ["a", "b"])
    np.testing.assert_array_equal(relight(space, {"a": 2.0}), sub.relight(space, {"a": 2.0}))
    with pytest.raises(rendspace_photo.InputError, match="unknown light"):
        relight(space, {"c": 1.0})
