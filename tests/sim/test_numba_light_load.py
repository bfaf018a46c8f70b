"""aan's cached loops load without numba's registry refresh, and nothing else changes (aan._numba_load).

Oracle: fresh processes on one loop cache. The first makes sure the loops are compiled (it may load them
when the suite has compiled them already). In the next ones the loops load from the cache (numba counts the
hits):
- with the light load, ``numba.np.arraymath`` (one of the registries ``refresh()`` imports) is still not
  imported after the run, so the refresh was skipped; with ``AAN_NUMBA_LIGHT_LOAD=0`` it is;
- both give the same numbers, bit for bit (a hash of every recorded array), for the parallel loop (whose thread
  pool starts on load; tests/sim/test_loop_cache.py loads the serial one, light, and checks its numbers);
- after the light load, a function outside aan that is in numba's cache loads the way numba does it (the
  registries are imported then), and a new function that needs those registries (``np.sum``, lowered in
  ``numba.np.arraymath``) still compiles in the same process.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

SCRIPT = r"""
import hashlib, json, sys
import numpy as np
from aan.robots import Arm2
from aan.patients import ConstantTorque
from aan.trajectories import Setpoint
from aan.controllers import ImpedanceController
from aan.sim import simulate, SimOptions
from aan.sim.engine import trial_kernel

args = (Arm2(), ConstantTorque([3.0, 0.0]), Setpoint([0.5, 0.0]), ImpedanceController(K=20.0, D=4.0))
h, hits = hashlib.sha256(), 0
res = simulate(*args, q0=[0.0, 0.0], qd0=[0.0, 0.0], options=SimOptions(trial_period=0.05, trials=2, parallel=True))
for s in res.summaries:
    h.update(np.ascontiguousarray(s.final).tobytes())
h.update(np.ascontiguousarray(res.traces).tobytes())
rt, _ = trial_kernel(*args, parallel=True)
hits += sum(rt.stats.cache_hits.values())
after_aan = "numba.np.arraymath" in sys.modules
sys.path.insert(0, sys.argv[1])
import aan_light_load_user_fn as user
user_value = float(user.total(np.arange(4.0)))
after_user = "numba.np.arraymath" in sys.modules
import numba as nb
fresh = nb.njit(lambda a: np.sum(a) + a.shape[0])
print(json.dumps({"hash": h.hexdigest(), "hits": hits, "after_aan": after_aan, "after_user": after_user,
                  "user": user_value, "fresh": float(fresh(np.arange(3.0))),
                  "user_hits": sum(user.total.stats.cache_hits.values())}))
"""

USER_MODULE = """
import numba as nb


@nb.njit(cache=True)
def total(a):
    return a.sum() * 2.0
"""


def _run(folder: Path, **env) -> dict:
    full = {**os.environ, **env}
    full.pop("NUMBA_DISABLE_JIT", None)
    r = subprocess.run([sys.executable, "-c", SCRIPT, str(folder)], capture_output=True, text=True, env=full,
                       timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    return json.loads(r.stdout.strip().splitlines()[-1])


def test_cached_loops_load_without_the_registry_refresh_and_give_the_same_numbers(tmp_path):
    (tmp_path / "aan_light_load_user_fn.py").write_text(textwrap.dedent(USER_MODULE))
    first = _run(tmp_path)                                  # compiles what is not cached yet
    light = _run(tmp_path)
    heavy = _run(tmp_path, AAN_NUMBA_LIGHT_LOAD="0")
    assert light["hits"] >= 1 and heavy["hits"] >= 1        # the loop loaded from the cache
    assert light["user_hits"] == 1 and heavy["user_hits"] == 1
    assert light["after_aan"] is False                      # the refresh was skipped
    assert heavy["after_aan"] is True                       # numba's own load refreshes
    assert light["after_user"] is True                      # a function outside aan loads as numba does it
    assert light["hash"] == heavy["hash"] == first["hash"]
    assert light["user"] == heavy["user"] == 12.0 and light["fresh"] == heavy["fresh"] == 6.0


def test_the_patch_is_in_place_and_takes_only_aan_functions():
    """``install`` patched numba's load (the private methods it calls exist in the pinned numba), and it
    decides by the function's module: aan's package and its generated loop modules, nothing else."""
    from numba.core import caching

    from aan import _numba_load
    from aan.sim import kernel  # noqa: F401  (installs the patch)

    assert _numba_load.install() is True
    assert getattr(caching.Cache.load_overload, "__aan_light__", False)

    class FakeCache:
        def __init__(self, module):
            self._py_func = type("F", (), {"__module__": module})()

    assert _numba_load._is_own(FakeCache("aan.robots.arm2"))
    assert _numba_load._is_own(FakeCache("aan_loop_0123abcd"))
    assert not _numba_load._is_own(FakeCache("aanother"))
    assert not _numba_load._is_own(FakeCache("numpy.linalg"))
    assert not _numba_load._is_own(FakeCache("__main__"))


def test_the_light_load_skips_the_refresh_and_a_load_that_fails_is_retried_by_numba_s_own():
    """On a fake cache and context: an aan function's load does not refresh the context; one that raises is
    retried by numba's load, which refreshes first and returns what the cache then gives."""
    import contextlib

    from numba.core import caching
    from numba.core.registry import cpu_target
    from numba.core.runtime import rtsys

    from aan.sim import kernel  # noqa: F401  (installs the patch)

    rtsys.initialize(cpu_target.target_context)  # the light load's runtime step is then a no-op

    class Context:
        def __init__(self):
            self.refreshed = 0

        def refresh(self):
            self.refreshed += 1

    class FakeCache:
        _py_func = type("F", (), {"__module__": "aan.fake"})()

        def __init__(self, fail_first):
            self.fail_first, self.calls = fail_first, 0

        def _guard_against_spurious_io_errors(self):
            return contextlib.nullcontext()

        def _load_overload(self, sig, target_context):
            self.calls += 1
            if self.fail_first and self.calls == 1:
                raise KeyError("a registry the light load did not import")
            return "loaded"

    ok, ctx = FakeCache(fail_first=False), Context()
    assert caching.Cache.load_overload(ok, None, ctx) == "loaded" and ctx.refreshed == 0 and ok.calls == 1
    bad, ctx = FakeCache(fail_first=True), Context()
    assert caching.Cache.load_overload(bad, None, ctx) == "loaded" and ctx.refreshed == 1 and bad.calls == 2
