"""The cluster path: the row blocks of a basis as a Dask array, run on a Dask scheduler.

The streaming passes (:mod:`rendspace_photo.blocks`) run here by default. Inside
:func:`use_scheduler` — or with ``scheduler=`` on :func:`rendspace_photo.relight`,
:func:`rendspace_photo.inverse.fit.fit`, :func:`rendspace_photo.analysis.space_report` and
:func:`rendspace_photo.daylight.animate.render_day` (the commands' ``--scheduler``) — they run on
Dask instead:

* ``'threads'`` — Dask's thread pool in this process;
* ``'processes'`` — a pool of worker processes on this machine (one per core);
* an address (``tcp://host:8786``, ``host:8786``, ``inproc://…``) or a ``distributed.Client`` —
  the workers of a ``dask.distributed`` cluster (docs/cluster.md).

:func:`basis_array` is the basis as a ``dask.array`` chunked into the same row blocks that
:func:`rendspace_photo.blocks.block_rows` cuts; each task opens the space file by its path and
reads its block through :meth:`rendspace_photo.io.lazy.LazyBasis.read_rows` (so the workers need
the file at the same path: shared storage). :func:`map_blocks` runs a function on every block
and hands the results back in row order, a few blocks at a time (the caller writes each into
its place: outputs assembled in order, memory bounded); :func:`tree_reduce` combines per-block
results in a fixed binary tree (Gram matrices, right-hand sides, statistics: the tree's order,
not the stream's, so float64 sums agree with the local pass to rounding, not bit for bit).

Dask and ``distributed`` are the ``cluster`` extra; nothing here imports them until a scheduler
is used, so the commands without ``--scheduler`` never load them.
"""
from __future__ import annotations

import contextlib
import contextvars
import functools
import os
import re
import uuid
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field

import numpy as np

from .errors import InputError, MissingExtraError, param

__all__ = ["Scheduler", "use_scheduler", "current_scheduler", "parse_scheduler", "basis_array",
           "map_blocks", "tree_reduce", "task_budget", "task_rows", "add", "scheduled",
           "SCHEDULERS", "CONNECT_TIMEOUT"]

#: The local schedulers by name; anything else must be a scheduler address.
SCHEDULERS = ("threads", "processes")
#: Seconds to wait for a cluster's scheduler before refusing (``use_scheduler(timeout=…)``).
CONNECT_TIMEOUT = 10.0
_ADDRESS = re.compile(r"^(?:(tcp|tls|ucx|inproc|ws|wss)://)?[^\s/:]+(?::\d+)?(?:/[^\s]*)?$")
_CURRENT: contextvars.ContextVar[Scheduler | None] = contextvars.ContextVar(
    "rendspace_scheduler", default=None)


@dataclass
class Scheduler:
    """A scheduler in force: what ``dask.compute`` is given, and how many tasks run at once.

    Attributes
    ----------
    name : str
        ``'threads'``, ``'processes'`` or the cluster's address.
    workers : int
        Tasks that run at the same time (threads of the cluster, or local cores).
    compute : dict
        Keyword arguments of ``dask.compute`` (``scheduler=``, ``pool=``, ``num_workers=``).
    """

    name: str
    workers: int
    compute: dict = field(default_factory=dict)


def _dask(what: str = "the cluster path"):
    """``dask`` with ``dask.array``, or the error that says which extra installs it."""
    try:
        import dask
        import dask.array  # noqa: F401
    except ImportError:
        raise MissingExtraError(
            f"{what} ({param('scheduler')}) needs dask, an optional dependency: "
            "pip install 'rendspace_photo[cluster]'") from None
    return dask


def parse_scheduler(text) -> str:
    """``'threads'``, ``'processes'`` or a scheduler address, checked; InputError otherwise."""
    s = str(text).strip()
    if s in SCHEDULERS or (s and _ADDRESS.match(s) and (":" in s or "://" in s)):
        return s
    raise InputError(f"unknown {param('scheduler')} {text!r}: give threads, processes or a "
                     "Dask scheduler's address such as tcp://host:8786")


def _local(name: str, stack: contextlib.ExitStack) -> Scheduler:
    cores = max(1, os.cpu_count() or 1)
    if name == "threads":
        return Scheduler(name, cores, {"scheduler": "threads", "num_workers": cores})
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    # one pool for the whole context: Dask would start (and import into) new processes per call
    pool = stack.enter_context(ProcessPoolExecutor(
        cores, mp_context=multiprocessing.get_context("spawn")))
    return Scheduler(name, cores, {"scheduler": "processes", "pool": pool})


def _connect(address: str, timeout: float, stack: contextlib.ExitStack) -> Scheduler:
    try:
        from distributed import Client
    except ImportError:
        raise MissingExtraError(
            f"a scheduler address ({param('scheduler')}) needs distributed, an optional "
            "dependency: pip install 'rendspace_photo[cluster]'") from None
    try:
        client = Client(address, timeout=timeout, set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:
        raise InputError(
            f"cannot reach the Dask scheduler at {address!r} within {timeout:g} s "
            f"({type(exc).__name__}); start one with 'dask-scheduler' and workers with "
            f"'dask-worker {address}', or give {param('scheduler')} threads") from None
    stack.callback(client.close)
    return _from_client(client, address)


def _from_client(client, name: str) -> Scheduler:
    threads = sum(client.nthreads().values()) or 1
    return Scheduler(name, int(threads), {"scheduler": client})


@contextlib.contextmanager
def use_scheduler(scheduler, *, timeout: float | None = None) -> Iterator[Scheduler | None]:
    """Run the streaming passes of the block on ``scheduler``.

    Parameters
    ----------
    scheduler : str, distributed.Client or None
        ``'threads'``, ``'processes'``, a scheduler address or a client; None keeps the one in
        force (the local path, outside any context).
    timeout : float, optional
        Seconds to wait for a cluster's scheduler (default :data:`CONNECT_TIMEOUT`).

    Raises
    ------
    InputError
        An unknown name, or a scheduler that does not answer within ``timeout`` (before any
        work).
    MissingExtraError
        Dask (or ``distributed``, for an address) is not installed.
    """
    if scheduler is None:
        yield _CURRENT.get()
        return
    with contextlib.ExitStack() as stack:
        if hasattr(scheduler, "nthreads") and hasattr(scheduler, "submit"):   # a Client
            _dask()
            comm = getattr(scheduler, "scheduler", None)
            sch = _from_client(scheduler, str(getattr(comm, "address", None) or "client"))
        else:
            name = parse_scheduler(scheduler)
            _dask()
            sch = (_local(name, stack) if name in SCHEDULERS else
                   _connect(name, CONNECT_TIMEOUT if timeout is None else float(timeout), stack))
        token = _CURRENT.set(sch)
        try:
            yield sch
        finally:
            _CURRENT.reset(token)


def scheduled(fn: Callable) -> Callable:
    """Give ``fn`` a keyword ``scheduler`` (default None: the one in force): the call runs in
    :func:`use_scheduler` of it."""
    @functools.wraps(fn)
    def call(*args, scheduler=None, **kwargs):
        with use_scheduler(scheduler):
            return fn(*args, **kwargs)
    return call


def current_scheduler() -> Scheduler | None:
    """The scheduler in force, or None for the local path."""
    return _CURRENT.get()


def task_budget(avail: int, sch: Scheduler) -> int:
    """Bytes of one task's block when ``avail`` bytes are left for blocks: the tasks running at
    once, and the results of as many waiting to be collected, share them."""
    return max(1, int(avail) // (2 * max(1, sch.workers)))


def task_rows(basis, avail: int | None = None, *, lights=None, align_values: int = 1,
              extra_row_bytes: int = 0) -> int:
    """Rows per task's block on the scheduler in force: :func:`task_budget` of ``avail`` (default
    a quarter of the memory budget), at most :data:`~rendspace_photo.blocks.BLOCK_BYTES` per
    block, aligned as :func:`~rendspace_photo.blocks.block_rows` aligns them.
    ``extra_row_bytes``: what a task's result holds per row besides the block."""
    from .blocks import BLOCK_BYTES, block_rows, row_bytes
    from .budget import current_budget

    sch = current_scheduler()
    avail = current_budget() // 4 if avail is None else int(avail)
    share = min(BLOCK_BYTES, task_budget(avail, sch) if sch is not None else avail)
    if extra_row_bytes:   # scale the share so that block and result fit it together
        rb = max(1, row_bytes(basis, lights))
        share = max(1, share * rb // (rb + int(extra_row_bytes)))
    return block_rows(basis, share, lights=lights, align_values=align_values)[0]


def add(a, b):
    """``a + b`` of per-block results: arrays and numbers, or lists, tuples and dicts of them
    (element by element)."""
    if isinstance(a, dict):
        return {k: add(a[k], b[k]) for k in a}
    if isinstance(a, (list, tuple)):
        return type(a)(add(x, y) for x, y in zip(a, b))
    return a + b


class _Rows:
    """What ``dask.array.from_array`` slices: row blocks of a basis (an ndarray or a lazy
    basis, whose tasks open its file by path), of some lights."""

    ndim = 4

    def __init__(self, basis, lights=None):
        self.basis = basis
        self.lights = None if lights is None else np.asarray(lights, dtype=np.int64)
        N, H, W, C = basis.shape
        self.shape = (N if lights is None else len(self.lights), H, W, C)
        self.dtype = np.dtype(basis.dtype)

    def __getitem__(self, index):
        from .blocks import read_rows

        rows = index[1] if isinstance(index, tuple) and len(index) > 1 else slice(None)
        y0, y1, _ = rows.indices(self.shape[1])
        if y1 <= y0:
            return np.empty((self.shape[0], 0) + self.shape[2:], self.dtype)
        block = read_rows(self.basis, y0, y1, self.lights)
        return block if not isinstance(index, tuple) else block[(index[0], slice(None))
                                                                 + tuple(index[2:])]


def basis_array(basis, rows: int, *, lights=None):
    """The basis as a ``dask.array`` of row blocks ``(n, rows, W, C)`` (the last may be
    shorter), ``n`` = the lights read (default all)."""
    da = _dask().array
    src = _Rows(basis, lights)
    n, H, W, C = src.shape
    return da.from_array(src, chunks=(n, int(rows), W, C), lock=False, asarray=False,
                         name=f"rendspace-rows-{uuid.uuid4().hex}",
                         meta=np.empty((0, 0, 0, 0), src.dtype))


def _task(fn, block, *args):
    """One block's work, run with the local path in force (a task never schedules more tasks)."""
    token = _CURRENT.set(None)
    try:
        return fn(np.asarray(block), *args)
    finally:
        _CURRENT.reset(token)


def _block_tasks(basis, rows: int, fn: Callable, args: Sequence, row_args: Sequence, lights):
    """One delayed result per row block, in row order: ``fn(block, *row_args[y0:y1], *args)``."""
    dask = _dask()
    da = dask.array
    B = basis_array(basis, rows, lights=lights)
    pairs: list = [B, "nhwc"]
    for k, a in enumerate(row_args):           # arrays cut into the same rows as the basis
        a = np.asarray(a)
        arr = da.from_array(a, chunks=(B.chunks[1],) + a.shape[1:],
                            name=f"rendspace-rowarg-{uuid.uuid4().hex}")
        pairs += [arr, "h" + "".join(chr(ord("A") + k * 4 + i) for i in range(a.ndim - 1))]
    for a in args:
        pairs += [a, None]
    res = da.blockwise(_task, "h", fn, None, *pairs, dtype=object, concatenate=True,
                       meta=np.empty((0,), object))
    return list(res.to_delayed(optimize_graph=True).ravel())


def map_blocks(basis, rows: int, fn: Callable, *args, row_args: Sequence = (), lights=None
               ) -> Iterator[tuple[int, int, object]]:
    """Yield ``(y0, y1, fn(block, *row_args[y0:y1], *args))`` for every row block, in order.

    Blocks are computed on the scheduler in force, ``2 · workers`` at a time, so at most that
    many results wait on the caller.
    """
    dask = _dask()
    sch = current_scheduler()
    kw = {} if sch is None else sch.compute
    tasks = _block_tasks(basis, rows, fn, args, row_args, lights)
    H = basis.shape[1]
    wave = 2 * (1 if sch is None else sch.workers)
    for i0 in range(0, len(tasks), wave):
        done = dask.compute(*tasks[i0:i0 + wave], **kw)
        for i, r in enumerate(done, start=i0):
            yield i * rows, min(H, (i + 1) * rows), r
        del done


def tree_reduce(basis, rows: int, fn: Callable, *args, combine: Callable, row_args=(),
                lights=None):
    """``fn`` of every row block, combined pairwise in a fixed binary tree of tasks (block ``2i``
    with ``2i + 1``, then the pairs, …): one result, the same whatever the scheduler."""
    dask = _dask()
    sch = current_scheduler()
    parts = _block_tasks(basis, rows, fn, args, row_args, lights)
    node = dask.delayed(combine, pure=True)
    while len(parts) > 1:
        parts = [node(parts[i], parts[i + 1]) if i + 1 < len(parts) else parts[i]
                 for i in range(0, len(parts), 2)]
    return dask.compute(parts[0], **({} if sch is None else sch.compute))[0]
