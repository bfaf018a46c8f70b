"""Vectorisable maths for the batch-vectorised loop (``SimOptions(simd=True)``, :mod:`aan.sim._loop_lanes`).

LLVM vectorises the lane loop (one iteration per robot of a chunk) only if its body makes no calls. Every
kernel of the library calls ``np.sin``/``np.cos`` (``math.sin``/``math.cos``), which numba lowers to calls
into libm; the vector-math libraries that would replace them (SVML, libmvec) are not reachable from PyPI's
llvmlite (issue 12's note). :func:`lane_kernel` therefore makes, for the lanes build only, a copy of a kernel
whose ``sin``/``cos`` are :func:`vsin`/:func:`vcos`: a branch-free range reduction and polynomial
(:func:`sincos_vec`), within 2 ulp of glibc's for |x| ≤ 1e5 (tests/sim/test_lanes.py). The kernels' source
is unchanged; the strict build never sees these functions.
"""

from __future__ import annotations

import functools
import math
import types as pytypes

import numba as nb
import numpy as np
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.core.registry import CPUDispatcher
from numba.extending import intrinsic


@intrinsic
def fma(typingctx, a, b, c):
    """a·b + c with one rounding (``llvm.fma.f64``: one vfmadd on x86-64, vectorisable)."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        fnty = ir.FunctionType(ir.DoubleType(), [ir.DoubleType()] * 3)
        fn = cgutils.get_or_insert_function(builder.module, fnty, "llvm.fma.f64")
        return builder.call(fn, args)

    return sig, codegen


# Cody–Waite π/2 = P1 + P2 + P3 (fdlibm's pio2_1 and pio2_2, 33 bits each, and pio2_2t, the tail); with FMA
# each step r − j·Pk rounds once, and x − j·P1, r − j·P2 are exact for |j| < 2^20
_TWO_OVER_PI = 6.36619772367581382433e-01
_P1 = 1.57079632673412561417e+00
_P2 = 6.07710050630396597660e-11
_P3 = 2.02226624879595063154e-21
# fdlibm's __kernel_sin / __kernel_cos minimax coefficients on [−π/4, π/4]
_S1 = -1.66666666666666324348e-01
_S2 = 8.33333333332248946124e-03
_S3 = -1.98412698298579493134e-04
_S4 = 2.75573137070700676789e-06
_S5 = -2.50507602534068634195e-08
_S6 = 1.58969099521155010221e-10
_C1 = 4.16666666666666019037e-02
_C2 = -1.38888888888741095749e-03
_C3 = 2.48015872894767294178e-05
_C4 = -2.75573143513906633035e-07
_C5 = 2.08757232129817482790e-09
_C6 = -1.13596475577881948265e-11


@nb.njit(inline="always")
def sincos_vec(x):
    """(sin x, cos x) without branches or calls: j = round(2x/π), r = x − jπ/2 in three FMA steps, fdlibm's
    polynomials on [−π/4, π/4], the quadrant by selects. Within 2 ulp of glibc for |x| ≤ 1e5; NaN and ±inf
    give NaN. Accuracy degrades beyond |x| ~ 2^20·π/2 (a joint angle there has left any workspace)."""
    j = np.floor(x * _TWO_OVER_PI + 0.5)  # a float (math.floor would give an int, undefined for inf)
    r = fma(-j, _P1, x)
    r = fma(-j, _P2, r)
    r = fma(-j, _P3, r)
    z = r * r
    ps = fma(z, fma(z, fma(z, fma(z, _S6, _S5), _S4), _S3), _S2)
    s = fma(z * r, fma(z, ps, _S1), r)
    pc = z * fma(z, fma(z, fma(z, fma(z, fma(z, _C6, _C5), _C4), _C3), _C2), _C1)
    hz = 0.5 * z
    w = 1.0 - hz
    c = w + (((1.0 - w) - hz) + z * pc)
    # the quadrant from j as an integer (NaN/inf give an arbitrary integer; s and c are NaN then anyway)
    n = np.int64(j) if abs(j) < 4.0e18 else np.int64(0)
    odd = (n & 1) != 0
    sn = c if odd else s
    cs = s if odd else c
    sn = -sn if (n & 2) != 0 else sn
    cs = -cs if ((n + 1) & 2) != 0 else cs
    return sn, cs


@nb.njit(inline="always")
def vsin(x):
    """sin x by :func:`sincos_vec` (the cosine's share is folded away by LLVM, or shared with a vcos(x))."""
    return sincos_vec(x)[0]


@nb.njit(inline="always")
def vcos(x):
    """cos x by :func:`sincos_vec`."""
    return sincos_vec(x)[1]


@nb.njit(inline="always")
def vmin(a, b):
    """min(a, b) of two scalars as a select (Python's: the first unless the second is smaller)."""
    return b if b < a else a


@nb.njit(inline="always")
def vmax(a, b):
    """max(a, b) of two scalars as a select (Python's: the first unless the second is larger)."""
    return b if b > a else a


def _shim(module, name: str):
    """A module object with the attributes of ``module`` but sin/cos replaced (what a lane kernel sees as np/math)."""
    m = pytypes.ModuleType(name)
    m.__dict__.update({k: v for k, v in vars(module).items() if not k.startswith("__")})
    m.sin = vsin
    m.cos = vcos
    return m


_NP = _shim(np, "aan_lanes_numpy")
_MATH = _shim(math, "aan_lanes_math")
_SWAP = {id(math.sin): vsin, id(math.cos): vcos, id(np.sin): vsin, id(np.cos): vcos}


def _swap(v):
    if v is np:
        return _NP
    if v is math:
        return _MATH
    if id(v) in _SWAP:
        return _SWAP[id(v)]
    if isinstance(v, CPUDispatcher) and v is not vsin and v is not vcos and v is not sincos_vec:
        return lane_kernel(v)
    return v


def _two_args(py, name: str) -> bool:
    """True when every call of the builtin ``name`` in ``py``'s source has two positional arguments."""
    import ast
    import inspect
    import textwrap

    try:
        tree = ast.parse(textwrap.dedent(inspect.getsource(py)))
    except (OSError, TypeError, SyntaxError):
        return False
    calls = [n for n in ast.walk(tree) if isinstance(n, ast.Call) and isinstance(n.func, ast.Name) and n.func.id == name]
    return bool(calls) and all(len(c.args) == 2 and not c.keywords and not any(isinstance(a, ast.Starred) for a in c.args)
                               for c in calls)


@functools.lru_cache(maxsize=None)
def lane_kernel(f):
    """The lanes build's copy of kernel ``f`` (a numba dispatcher): the same code with sin/cos bound to
    :func:`vsin`/:func:`vcos`, the builtins min/max of two scalars as :func:`vmin`/:func:`vmax`, and every
    dispatcher it calls copied the same way (recursively), compiled ``inline="always"``. Returns ``f`` itself when the JIT is disabled."""
    if nb.config.DISABLE_JIT or not isinstance(f, CPUDispatcher):
        return f
    py = f.py_func
    code = py.__code__
    g = dict(py.__globals__)
    for name in code.co_names:
        if name in g:
            g[name] = _swap(g[name])
    # the builtins min and max (numba's are calls) as selects, where a kernel uses them on two scalars
    for name, f2 in (("min", vmin), ("max", vmax)):
        if name in code.co_names and name not in g and _two_args(py, name):
            g[name] = f2
    closure = None
    if py.__closure__:
        closure = tuple(pytypes.CellType(_swap(c.cell_contents)) for c in py.__closure__)
    copy = pytypes.FunctionType(code, g, py.__name__, py.__defaults__, closure)
    copy.__qualname__ = py.__qualname__
    copy.__module__ = py.__module__
    copy.__doc__ = py.__doc__
    return nb.njit(inline="always")(copy)
