"""The composed trial loop is cached on disk across processes, and any edit of an inlined kernel recompiles it.

Oracle: a copy of the package in a temporary folder, run in fresh processes with their own cache folder:
the second run loads the compiled loop (numba reports a cache hit; same generated module), and after an
edit of a kernel in *another* module than the loop (the constant patient's torque doubled) the next run
compiles a new loop and its numbers show the edit (numba alone would have missed it: docs/architecture.md).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import aan

SCRIPT = r"""
import json
from aan.robots import Arm2
from aan.patients import ConstantTorque
from aan.trajectories import Setpoint
from aan.controllers import ImpedanceController
from aan.sim import simulate, SimOptions
from aan.sim.engine import trial_kernel
args = (Arm2(), ConstantTorque([3.0, 0.0]), Setpoint([0.5, 0.0]), ImpedanceController(K=20.0, D=4.0))
res = simulate(*args, q0=[0.0, 0.0], qd0=[0.0, 0.0], options=SimOptions(trial_period=0.01, trials=1))
rt, _ = trial_kernel(*args, parallel=False)   # a 10-step run: the serial loop (parallel='auto')
print(json.dumps({"tau_h1": float(res.summaries[0].final[0, res.names.index("tau_h1")]),
                  "hits": sum(rt.stats.cache_hits.values()), "module": rt.py_func.__module__,
                  "aan": __import__("aan").__file__}))
"""


def _run(root: Path, cache: Path) -> dict:
    env = {**os.environ, "PYTHONPATH": str(root), "AAN_CACHE_DIR": str(cache)}
    env.pop("NUMBA_DISABLE_JIT", None)
    r = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, env=env, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    out = json.loads(r.stdout.strip().splitlines()[-1])
    out["stderr"] = r.stderr
    return out


@pytest.fixture
def package_copy(tmp_path):
    src = Path(aan.__file__).resolve().parent
    shutil.copytree(src, tmp_path / "pkg" / "aan", ignore=shutil.ignore_patterns("__pycache__"))
    return tmp_path / "pkg", tmp_path / "cache"


def test_a_warm_cache_loads_the_loop_and_an_edited_kernel_recompiles_it(package_copy):
    root, cache = package_copy
    first = _run(root, cache)
    assert first["aan"].startswith(str(root)) and first["tau_h1"] == 3.0
    assert first["module"].startswith("aan_loop_") and first["hits"] == 0
    second = _run(root, cache)
    assert second["module"] == first["module"] and second["hits"] >= 1 and second["tau_h1"] == 3.0
    # edit a kernel the loop inlines from another module
    torque = root / "aan" / "patients" / "torque.py"
    text = torque.read_text()
    assert "    out[0] = ph[O_TAU]\n" in text
    torque.write_text(text.replace("    out[0] = ph[O_TAU]\n", "    out[0] = 2.0 * ph[O_TAU]\n"))
    third = _run(root, cache)
    assert third["module"] != first["module"] and third["hits"] == 0
    assert third["tau_h1"] == 6.0


def test_an_unwritable_cache_folder_falls_back_to_compiling_in_the_process(package_copy, tmp_path):
    root, _ = package_copy
    blocked = tmp_path / "file-not-folder"
    blocked.write_text("")
    out = _run(root, blocked)           # $AAN_CACHE_DIR is a file: the loops folder cannot be made
    assert out["tau_h1"] == 3.0 and not out["module"].startswith("aan_loop_")
    # said once, naming the folder and the way out
    assert out["stderr"].count("cannot write the loop cache") == 1 and "AAN_CACHE_DIR" in out["stderr"]


def test_task_signals_are_refused_for_a_loop_that_is_not_two_dof():
    from aan.sim.kernel import build_trial_kernel, kin_none, plant_signals_none

    f = kin_none
    with pytest.raises(ValueError, match="2-DOF"):
        build_trial_kernel(f, f, f, f, f, f, 6, 3, 0, 3, 0, 0, False, task=True)


def test_only_kernels_importable_from_aan_by_name_go_into_a_generated_module():
    """A kernel defined outside the package (here, in this test file) cannot be imported by a generated module
    in another process: it compiles in the process instead."""
    import numba as nb

    from aan.patients.torque import _constant
    from aan.sim.kernel import _importable

    @nb.njit
    def local_kernel(ph, t, trial, x, r, out):
        out[0] = 0.0

    assert _importable(_constant) == "aan.patients.torque:_constant"
    assert _importable(local_kernel) is None             # a closure of a test function
    assert _importable(test_task_signals_are_refused_for_a_loop_that_is_not_two_dof) is None   # a module outside aan


def test_a_kernel_made_by_an_importable_factory_is_rebuilt_by_its_call():
    """Xu's law is made per estimator by a cached factory: the generated module imports the factory and the
    estimator and calls it, which must hand back the very kernel the caller holds; a factory attribute that
    names a missing factory, or whose call gives another object, leaves the loop to compile in the process."""
    import numba as nb

    from aan.controllers.xu2023 import ObserverEstimate, make_law
    from aan.sim.kernel import FACTORY_ATTR, _kernel_lines

    law = make_law(ObserverEstimate.kernel)
    lines = _kernel_lines("ctrl_law", law)
    assert lines is not None and lines[-1] == "ctrl_law = _factory_ctrl_law(_arg_ctrl_law_0, False)"
    ns: dict = {}
    exec("\n".join(lines), ns)
    assert ns["ctrl_law"] is law and make_law(ObserverEstimate.kernel, row=False) is law

    @nb.njit
    def fake(pc, pst, t, trial, x, oz, r, tau_meas, prof_prev, d, u, sig, pout, w):
        u[0] = 0.0

    setattr(fake, FACTORY_ATTR, ("aan.controllers.xu2023:make_law", (ObserverEstimate.kernel, False)))
    assert _kernel_lines("ctrl_law", fake) is None      # the call gives Xu's law, not this kernel
    setattr(fake, FACTORY_ATTR, ("aan.controllers.xu2023:no_such_factory", ()))
    assert _kernel_lines("ctrl_law", fake) is None
    setattr(fake, FACTORY_ATTR, ("aan.controllers.xu2023:make_law", (fake, False)))
    assert _kernel_lines("ctrl_law", fake) is None      # an argument that is not importable
