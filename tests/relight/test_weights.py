"""Module weights: every form, the CLI grammar, colour conversions and validation."""
import numpy as np
import pytest

from rendspace_photo.errors import WeightError
from rendspace_photo.relight.weights import (illuminant_xy, kelvin_xy, parse_value,
                                             resolve_weights, weight_matrix)

NAMES = ("key", "fill", "rim")


def wm(spec, C=3, cs="linear-srgb"):
    return weight_matrix(spec, n_bands=C, colour_space=cs, name="x")


@pytest.mark.parametrize("text,expected", [
    ("1.5", 1.5), ("-0.25", -0.25), ("2e-3", 2e-3),
    ("0.5,0.4,0.3", {"rgb": [0.5, 0.4, 0.3]}),
    ("3200K", {"kelvin": 3200.0}), ("3200k", {"kelvin": 3200.0}),
    ("+1ev", {"ev": 1.0}), ("-0.5EV", {"ev": -0.5}),
    ("3200K*2", {"kelvin": 3200.0, "intensity": 2.0}),
    ("0.5,0.4,0.3*-1ev", {"rgb": [0.5, 0.4, 0.3], "ev": -1.0}),
    ("D65", {"illuminant": "D65"}),
])
def test_parse_value(text, expected):
    assert parse_value(text) == expected


@pytest.mark.parametrize("text", ["", "abc,", "1..2", "3200KK", "1,2,x", "*2", "3200K*D65",
                                  "notanilluminant", "1ev2"])
def test_parse_value_rejects(text):
    with pytest.raises(WeightError):
        parse_value(text)


def test_forms_expand_to_matrices():
    np.testing.assert_array_equal(wm(2.0), 2 * np.eye(3))
    np.testing.assert_array_equal(wm([1, 2, 3]), np.diag([1.0, 2, 3]))
    m = [[1, 0.1, 0], [0, 1, 0], [0.2, 0, 1]]
    np.testing.assert_array_equal(wm({"matrix": m}), np.array(m))
    np.testing.assert_allclose(wm({"scale": 3, "ev": 1, "intensity": 0.5}), 3 * np.eye(3))
    np.testing.assert_allclose(wm({"rgb": [1, 2, 3], "ev": -1}), np.diag([0.5, 1, 1.5]))
    assert wm({"matrix": [[1] * 31] * 3}, C=31).shape == (3, 31)


def test_kelvin_and_illuminant_colours():
    Yw = np.array([0.2126, 0.7152, 0.0722])
    d65 = np.diag(wm({"illuminant": "D65"}))
    np.testing.assert_allclose(d65, 1.0, atol=2e-3)          # sRGB white is D65
    warm = np.diag(wm({"kelvin": 3200}))
    assert warm[0] > warm[1] > warm[2] > 0
    np.testing.assert_allclose(Yw @ warm, 1.0, rtol=1e-3)    # unit luminance
    np.testing.assert_allclose(Yw @ np.diag(wm({"kelvin": 3200, "intensity": 2})), 2.0, rtol=1e-3)
    cool = np.diag(wm({"kelvin": 12000}))
    assert cool[2] > cool[0]
    np.testing.assert_allclose(illuminant_xy("a"), [0.44758, 0.40745], atol=1e-5)
    np.testing.assert_allclose(kelvin_xy(2856), [0.44758, 0.40745], atol=2e-3)  # A ≈ 2856 K
    # ACEScg has other primaries: the same colour, other numbers
    assert not np.allclose(np.diag(wm({"kelvin": 3200}, cs="acescg")), warm)


@pytest.mark.parametrize("spec", [
    float("nan"), float("inf"), "1.0", True, [1, 2], [1, 2, "x"], {"kelvin": 500},
    {"kelvin": 3200, "rgb": [1, 1, 1]}, {"colour": 1}, {"matrix": [[1, 2], [3]]},
    {"matrix": [[1, 2]]}, {"ev": 100}, {"illuminant": "Z9"}, {"matrix": []},
])
def test_bad_weights(spec):
    with pytest.raises(WeightError):
        wm(spec)


def test_kelvin_needs_rgb_space():
    with pytest.raises(WeightError):
        wm({"kelvin": 3200}, C=31, cs="spectral")
    with pytest.raises(WeightError, match="primaries"):
        wm({"kelvin": 3200}, cs="camera")


def test_resolve_defaults_only_exposure():
    W = resolve_weights({"fill": 0.5}, NAMES, n_bands=3, colour_space="linear-srgb")
    np.testing.assert_array_equal(W[:, 0, 0], [1, 0.5, 1])     # unmentioned lights keep 1
    W = resolve_weights({"fill": 0.5}, NAMES, n_bands=3, colour_space="linear-srgb",
                        only=["fill", "rim"], exposure=1)
    np.testing.assert_array_equal(W[:, 0, 0], [0, 1, 2])
    with pytest.raises(WeightError, match="did you mean 'fill'"):
        resolve_weights({"fil": 1}, NAMES, n_bands=3, colour_space="linear-srgb")
    with pytest.raises(WeightError):
        resolve_weights({"key": 1}, NAMES, n_bands=3, colour_space="linear-srgb", only=["rim"])
    with pytest.raises(WeightError):
        resolve_weights({}, NAMES, n_bands=3, colour_space="linear-srgb", only=["rim", "rim"])
    with pytest.raises(WeightError):
        resolve_weights({}, NAMES, n_bands=3, colour_space="linear-srgb", exposure=float("nan"))


def test_resolve_output_matrix_and_band_mismatch():
    om = np.random.default_rng(0).random((3, 5))
    W = resolve_weights({"key": 2.0}, NAMES, n_bands=5, colour_space="spectral", output_matrix=om)
    np.testing.assert_allclose(W[0], 2 * om)
    with pytest.raises(WeightError, match="output bands"):
        resolve_weights({"key": {"matrix": np.ones((3, 5)).tolist()}}, NAMES, n_bands=5,
                        colour_space="spectral")
