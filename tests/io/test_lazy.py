"""Spaces larger than the memory budget: the lazy basis streamed through the kernels.

One space of 48 lights × 512×768 px half (113 MB in memory) is relit, fitted, described, turned
into daylight frames and a preview pyramid under budgets several times smaller than the basis;
every result must equal the in-memory path and the traced peak memory must stay within the
budget (numpy's allocations are traced; a small constant is allowed for the interpreter's own).
A CLI run in a subprocess checks the peak RSS the same way.
"""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.helpers import traced_peak

from rendspace_photo import RenderingSpace, load_space, relight
from rendspace_photo.analysis import space_report
from rendspace_photo.budget import memory_limit
from rendspace_photo.daylight.animate import day_frames
from rendspace_photo.errors import InputError, NonFiniteError
from rendspace_photo.inverse.fit import fit
from rendspace_photo.mix.pyramid import Pyramid
from rendspace_photo.io.store import save_space

#: Tall and narrow: a read decodes whole EXR chunks (32 rows of every channel: 9 MiB here, see
#: LazyBasis.read_overhead), and the budgets below hold that plus blocks of a few rows.
N, H, W = 48, 2048, 256
MiB = 1 << 20
#: Allowed beyond the budget: numba's per-call arrays, the tile-activity maps, dict and list
#: objects of the reports — none grows with the basis.
SLACK = 2 * MiB


@pytest.fixture(scope="module")
def big(tmp_path_factory):
    rng = np.random.default_rng(7)
    yy, xx = np.mgrid[0:H, 0:W].astype(np.float32)
    B = np.empty((N, H, W, 3), np.float16)
    for n in range(N):
        cx, cy = rng.uniform(0, W), rng.uniform(0, H)
        base = 1.0 / (1.0 + ((xx - cx) ** 2 + (yy - cy) ** 2) / (0.05 * W * W))
        if n % 7 == 3:
            base[: H // 3] = 0            # a light that is dark over a part (tile skipping)
        for c in range(3):
            B[n, :, :, c] = base * (0.4 + 0.2 * c) * (1 + 0.05 * rng.random((H, W)))
    p = tmp_path_factory.mktemp("lazy") / "big.exr"
    save_space(RenderingSpace(B, [f"l{n:02d}" for n in range(N)]), p)
    return p, load_space(p, lazy=False)



WEIGHTS = {"l00": 0.5, "l01": [1.0, 0.5, 0.25], "l03": 2.0, "l05": {"kelvin": 3200},
           "l07": {"matrix": [[1, 0.1, 0], [0, 1, 0], [0.2, 0, 1]]}}


@pytest.mark.parametrize("weights", [WEIGHTS, None, {"l10": 1.0}], ids=["mixed", "all", "one"])
@pytest.mark.parametrize("budget", [16 * MiB, 20 * MiB])
def test_relight_streams_within_the_budget(big, budget, weights):
    path, mem = big
    ref = relight(mem, weights)
    lazy = load_space(path)
    assert lazy.is_lazy and lazy.nbytes() > 6 * budget
    with memory_limit(budget):
        # numba loads a kernel's cached code on its first call in a process, and that Python
        # allocation is traced: in a fresh process (a fresh clone's CI) it reached 8–10 MB.
        # Warm the streamed path on another opening of the file; the measured call then holds
        # only what the relight itself allocates.
        relight(load_space(path), weights)
        got, peak = traced_peak(lambda: relight(lazy, weights))
    # aligned blocks (a tile is 2048 px = 8 rows here): bit for bit
    np.testing.assert_array_equal(got, ref)
    assert peak <= budget + SLACK
    assert lazy.is_lazy                        # nothing read the basis whole


def test_fit_info_daylight_pyramid_stream_equal(big):
    path, mem = big
    rng = np.random.default_rng(1)
    x = rng.uniform(0.2, 1.0, N)
    target = np.einsum("n,nhwc->hwc", x, mem.images.astype(np.float32)).astype(np.float32)
    target += rng.normal(0, 1e-3, target.shape).astype(np.float32)
    ref_fit = fit(mem, target, mode="rgb")
    ref_info = space_report(mem)
    omega = rng.uniform(0, 1, (3, N))
    ref_frames = list(day_frames(mem, omega))
    ref_pyr = Pyramid(mem.images)
    lazy = load_space(path)
    budget = 64 * MiB                          # the basis is 151 MB
    with memory_limit(budget):
        got_fit, peak_fit = traced_peak(lambda: fit(lazy, target, mode="rgb"))
        got_info, peak_info = traced_peak(lambda: space_report(lazy))
        frames, peak_day = traced_peak(lambda: [f.copy() for f in day_frames(lazy, omega)])
    with memory_limit(12 * MiB):
        pyr, peak_pyr = traced_peak(lambda: Pyramid(lazy.basis))
    omega12 = rng.uniform(0, 1, (12, N))
    ref12 = list(day_frames(mem, omega12))
    with memory_limit(20 * MiB):             # one frame per pass, 12 passes: spooled to a file
        diff, peak_spool = traced_peak(lambda: [float(np.abs(a - b).max() / np.abs(b).max())
                                          for a, b in zip(day_frames(lazy, omega12), ref12)])
    # float32 BLAS products of other shapes (all 12 frames × a chunk): the same dot products
    # over the lights, rounded in another order, within N · 2⁻²⁴ of the frame's maximum
    assert len(diff) == 12 and max(diff) <= N * 2.0 ** -24
    assert peak_spool <= 20 * MiB + SLACK
    # the same chunks, summed in the same order: the same weights and report
    assert got_fit.weights == ref_fit.weights
    assert got_fit.residual_rms == ref_fit.residual_rms
    assert json.dumps(got_info, sort_keys=True) == json.dumps(ref_info, sort_keys=True)
    assert all(np.array_equal(a, b) for a, b in zip(frames, ref_frames))
    assert all(np.array_equal(a, b) for a, b in zip(pyr.levels[1:], ref_pyr.levels[1:]))
    np.testing.assert_array_equal(pyr.light_max, ref_pyr.light_max)
    assert peak_fit <= budget + SLACK and peak_info <= budget + SLACK
    frame_bytes = H * W * 3 * 4
    assert peak_day <= budget + 3 * frame_bytes + SLACK      # + the frames the test keeps
    assert peak_pyr <= 12 * MiB + ref_pyr.nbytes + SLACK      # levels 1… are held
    assert lazy.is_lazy


def _with_values(src, dst, basis, spots):
    """A copy of the space file ``src`` with ``{(light, y, x, band): value}`` set (NaN/Inf
    that a space would refuse to write), through OpenImageIO."""
    import OpenImageIO as oiio

    inp = oiio.ImageInput.open(str(src))
    spec = inp.spec()
    px = inp.read_image(0, 0, 0, spec.nchannels, oiio.FLOAT)
    inp.close()
    C = basis.shape[3]
    for (n, y, x, c), v in spots.items():
        px[y, x, basis.channels[n * C + c]] = v
    out = oiio.ImageOutput.create(str(dst))
    assert out.open(str(dst), spec) and out.write_image(px)
    out.close()


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "numpy"])
def test_parallel_decoders_read_the_same_bits(big, tmp_path, monkeypatch, compiled):
    """A read on several decoders (each its own ImageInput, taking the next chunk-aligned step)
    and the compiled or numpy de-interleave give the one-decoder numpy read bit for bit, NaN/Inf
    replaced by 0 and counted the same; ragged row ranges and a light subset in any order."""
    from rendspace_photo.io import lazy as lazy_mod

    path, mem = big
    basis = load_space(path).basis
    monkeypatch.setattr(lazy_mod, "COMPILED_MIN_VALUES", 1 if compiled else 1 << 62)
    lights = [7, 2, 30, 31, 3]
    for y0, y1 in ((0, H), (5, 203), (1000, 1033)):
        for threads in (1, 2, 3):
            np.testing.assert_array_equal(basis.read_rows(y0, y1, threads=threads),
                                          mem.images[:, y0:y1])
            np.testing.assert_array_equal(basis.read_rows(y0, y1, lights, threads=threads),
                                          mem.images[lights, y0:y1])
    B = mem.images[:4, :256].astype(np.float32)
    src, bad = tmp_path / "ok.exr", tmp_path / "bad.exr"
    save_space(RenderingSpace(B, list("abcd")), src, storage="float")
    spots = {(1, 40, 7, 2): np.nan, (3, 200, 0, 0): np.inf, (0, 255, 255, 1): -np.inf}
    _with_values(src, bad, load_space(src).basis, spots)
    for (n, y, x, c), v in spots.items():
        B[n, y, x, c] = v
    lazy = load_space(bad, allow_nonfinite=True).basis
    clean = np.where(np.isfinite(B), B, 0)
    for threads in (1, 3):
        got = lazy.read_rows(0, 256, threads=threads)
        assert np.array_equal(got, clean) and not np.signbit(got[~np.isfinite(B)]).any()
        np.testing.assert_array_equal(lazy.read_rows(0, 256, check_finite=False, threads=threads),
                                      B)
    strict = load_space(bad, allow_nonfinite=True).basis
    strict.allow_nonfinite = False
    with pytest.raises(NonFiniteError, match="^3 NaN/Inf"):
        strict.read_rows(0, 256, threads=3)


def test_block_rows_count_every_decoder(big):
    """The blocks a budget buys leave room for the decoders they run on: block plus
    ``threads`` × the step overhead within the budget, at least a step per decoder, and a
    budget too small for two decoders reads on one."""
    from rendspace_photo.blocks import block_rows, read_overhead, read_threads, row_bytes

    path, _ = big
    basis = load_space(path).basis
    basis.max_threads = 4
    per, step = basis.step_overhead(), 32 * row_bytes(basis)
    assert read_threads(basis, 2 * (per + step) - 1) == 1
    for budget in (12 * MiB, 2 * (per + step), 40 * MiB, 64 * MiB, 1 << 30):
        t = read_threads(basis, budget)
        rows, _ = block_rows(basis, budget)
        assert 1 <= t <= 4 and read_overhead(basis, threads=t) == t * per
        assert rows * row_bytes(basis) + t * per <= budget
        assert t == 1 or rows >= 32 * t
    assert read_threads(basis, 1 << 30) == 4


def test_relight_on_parallel_decoders_within_the_budget(big):
    """A budget that holds three decoders: the streamed relight runs on them (each holding a
    chunk of every channel), bit for bit the in-memory relight, within the budget."""
    from rendspace_photo.blocks import read_threads

    path, mem = big
    ref = relight(mem, WEIGHTS)
    lazy = load_space(path)
    lazy.basis.max_threads = 3
    budget = 64 * MiB
    with memory_limit(budget):
        assert read_threads(lazy.basis, budget - H * W * 3 * 4) == 3
        relight(load_space(path), WEIGHTS)                      # warm (see above)
        got, peak = traced_peak(lambda: relight(lazy, WEIGHTS))
    np.testing.assert_array_equal(got, ref)
    assert peak <= budget + SLACK


def test_refused_before_work_when_it_cannot_fit(big):
    path, _ = big
    lazy = load_space(path)
    with memory_limit(2 * MiB):
        with pytest.raises(InputError, match=r"relight of 48 lights .* memory 16M"):
            relight(lazy)
        with pytest.raises(InputError, match=r"fit of 48 lights"):
            fit(lazy, np.zeros((H, W, 3), np.float32))
        with pytest.raises(InputError, match="exceeds the memory budget"):
            lazy.images
    assert lazy.is_lazy


def _child_peak(body: str) -> int:
    """Peak RSS [bytes] of a fresh process running ``body``: VmHWM, its own high-water mark
    (ru_maxrss would carry this process's peak across fork and exec)."""
    code = ("from rendspace_photo.bench.scale import peak_rss\n" + body +
            "\nprint('RSS', peak_rss())\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    return int([x for x in out.stdout.splitlines() if x.startswith("RSS")][-1].split()[1])


def _cli(args) -> str:
    return f"from rendspace_photo.cli import main\nassert main({args!r}) == 0"


def test_cli_peak_rss_is_bounded(big, tmp_path):
    """The relight command's peak RSS, beyond that of relighting a tiny space, stays within the
    budget while the basis is several times larger; reading the basis whole, measured the
    same way, costs the basis."""
    path, _ = big
    tiny = tmp_path / "tiny.exr"
    save_space(RenderingSpace(np.full((2, 8, 8, 3), 0.5, np.float32), ["a", "b"]), tiny)
    # the base loads every relight kernel (a tiny relight alone is summed in numpy; numba's
    # import and compiled code are ~100 MB of RSS that do not grow with the space)
    base = _child_peak(_cli(["relight", str(tiny), "-o", str(tmp_path / "t.exr")]) +
                       "\nfrom rendspace_photo.warmup import _relight, _spaces\n"
                       "_relight(_spaces())\n")
    budget = 24 * MiB
    peak = _child_peak(_cli(["relight", str(path), "-o", str(tmp_path / "b.exr"),
                             "--memory", "24M"]))
    basis = N * H * W * 3 * 2
    # the budget holds the output, the blocks and the EXR decoder's chunk (read_overhead); the
    # writer's float32 copy of the output comes on top, and the allocator's arenas and the
    # kernels' thread buffers: 5.7 MB measured (before the decoder was counted and bounded to
    # one chunk at a time, its two chunks in flight made 13 MB more than this)
    extra = H * W * 3 * 4 + 8 * MiB
    assert budget + extra < basis / 3
    assert peak - base <= budget + extra
    # the same base (the relight kernels loaded), then the basis read whole
    whole = _child_peak(_cli(["relight", str(tiny), "-o", str(tmp_path / "u.exr")])
                        + "\nfrom rendspace_photo.warmup import _relight, _spaces\n"
                          "_relight(_spaces())\n"
                        + f"\nfrom rendspace_photo import load_space\n"
                          f"assert load_space({str(path)!r}, lazy=False).n_lights == {N}")
    assert whole - base >= basis


_READ_PEAK = """
import sys
import numpy as np
import OpenImageIO as oiio
from rendspace_photo.io.store import load_space

def status(key):
    for line in open("/proc/self/status"):
        if line.startswith(key):
            return int(line.split()[1]) * 1024

oiio.attribute("threads", 4)        # a read spanning four chunks could decode them at once
lazy = load_space(sys.argv[1]).basis
threads = int(sys.argv[2])
lazy.read_rows(0, 128, [0], threads=threads)   # the decoders' own first-use allocations
open("/proc/self/clear_refs", "w").write("5")     # reset VmHWM to the current RSS
now = status("VmRSS")
block = lazy.read_rows(0, 128, [0], threads=threads)
print(status("VmHWM") - now, lazy.read_overhead([0], threads=threads), block.nbytes)
"""


@pytest.mark.skipif(not Path("/proc/self/clear_refs").exists(), reason="Linux /proc only")
@pytest.mark.parametrize("threads", [1, 4])
def test_a_read_costs_no_more_than_its_accounted_overhead(tmp_path, threads):
    """OpenEXR decodes a chunk with every channel of the file, whichever were asked for: one
    light's rows of a 144-light file cost a chunk of all 432 channels. The reader decodes one
    chunk at a time and :meth:`LazyBasis.read_overhead` counts it, so the measured peak of a
    read (in a fresh process) stays within the block plus that overhead however many decoder
    threads OpenImageIO has; on ``threads`` decoders of its own (four steps at once here) the
    overhead counts each."""
    n, h, w = 144, 128, 768
    rng = np.random.default_rng(3)
    B = rng.random((n, h, w, 3), dtype=np.float32).astype(np.float16)
    path = tmp_path / "wide.exr"
    save_space(RenderingSpace(B, [f"l{i:03d}" for i in range(n)]), path)
    out = subprocess.run([sys.executable, "-c", _READ_PEAK, str(path), str(threads)],
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    peak, overhead, block = (int(v) for v in out.stdout.split())
    chunk = 32 * w * n * 3 * 2                 # one PIZ chunk of every channel, as decoded
    assert overhead >= 2 * chunk * threads     # the decoders' buffers are counted …
    assert peak <= overhead + block + 2 * MiB  # … and bound what a read takes
    if threads > 1:                            # (and the decoders did run side by side)
        assert peak > overhead // threads + block


def test_spooled_frames_take_any_float_weights(big):
    """The spool writes float32 products whatever the weights' dtype (a float64 ``Ω`` once wrote
    8-byte values at 4-byte offsets: garbage frames)."""
    from rendspace_photo.daylight.frames import _spooled

    path, mem = big
    omega = np.random.default_rng(3).uniform(0, 1, (3, N))            # float64
    ref = list(day_frames(mem, omega))
    lazy = load_space(path)
    with memory_limit(20 * MiB):
        got = [f.copy() for f in _spooled(lazy.basis, omega, 20 * MiB, mem.images.shape[1:])]
    assert len(got) == 3
    for a, b in zip(got, ref):
        assert np.isfinite(a).all()
        assert float(np.abs(a - b).max() / np.abs(b).max()) <= N * 2.0 ** -24
