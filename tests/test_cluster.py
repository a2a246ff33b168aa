"""The cluster path (rendspace_photo.cluster): Dask results against the local ones.

A two-worker ``distributed.LocalCluster`` with ``processes=False`` (two worker threads in this
process: starting worker processes costs seconds of imports each on the 2-core test machine; the
tasks, their pickled arguments and the client–scheduler protocol are the same). The space file is
read by path in the tasks, as on a real cluster. Budgets are small so that every pass has
several row blocks.

Equalities: a relight and the day frames are bit for bit (each row block is the same sum of the
same values); the float64 reductions (Gram, right-hand sides, statistics) are added in a tree
instead of in stream order, so they agree to float64 rounding: the terms are non-negative
(basis values ≥ 0, squares) or sums of at most a few thousand of them, and reassociating k
partial sums moves a sum of non-negative terms by at most k·2⁻⁵³ relative; 1e-12 leaves room for
the signed cross terms of the right-hand sides (targets ≥ 0 here too).
"""
from __future__ import annotations

import sys
import threading

import numpy as np
import pytest

from rendspace_photo import LightInfo, RenderingSpace, cluster, load_space, relight, save_space
from rendspace_photo.analysis import space_report
from rendspace_photo.budget import memory_limit, parse_memory
from rendspace_photo.daylight.animate import day_frames
from rendspace_photo.errors import InputError, MissingExtraError
from rendspace_photo.inverse.fit import fit
from rendspace_photo.inverse.normal import gram_pass, rhs_pass

distributed = pytest.importorskip("distributed")

RTOL_TREE = 1e-12   # float64 sums reassociated in a tree (module docstring)
BUDGET = "4M"       # several row blocks of the 4 × 400 × 256 test space


@pytest.fixture(scope="module")
def local_cluster():
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                  dashboard_address=":0") as lc:
        yield lc.scheduler_address


@pytest.fixture(scope="module")
def space_file(tmp_path_factory):
    rng = np.random.default_rng(11)
    imgs = rng.uniform(0.0, 1.0, (4, 400, 256, 3)).astype(np.float32)
    imgs[1, :150] = 0.0                    # dark tiles: the activity map differs per block
    imgs[3, :, :100] *= 1e-3
    sp = RenderingSpace(imgs, ["key", "fill", "rim", "amb"],
                        lights=[LightInfo(), LightInfo(), LightInfo(), LightInfo(kind="ambient")])
    path = tmp_path_factory.mktemp("cluster") / "space.exr"
    save_space(sp, path)
    return path


@pytest.fixture(scope="module")
def target(space_file):
    sp = load_space(space_file, lazy=False)
    rng = np.random.default_rng(5)
    x = np.array([0.4, 1.3, 0.7, 0.2])
    img = np.einsum("n,nhwc->hwc", x, sp.images.astype(np.float64))
    return (img + rng.uniform(0, 0.02, img.shape)).astype(np.float32)


WEIGHTS = {"key": 0.5, "fill": [1.0, 2.0, 3.0], "rim": {"kelvin": 3200}}


def test_relight_is_bit_for_bit(space_file, local_cluster):
    lz = load_space(space_file)
    with memory_limit(BUDGET):
        local = relight(lz, WEIGHTS)
        remote = relight(lz, WEIGHTS, scheduler=local_cluster)
        with cluster.use_scheduler("threads"):
            threads = relight(lz, WEIGHTS)
    assert remote.dtype == np.float32 and remote.shape == local.shape
    assert np.array_equal(remote, local)
    assert np.array_equal(threads, local)


def test_relight_in_small_blocks_of_an_odd_width_is_bit_for_bit(tmp_path, local_cluster):
    """236 px (708 values a row, not a multiple of the kernel's 96-value block) and a budget
    that leaves a task 30 rows: rounded to 24, whole 96-value blocks, the in-memory kernel's
    values (30-row blocks differ by rounding)."""
    from rendspace_photo.relight import resolve_for
    from rendspace_photo.relight.kernel import weighted_sum

    rng = np.random.default_rng(4)
    path = tmp_path / "odd.exr"
    save_space(RenderingSpace(rng.uniform(0.1, 1.0, (8, 400, 236, 3)).astype(np.float32),
                              [f"l{i}" for i in range(8)]), path)
    w = {f"l{i}": float(x) for i, x in enumerate(rng.uniform(0.2, 1.5, 8))}
    whole = load_space(path, lazy=False)
    local = weighted_sum(whole.images, resolve_for(whole, w))   # one call, the whole image
    lz = load_space(path)
    with memory_limit("8M"):    # below twice the half basis: the kernel, not the numpy path
        remote = relight(lz, w, scheduler=local_cluster)
    assert np.array_equal(remote, local)


def test_relight_of_a_small_space_matches_its_numpy_path(space_file, local_cluster):
    sp = load_space(space_file, lazy=False)       # 1.2 M values: the numpy path locally
    local = relight(sp, WEIGHTS)
    assert np.array_equal(relight(sp, WEIGHTS, scheduler=local_cluster), local)


def test_fit_passes_agree_to_float64_rounding(space_file, target, local_cluster):
    lz = load_space(space_file)
    mask = np.ones(target.shape[:2])
    mask[:40] = 0.0
    mask[200:260, 30:90] = 0.5
    with memory_limit(BUDGET):
        for mode, w in (("scalar", None), ("rgb", mask), ("matrix", mask)):
            local = gram_pass(mode, lz.basis, target, w)
            with cluster.use_scheduler(local_cluster):
                remote = gram_pass(mode, lz.basis, target, w)
                b_r, tt_r = rhs_pass(mode, lz.basis, target, w)
            b_l, tt_l = rhs_pass(mode, lz.basis, target, w)
            assert len(remote) == len(local)
            for p, q in zip(remote, local):
                np.testing.assert_allclose(p.G, q.G, rtol=RTOL_TREE)
                np.testing.assert_allclose(p.b, q.b, rtol=RTOL_TREE)
                np.testing.assert_allclose(p.tt, q.tt, rtol=RTOL_TREE)
            for x, y in zip(b_r + tt_r, b_l + tt_l):
                np.testing.assert_allclose(x, y, rtol=RTOL_TREE)


def test_fit_result_equals_the_local_one(space_file, target, local_cluster):
    lz = load_space(space_file)
    with memory_limit("16M"):           # the fit holds its target and fitted image
        local = fit(lz, target, mode="rgb")
        remote = fit(lz, target, mode="rgb", scheduler=local_cluster)
    # κ ≈ 4 here: the solve moves a 1e-12 change of G and b by well under 1e-9 relative
    for name in local.weights:
        np.testing.assert_allclose(remote.weights[name], local.weights[name], rtol=1e-9)
    assert remote.residual_rms == pytest.approx(local.residual_rms, rel=1e-9)


def test_info_equals_the_local_report(space_file, local_cluster):
    with memory_limit(BUDGET):
        local = space_report(load_space(space_file))
        remote = space_report(load_space(space_file), scheduler=local_cluster)
    assert remote["rank"] == local["rank"] and remote["dead"] == local["dead"]
    assert remote["condition"] == pytest.approx(local["condition"], rel=1e-9)
    for a, b in zip(remote["lights"], local["lights"]):
        assert a["max"] == b["max"]                     # a maximum does not depend on order
        np.testing.assert_allclose(a["mean"], b["mean"], rtol=RTOL_TREE)
        assert a["energy_share"] == pytest.approx(b["energy_share"], rel=RTOL_TREE)


def test_day_frames_are_bit_for_bit(space_file, local_cluster):
    lz = load_space(space_file)
    W = np.random.default_rng(2).uniform(0.0, 1.0, (6, 4))
    with memory_limit("4M"):
        local = np.stack(list(day_frames(lz, W, budget_bytes=2 << 20)))
        with cluster.use_scheduler(local_cluster):
            remote = np.stack(list(day_frames(lz, W, budget_bytes=2 << 20)))
    assert np.array_equal(remote, local)


@pytest.mark.slow
def test_processes_scheduler(space_file):
    lz = load_space(space_file)
    with memory_limit(BUDGET):
        local = relight(lz, WEIGHTS)
        remote = relight(lz, WEIGHTS, scheduler="processes")
    assert np.array_equal(remote, local)


def test_blocks_share_the_budget_between_workers(space_file, local_cluster):
    lz = load_space(space_file)
    with memory_limit(BUDGET):
        alone = cluster.task_rows(lz.basis)
        with cluster.use_scheduler(local_cluster) as sch:
            assert sch.workers == 2
            shared = cluster.task_rows(lz.basis)
    assert shared * lz.basis.row_bytes() * 2 * sch.workers <= parse_memory(BUDGET) // 4
    assert shared < alone


@pytest.mark.parametrize("name", ["", "thread", "tcp://", "a b:1", "http://x y"])
def test_unknown_scheduler_is_refused(name):
    with pytest.raises(InputError, match="scheduler"):
        with cluster.use_scheduler(name):
            pass


def test_unreachable_address_fails_within_the_timeout():
    """An address with nothing listening: a clear InputError, not a hang."""
    box = {}

    def connect():
        try:
            with cluster.use_scheduler("tcp://127.0.0.1:9", timeout=1.0):
                box["ok"] = True
        except InputError as exc:
            box["error"] = str(exc)

    t = threading.Thread(target=connect, daemon=True)
    t.start()
    t.join(60.0)   # a bound on a hang, not a timing: the connect gives up after 1 s
    assert not t.is_alive()
    assert "cannot reach the Dask scheduler at 'tcp://127.0.0.1:9' within 1 s" in box["error"]
    assert "dask-scheduler" in box["error"]


def test_without_dask_the_extra_is_named(monkeypatch, space_file):
    monkeypatch.setitem(sys.modules, "dask", None)
    with pytest.raises(MissingExtraError, match=r"pip install 'rendspace_photo\[cluster\]'"):
        relight(load_space(space_file), WEIGHTS, scheduler="threads")


# --- the command line ------------------------------------------------------------------------
def test_cli_relight_one_and_many_looks(tmp_path, cli, space_file, local_cluster):
    from helpers import read_pixels

    look = tmp_path / "warm.json"
    look.write_text('{"weights": {"key": 0.5, "rim": {"kelvin": 3200}}}')
    cool = tmp_path / "cool.json"
    cool.write_text('{"weights": {"fill": [0.2, 0.4, 1.0]}}')
    for sched, tag in ((None, "local"), (local_cluster, "dask")):
        extra = [] if sched is None else ["--scheduler", sched]
        res = cli("relight", space_file, "-o", tmp_path / f"{tag}.exr", "--look", look,
                  "--memory", "8M", *extra)
        assert res.code == 0, res.err
        res = cli("relight", space_file, "-o", tmp_path / f"{tag}/", "--look", look, "--look",
                  cool, "--memory", "8M", *extra)
        assert res.code == 0, res.err
    assert np.array_equal(read_pixels(tmp_path / "dask.exr")[0],
                          read_pixels(tmp_path / "local.exr")[0])
    for name in ("warm.exr", "cool.exr"):
        assert np.array_equal(read_pixels(tmp_path / "dask" / name)[0],
                              read_pixels(tmp_path / "local" / name)[0])


def test_cli_info_and_fit(tmp_path, cli, space_file, target, local_cluster):
    import json

    from helpers import write_exr

    t = write_exr(tmp_path / "target.exr", target)
    reps = {}
    for sched in (None, local_cluster):
        extra = [] if sched is None else ["--scheduler", sched]
        res = cli("info", space_file, "--json", "--memory", "8M", *extra)
        assert res.code == 0, res.err
        out = tmp_path / f"fit_{len(reps)}.json"
        fres = cli("fit", space_file, t, "-o", out, "--memory", "32M", *extra)
        assert fres.code == 0, fres.err
        reps[sched] = (json.loads(res.out), json.loads(out.read_text()))
    (info_l, fit_l), (info_d, fit_d) = reps[None], reps[local_cluster]
    assert info_d["rank"] == info_l["rank"]
    assert info_d["condition"] == pytest.approx(info_l["condition"], rel=1e-9)
    for name, w in fit_l["weights"].items():
        assert fit_d["weights"][name] == pytest.approx(w, rel=1e-9)


def test_cli_daylight_frames(tmp_path, cli, sun_space, local_cluster):
    from helpers import read_pixels

    space, _ = sun_space
    args = ["2026-06-21T09:00:00+02:00", "2026-06-21T15:00:00+02:00", "2h", "--lat", "48.85",
            "--lon", "2.35", "--frame-format", "exr"]
    assert cli("daylight", space, "--frames", *args, "-o", tmp_path / "local").code == 0
    res = cli("daylight", space, "--frames", *args, "-o", tmp_path / "dask", "--scheduler",
              local_cluster)
    assert res.code == 0, res.err
    frames = sorted(p.name for p in (tmp_path / "local").glob("frame_*.exr"))
    assert len(frames) == 4
    for name in frames:
        assert np.array_equal(read_pixels(tmp_path / "dask" / name)[0],
                              read_pixels(tmp_path / "local" / name)[0])


def test_cli_bad_schedulers(tmp_path, cli, space_file, monkeypatch):
    from helpers import assert_clean_error

    out = tmp_path / "out.exr"
    assert_clean_error(cli("relight", space_file, "-o", out, "--scheduler", "thread"),
                       contains="--scheduler")
    monkeypatch.setattr(cluster, "CONNECT_TIMEOUT", 1.0)
    assert_clean_error(cli("info", space_file, "--scheduler", "tcp://127.0.0.1:9"),
                       contains="cannot reach the Dask scheduler")
    monkeypatch.setitem(sys.modules, "dask", None)
    res = cli("fit", space_file, space_file, "-o", tmp_path / "f.json", "--scheduler", "threads")
    assert res.code == 1 and res.err.count("\n") == 1
    assert "error: " in res.err and "pip install 'rendspace_photo[cluster]'" in res.err
    assert "--scheduler" in res.err
    assert not out.exists() and not (tmp_path / "f.json").exists()
