"""Sky subdivisions and daylight-coefficient weights (no rendering: see test_dome.py for that)."""
import numpy as np
import pytest

from rendspace_photo import LightInfo, RenderingSpace
from rendspace_photo.daylight.coefficients import (coefficient_weights, patch_lights,
                                                   relight_sky, sky_patch_weights)
from rendspace_photo.daylight.patches import (MAX_MF, TREGENZA_ROW_PATCHES, get_subdivision,
                                              patch_index)
from rendspace_photo.daylight.sky import SKY_NAMES, get_sky
from rendspace_photo.errors import InputError

EXACT = 1e-12          # closed-form geometry (solid angles, unit vectors) in float64
QUADRATURE = 1e-12     # a rule that is exact for the integrand (polynomial in sin(alt))
CONVERGED = 1e-4       # default quadrature against a 6× finer one, relative to the largest weight
PUBLISHED = 5e-5       # Tregenza's solid angles as printed (4 decimals)
KERNEL = 145 * 2.0 ** -24  # float32 sum of 145 images vs float64, relative to the image max

SUBDIVISIONS = ["tregenza", "reinhart:2", "reinhart:3", "reinhart:4", "reinhart:6"]


def _inside(sub, u, patches=None):
    """Boolean (n, P): direction n inside the bounds of patch p (or (n,): of ``patches[n]``)."""
    alt = np.arcsin(np.clip(u[:, 2], 0, 1))[:, None]
    az = np.arctan2(u[:, 0], u[:, 1])[:, None]
    b = sub.bounds if patches is None else sub.bounds[patches][:, None, :]
    a0, a1, z0, z1 = np.moveaxis(b, -1, 0)
    cap = a1 >= np.pi / 2 - 1e-15
    in_alt = (alt >= a0) & ((alt < a1) | cap)
    out = in_alt & (((az - z0) % (2 * np.pi) < z1 - z0) | cap)
    return out if patches is None else out[:, 0]


# --- patches ----------------------------------------------------------------------------------
@pytest.mark.parametrize("name", SUBDIVISIONS)
def test_solid_angles_sum_to_2pi_and_counts(name):
    sub = get_subdivision(name)
    assert sub.n_patches == 144 * sub.mf ** 2 + 1
    assert abs(sub.solid_angles.sum() - 2 * np.pi) < EXACT * 2 * np.pi * sub.n_patches
    assert np.all(sub.solid_angles > 0)
    np.testing.assert_allclose(np.linalg.norm(sub.directions, axis=1), 1.0, atol=EXACT)
    assert np.all(sub.directions[:, 2] > 0)
    # every centre lies in its own patch, and the lookup finds it
    assert np.all(_inside(sub, sub.directions, np.arange(sub.n_patches)))
    np.testing.assert_array_equal(patch_index(sub.directions, sub), np.arange(sub.n_patches))


def test_tregenza_is_radiance_mf1():
    t = get_subdivision("tregenza")
    assert get_subdivision("reinhart:1") is t and get_subdivision(" Tregenza ") is t
    assert tuple(t.row_count) == TREGENZA_ROW_PATCHES + (1,)
    np.testing.assert_allclose(np.degrees(t.row_alt), [0, 12, 24, 36, 48, 60, 72, 84, 90],
                               atol=1e-12)
    # Tregenza (1987), solid angle per band [sr], horizon band first, the zenith cap last
    published = [0.0435, 0.0416, 0.0474, 0.0407, 0.0429, 0.0445, 0.0455, 0.0344]
    per_row = t.solid_angles[t.row_start[:-1]]
    np.testing.assert_allclose(per_row, published, atol=PUBLISHED)
    # patch 0 faces north, the next one lies towards the east; the cap is the zenith
    np.testing.assert_allclose(t.directions[0], [0, np.cos(np.radians(6)), np.sin(np.radians(6))],
                               atol=EXACT)
    assert t.directions[1, 0] > 0
    np.testing.assert_allclose(t.directions[-1], [0, 0, 1], atol=EXACT)
    assert get_subdivision("reinhart:2").n_patches == 577
    assert len(t.patch_names()) == 145 and t.patch_names()[0] == "patch000"


@pytest.mark.parametrize("name", SUBDIVISIONS)
def test_patch_lookup_of_random_directions(rng, name):
    sub = get_subdivision(name)
    u = rng.normal(size=(3000, 3))
    u[:, 2] = np.abs(u[:, 2])
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    idx = patch_index(u, sub)
    inside = _inside(sub, u)
    assert np.all(inside.sum(axis=1) == 1)              # the patches tile the hemisphere
    np.testing.assert_array_equal(idx, inside.argmax(axis=1))
    assert patch_index(u.reshape(30, 100, 3), sub).shape == (30, 100)


def test_patch_lookup_examples():
    t = get_subdivision("tregenza")
    el = np.radians(3.0)
    east_north_east = [np.sin(np.radians(45)) * np.cos(el), np.cos(np.radians(45)) * np.cos(el),
                       np.sin(el)]
    assert patch_index(east_north_east, t) == 4          # 45° lies in 42°–54°, centre 48°
    assert patch_index([0, 0, 1], t) == 144
    assert patch_index([0, 1, 0], t) == 0                # on the horizon: the lowest row
    assert patch_index([0, -1, 0.05], t) == 15            # due south, column 15 of 30


@pytest.mark.parametrize("bad", ["nope", "reinhart:0", f"reinhart:{MAX_MF + 1}", "reinhart:x",
                                 "reinhart:", 3])
def test_unknown_subdivision(bad):
    with pytest.raises(InputError, match="valid: tregenza, reinhart:N"):
        get_subdivision(bad)


@pytest.mark.parametrize("bad", [[0, 0, -1], [0.2, 0.3, -0.01], [np.nan, 0, 1], [0, 0, 0],
                                 [1, 2], [[0, 0, 1], [0, 1, -0.5]]])
def test_patch_index_bad_input(bad):
    with pytest.raises(InputError):
        patch_index(bad)


# --- weights ----------------------------------------------------------------------------------
class _Uniform:
    name = "uniform"
    sun_dependent = False

    def radiance(self, u, s):
        return np.where(np.asarray(u)[..., 2] > 0, 1.0, 0.0)


class _Blend:
    """(1 − b) · A + b · B: a partly cloudy sky, any object with radiance(u, s) will do."""
    name = "blend"

    def __init__(self, a, b, frac):
        self.a, self.b, self.frac = a, b, frac

    def radiance(self, u, s):
        return (1 - self.frac) * self.a.radiance(u, s) + self.frac * self.b.radiance(u, s)


@pytest.mark.parametrize("name", ["tregenza", "reinhart:2"])
def test_weights_exact_for_uniform_and_overcast(name):
    sub = get_subdivision(name)
    np.testing.assert_allclose(sky_patch_weights(_Uniform(), None, subdivision=name), 1.0,
                               rtol=QUADRATURE)
    # paper eq. 5: (1 + 2 sin alt)/3 is linear in sin(alt), its patch mean (1 + z0 + z1)/3
    z0, z1 = np.sin(sub.bounds[:, 0]), np.sin(sub.bounds[:, 1])
    for sun in (None, [0.3, -0.2, 0.5]):
        w = sky_patch_weights("overcast", sun, subdivision=name, nodes=2)
        np.testing.assert_allclose(w, (1 + z0 + z1) / 3, rtol=QUADRATURE)


@pytest.mark.parametrize("sky", SKY_NAMES)
def test_weights_converge_for_every_sky(sky):
    s = np.array([0.35, -0.55, 0.6])
    w = sky_patch_weights(sky, s)
    fine = sky_patch_weights(sky, s, nodes=48)
    assert np.all(w >= 0)
    assert np.max(np.abs(w - fine)) < CONVERGED * fine.max()
    # the sun's patch is the brightest for skies with a circumsolar peak
    if get_sky(sky).c >= 10:
        assert int(np.argmax(w)) == int(patch_index(s))


def test_weights_vectorised_over_suns_and_linear_in_the_sky(rng):
    suns = rng.normal(size=(5, 3))
    suns[:, 2] = np.abs(suns[:, 2]) + 0.1
    W = sky_patch_weights("clear", suns)
    assert W.shape == (5, 145)
    for t in range(5):
        np.testing.assert_allclose(W[t], sky_patch_weights("clear", suns[t]), rtol=QUADRATURE)
    blend = _Blend(get_sky("overcast"), get_sky("clear"), 0.3)
    np.testing.assert_allclose(
        sky_patch_weights(blend, suns[0]),
        0.7 * sky_patch_weights("overcast", suns[0]) + 0.3 * sky_patch_weights("clear", suns[0]),
        rtol=QUADRATURE)


def test_direct_sun_goes_into_its_patch():
    s = np.array([-0.4, 0.2, 0.5])
    sub = get_subdivision("tregenza")
    i = int(patch_index(s, sub))
    d = sky_patch_weights("clear", s, sun_irradiance=7.5) - sky_patch_weights("clear", s)
    expected = np.zeros(145)
    expected[i] = 7.5 / sub.solid_angles[i]
    np.testing.assert_allclose(d, expected, atol=1e-12)


@pytest.mark.parametrize("kwargs, match", [
    ({"sun_direction": [0, 0.5, -0.1]}, "below the horizon"),
    ({"sun_direction": [0, 0, 0]}, "non-zero"),
    ({"sun_direction": [np.nan, 0, 1]}, "finite"),
    ({"sun_direction": [1, 2]}, "shape"),
    ({"sun_direction": None}, "depends on the sun"),
    ({"subdivision": "tregenza:2"}, "valid"),
    ({"nodes": 0}, "nodes"),
    ({"nodes": 2.5}, "nodes"),
    ({"sun_irradiance": -1.0}, "sun_irradiance"),
    ({"sun_irradiance": np.inf}, "sun_irradiance"),
    ({"sky": "cie:16"}, "unknown sky"),
    ({"sky": object()}, "radiance"),
])
def test_weights_bad_input(kwargs, match):
    args = {"sky": "clear", "sun_direction": [0.1, 0.2, 0.9]} | kwargs
    with pytest.raises(InputError, match=match):
        sky_patch_weights(args.pop("sky"), args.pop("sun_direction"), **args)


# --- spaces of patch images -------------------------------------------------------------------
def _patch_space(rng, *, extra_light=False, lights=None):
    names, infos = patch_lights("tregenza")
    names = list(names)
    infos = list(infos if lights is None else lights)
    imgs = rng.uniform(0, 1, (len(names), 6, 5, 3)).astype(np.float32)
    if extra_light:
        names.append("lamp")
        infos.append(LightInfo(kind="light"))
        imgs = np.concatenate([imgs, np.full((1, 6, 5, 3), 9.0, np.float32)])
    return RenderingSpace(imgs, names, lights=infos), imgs


def test_relight_sky_is_the_weighted_sum_without_other_lights(rng):
    space, imgs = _patch_space(rng, extra_light=True)
    s = [0.2, -0.6, 0.7]
    w = sky_patch_weights("cie:9", s)
    ref = np.tensordot(w, imgs[:145].astype(np.float64), axes=1)
    out = relight_sky(space, "cie:9", s)
    assert out.dtype == np.float32 and out.shape == (6, 5, 3)
    assert np.max(np.abs(out - ref)) < KERNEL * np.abs(ref).max()
    cw = coefficient_weights(space, "cie:9", s)
    assert "lamp" not in cw and len(cw) == 145
    md = space.lights[3].extra
    assert md["patch"] == 3 and md["subdivision"] == "tregenza"
    assert abs(md["solid_angle"] - get_subdivision("tregenza").solid_angles[3]) < EXACT


def test_patch_space_errors(rng):
    names, infos = patch_lights("tregenza")
    broken = list(infos)
    broken[7] = LightInfo(kind="light", extra={"patch": 6, "subdivision": "tregenza"})
    with pytest.raises(InputError, match="both patch 6"):
        coefficient_weights(_patch_space(rng, lights=broken)[0], "clear", [0, 0, 1])
    broken = list(infos)
    broken[7] = LightInfo(kind="light")
    with pytest.raises(InputError, match="1 of the 145 tregenza patches have no image"):
        coefficient_weights(_patch_space(rng, lights=broken)[0], "clear", [0, 0, 1])
    broken = list(infos)
    broken[7] = LightInfo(kind="light", extra={"patch": 7, "subdivision": "reinhart:2"})
    with pytest.raises(InputError, match="mixes sky subdivisions"):
        coefficient_weights(_patch_space(rng, lights=broken)[0], "clear", [0, 0, 1])
    broken = list(infos)
    broken[7] = LightInfo(kind="light", extra={"patch": 145, "subdivision": "tregenza"})
    with pytest.raises(InputError, match="not a patch of tregenza"):
        coefficient_weights(_patch_space(rng, lights=broken)[0], "clear", [0, 0, 1])
    plain = RenderingSpace(rng.uniform(0, 1, (2, 4, 4, 3)).astype(np.float32), ["a", "b"])
    with pytest.raises(InputError, match="no sky-patch lights"):
        relight_sky(plain, "clear", [0, 0, 1])
    space, _ = _patch_space(rng)
    with pytest.raises(InputError, match="one sun direction"):
        coefficient_weights(space, "clear", [[0, 0, 1], [0, 1, 1]])
