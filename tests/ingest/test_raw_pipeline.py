"""RAW ingest against synthetic DNGs with known radiance: decode, exposure, relighting, ambient."""
from __future__ import annotations

from datetime import datetime, timedelta, timezone

import numpy as np
import pytest

from rendspace_photo.errors import InputError
from rendspace_photo.ingest import ingest, load_manifest, plan_from_args
from rendspace_photo.ingest.raw import decode_raw, raw_white_balance
from rendspace_photo._fixtures.dng import CameraModel, write_dng

#: Noise-free decode vs truth (16-bit rounding of LibRaw's output, demosaicing of smooth areas).
RTOL_DECODE = 2e-3
#: Exposure normalisation: median signed relative difference on well-exposed pixels (issue: 1%).
RTOL_EXPOSURE = 0.01
#: Relit ingested space vs the ground-truth render: relative RMS on well-exposed pixels, set by
#: the simulated shot noise (20 000 e⁻ full well ⇒ ≈ 1–3 % per pixel at these levels).
RTOL_NOISY_RMS = 0.06


@pytest.fixture(scope="module")
def scene():
    """The room at 128×96, scaled so the brightest light reaches half of full scale at 1/60 f/8."""
    from rendspace_photo._fixtures import render_room

    room = render_room(width=128, height=96)
    k = 0.5 / float(room.images.max())
    return room.images * k, room.all_on * k, room.names


def _smooth(truth, lo=0.02):
    """Pixels away from the spot cones' edges, where demosaicing is exact enough to compare."""
    from scipy.ndimage import maximum_filter, minimum_filter

    lum = truth.mean(axis=2)
    flat = maximum_filter(lum, 3) <= 1.1 * minimum_filter(lum, 3)
    return flat & (lum > lo)


def _patches():
    """Four flat colour patches of 24×24 px (interiors compare exactly after demosaicing)."""
    colours = np.array([[0.30, 0.20, 0.10], [0.05, 0.25, 0.40], [0.6, 0.6, 0.6],
                        [0.02, 0.01, 0.03]])
    rad = np.zeros((48, 48, 3))
    for i, c in enumerate(colours):
        y, x = divmod(i, 2)
        rad[24 * y:24 * y + 24, 24 * x:24 * x + 24] = c
    inner = np.zeros((48, 48), bool)
    for y in (0, 24):
        for x in (0, 24):
            inner[y + 4:y + 20, x + 4:x + 20] = True
    return rad, inner


def test_noise_free_dng_decodes_to_the_radiance(tmp_path):
    rad, inner = _patches()
    p = tmp_path / "patches.dng"
    write_dng(p, rad, time=1 / 60, f_number=8, iso=100, noise=False)
    wb = raw_white_balance(p)
    np.testing.assert_allclose(wb, CameraModel().white_balance_raw(), rtol=1e-3)
    f = decode_raw(p, white_balance=wb)
    np.testing.assert_allclose(f.image[inner], rad[inner], rtol=RTOL_DECODE, atol=2e-5)
    assert f.image.dtype == np.float32 and not f.clipped.any()
    assert f.meta["exposure_time"] == pytest.approx(1 / 60) and f.meta["f_number"] == 8


def test_half_size_is_a_quarter_of_the_pixels_at_the_same_scale(tmp_path, scene):
    imgs, _, _ = scene
    p = tmp_path / "key.dng"
    write_dng(p, imgs[0], time=1 / 60, f_number=8, iso=100, noise=False)
    wb = raw_white_balance(p)
    full = decode_raw(p, white_balance=wb).image
    half = decode_raw(p, white_balance=wb, half_size=True).image
    assert half.shape == (full.shape[0] // 2, full.shape[1] // 2, 3)
    binned = full.reshape(half.shape[0], 2, half.shape[1], 2, 3).mean(axis=(1, 3))
    assert abs(half.sum() / binned.sum() - 1) < 0.01


def test_acescg_keeps_a_neutral_neutral_and_matches_colour_science(tmp_path):
    import colour

    rad, inner = _patches()
    p = tmp_path / "patches.dng"
    write_dng(p, rad, time=1 / 60, noise=False)
    img = decode_raw(p, white_balance=raw_white_balance(p), colour_space="acescg").image
    ref = colour.RGB_to_RGB(rad, "sRGB", "ACEScg", chromatic_adaptation_transform="Bradford")
    np.testing.assert_allclose(img[inner], ref[inner], rtol=RTOL_DECODE, atol=2e-5)
    grey = img[24 + 4:24 + 20, 4:20].reshape(-1, 3).mean(axis=0)
    np.testing.assert_allclose(grey, [0.6] * 3, rtol=RTOL_DECODE)


def test_clip_mask_marks_saturated_photosites(tmp_path):
    rad = np.full((32, 32, 3), 0.2)
    rad[8:16, 8:16] = 5.0
    p = tmp_path / "hot.dng"
    info = write_dng(p, rad, time=1 / 60, noise=False)
    f = decode_raw(p, white_balance=raw_white_balance(p))
    assert f.clipped[8:16, 8:16].all() and not f.clipped[20:, 20:].any()
    assert info["clipped"].any()


def test_every_pixel_a_clipped_photosite_reaches_is_masked(tmp_path, rng):
    """AHD spreads one photosite over ±4 px: the mask must cover all it changed."""
    import tifffile

    rad = rng.uniform(0.1, 0.4, (48, 48, 3))
    write_dng(tmp_path / "a.dng", rad, time=1 / 60, noise=False)
    with tifffile.TiffFile(tmp_path / "a.dng") as tf:
        page = tf.pages[0]
        cfa = page.asarray().copy()
        tags = [(t.code, t.dtype, t.count, t.value, True) for t in page.tags.values()
                if t.code >= 271 and t.code not in (273, 277, 278, 279, 284)]
    cfa[24, 25] = CameraModel().white
    tifffile.imwrite(tmp_path / "b.dng", cfa, photometric=32803, extratags=tags)
    wb = raw_white_balance(tmp_path / "a.dng")
    a = decode_raw(tmp_path / "a.dng", white_balance=wb)
    b = decode_raw(tmp_path / "b.dng", white_balance=wb)
    changed = (np.abs(a.image - b.image) / np.maximum(np.abs(a.image), 1e-6)).max(axis=2) > 1e-3
    assert changed.sum() > 9                      # more than a 3×3 neighbourhood
    assert not (changed & ~b.clipped).any()
    assert not a.clipped.any()


def test_a_camera_clipping_below_its_white_level_is_detected(tmp_path):
    """Many bodies saturate a few per cent below the nominal white level."""
    rad = np.full((48, 48, 3), 0.2)
    rad[8:24, 8:24] = 5.0
    cam = CameraModel(saturation=14200)           # WhiteLevel says 15000
    write_dng(tmp_path / "s.dng", rad, time=1 / 60, noise=False, camera=cam)
    f = decode_raw(tmp_path / "s.dng", white_balance=raw_white_balance(tmp_path / "s.dng"))
    assert f.meta["saturation"] == 14200
    assert f.clipped[8:24, 8:24].all() and not f.clipped[32:, 32:].any()


def test_different_shutter_iso_aperture_give_the_same_radiance(tmp_path, scene, rng):
    """Issue 3: within 1% (median relative difference on well-exposed pixels)."""
    imgs, _, _ = scene
    settings = [(1 / 60, 8.0, 100), (1 / 30, 8.0, 50), (1 / 250, 5.6, 400), (1 / 15, 16.0, 100),
                (1 / 125, 4.0, 100)]
    args = []
    for i, (t, n, iso) in enumerate(settings):
        p = tmp_path / f"key{i}.dng"
        write_dng(p, imgs[0] * 0.5, time=t, f_number=n, iso=iso, rng=rng)
        args.append(f"k{i}={p}")
    space, rep = ingest(plan_from_args(args))
    truth = imgs[0] * 0.5
    ok = _smooth(truth, lo=0.05)
    for i, entry in enumerate(rep["lights"]):
        got = space.images[i]
        med = float(np.median((got[ok] - truth[ok]) / truth[ok]))
        assert abs(med) < RTOL_EXPOSURE, (settings[i], med)
        assert entry["files"][0]["exposure"]["source"] == "exif"
    assert rep["reference_exposure"]["value"] == pytest.approx(1 / 60 / 64)


def test_ingested_space_relit_matches_the_ground_truth_render(tmp_path, scene, rng):
    imgs, all_on, names = scene
    args = []
    for n, im, (t, f, iso) in zip(names, imgs, [(1 / 60, 8, 100), (1 / 30, 8, 100),
                                                 (1 / 30, 5.6, 100), (1 / 60, 5.6, 200),
                                                 (1 / 8, 8, 100)]):
        write_dng(tmp_path / f"{n}.dng", im, time=t, f_number=f, iso=iso, rng=rng)
        args.append(f"{n}={tmp_path / f'{n}.dng'}")
    space, _ = ingest(plan_from_args(args))
    from rendspace_photo import relight

    out = relight(space, {})
    ok = _smooth(all_on, lo=0.05)
    rel_rms = np.sqrt(np.mean(((out[ok] - all_on[ok]) / all_on[ok]) ** 2))
    assert rel_rms < RTOL_NOISY_RMS
    assert abs(np.median((out[ok] - all_on[ok]) / all_on[ok])) < RTOL_EXPOSURE


def test_ambient_is_subtracted_without_clamping(tmp_path, scene, rng):
    """Each light frame holds its light plus the ambient, as a photographer shoots them."""
    imgs, _, names = scene
    amb = imgs[names.index("ambient")]
    (tmp_path / "m.toml").write_text(
        '[space]\nalign = "off"\n'
        '[[light]]\nname = "key"\nfiles = ["key.dng"]\n'
        '[[light]]\nname = "fill"\nfiles = ["fill.dng"]\n'
        '[[light]]\nname = "amb"\nfiles = ["amb.dng"]\nrole = "ambient"\n')
    for n in ("key", "fill"):
        write_dng(tmp_path / f"{n}.dng", imgs[names.index(n)] + amb, time=1 / 60, rng=rng)
    write_dng(tmp_path / "amb.dng", amb, time=1 / 15, rng=rng)
    plan = load_manifest(tmp_path / "m.toml")
    assert plan.subtract_ambient
    space, rep = ingest(plan)
    for n in ("key", "fill"):
        truth = imgs[names.index(n)]
        lit = _smooth(truth, lo=0.05)
        med = np.median((space.images[space.names.index(n)][lit] - truth[lit]) / truth[lit])
        assert abs(med) < RTOL_EXPOSURE
        sub = rep["lights"][space.names.index(n)]["ambient_subtracted"]
        assert 0 < sub["negative_fraction"] < 0.5      # noise where the light adds nothing
        assert sub["negative_energy_ratio"] < 0.05
    assert space.images.min() < 0                       # kept, not clamped
    assert space.kinds == ("light", "light", "ambient")


def test_a_lone_dng_without_iso_ingests_and_an_override_fills_it(tmp_path, scene, rng):
    imgs, _, _ = scene
    write_dng(tmp_path / "a.dng", imgs[0], time=1 / 60, rng=rng, iso_tag=False)
    space, rep = ingest(plan_from_args([f"a={tmp_path / 'a.dng'}"]))
    exp = rep["lights"][0]["files"][0]["exposure"]
    assert exp["iso"] is None and exp["assumed"] == ["iso"] and exp["time"] == pytest.approx(1 / 60)
    assert rep["lights"][0]["files"][0]["scale"] == 1.0
    (tmp_path / "m.toml").write_text('[[light]]\nname = "a"\nfiles = ["a.dng"]\n'
                                     'exposure = { iso = 100 }\n')
    space, rep = ingest(load_manifest(tmp_path / "m.toml"))
    assert rep["lights"][0]["files"][0]["exposure"]["source"] == "exif+manifest"


def test_sun_capture_time_from_exif_and_site_from_the_manifest(tmp_path, scene, rng):
    from rendspace_photo.daylight import Site, sun_position

    imgs, _, _ = scene
    when = datetime(2026, 6, 21, 9, 30, tzinfo=timezone(timedelta(hours=2)))
    write_dng(tmp_path / "morning.dng", imgs[0], time=1 / 60, rng=rng, timestamp=when)
    write_dng(tmp_path / "noon.dng", imgs[1], time=1 / 60, rng=rng)
    (tmp_path / "m.toml").write_text(
        '[space]\nalign = "off"\n[site]\nlatitude = 48.85\nlongitude = 2.35\n'
        '[[light]]\nname = "morning"\nfiles = ["morning.dng"]\nrole = "sun"\n'
        '[[light]]\nname = "noon"\nfiles = ["noon.dng"]\n'
        'sun = { time = 2026-06-21T13:50:00+02:00 }\n')
    space, rep = ingest(load_manifest(tmp_path / "m.toml"))
    site = Site(latitude=48.85, longitude=2.35)
    truth = sun_position([when, "2026-06-21T13:50:00+02:00"], site).direction
    np.testing.assert_allclose(np.array([li.direction for li in space.lights]), truth,
                               atol=1e-12)
    assert [e["sun"]["source"] for e in rep["lights"]] == ["exif", "manifest"]
    assert space.lights[0].time == when.isoformat()


@pytest.mark.parametrize("case, fragment", [
    ("night", "below the horizon"),
    ("no_site", "needs a site"),
    ("naive_exif", "no time zone"),
])
def test_sun_capture_errors(tmp_path, scene, rng, case, fragment):
    imgs, _, _ = scene
    stamp = datetime(2026, 6, 21, 23, 30, tzinfo=timezone(timedelta(hours=2)))
    if case == "naive_exif":
        stamp = datetime(2026, 6, 21, 12, 0)
    write_dng(tmp_path / "s.dng", imgs[0], time=1 / 60, rng=rng, timestamp=stamp)
    site = "" if case == "no_site" else "[site]\nlatitude = 48.85\nlongitude = 2.35\n"
    (tmp_path / "m.toml").write_text(site + '[[light]]\nname = "s"\nfiles = ["s.dng"]\n'
                                     'role = "sun"\n')
    with pytest.raises(InputError, match=fragment):
        ingest(load_manifest(tmp_path / "m.toml"))
