"""pytest plugin for mutant runs with ``NUMBA_DISABLE_JIT=1`` (loaded with ``-p nojit_shim``).

With the JIT disabled, ``numba.njit`` returns the plain Python function, which has no
``py_func``; a few tests read ``kernel.py_func`` to check a kernel's signature. This
plugin gives every function decorated while the JIT is off a ``py_func`` attribute that
points at itself, so those tests run unchanged. It does nothing when the JIT is on.
Loaded before any test module or conftest imports ``aan``.
"""

from __future__ import annotations

import functools

import numba
import numba.core.decorators as _decorators

if numba.config.DISABLE_JIT:

    def _with_py_func(original):
        @functools.wraps(original)
        def patched(*args, **kwargs):
            out = original(*args, **kwargs)
            if args and callable(args[0]) and not kwargs and len(args) == 1 and out is args[0]:
                # bare @njit: `out` is the function itself
                _mark(out)
                return out

            def decorator(func):
                res = out(func)
                _mark(res)
                return res

            return decorator

        return patched

    def _mark(func):
        try:
            func.py_func = func
        except (AttributeError, TypeError):
            pass

    numba.njit = _decorators.njit = _with_py_func(_decorators.njit)
    numba.jit = _decorators.jit = _with_py_func(_decorators.jit)
