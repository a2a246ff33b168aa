"""Half floats inside compiled kernels: binary16 bits ↔ float32 through LLVM, one instruction.

numba has no float16 arithmetic on the CPU, and numpy's own float16 conversion runs at about
1 GB/s. A half-float basis is therefore handed to the kernels as its ``uint16`` bits and
converted per value with LLVM's ``fpext half → float`` (the CPU's F16C ``vcvtph2ps``) or, the
other way, ``fptrunc`` (``vcvtps2ph``, round to nearest even). The relight kernel, the store's
half conversion, the fit's normal equations and the mixer's pyramid share these.
"""
from __future__ import annotations

import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic, overload

__all__ = ["half_bits_to_f32", "f32_to_half_bits", "to_f32", "kernel_view"]


@intrinsic
def half_bits_to_f32(typingctx, h):
    """float32 of a binary16 value given by its bits (uint16): LLVM fpext → vcvtph2ps."""
    sig = types.float32(types.uint16)

    def codegen(context, builder, signature, args):
        return builder.fpext(builder.bitcast(args[0], ir.HalfType()), ir.FloatType())

    return sig, codegen


@intrinsic
def f32_to_half_bits(typingctx, x):
    """Bits (uint16) of the binary16 nearest to a float32: LLVM fptrunc → vcvtps2ph."""
    sig = types.uint16(types.float32)

    def codegen(context, builder, signature, args):
        return builder.bitcast(builder.fptrunc(args[0], ir.HalfType()), ir.IntType(16))

    return sig, codegen


def to_f32(x):  # pragma: no cover - replaced by the overloads below
    """float32 of ``x``: half bits (uint16) converted, any other number cast (compiled only)."""
    raise NotImplementedError


@overload(to_f32, inline="always")
def _to_f32_impl(x):
    if x == types.uint16:
        return lambda x: half_bits_to_f32(x)
    return lambda x: np.float32(x)


def kernel_view(X: np.ndarray) -> np.ndarray:
    """``X`` as the compiled kernels take a basis: half as its ``uint16`` bits, and read-only.

    numba compiles one specialisation per array type, and writability is part of the type. A
    :class:`~rendspace_photo.space.RenderingSpace` holds its basis read-only while the chunks
    of a lazy basis are fresh, writable arrays; handing every basis over as a read-only view
    keeps to the one specialisation that ``rendspace warmup`` compiles (a writable chunk cost
    the first ``fit`` of a file 10 s of compilation after the warm-up: ``rendspace bench``,
    ``startup`` rows). A view: nothing is copied, and ``X`` itself is left as it is.
    """
    v = X.view(np.uint16) if X.dtype == np.float16 else X.view()
    v.flags.writeable = False
    return v
