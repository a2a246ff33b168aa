"""daylight.animate: the day animation as a library call (plan_day, day_weights, render_day)."""
import numpy as np
import pytest

from rendspace_photo.daylight import Site
from rendspace_photo.daylight.animate import (VIDEO_NAME, day_frames, day_weights, plan_day,
                                              render_day, steering_matrix)
from rendspace_photo.daylight.sky import get_sky
from rendspace_photo.errors import InputError, NonFiniteError
from rendspace_photo.io.display_codes import display_codes
from tests.helpers import (assert_untouched, fib, read_pixels, sky_images, sky_scene, snapshot,
                           sun_capture_space)

PARIS = Site(latitude=48.85, longitude=2.35)
DAY = ("2026-06-21T04:00:00+02:00", "2026-06-21T23:00:00+02:00")


@pytest.fixture(scope="module")
def space():
    rng = np.random.default_rng(11)
    u, T = sky_scene(rng, n_dirs=2000)
    caps = fib(12)
    lamp = np.full((20, 20, 3), 0.25, np.float32)
    return sun_capture_space(sky_images(u, T, caps, get_sky("clear")), caps, extra=lamp)


def _video_frames(path):
    import cv2

    cap = cv2.VideoCapture(str(path))
    n = 0
    while cap.read()[0]:
        n += 1
    cap.release()
    return n


def test_plan_day_grid_and_horizon():
    plan = plan_day(*DAY, 60, site=PARIS)
    assert len(plan.times) == 20 and plan.frames + len(plan.skipped) == 20
    assert 10 < plan.frames < 20 and np.all(plan.directions[:, 2] > 0)
    np.testing.assert_allclose(np.linalg.norm(plan.directions, axis=1), 1.0, atol=1e-12)
    assert plan.names("exr")[:2] == ["frame_0000.exr", "frame_0001.exr"]
    assert plan.names()[-1] == VIDEO_NAME


@pytest.mark.parametrize("args,needle", [
    ((DAY[1], DAY[0], 60), "before its start"),
    ((*DAY, 0), "positive"), ((*DAY, float("nan")), "positive"),
    ((*DAY, 0.001), "at most"),
    (("2026-06-21T23:00:00+02:00", "2026-06-21T23:30:00+02:00", 10), "below the horizon"),
])
def test_plan_day_refuses(args, needle):
    with pytest.raises(InputError, match=needle):
        plan_day(*args, site=PARIS)


def test_day_weights_sets_and_exposure(space):
    plan = plan_day(*DAY, 60, site=PARIS)
    W0, _ = steering_matrix(space, plan.directions)
    W, notes = day_weights(space, plan.directions, weights={"lamp": 2.0}, exposure=1.0)
    lamp = space.index("lamp")
    np.testing.assert_array_equal(W[:, lamp], 4.0)
    keep = np.arange(space.n_lights) != lamp
    np.testing.assert_allclose(W[:, keep], 2.0 * W0[:, keep], rtol=1e-15)
    with pytest.raises(InputError, match="scalar"):
        day_weights(space, plan.directions, weights={"lamp": [1.0, 0.5, 0.5]})
    with pytest.raises(InputError, match="sun captures"):
        day_weights(space, plan.directions, weights={"sun0": 1.0})


def test_sky_steering_matrix_is_the_per_instant_sky_method(space):
    """One factorisation for the day = ``daylight_weights(method='sky')`` frame by frame."""
    from rendspace_photo.daylight import daylight_weights

    plan = plan_day(*DAY, 60, site=PARIS)
    c = np.linspace(0.0, 1.0, plan.frames)                  # a cloudiness per frame
    report: dict = {}
    W, notes = steering_matrix(space, plan.directions, method="sky", cloudiness=c,
                               report=report)
    assert report["method"] == "sky" and report["captures"] == 12
    assert len(notes) == plan.frames
    lamp = space.index("lamp")
    assert np.all(W[:, lamp] == 0.0)                        # artificial lights: not steered
    ref = np.zeros_like(W)
    for t, (s, ct) in enumerate(zip(plan.directions, c)):
        dw = daylight_weights(space, s, method="sky", cloudiness=ct)
        assert dw.warnings == notes[t]
        for name, w in dw.weights.items():
            ref[t, space.index(name)] = w
    # float64 sums of ≤ (8+1)² = 81 products, evaluated in another order per row
    np.testing.assert_allclose(W, ref, rtol=0, atol=1e-12 * np.abs(ref).max())
    # the day's weights differ from eq. 11's (it is another method), and the paper refuses
    # the sun's disc it has no model of
    Wp, _ = steering_matrix(space, plan.directions, cloudiness=c)
    assert np.abs(Wp - W).max() > 1e-3 * np.abs(W).max()
    with pytest.raises(InputError, match="method 'sky'"):
        steering_matrix(space, plan.directions, sun_irradiance=2.0)
    with pytest.raises(InputError, match="unknown steering method"):
        steering_matrix(space, plan.directions, method="best")


def test_render_day_by_the_sky_method(tmp_path, space):
    plan = plan_day(*DAY, 60, site=PARIS)
    res = render_day(space, plan, tmp_path / "day", frame_format="exr", video=False,
                     method="sky", cloudiness=0.3, weights={"lamp": 0.5})
    assert res.to_json()["method"] == "sky" and res.steering["degree"] == 8
    W, _ = day_weights(space, plan.directions, method="sky", cloudiness=0.3,
                       weights={"lamp": 0.5})
    expect = list(day_frames(space, W))
    for i in (0, plan.frames - 1):
        got, _ = read_pixels(tmp_path / "day" / f"frame_{i:04d}.exr")
        np.testing.assert_array_equal(got, expect[i])        # float32 written as is


@pytest.mark.parametrize("fmt", ["png", "exr"])
def test_render_day_frames_are_the_product(tmp_path, space, fmt):
    plan = plan_day(*DAY, 60, site=PARIS)
    res = render_day(space, plan, tmp_path / "day", frame_format=fmt, threads=3,
                     budget_bytes=3 * 20 * 20 * 3 * 4)        # groups of 3 frames
    assert res.frames == plan.frames and res.video == tmp_path / "day" / VIDEO_NAME
    assert _video_frames(res.video) == plan.frames
    W, _ = day_weights(space, plan.directions)
    expect = list(day_frames(space, W))
    for i in (0, plan.frames // 2, plan.frames - 1):
        got, _ = read_pixels(tmp_path / "day" / f"frame_{i:04d}.{fmt}")
        if fmt == "exr":   # float32 written as is; groups of 3 frames against one group of
            # all: BLAS may sum the N lights in another order for another matrix shape, so
            # equal within the float32 bound of an N-term sum, N·2⁻²⁴·Σ|w_n b_n| (half
            # rounding would be 2⁻¹¹ of the value)
            mag = np.tensordot(np.abs(W[i]), np.abs(np.asarray(space.images, np.float64)), 1)
            assert np.all(np.abs(got - expect[i]) <= space.n_lights * 2.0 ** -24 * mag)
        else:
            codes, _ = display_codes(expect[i], colour_space=space.colour_space)
            np.testing.assert_array_equal(got, codes)          # one conversion, the same codes
    # an existing animation is not replaced without force; with force it is
    with pytest.raises(InputError, match="exists"):
        render_day(space, plan, tmp_path / "day", frame_format=fmt)
    assert render_day(space, plan, tmp_path / "day", frame_format=fmt, force=True,
                      video=False).video is None


def test_render_day_refuses_before_work(tmp_path, space, monkeypatch):
    from rendspace_photo.daylight import animate

    def boom(*a, **k):
        raise AssertionError("rendered before validating")
    monkeypatch.setattr(animate, "day_frames", boom)
    plan = plan_day(*DAY, 60, site=PARIS)
    before = snapshot(tmp_path)
    for kw, needle in (({"fps": 0}, "frame rate"), ({"fps": float("inf")}, "frame rate"),
                       ({"frame_format": "gif"}, "frame format"),
                       ({"weights": {"nosuch": 1.0}}, "nosuch"),
                       ({"display": "hdr"}, "display")):
        with pytest.raises(InputError, match=needle):
            render_day(space, plan, tmp_path / "day", **kw)
    (tmp_path / "file").write_text("x")
    with pytest.raises(InputError, match="is a file"):
        render_day(space, plan, tmp_path / "file")
    with pytest.raises(InputError, match="does not exist"):
        render_day(space, plan, tmp_path / "no" / "day")
    (tmp_path / "file").unlink()
    assert_untouched(tmp_path, before)


def test_render_day_failure_leaves_nothing(tmp_path, space, monkeypatch):
    import errno

    from rendspace_photo.io import images

    real, calls = images.write_pixels, []

    def fail_fourth(tmp, spec, data, *, final):
        calls.append(final)
        if len(calls) == 4:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(tmp, spec, data, final=final)
    monkeypatch.setattr(images, "write_pixels", fail_fourth)
    before = snapshot(tmp_path)
    with pytest.raises(OSError, match="No space"):
        render_day(space, plan_day(*DAY, 60, site=PARIS), tmp_path / "day", threads=2)
    assert len(calls) >= 4
    assert not (tmp_path / "day").exists()
    assert_untouched(tmp_path, before)


def test_render_day_non_finite_refused(tmp_path, space):
    plan = plan_day(*DAY, 60, site=PARIS)
    with pytest.raises(NonFiniteError, match="float32 range"):
        render_day(space, plan, tmp_path / "day", exposure=200.0)   # 2^200 overflows float32
    assert not (tmp_path / "day").exists()


def test_render_day_memory_is_bounded(tmp_path):
    """Peak numpy memory: two groups of float frames and the codes in flight, not the day."""
    import tracemalloc

    from rendspace_photo.daylight.patches import fibonacci_hemisphere
    from rendspace_photo.space import LightInfo, RenderingSpace

    rng = np.random.default_rng(5)
    n, H, W = 9, 120, 160
    B = rng.uniform(0.0, 0.2, (n, H, W, 3)).astype(np.float32)
    sp = RenderingSpace(B, [f"s{i}" for i in range(n)],
                        lights=[LightInfo(kind="sun", direction=tuple(c))
                                for c in fibonacci_hemisphere(n)])
    plan = plan_day(*DAY, 20, site=PARIS)
    frame = H * W * 3 * 4
    budget, threads = 2 * frame, 2
    render_day(sp, plan, tmp_path / "warm", threads=threads, budget_bytes=budget, video=False)
    tracemalloc.start()   # after a first run: imports (colour-science, pvlib) are not counted
    try:
        res = render_day(sp, plan, tmp_path / "day", threads=threads, budget_bytes=budget)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert res.frames == plan.frames > 40
    whole_day = plan.frames * frame
    # two groups of float frames, one frame being encoded, codes queued for the video and held by
    # pending writes (at most 2·threads each, a quarter of a float frame apiece), 1 MB of rest
    bound = 2 * budget + frame + (4 * threads + 2) * frame // 4 + 2 ** 20
    assert peak < bound < whole_day / 3, (peak, bound, whole_day)
