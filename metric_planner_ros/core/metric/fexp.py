"""``fexp``: an exp that LLVM vectorises inside compiled loops (used by the compiled Composer and lattice metric).

numpy's own exp is vectorised (SIMD); a scalar libm exp called from a compiled loop is several
times slower. ``fexp`` is written out: Cody-Waite range reduction, a Taylor polynomial, and 2^n
built from the float's exponent bits, so LLVM vectorises it like any other arithmetic:

* float64: degree 12, a few ulps (plus ~3e-17 |x| from the reduction under fast-math);
* float32: degree 7, computed in float32 throughout (< 3e-7 relative, ~5 ulps).

Arguments below -708 (float64) / -87 (float32) give 0; above 709 / 88 they are clamped.
"""
from __future__ import annotations

import math

import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic, overload

from ..compile import FASTMATH, njit_fast


@intrinsic
def _bits_to_float(typingctx, bits):
    """Reinterpret an int32 / int64 as float32 / float64 (the same bits)."""
    if bits == types.int32:
        sig, llty = types.float32(types.int32), ir.FloatType()
    elif bits == types.int64:
        sig, llty = types.float64(types.int64), ir.DoubleType()
    else:
        return None

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], llty)
    return sig, codegen


def fexp(x):                                    # noqa: D401 - typed by the overload below
    """exp(x), vectorisable (see the module docstring); callable from compiled code only."""
    raise NotImplementedError


_F32 = np.float32
_LOG2E32, _LN2HI32, _LN2LO32 = _F32(1.4426950408889634), _F32(0.693145751953125), _F32(1.428606765330187e-06)
_LO32, _HI32, _HALF32, _ZERO32 = _F32(-87.0), _F32(88.0), _F32(0.5), _F32(0.0)
_C32 = tuple(_F32(1.0 / math.factorial(i)) for i in range(8))
_LOG2E, _LN2HI, _LN2LO = 1.4426950408889634, 0.6931471803691238, 1.9082149292705877e-10
_C64 = tuple(1.0 / math.factorial(i) for i in range(13))


@overload(fexp, jit_options={"fastmath": FASTMATH})
def _fexp_impl(x):
    if x == types.float32:
        c0, c1, c2, c3, c4, c5, c6, c7 = _C32

        def impl32(x):
            # every step in float32 (an int or float64 intermediate would halve the SIMD width)
            xc = min(max(x, _LO32), _HI32)
            n = np.floor(xc * _LOG2E32 + _HALF32)
            f = (xc - n * _LN2HI32) - n * _LN2LO32
            # Horner's rule written out (a loop compiles to other bits under fast-math)
            p = c0 + f * (c1 + f * (c2 + f * (c3 + f * (c4 + f * (c5 + f * (c6 + f * c7))))))
            scale = _bits_to_float(np.int32((np.int32(n) + 127) << 23))
            return _ZERO32 if x < _LO32 else p * scale
        return impl32
    if x == types.float64:
        c = _C64

        def impl64(x):
            xc = min(max(x, -708.0), 709.0)
            n = np.floor(xc * _LOG2E + 0.5)
            f = (xc - n * _LN2HI) - n * _LN2LO
            p = c[0] + f * (c[1] + f * (c[2] + f * (c[3] + f * (c[4] + f * (c[5] + f * (c[6] + f * (
                c[7] + f * (c[8] + f * (c[9] + f * (c[10] + f * (c[11] + f * c[12])))))))))))
            scale = _bits_to_float((np.int64(n) + 1023) << 52)
            return 0.0 if x < -708.0 else p * scale
        return impl64
    return None


@njit_fast
def exp_array(x, out):
    """out[:] = fexp(x[:]) (for tests and benchmarks of fexp itself)."""
    for i in range(x.shape[0]):
        out[i] = fexp(x[i])
