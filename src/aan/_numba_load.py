"""Loading aan's cached machine code without numba's registry refresh (issue 12: start-up on a warm cache).

Before numba loads a function from its on-disk cache, ``Cache.load_overload`` calls ``refresh()`` on the
target context. That imports every lowering registry numba has (array math, linear algebra, random,
typed containers...), and the linear-algebra check imports ``scipy.linalg``. On this project's machines
that costs 0.5–0.6 s per process, about a third of a warm ``aan run cao2021/3.1``: more than loading and
running the loop itself.

A cached function is machine code. Loading it needs numba's runtime (NRT, for the arrays it allocates),
not the registries: they are used only to *lower* (compile) a function, and every compile refreshes them
itself (``numba.core.compiler.CompilerBase.__init__``). So for aan's own functions, :func:`install` makes
the load initialise the runtime and skip the refresh. A cache miss compiles as before, with the full
refresh. A load that fails without the refresh is retried by numba's own load, which refreshes first (and
raises what it raises). Functions outside aan (a user's own ``@njit(cache=True)``) load as numba does it.

``AAN_NUMBA_LIGHT_LOAD=0`` turns this off (numba's own load for everything). The patch uses two private
methods of ``numba.core.caching.Cache`` (``_load_overload``, ``_guard_against_spurious_io_errors``) of the
pinned numba; when either is missing, nothing is patched and numba's load runs.
"""

from __future__ import annotations

import os

#: module-name prefixes of the functions that load without the refresh: the package and its generated loop
#: modules (``aan_loop_*``, ``aan_lanes_*``, ``aan_reftab_*``, the real-time steps' ``aan_rt*``)
OWN_PREFIXES = ("aan.", "aan_")

_INSTALLED: list[bool] = []


def enabled() -> bool:
    """Whether the light load is on (``AAN_NUMBA_LIGHT_LOAD`` unset, empty or anything but ``0``)."""
    return os.environ.get("AAN_NUMBA_LIGHT_LOAD", "1") != "0"


def _is_own(cache) -> bool:
    mod = getattr(getattr(cache, "_py_func", None), "__module__", None) or ""
    return mod.startswith(OWN_PREFIXES)


def install() -> bool:
    """Patch ``numba.core.caching.Cache.load_overload`` once per process (idempotent); True when the light
    load is in place. Only aan's functions (:data:`OWN_PREFIXES`) take it; the decision is made per load, so
    ``AAN_NUMBA_LIGHT_LOAD`` set later in the process still applies."""
    if _INSTALLED:
        return _INSTALLED[0]
    from numba.core import caching
    from numba.core.runtime import rtsys

    cls = caching.Cache
    if not all(hasattr(cls, a) for a in ("load_overload", "_load_overload", "_guard_against_spurious_io_errors")):
        _INSTALLED.append(False)
        return False
    numba_load = cls.load_overload

    def load_overload(self, sig, target_context):
        if not (enabled() and _is_own(self)):
            return numba_load(self, sig, target_context)
        rtsys.initialize(target_context)  # the runtime the loaded code calls (idempotent)
        try:
            with self._guard_against_spurious_io_errors():
                return self._load_overload(sig, target_context)
        except Exception:  # noqa: BLE001 - whatever the light load missed, numba's own load decides
            return numba_load(self, sig, target_context)

    load_overload.__doc__ = numba_load.__doc__
    load_overload.__aan_light__ = True
    cls.load_overload = load_overload
    _INSTALLED.append(True)
    return True
