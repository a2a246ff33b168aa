"""The bench harness runs and its accuracy figures are right (times are reported, not tested)."""
import numpy as np
import pytest

from rendspace_photo.bench import format_bench, run_bench
from rendspace_photo.errors import InputError

pytestmark = pytest.mark.slow   # the whole module: see CONTRIBUTING.md


@pytest.fixture(scope="module")
def result():
    return run_bench(quick=True, lights=5, megapixels=0.05, repeats=1)


def test_rows_and_errors(result):
    rows = result["rows"]
    kernel = [r for r in rows if r["method"].startswith("rendspace kernel")]
    assert {r["storage"] for r in kernel} == {"float32", "half"}
    for r in kernel:
        assert r["max_rel_error"] < 1e-5          # float32 accumulation vs float64 reference
        assert r["seconds"] > 0 and r["gb_per_s"] > 0 and r["fraction_of_bound"] > 0
    half_rgb = next(r for r in kernel if r["storage"] == "half" and r["case"] == "rgb weights")
    assert half_rgb["error_vs_float32_source"] <= 1e-3   # the half-storage target
    methods = {r["method"] for r in rows}
    assert {"numpy einsum", "numpy tensordot", "OpenCV addWeighted chain",
            "OpenImageIO mad chain"} <= methods
    for r in rows:
        if r["max_rel_error"] is not None:
            assert r["max_rel_error"] < 1e-5, r


def test_compressed_mix_rows(result):
    """The mixer on the factors: the error of the compressed mix within the file's bound."""
    rows = [r for r in result["rows"] if r["case"].endswith(" compressed")]
    assert [r["method"] for r in rows] == ["mixer, full basis", "mixer, rank 3"]
    assert rows[0]["rel_error"] < 1e-5 and rows[1]["rank"] == 3
    assert 0 < rows[1]["rel_error"] <= rows[1]["bound"] and rows[1]["refused"] == 0
    assert rows[1]["pyramid_mb"] < rows[0]["pyramid_mb"]


def test_mix_rows(result):
    """The mixer's page equals the float64 sum of its level on both paths (times not tested)."""
    mix = {r["method"]: r for r in result["rows"] if r["bench"] == "mix"}
    assert {"MixSession.frame (mix+encode)", "numpy einsum + to_display",
            "rendspace mix → first picture", "page, server path", "page, WebGL2 path"} <= set(mix)
    for m in ("page, server path", "page, WebGL2 path"):
        assert mix[m]["max_rel_error"] < 1e-5 and mix[m]["fps"] > 0 and mix[m]["frames"] > 0
    assert mix["rendspace mix → first picture"]["path"] in ("server", "gpu")


def test_exr_rows(result):
    """Both ways of reading the renderer EXR find exactly the light groups, exactly."""
    exr = {r["method"]: r for r in result["rows"] if r["bench"] == "exr"}
    assert set(exr) == {"rendspace ingest", "OpenImageIO read_image + numpy"}
    for r in exr.values():
        assert r["max_rel_error"] == 0.0 and r["peak_mb"] > 0
        assert r["lights_found"] == [f"light{i:02d}" for i in range(5)]


def test_sky_vs_paper_rows(result):
    """Quick rows: 16 captures, clear / CIE 9 / 50% cloudiness; sky steering ≤ 0.7× the paper."""
    rows = [r for r in result["rows"] if r["case"].startswith("sky vs paper")]
    assert len(rows) == 3
    for r in rows:
        assert r["rel_rms_median"] <= 0.7 * min(r["paper_median"].values()), r["note"]
        assert r["oracle_median"] <= r["rel_rms_median"]       # the oracle is the floor
        assert r["prior"]["chosen"] == "likelihood"


def test_dome_sun_rows(result):
    """Quick: two dome suns at 0.5% noise, paper K=4 and sky steering; both within a degree."""
    rows = {r["case"]: r for r in result["rows"] if r["case"].startswith("sun recovery")}
    assert set(rows) == {"sun recovery, noise 0.5%, paper K=4", "sun recovery, noise 0.5%, sky"}
    for r in rows.values():
        assert 0 <= r["angle_error_median_deg"] <= r["angle_error_deg"] < 1.0


def test_format_and_config(result):
    text = format_bench(result)
    assert "read bound" in text and "rendspace kernel" in text
    assert result["config"]["lights"] == 5
    with pytest.raises(InputError):
        run_bench(only=["nope"])
    with pytest.raises(InputError):
        run_bench(lights=0)


def test_batch_rows(result):
    """One relight -o DIR/ writes the same files as one command per look (times not tested)."""
    batch = {r["method"]: r for r in result["rows"] if r["bench"] == "batch"}
    assert set(batch) == {"relight --look ×K -o DIR/ (one load)",
                          "K × relight --look (a load each)"}
    one = batch["relight --look ×K -o DIR/ (one load)"]
    assert one["max_rel_error"] == 0.0 and one["seconds"] > 0 and one["speedup"] > 0


def test_align_rows(result):
    """Static pairs are never resampled by the significance rule; moved pairs are found and
    corrected to issue 3's 0.1 px (times not tested)."""
    rows = {(r["case"].split(",")[0], r["method"].split(" (")[0]): r
            for r in result["rows"] if r["bench"] == "align"}
    assert rows[("static", "significance")]["resampled_fraction"] == 0
    assert rows[("static", "significance")]["errors"] == 0
    moved = rows[("moved", "significance")]
    assert moved["resampled_fraction"] == 1 and moved["max_corner_error_px"] < 0.1
    assert {m for _, m in rows} == {"significance", "0.1 px threshold"}


def test_startup_rows(result):
    """The start-up rows time each command beside python -c pass (times reported, not tested)."""
    rows = {r["method"]: r for r in result["rows"] if r["bench"] == "startup"}
    assert list(rows)[:2] == ["python -c pass", 'python -c "import numpy"']
    assert {"rendspace --help", "rendspace info", "rendspace relight 3200K → PNG",
            "rendspace fit (scalar)"} <= set(rows)
    assert rows["python -c pass"]["ratio_to_python"] == 1.0
    for r in rows.values():
        assert r["seconds"] > 0 and r["ratio_to_python"] > 0
    assert not [r for r in result["rows"] if r["case"].startswith("first run")]   # quick


def test_animation_and_kernel_rows(result):
    """The issue-13 rows are there, side by side with their alternatives (times not tested)."""
    anim = {r["method"]: r for r in result["rows"] if r["bench"] == "animation"}
    assert set(anim) == {"render_day", "from memory, parallel", "from memory, sequential",
                         "from memory, OpenCV mp4v", "0.1.0 path"}
    assert anim["from memory, parallel"]["ratio_to_memory"] == 1.0
    assert all(r["frames"] == anim["render_day"]["frames"] > 1 for r in anim.values())
    rel = [r for r in result["rows"] if r["bench"] == "relight"]
    cases = {r["case"].split(" ")[0] for r in rel}
    assert {"scalar", "31-band", "first"} <= cases
    scalar = [r for r in rel if r["case"].startswith("scalar ") and r["case"][7].isdigit()]
    assert {r["method"] for r in scalar} == {"weighted_sum (dispatch)",
                                             "numba scalar kernel (before)", "numpy tensordot"}
    for r in scalar + [r for r in rel if r["case"].startswith("31-band")]:
        assert r["max_rel_error"] < 1e-5, r     # float32 sums of ≤ 16 terms
    assert any(r["method"] == "general M×N kernel (before)" for r in rel)
    m3 = {(r["storage"], r["method"]): r for r in rel if r["case"] == "3x3 matrix weights"}
    for st in ("float32", "half"):        # the rotated kernel and the one before it agree
        assert {"rendspace kernel", "stride-3 3×3 kernel (before)"} <= {m for s, m in m3 if s == st}
        assert m3[st, "rendspace kernel"]["max_rel_error"] < 48 * 2.0 ** -24
        assert m3[st, "stride-3 3×3 kernel (before)"]["max_rel_error"] < 48 * 2.0 ** -24


def test_weather_rows(result):
    """A year's statistics agree with the float64 reference, blocks and loop alike; sky steering
    reproduces the dome under Perez skies (the sky part: measured 0.36 % median, 0.95 % worst
    over 40 hours; the quick run takes 6)."""
    rows = [r for r in result["rows"] if r["bench"] == "weather"]
    stats = {r["method"]: r for r in rows if r.get("peak_mb") is not None}
    assert set(stats) == {"hourly_statistics (hour blocks × pixel chunks)",
                          "relight per hour + luminance"}
    for r in stats.values():
        assert r["max_rel_error"] < 1e-5 and r["daylight_hours"] > 0
    dome = {r["case"]: r for r in rows if r["case"].startswith("sky steering vs the dome")}
    sky = dome["sky steering vs the dome, Perez sky only"]
    assert sky["hours"] > 0 and sky["rel_rms_max"] < 0.02
    sun = dome["sky steering vs the dome, Perez sky + direct sun"]
    assert 0 < sun["rel_rms_median"] <= sun["rel_rms_max"]
    frames = {r["method"]: r for r in rows if r.get("frames") is not None}
    assert set(frames) == {"render_year (frames + statistics, no video)",
                           "relight + write_image + luminance per hour"}
    for r in frames.values():       # float32 sums of 145 positive terms against float64
        assert r["max_rel_error"] < 145 * 2.0 ** -24 and r["frames"] > 0 and r["seconds"] > 0


def test_sky_plan_rows(result):
    """The plan for sky steering, steered by it, beside the paper's plan by both methods: the
    paper's plan and method is the reference of the ratios (1 against itself)."""
    rows = [r for r in result["rows"] if r["bench"] == "plan" and "expected_median" in r]
    assert rows and len(rows) % 3 == 0
    for r in rows:
        assert 0 < r["median_error"] <= r["worst_error"] and 0 < r["expected_median"]
        if r["method"].startswith("paper plan, paper method"):
            assert r["over_paper_median"] == r["over_paper_worst"] == 1.0


def test_compress_rows(result):
    """The compressed rows: the relit error within the stated bound, a refused rank refused."""
    rows = [r for r in result["rows"] if r["bench"] == "compress"
            and not r["case"].endswith("budget")]
    assert [r["method"] for r in rows] == ["full basis", "compressed, rank 2", "compressed, rank 4"]
    whole, bounded = [r for r in result["rows"] if r["case"].endswith(" budget")]
    assert bounded["chunk_rows"] is not None and whole["chunk_rows"] is None   # it was chunked
    assert bounded["peak_mb"] <= bounded["budget_mb"]                          # and bounded
    assert bounded["max_rel_diff"] <= 4 * bounded["rank"] * 2.0 ** -24    # float32 components
    for r in rows[1:]:
        assert 0 < r["rel_error"] <= r["bound"]        # the bound holds on the real image
        assert r["refused"] == (r["bound"] > r["stated_error"])
        assert r["bytes"] < r["full_bytes"]
    assert rows[2]["rel_error"] < rows[1]["rel_error"]  # more rank, less error


def test_scale_rows(result):
    """The scale rows: every streamed job equals the in-memory one (float32 sums of 5 terms in
    other block orders: ≤ 5·2⁻²⁴ relative), and the space ``rendspace ingest`` builds from one
    half EXR frame per light is the bench space: its lights' maxima equal, its condition number
    to the rounding of the Gram sums."""
    rows = {r["method"]: r for r in result["rows"] if r["bench"] == "scale"
            and "skipped" not in r}     # the ingest is left out, with a row, on a full disk
    assert {"info in memory", "info streamed", "relight in memory", "relight streamed",
            "decode, OpenImageIO alone",
            "ingest streamed (rendspace ingest, frames read in place)"} <= set(rows)
    for r in rows.values():
        assert r["seconds"] > 0 and r["peak_rss_mib"] >= r["base_rss_mib"] > 0
        if r["method"].endswith("in memory") or r["method"].startswith("decode"):
            assert r["max_rel_error"] is None
        else:
            assert r["max_rel_error"] <= 5 * 2.0 ** -24, r
    assert rows["info streamed"]["max_rel_error"] == 0
    ingest = rows["ingest streamed (rendspace ingest, frames read in place)"]
    assert ingest["max_rel_error"] == 0 and ingest["frames_mib"] > 0   # the same half values
    assert ingest["condition_rel_diff"] <= 1e-9    # float64 Gram sums in another order × κ
    spooled = rows.get("ingest through the scratch spool (before)")
    if spooled is not None:                        # the disk held its spool
        assert spooled["max_rel_error"] == 0 and spooled["condition_rel_diff"] <= 1e-9


def test_scale_basis_does_not_depend_on_its_blocks():
    """The scale entry's basis is the same however its rows are cut: the space file (blocks of
    every light) and the ingest job's frames (blocks of one light, taller) hold the same values,
    so the ingested space can equal the bench space at every size (at 64 × 24 MP the blocks
    had differed and the maxima by one half ulp)."""
    from rendspace_photo.bench import BenchConfig
    from rendspace_photo.bench.scale import _basis_rows

    cfg = BenchConfig(lights=3, megapixels=0.01, seed=4)
    H, W = 87, 115
    whole = _basis_rows(cfg, H, W, 0, H)
    for cuts in ([0, 32, 64, H], [0, 13, 50, 51, H], [0, 40, H]):
        parts = [_basis_rows(cfg, H, W, a, b) for a, b in zip(cuts, cuts[1:])]
        np.testing.assert_array_equal(np.concatenate(parts, axis=1), whole)
    np.testing.assert_array_equal(_basis_rows(cfg, H, W, 10, 70, [2]), whole[2:3, 10:70])
    assert whole.min() > 0 and np.unique(whole[0, :, 0, 0]).size == H      # noisy, not tiled


def test_stream_read_rows(result):
    """The streamed relights equal the in-memory one, warm and cold (bit for bit where blocks
    hold whole kernel tiles; the quick width does not, so to rounding: ≤ N·2⁻²⁴ with N = 8
    lights), and their ratios to the read are reported (times not tested)."""
    rows = [r for r in result["rows"] if r["bench"] == "stream_read"]
    assert len(rows) == 6 and sum(r["page_cache"].startswith("cold") for r in rows) == 3
    for r in rows:
        assert r["ratio_to_read"] > 0 and r["cpu_seconds"] >= 0
        if r["method"].startswith("relight"):
            assert r["max_rel_error"] <= 8 * 2.0 ** -24 and r["decoders"] >= 1


def test_neardup_rows(result):
    """Near-duplicate lights: the old path took the QR pass, the new one the Gram, same weights
    (the QR path's κ is not squared: 1e-6 covers the Gram's κ_kept² · 2⁻⁵³ and the half basis)."""
    rows = {r["method"]: r for r in result["rows"] if r["bench"] == "neardup"}
    assert rows["distinct"]["solver"] == "gram"
    assert rows["near-duplicate, QR pass (before)"]["solver"] == "qr"
    now = rows["near-duplicate, Gram cut (now)"]
    assert now["solver"] == "gram" and now["rank"] == rows["distinct"]["rank"] - 1
    assert now["max_rel_error"] < 1e-6
