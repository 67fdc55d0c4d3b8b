"""Transcendental functions of arrays that give the same bits on every x86-64 CPU.

NumPy's own ``np.exp``, ``np.log``, ``np.sin``, ``np.cos``, ``np.power`` dispatch at run time to code chosen by
the CPU: on a CPU with AVX-512 (most Intel Xeons) NumPy >= 1.22 takes vectorised SVML routines, elsewhere (AMD
EPYC up to Zen 3, this project's other CI machine) its own AVX2 or scalar loops, and the two differ in the last
bit for some inputs. A bake whose ember births or flame sources went through them would then differ between
an Intel and an AMD farm node. These ufuncs call the C library's scalar functions (glibc's, through numba) for
every element: one implementation per process on any CPU with AVX2 and FMA, whichever vendor made it
(docs/numerics.md, "What is bitwise reproducible").

Use them wherever a value computed from arrays feeds the simulation or the caches; plain NumPy is fine for
reporting and plots. ``fma`` is the one fused multiply-add the kernels may contain (they take no fastmath).
"""
import math

import numba as nb
from llvmlite import ir
from numba.core import types
from numba.extending import intrinsic


@nb.vectorize(["float64(float64)"], cache=True)
def exp(x):
    return math.exp(x)


@nb.vectorize(["float64(float64)"], cache=True)
def expm1(x):
    return math.expm1(x)


@nb.vectorize(["float64(float64)"], cache=True)
def log(x):
    return math.log(x)


@nb.vectorize(["float64(float64, float64)"], cache=True)
def power(x, y):
    return x ** y


@nb.vectorize(["float64(float64)"], cache=True)
def sin(x):
    return math.sin(x)


@nb.vectorize(["float64(float64)"], cache=True)
def cos(x):
    return math.cos(x)


@intrinsic
def fma(typingctx, a, b, c):
    """a * b + c rounded once (IEEE-754 fusedMultiplyAdd, float64): an explicit FMA, the same bits in scalar and
    vector code on every CPU (an FMA instruction where the CPU has one, libm's exact fma() otherwise).

    No kernel takes fastmath contraction, so these are the only fused operations the kernels contain."""
    if not all(isinstance(x, types.Float) and x.bitwidth == 64 for x in (a, b, c)):
        return None

    def codegen(context, builder, signature, args):
        double = ir.DoubleType()
        function = builder.module.declare_intrinsic("llvm.fma", [double], ir.FunctionType(double, [double] * 3))
        return builder.call(function, args)

    return types.float64(types.float64, types.float64, types.float64), codegen
