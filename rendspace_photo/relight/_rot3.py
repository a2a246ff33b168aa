"""3×3 colour-matrix and RGB weights on interleaved RGB in runs of 8 pixels: rotated accumulators.

For 3×3 weights ``W_n`` (paper eq. 4 over the ring of 3×3 matrices, §5.3) the relit value at
``k = 3p + r`` (pixel ``p``, band ``r``) is ``out[k] = Σ_n Σ_c W_n[r, c] · B_n[3p + c]``. Read
straight from the interleaved basis, that needs the three bands of each pixel side by side:
stride-3 loads, which the CPU makes with shuffles that cost more than the multiply-adds
(``rendspace bench``, ``relight`` rows: the kernel this replaces ran at 0.18–0.43 of the read
bound on half storage). Here every value is instead multiplied where it lies. Each value
``B_n[k]`` of band ``c = k mod 3`` feeds three *rotated* accumulators

    U_s[k] = Σ_n W_n[(c + s) mod 3, c] · B_n[k],        s = 0, 1, 2,

whose weights are period-3 rows (:func:`rotated_weights`): three vector multiply-adds per
vector of values, contiguous loads, no shuffle per light. After the last light the rotations
are undone once per pixel, ``out[3p + r] = Σ_c U_{(r − c) mod 3}[3p + c]``, that is

    out[k] = U_0[k] + U_1[k + 2 if r = 0 else k − 1] + U_2[k − 2 if r = 2 else k + 1],

— a fixed permutation within each run of 24 values (8 pixels), paid once whatever the number
of lights.

:func:`rot3_chunks` emits that loop in LLVM IR: for each run of 24 values, nine 8-lane float
accumulators held in registers over a group of lights (three loads of the light's values —
half converted by ``fpext``, the CPU's ``vcvtph2ps`` — and nine multiply-adds against its
rotated weights, with no shuffle in the loop over lights), then either kept for the next group
or un-rotated (three shuffles per vector, once per run) and written. :func:`rgb3_kernel` runs it
over the tiles. An output larger than the caches (:data:`STREAM_VALUES`) is written with
non-temporal stores (``vmovntps``, 16 bytes each, fenced with ``sfence`` at the end of every call):
an ordinary store first reads the line it writes, which on half storage adds a quarter to the
bytes the kernel moves (a float32 output is an eighth of a 16-light half basis, read and written
back); the figures, with and without, are in docs/benchmarks.md. The multiply-adds are
``llvm.fmuladd``: fused where the CPU has FMA (x86-64 with FMA3, ARMv8), in light order, so on
a given machine the sums do not depend on the group size. LLVM lowers the 8-lane vectors to
what the CPU has, so nothing is built at install; on a CPU with 16 vector registers of 128 bits
(SSE, NEON) the nine accumulators take two registers each and some spill to the stack —
slower, still exact to the same rounding.

The kernel :func:`rgb3_kernel` lives here, next to the IR it calls, because numba's disk cache
checks the source file of a cached kernel only: a kernel in another file would keep running
the loop compiled before an edit of this one.
"""
from __future__ import annotations

import platform

import numba as nb
import numpy as np
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

from ..halfbits import to_f32 as _to_f32
from ._jit import CACHE, FASTMATH, active_lights

__all__ = ["CHUNK", "STREAM_VALUES", "rotated_weights", "diagonal_weights", "rot3_chunks",
           "diag3_chunks", "rgb3_kernel"]

#: Values per run (8 pixels of 3 bands: three 8-lane vectors).
CHUNK = 24
#: Rotated weights per light: 3 rotations × :data:`CHUNK` values.
_PER_LIGHT = 3 * CHUNK
#: Outputs of at least this many values (8 MiB of float32) are written with non-temporal stores:
#: larger than the L2 caches, and swept out of the last level by the basis read after them.
STREAM_VALUES = 1 << 21
#: Non-temporal stores and ``sfence`` are emitted on x86-64 only; elsewhere ``stream`` is ignored.
_NT_STORES = platform.machine().lower() in ("x86_64", "amd64")

_F8 = ir.VectorType(ir.FloatType(), 8)
_I64 = ir.IntType(64)
# where out[k] takes its U_1 and U_2 terms, k = 0 … 23 (see the module docstring)
_FROM_U1 = [k + 2 if k % 3 == 0 else k - 1 for k in range(CHUNK)]
_FROM_U2 = [k - 2 if k % 3 == 2 else k + 1 for k in range(CHUNK)]


def rotated_weights(W9: np.ndarray) -> np.ndarray:
    """The period-3 weight rows of :func:`rot3_chunks`, 64-byte aligned.

    Parameters
    ----------
    W9 : (N, 9) array_like
        Each light's 3×3 matrix, row-major (``W9[n, 3r + c] = W_n[r, c]``).

    Returns
    -------
    (N · 72,) ndarray of float32
        ``w[72 n + 24 s + k] = W_n[(c + s) mod 3, c]`` with ``c = k mod 3``.
    """
    W = np.asarray(W9, np.float32).reshape(-1, 3, 3)
    c = np.arange(CHUNK) % 3
    return _aligned(np.stack([W[:, (c + s) % 3, c] for s in range(3)], axis=1))  # (N, 3, 24)


def diagonal_weights(d: np.ndarray) -> np.ndarray:
    """The weight rows of :data:`diag3_chunks` for per-band weights on RGB, 64-byte aligned.

    Parameters
    ----------
    d : (N, 3) array_like
        Each light's band weights (the diagonal of its matrix).

    Returns
    -------
    (N · 24,) ndarray of float32
        ``w[24 n + k] = d[n, k mod 3]``.
    """
    return _aligned(np.tile(np.asarray(d, np.float32).reshape(-1, 3), (1, CHUNK // 3)))


def _aligned(rows: np.ndarray) -> np.ndarray:
    flat = rows.reshape(-1)
    buf = np.empty(flat.size + 16, np.float32)
    off = (-(buf.ctypes.data // 4)) % 16          # 32-byte vector loads never split a line
    out = buf[off:off + flat.size]
    out[:] = flat
    return out


def _vec_ptr(builder, ptr, ty):
    return builder.bitcast(ptr, ty.as_pointer())


def _gather24(builder, vecs, src):
    """The three 8-vectors ``v[src[8j : 8j + 8]]`` of the 24 lanes of ``vecs`` side by side."""
    i32 = ir.IntType(32)
    lo = builder.shuffle_vector(vecs[0], vecs[1],
                                ir.Constant(ir.VectorType(i32, 16), list(range(16))))
    hi = builder.shuffle_vector(vecs[2], vecs[2],
                                ir.Constant(ir.VectorType(i32, 16), list(range(8)) * 2))
    return [builder.shuffle_vector(lo, hi, ir.Constant(ir.VectorType(i32, 8),
                                                       src[8 * j:8 * j + 8]))
            for j in range(3)]


def _chunks_intrinsic(nrot: int):
    """The compiled run loop with ``nrot`` rotations: 3 for 3×3 weights, 1 for diagonal ones."""

    def chunks(typingctx, B, L, idx, g0, g1, j0, n_chunks, wrot, U, first, last, stream, out):
        return _typed(nrot, B, L, idx, g0, g1, j0, n_chunks, wrot, U, first, last, stream, out)

    chunks.__name__ = chunks.__qualname__ = "rot3_chunks" if nrot == 3 else "diag3_chunks"
    chunks.__doc__ = _ROT3_DOC if nrot == 3 else _DIAG3_DOC
    return intrinsic(chunks)


_ROT3_DOC = """Rotated-accumulator sums over the lights ``idx[g0:g1]`` of ``n_chunks`` runs.

    Compiled only. For run ``q`` (values ``j0 + 24q …``): start from zero if ``first``, else
    from ``U[72q : 72q + 72]``; add every light's three rotated products; then if ``last``
    write the un-rotated sums to ``out[j0 + 24q : j0 + 24q + 24]``, else keep them in ``U``.

    Parameters
    ----------
    B : (N · L,) array of float32, or of uint16 (half bits)
        The basis, flat, light ``n`` at ``n · L``.
    L : int64
        Values per light.
    idx : (N,) array of int64
        Light indices; ``idx[g0:g1]`` are summed, in that order.
    g0, g1, j0, n_chunks : int64
    wrot : (N · 72,) array of float32
        From :func:`rotated_weights`.
    U : array of float32
        The runs' rotated sums between groups of lights (72 per run; unused if ``first`` and
        ``last``).
    first, last : int64
        Non-zero for the first and the last group of lights.
    stream : int64
        Non-zero to write ``out`` with non-temporal stores (on x86-64, where ``out[j0]`` is
        16-byte aligned; otherwise ordinary stores), fenced before returning.
    out : array of float32
        The output, flat.
    """

_DIAG3_DOC = """:func:`rot3_chunks` for diagonal (per-band) weights on RGB: the rotation 0 alone.

    ``wrot`` is :func:`diagonal_weights` (24 values per light), ``U`` holds 24 values per run,
    and the sums are written as they are (nothing to un-rotate): three vector multiply-adds
    per run and light.
    """


def _typed(nrot, B, L, idx, g0, g1, j0, n_chunks, wrot, U, first, last, stream, out):
    ok = (isinstance(B, types.Array) and B.ndim == 1 and B.dtype in (types.float32, types.uint16)
          and all(isinstance(a, types.Array) and a.ndim == 1 and a.layout == "C"
                  for a in (B, idx, wrot, U, out))
          and U.mutable and out.mutable and idx.dtype == types.int64
          and all(a.dtype == types.float32 for a in (wrot, U, out))
          and all(isinstance(a, types.Integer)
                  for a in (L, g0, g1, j0, n_chunks, first, last, stream)))
    if not ok:
        return None
    sig = types.void(B, L, idx, g0, g1, j0, n_chunks, wrot, U, first, last, stream, out)
    half = B.dtype == types.uint16
    nacc = 3 * nrot                 # 8-lane accumulators: 3 vectors of a run per rotation
    per = nrot * CHUNK              # weights per light, and sums kept per run

    def codegen(context, builder, signature, args):
        Ba, La, idxa, g0a, g1a, j0a, nch, wa, Ua, firsta, lasta, streama, outa = [
            context.cast(builder, v, t, types.int64) if isinstance(t, types.Integer) else v
            for v, t in zip(args, signature.args)]
        ty = signature.args
        bd, idd, wd, ud, od = [context.make_array(ty[i])(context, builder, a).data
                               for i, a in ((0, Ba), (2, idxa), (7, wa), (8, Ua), (12, outa))]
        fma = cgutils.get_or_insert_function(
            builder.module, ir.FunctionType(_F8, [_F8, _F8, _F8]), "llvm.fmuladd.v8f32")
        acc = cgutils.alloca_once(builder, _F8, size=nacc)   # promoted to registers by LLVM
        zero = ir.Constant(_F8, [0.0] * 8)
        const = [ir.Constant(_I64, v) for v in range(nacc)]
        first1 = builder.icmp_signed("!=", firsta, ir.Constant(_I64, 0))
        last1 = builder.icmp_signed("!=", lasta, ir.Constant(_I64, 0))
        count = builder.sub(g1a, g0a)
        # non-temporal stores where asked, on x86-64, for the last group, out[j0] 16-byte aligned
        # (every run then is: 24 values are 96 bytes)
        nt = ir.Constant(ir.IntType(1), 0)
        if _NT_STORES:
            addr = builder.ptrtoint(builder.gep(od, [j0a]), _I64)
            nt = builder.and_(builder.and_(last1, builder.icmp_signed("!=", streama, const[0])),
                              builder.icmp_signed("==", builder.and_(addr, ir.Constant(_I64, 15)),
                                                  const[0]))
        ntmeta = builder.module.add_metadata([ir.Constant(ir.IntType(32), 1)])
        with cgutils.for_range(builder, nch) as qloop:
            q = qloop.index
            base = builder.add(j0a, builder.mul(q, ir.Constant(_I64, CHUNK)))
            up = _vec_ptr(builder, builder.gep(ud, [builder.mul(q, ir.Constant(_I64, per))]),
                          _F8)
            with builder.if_else(first1) as (then, other):
                with then:
                    for v in range(nacc):
                        builder.store(zero, builder.gep(acc, [const[v]]))
                with other:
                    for v in range(nacc):
                        builder.store(builder.load(builder.gep(up, [const[v]]), align=4),
                                      builder.gep(acc, [const[v]]))
            with cgutils.for_range(builder, count) as loop:
                n = builder.load(builder.gep(idd, [builder.add(g0a, loop.index)]))
                xp = builder.gep(bd, [builder.add(builder.mul(n, La), base)])
                wp = _vec_ptr(builder, builder.gep(wd, [builder.mul(n, ir.Constant(_I64, per))]),
                              _F8)
                xs = []
                for j in range(3):
                    if half:
                        i16x8 = ir.VectorType(ir.IntType(16), 8)
                        raw = builder.load(builder.gep(_vec_ptr(builder, xp, i16x8), [const[j]]),
                                           align=2)
                        xs.append(builder.fpext(
                            builder.bitcast(raw, ir.VectorType(ir.HalfType(), 8)), _F8))
                    else:
                        xs.append(builder.load(builder.gep(_vec_ptr(builder, xp, _F8),
                                                           [const[j]]), align=4))
                for s in range(nrot):
                    for j in range(3):
                        ap = builder.gep(acc, [const[3 * s + j]])
                        w = builder.load(builder.gep(wp, [const[3 * s + j]]), align=4)
                        builder.store(builder.call(fma, [xs[j], w, builder.load(ap)]), ap)
            a = [builder.load(builder.gep(acc, [const[v]])) for v in range(nacc)]
            with builder.if_else(last1) as (then, other):
                with then:
                    op = _vec_ptr(builder, builder.gep(od, [base]), _F8)
                    if nrot == 3:
                        u1 = _gather24(builder, a[3:6], _FROM_U1)
                        u2 = _gather24(builder, a[6:9], _FROM_U2)
                        res = [builder.fadd(builder.fadd(a[j], u1[j]), u2[j]) for j in range(3)]
                    else:
                        res = a
                    with builder.if_else(nt) as (streamed, cached):
                        with streamed:
                            _store_nt(builder, res, builder.gep(od, [base]), ntmeta)
                        with cached:
                            for j in range(3):
                                builder.store(res[j], builder.gep(op, [const[j]]), align=4)
                with other:
                    for v in range(nacc):
                        builder.store(a[v], builder.gep(up, [const[v]]), align=4)
        if _NT_STORES:
            with builder.if_then(nt):     # the streamed lines reach memory before we return
                sfence = cgutils.get_or_insert_function(
                    builder.module, ir.FunctionType(ir.VoidType(), []), "llvm.x86.sse.sfence")
                builder.call(sfence, [])
        return context.get_dummy_value()

    return sig, codegen


def _store_nt(builder, vecs, ptr, meta):
    """Non-temporal stores of 8-vectors ``vecs`` side by side at ``ptr`` (16-byte aligned), in
    halves of four lanes (``vmovntps xmm``: the alignment numpy's large arrays have)."""
    i32 = ir.IntType(32)
    f4 = ir.VectorType(ir.FloatType(), 4)
    p4 = _vec_ptr(builder, ptr, f4)
    for j, v in enumerate(vecs):
        for h in range(2):
            part = builder.shuffle_vector(v, v, ir.Constant(ir.VectorType(i32, 4),
                                                            list(range(4 * h, 4 * h + 4))))
            st = builder.store(part, builder.gep(p4, [ir.Constant(_I64, 2 * j + h)]), align=16)
            st.set_metadata("nontemporal", meta)


rot3_chunks = _chunks_intrinsic(3)
diag3_chunks = _chunks_intrinsic(1)


@nb.njit(parallel=True, fastmath=FASTMATH, cache=CACHE)
def rgb3_kernel(B, wrot, nrot, active, tile, group, out, stream):
    """RGB weights, 3×3 (``nrot = 3``) or diagonal (``nrot = 1``), in runs of 8 pixels.

    3×3: out[3p + m] = Σ_n Σ_c W_n[m, c] · B[n, 3p + c], ``wrot`` from :func:`rotated_weights`;
    diagonal: out[3p + c] = Σ_n d[n, c] · B[n, 3p + c], ``wrot`` from :func:`diagonal_weights`.
    ``B`` is ``(N, L)`` (float32, or half bits as uint16), ``active`` the ``(N, n_tiles)`` tile
    activity, ``out`` ``(L,)`` float32. Each tile's runs of 24 values take the lights a group at
    a time through the compiled run loop (:data:`rot3_chunks`, :data:`diag3_chunks`: ``3 ·
    nrot`` vector accumulators in registers, ``nrot`` multiply-adds a value; between groups the
    runs' sums wait in ``U``, 4 · ``nrot`` bytes a value of the tile, in L2 cache). The sums
    are in light order, so they are the same, bit for bit, for any group size. A tile's short
    tail (the image's last values) is summed per value. Non-zero ``stream`` writes ``out`` with
    non-temporal stores where it is 16-byte aligned (the caller passes ``out.size >=``
    :data:`STREAM_VALUES`); the values are the same.
    """
    N, L = B.shape
    B1 = B.reshape(-1)
    per = nrot * CHUNK
    # the run loop reads and writes through raw pointers: the sizes it trusts, checked once
    if (nrot not in (1, 3) or wrot.size < N * per or out.size < L or L % 3 or group < 1
            or tile < CHUNK or tile % CHUNK or active.shape[0] != N
            or active.shape[1] != max(1, -(-L // tile))):
        raise ValueError("rgb3_kernel: inconsistent arguments")
    st = np.int64(stream != 0)
    for t in nb.prange(active.shape[1]):
        idx = np.empty(N, np.int64)
        m = active_lights(active, t, idx)
        j0 = t * tile
        j1 = min(L, j0 + tile)
        n_ch = (j1 - j0) // CHUNK
        U = np.empty(per * n_ch if m > group else 0, np.float32)
        if m == 0:
            for j in range(j0, j0 + n_ch * CHUNK):
                out[j] = 0.0
        for g0 in range(0, m if n_ch else 0, group):  # a few light streams at once
            g1 = min(m, g0 + group)
            first, last = np.int64(g0 == 0), np.int64(g1 == m)
            if nrot == 3:
                rot3_chunks(B1, L, idx, g0, g1, j0, n_ch, wrot, U, first, last, st, out)
            else:
                diag3_chunks(B1, L, idx, g0, g1, j0, n_ch, wrot, U, first, last, st, out)
        for j in range(j0 + n_ch * CHUNK, j1):  # tail
            p3 = j - j % 3
            v = np.float32(0.0)
            for i in range(m):
                n = idx[i]
                if nrot == 3:
                    for c in range(3):
                        v += wrot[n * per + ((j - p3 - c) % 3) * CHUNK + c] \
                            * _to_f32(B[n, p3 + c])
                else:
                    v += wrot[n * per + j - p3] * _to_f32(B[n, j])
            out[j] = v
