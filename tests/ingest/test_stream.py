"""Streaming ingest: a set several times larger than the memory budget goes to the space file
through a scratch spool and row blocks; the file equals the in-memory ingest's, bit for bit,
the traced peak memory stays within the budget, and a failure leaves nothing behind."""
from __future__ import annotations


import numpy as np
import pytest

from tests.helpers import traced_peak

from helpers import write_exr
from rendspace_photo.budget import memory_limit
from rendspace_photo.errors import InputError, NonFiniteError
from rendspace_photo.ingest import ingest, ingest_to_file, plan_from_args
from rendspace_photo.ingest.pipeline import FRAMES_HELD, write_plan
from rendspace_photo.io.store import load_space, save_space
from rendspace_photo.io.writer import exr_buffer_bytes

N, H, W = 32, 256, 384
MiB = 1 << 20
FRAME = H * W * 3 * 4
#: OpenEXR's line buffer without compression threads: a 32-row half chunk and its copy.
LINES = exr_buffer_bytes(0, 32 * W * N * 3 * 2)
#: The budget without alignment: the 3 frames decoding holds, the line buffers, a few blocks.
BUDGET = 10 * MiB
#: Allowed beyond the budget: the reports, dicts and lists of the passes, which do not grow
#: with the frames (measured: 5.6 MiB traced in a 6 MiB budget without alignment).
SLACK = 1 * MiB


def _frames(rng):
    """N linear frames: one texture lit by N smooth falloffs, one frame moved by a sub-pixel
    shift (alignment resamples it)."""
    from scipy.ndimage import shift

    tex = 0.2 + 0.8 * rng.random((H, W, 3)).astype(np.float32)
    yy, xx = np.mgrid[0:H, 0:W].astype(np.float32)
    out = []
    for n in range(N):
        cy, cx = rng.uniform(0, H), rng.uniform(0, W)
        fall = 0.4 / (1 + 3 * ((yy - cy) ** 2 + (xx - cx) ** 2) / (0.5 * W) ** 2)
        out.append((tex * fall[..., None]).astype(np.float32))
    out[5] = shift(out[5], (1.4, -0.6, 0), order=3, mode="nearest").astype(np.float32)
    return out


@pytest.fixture(scope="module")
def captures(tmp_path_factory):
    d = tmp_path_factory.mktemp("stream")
    rng = np.random.default_rng(3)
    args = []
    for n, img in enumerate(_frames(rng)):
        write_exr(d / f"l{n:02d}.exr", img)
        args.append(f"l{n:02d}={d / f'l{n:02d}.exr'}")
    return d, args



def _same_file(a, b):
    sa, sb = load_space(a, lazy=False), load_space(b, lazy=False)
    assert sa.names == sb.names and sa.metadata() == sb.metadata()
    assert np.array_equal(sa.images, sb.images)
    ga, gb = sa.derived["gram"]["matrix"][0], sb.derived["gram"]["matrix"][0]
    assert np.array_equal(ga, gb)   # the same values in the same fixed chunks: the same sums
    return sa


@pytest.mark.slow
@pytest.mark.parametrize("align, budget, in_place", [
    ("off", BUDGET, False), ("off", 18 * MiB, None),     # in place: blocks of 32 whole rows
    ("translation", FRAMES_HELD["align"] * FRAME + LINES + 2 * MiB, None)])
def test_streamed_ingest_equals_the_in_memory_one_within_the_budget(captures, tmp_path, align,
                                                                    budget, in_place):
    """Through the scratch spool, and with the frames read in place (EXR frames, no
    alignment: the default then)."""
    d, args = captures
    kw = dict(align=align, ambient=["l00"], subtract_ambient=True)
    space, rep = ingest(plan_from_args(args, **kw))
    save_space(space, tmp_path / "mem.exr")
    assert N * FRAME > 1.8 * budget   # the set is several times the budget (3.8× without align)
    with memory_limit(budget):
        (streamed, srep), peak = traced_peak(lambda: ingest_to_file(
            plan_from_args(args, **kw), tmp_path / "stream.exr", in_place=in_place))
    spool = "in place" if align == "off" and in_place is None else "file"
    assert srep["memory"]["spool"] == spool and srep["memory"]["rows"] < H
    assert peak < budget + SLACK, (peak, budget)
    _same_file(tmp_path / "mem.exr", tmp_path / "stream.exr")
    assert streamed.n_lights == N and streamed.basis.__class__.__name__ == "LazyBasis"
    for a, b in zip(rep["lights"], srep["lights"]):
        assert a.get("alignment") == b.get("alignment")
        if "ambient_subtracted" in a:     # float64 sums over blocks in another order
            sa, sb = a["ambient_subtracted"], b["ambient_subtracted"]
            assert sa["negative_fraction"] == sb["negative_fraction"]
            assert sb["negative_energy_ratio"] == pytest.approx(sa["negative_energy_ratio"],
                                                                rel=1e-9)
    if align != "off":
        assert not srep["lights"][5]["alignment"]["skipped"]
    assert not list(tmp_path.glob(".rs-*"))   # no scratch or temporary file left


@pytest.mark.slow
def test_the_peak_grows_with_the_budget_not_the_set(captures, tmp_path):
    """Twice the frames in the same budget: the same bound (the peak is the budget's)."""
    d, args = captures
    peaks = []
    for k in (N // 2, N):
        with memory_limit(BUDGET):
            _, peak = traced_peak(lambda: ingest_to_file(plan_from_args(args[:k], align="off"),
                                                     tmp_path / f"s{k}.exr"))
        peaks.append(peak)
    assert max(peaks) < BUDGET + SLACK
    # without a budget the whole set is held: the in-memory ingest's peak is the basis
    _, whole = traced_peak(lambda: ingest(plan_from_args(args, align="off")))
    assert whole > N * FRAME


def test_a_set_that_fits_is_spooled_in_memory(captures, tmp_path):
    d, args = captures
    _, rep = ingest_to_file(plan_from_args(args[:4], align="off"), tmp_path / "s.exr",
                            in_place=False)
    assert rep["memory"]["spool"] == "memory" and rep["memory"]["rows"] == H
    assert rep["seconds"]["write"] > 0


def test_failure_midway_leaves_no_output(captures, tmp_path):
    """A NaN in the last frame is found in the write pass: no space, no temporary file."""
    d, args = captures
    bad = np.full((H, W, 3), 0.25, np.float32)
    bad[H - 3, 7, 1] = np.nan
    write_exr(tmp_path / "bad.exr", bad)
    out = tmp_path / "space.exr"
    with memory_limit(BUDGET), pytest.raises(NonFiniteError, match="1 NaN/Inf"):
        ingest_to_file(plan_from_args(args[:12] + [f"bad={tmp_path / 'bad.exr'}"], align="off"),
                       out)
    assert not out.exists() and not list(tmp_path.glob(".rs-*"))
    # allowed, the value is replaced and counted
    with memory_limit(BUDGET):
        sp, rep = ingest_to_file(plan_from_args(args[:2] + [f"bad={tmp_path / 'bad.exr'}"],
                                                align="off"), out, allow_nonfinite=True)
    assert rep["write"]["nonfinite_replaced"] == 1 and sp.n_lights == 3


def test_a_budget_too_small_for_the_frames_is_refused_before_decoding(captures, tmp_path):
    d, args = captures
    held = FRAME * FRAMES_HELD["align"]
    with memory_limit(held - MiB), pytest.raises(InputError, match="memory budget"):
        ingest_to_file(plan_from_args(args, align="translation"), tmp_path / "s.exr")
    assert not list(tmp_path.iterdir())


def test_existing_output_is_refused_before_work(captures, tmp_path):
    d, args = captures
    out = tmp_path / "s.exr"
    out.write_bytes(b"keep")
    with pytest.raises(InputError, match="exists"):
        ingest_to_file(plan_from_args(args[:2], align="off"), out)
    assert out.read_bytes() == b"keep"


def test_write_plan_rows_are_whole_piz_chunks():
    p = write_plan(16, (4000, 6000, 3), budget=8 << 30, align=True)
    assert p["spool"] == "file" and p["rows"] % 32 == 0 and 32 <= p["rows"] < 4000
    chunk = 32 * 6000 * 16 * 3 * 2
    frames = FRAMES_HELD["align"] * 4000 * 6000 * 12
    assert p["held"] == frames + exr_buffer_bytes(p["exr_threads"], chunk)
    assert p["exr_threads"] >= 1                  # 8 GiB affords OpenEXR's threads
    tight = write_plan(16, (4000, 6000, 3), align=True,
                       budget=frames + exr_buffer_bytes(0, chunk) + (8 << 20))
    assert tight["exr_threads"] == 0              # a tight budget writes without them
    small = write_plan(4, (64, 96, 3), budget=64 * MiB, align=False)
    assert small["spool"] == "memory" and small["rows"] == 64


def _child_peak(args) -> int:
    """Peak RSS [bytes] of a fresh `rendspace` run (VmHWM, the process's own high-water mark)."""
    import subprocess
    import sys

    code = ("from rendspace_photo.bench.scale import peak_rss\n"
            "from rendspace_photo.cli import main\n"
            f"assert main({[str(a) for a in args]!r}) == 0\nprint('RSS', peak_rss())\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    return int([x for x in out.stdout.splitlines() if x.startswith("RSS")][-1].split()[1])


@pytest.mark.slow
def test_cli_ingest_peak_rss_is_bounded_by_the_budget(captures, tmp_path):
    """`rendspace ingest --memory 10M` of 32 frames (38 MB): the peak RSS beyond that of
    ingesting two frames stays within the budget (OpenEXR's line buffers included) and
    OpenImageIO's buffer of a frame; without a budget the same command holds the whole set."""
    d, args = captures
    base = _child_peak(["ingest", *args[:2], "-o", tmp_path / "two.exr", "--align", "off"])
    budget = BUDGET
    peak = _child_peak(["ingest", *args, "-o", tmp_path / "s.exr", "--align", "off",
                        "--memory", "10M"])
    # beyond the budget: OpenImageIO's decoded frame before numpy's copy, and its file buffers
    assert peak - base < budget + 2 * FRAME + 2 * MiB, (peak - base) / MiB
    whole = _child_peak(["ingest", *args, "-o", tmp_path / "w.exr", "--align", "off"])
    assert whole - base > N * FRAME * 0.9      # in memory (the set fits the default budget)
    _same_file(tmp_path / "s.exr", tmp_path / "w.exr")       # the same space either way
