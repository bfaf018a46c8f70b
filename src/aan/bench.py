"""Speed of the compiled closed loop against ``scipy.integrate.solve_ivp`` in the same process.

The loop is the Cao 2021 §3.1 system (2-link arm, constant torque, eq. (3) with
the eq. (7) learning law, w = 0.4), 4 trials of 10 s at 1 ms, for one robot and
for a batch. Compile time is excluded (one warm-up run); the best of a few
repeats is kept, since the machines are shared. Allocation and first touch of the
learned-profile buffers (B x 10001 x 3 doubles, twice) are included in
``batch_steps_per_s_cold``; ``batch_steps_per_s`` reuses a :class:`~aan.sim.Workspace`,
as a cohort sweep does.
Ratios, not absolute numbers, are what carry across machines. Every result says what it was measured on
(:func:`machine`: the CPU as LLVM sees it, its vector width, the cores) and by which code (``provenance``).

The single-robot figures (``single_steps_per_s``, ``han_single_steps_per_s``, ``xu_single_steps_per_s``) use the
default ``SimOptions(parallel="auto")``, which compiles the serial loop for one robot, as ``aan run`` does; the
batches use the parallel loop, which "auto" picks for them too. ``single_steps_per_s_parallel`` is the parallel
loop on one robot (slower: its parfor body is outlined).
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np
from scipy.integrate import solve_ivp

from ._validate import ConfigError, SetupError, count
from .controllers import CaoController, FixedFactor
from .controllers.cao2021 import stiffness_coefficient
from .patients import ConstantTorque
from .robots import Arm2
from .sim import SafetyConfig, SimOptions, Workspace, simulate
from .trajectories import Setpoint

#: largest --batch: the learned-profile buffers take B x 10001 x 3 doubles twice (~0.5 MB a robot, ~5 GB here)
MAX_BATCH = 10_000

Q0 = (3.0, 2.0)
QD0 = (1.0, 0.0)
SAFETY = SafetyConfig(torque_limit=(1000.0, 1000.0))


def check_batch(batch) -> int:
    """``batch`` (robots) as an int in [1, :data:`MAX_BATCH`]; else a ConfigError naming ``batch``."""
    return count("batch", batch, 1, MAX_BATCH)


def _run(batch: int, trials: int, period: float, dt: float = 1e-3, workspace=None, fastmath: bool = False,
         parallel=True, simd: bool = False):
    tau = np.tile([10.0, 0.0], (batch, 1))
    # the parallel loop unless asked ("auto" gives a short single-robot run the serial one)
    opts = SimOptions(dt=dt, trial_period=period, trials=trials, record_every=0, record_trials="none",
                      parallel=parallel, fastmath=fastmath, simd=simd)
    t0 = time.perf_counter()
    simulate(Arm2(), ConstantTorque(tau), Setpoint([1.0, 0.0]), CaoController(factor=FixedFactor(0.4)),
             q0=Q0, qd0=QD0, options=opts, safety=SAFETY, workspace=workspace)
    return time.perf_counter() - t0


def solve_ivp_rate(horizon: float = 0.5, dt: float = 1e-3) -> float:
    """Steps/s of the same first-trial loop (K(t−T) = K₀ = I) with solve_ivp(max_step=dt)."""
    arm = Arm2()
    w, gamma = 0.4, 0.01
    c = float(stiffness_coefficient(w, gamma))
    qd = np.array([1.0, 0.0])
    tau_i = np.array([10.0, 0.0])

    def rhs(t, x):
        q, v = x[:2], x[2:]
        M, C, G = arm.dynamics(q, v)
        qe, ve = q - qd, v
        s = ve + qe
        K = c * (np.outer(s, s) + w * np.eye(2))
        tau = -K @ s + M @ (-ve) + C @ (-qe) + G
        tau = np.clip(tau, -1000.0, 1000.0)
        return np.concatenate([v, np.linalg.solve(M, tau + tau_i - C @ v - G)])

    t0 = time.perf_counter()
    solve_ivp(rhs, (0.0, horizon), np.array([*Q0, *QD0]), method="RK45", max_step=dt)
    return (horizon / dt) / (time.perf_counter() - t0)


def _han_run(batch: int, operations: int, workspace=None, parallel=True):
    """The Han 2023 Case I loop: SEA arm (8 states), passive human, learning and adaptation on."""
    from .scenarios import get

    run, = get("han2023/case1").runs({"operations": operations, "record_every": 0})
    run.options = replace(run.options, parallel=parallel)
    q0 = np.tile(np.asarray(run.q0, float), (batch, 1))
    t0 = time.perf_counter()
    simulate(run.robot, run.patient, run.reference, run.controller, q0=q0, qd0=run.qd0, options=run.options,
             safety=run.safety, workspace=workspace)
    return time.perf_counter() - t0


def han_benchmarks(*, batch: int = 1000, repeats: int = 3) -> dict:
    """Steps/s of the Han closed loop (4 s operations at 1 ms), one robot (default options: the serial loop)
    and a batch (the parallel loop)."""
    _han_run(1, 2, parallel="auto")  # compile (two operations: the adaptation between them runs too)
    steps = 4000
    single = max(4 * steps / _han_run(1, 4, parallel="auto") for _ in range(repeats))
    ws = Workspace()
    _han_run(batch, 2, ws)
    batched = max(batch * 2 * steps / _han_run(batch, 2, ws) for _ in range(max(1, repeats - 1)))
    return {"han_single_steps_per_s": single, "han_batch_steps_per_s": batched}


def _xu_run(run, batch: int, workspace=None):
    q0 = np.tile(np.asarray(run.q0, float), (batch, 1))
    t0 = time.perf_counter()
    simulate(run.robot, run.patient, run.reference, run.controller, q0=q0, qd0=run.qd0, options=run.options,
             safety=run.safety, workspace=workspace)
    return time.perf_counter() - t0


def xu_benchmarks(*, batch: int = 1000, repeats: int = 3) -> dict:
    """Steps/s of the Xu closed loop: hip–knee robot + leg, 14 MyoLeg muscles evaluated twice per stage
    (the subject and the EMG estimate), deformation and gain adaptation on; 5 s gait cycles at 1 ms.

    The muscle tables are in the static block (one for the batch), so a batch of 1000 costs the per-robot rows
    only. The single-robot rate includes the per-trial work in Python (Xu's adapter: the required torque over
    the cycle, ~0.4 ms a trial)."""
    from .scenarios import get

    run, = get("xu2023/subject1").runs({"participation": "[0.5, 0.5]", "cycles": 1, "record_every": 10})
    run.options = replace(run.options, record_every=0, parallel="auto")  # one robot: the serial loop
    _xu_run(run, 1)  # compile
    steps = 2 * 5000
    single = max(steps / _xu_run(run, 1) for _ in range(repeats))
    run.options = replace(run.options, parallel=True)
    _xu_run(run, 2)  # compile
    ws = Workspace()
    batched = max(batch * steps / _xu_run(run, batch, ws) for _ in range(max(1, repeats - 1)))
    return {"xu_single_steps_per_s": single, "xu_batch_steps_per_s": batched, "xu_batch_size": batch}


def startup_benchmarks(scenario: str = "cao2021/3.1", repeats: int = 3) -> dict:
    """Wall seconds of whole processes: ``aan show`` (no simulation), and ``aan run SCENARIO --json`` with an
    empty loop cache (the composed loop compiles) and again with it warm (it loads), in a temporary
    ``AAN_CACHE_DIR`` (issue 12: a warm run within 1.5× of ``aan show``). The warm runs and ``aan show``
    alternate, ``repeats`` times each, and the fastest of each counts.

    ``warm_start_numba_load_s`` is the warm run with ``AAN_NUMBA_LIGHT_LOAD=0``: numba's own cache load, which
    refreshes every lowering registry first (:mod:`aan._numba_load`), in the same rounds. ``numba_import_s``
    is a process that imports numba and nothing else, and ``numba_load_s`` one that also refreshes its
    registries: the floors under a warm run with and without the light load."""
    import os
    import subprocess
    import sys
    import tempfile

    def wall(args, env):
        t0 = time.perf_counter()
        r = subprocess.run([sys.executable, "-m", "aan.cli", *args], capture_output=True, text=True, env=env)
        if r.returncode != 0:
            raise RuntimeError(f"aan {' '.join(args)} failed: {r.stderr[-500:]}")
        return time.perf_counter() - t0

    def python(code):
        t0 = time.perf_counter()
        r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
        if r.returncode != 0:
            raise RuntimeError(f"{code!r} failed: {r.stderr[-500:]}")
        return time.perf_counter() - t0

    refresh = "import numba\nfrom numba.core.registry import cpu_target\ncpu_target.target_context.refresh()\n"
    with tempfile.TemporaryDirectory(prefix="aan-bench-cache-") as cache:
        env = {**os.environ, "AAN_CACHE_DIR": cache}
        heavy = {**env, "AAN_NUMBA_LIGHT_LOAD": "0"}
        cold = wall(["run", scenario, "--json"], env)
        rounds = [(wall(["show", scenario], env), wall(["run", scenario, "--json"], env),
                   wall(["run", scenario, "--json"], heavy), python("import numba"), python(refresh))
                  for _ in range(max(1, repeats))]
    show, warm, warm_heavy, imp, floor = (min(r[i] for r in rounds) for i in range(5))
    return {"show_s": show, "cold_start_s": cold, "warm_start_s": warm, "warm_start_over_show": warm / show,
            "warm_start_numba_load_s": warm_heavy, "numba_import_s": imp, "numba_load_s": floor,
            "numba_load_over_show": floor / show}


#: what ``aan bench`` says it takes (measured on a quiet 2-core machine with a warm loop cache: Cao ~80 s (single,
#: serial, batch, fast build, batch-vectorised loop), solve_ivp ~1 s, Han ~40 s, Xu (batch 1000) ~125 s, start-up
#: runs ~10 s, 5.3 min in all; on a loaded machine 8.6 min (Cao 261 s, Han 45 s, Xu 195 s, start-up 16 s); a cold
#: cache adds a few minutes of compiling)
ESTIMATE = "about 5 minutes on 2 cores, up to 9 on a loaded machine (add a few with a cold compile cache)"


#: the parts of :func:`run_benchmarks`, in the order they run (``aan bench --only``)
PARTS = ("cao", "han", "xu", "startup")


def check_parts(parts) -> tuple:
    """``parts`` (names from :data:`PARTS`, or a comma-separated string of them) as a tuple in run order; a
    ConfigError naming the unknown one otherwise."""
    names = [p.strip() for p in parts.split(",")] if isinstance(parts, str) else [str(p) for p in parts]
    names = [n for n in names if n]
    if not names:
        raise ConfigError(f"only: name at least one of {', '.join(PARTS)}")
    for n in names:
        if n not in PARTS:
            raise ConfigError(f"only: unknown part {n!r}; the parts are {', '.join(PARTS)}")
    return tuple(p for p in PARTS if p in names)


def _cao_benchmarks(batch: int, repeats: int) -> dict:
    """The Cao loop: one robot (default options: the serial loop, and the parallel loop), the batch (cold and
    with a workspace), the fast build and the batch-vectorised loop against the strict reference loop."""
    _run(1, 1, 0.01)  # compile
    _run(2, 1, 0.01)
    single_steps = 4 * 10_000
    # one robot with the default options: parallel="auto" compiles the serial loop for it
    _run(1, 1, 0.01, parallel="auto")  # compile
    single = max(single_steps / _run(1, 4, 10.0, parallel="auto") for _ in range(repeats))
    single_parallel = max(single_steps / _run(1, 4, 10.0) for _ in range(repeats))
    batch_steps = batch * 4 * 10_000
    cold = batch_steps / _run(batch, 4, 10.0)
    ws = Workspace()  # a cohort sweep reuses its profile buffers: measure that, warm
    _run(batch, 1, 10.0, workspace=ws)
    batched = max(batch_steps / _run(batch, 4, 10.0, workspace=ws) for _ in range(repeats))

    def against_reference(**variant):
        """Best rates (reference loop, variant) at this batch, interleaved in one workspace."""
        _run(batch, 1, 0.01, **variant)  # compile
        ref, var = [], []
        for _ in range(repeats):
            ref.append(batch_steps / _run(batch, 4, 10.0, workspace=ws))
            var.append(batch_steps / _run(batch, 4, 10.0, workspace=ws, **variant))
        return max(ref), max(var)

    # the fast build (SimOptions(fastmath=True)) and the batch-vectorised loop (simd=True) against the strict one
    strict_fm, fast_fm = against_reference(fastmath=True)
    ref_sd, simd_sd = against_reference(simd=True)
    batched = max(batched, strict_fm, ref_sd)
    return {
        "single_steps_per_s": single,
        "single_steps_per_s_parallel": single_parallel,
        "batch_steps_per_s": batched,
        "batch_size": batch,
        "batch_steps_per_s_cold": cold,
        "batch_steps_per_s_fastmath": fast_fm,
        "fastmath_over_strict": fast_fm / strict_fm,
        "batch_steps_per_s_simd": simd_sd,
        "simd_over_reference": simd_sd / ref_sd,
    }


def machine() -> dict:
    """What the rates were measured on: the CPU's model (``/proc/cpuinfo``, else ``platform.processor()``), the
    CPU numba compiles for (``NUMBA_CPU_NAME``, else LLVM's host name, e.g. ``znver3``, ``rocketlake``), the
    widest vectors it compiles for (from ``NUMBA_CPU_FEATURES``, else the host's: 512 bits with AVX-512F, 256
    with AVX2, else 128), the cores this process may use, and the OS. The batch-vectorised loop's rate follows
    the vector width (``docs/architecture.md``)."""
    import os
    import platform

    import llvmlite.binding as ll
    from numba.core import config

    model = None
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            model = next((line.split(":", 1)[1].strip() for line in f if line.startswith("model name")), None)
    except OSError:
        pass
    if config.CPU_FEATURES:  # NUMBA_CPU_FEATURES: "+avx2,-avx512f,..."
        features = {f[1:]: f[0] == "+" for f in config.CPU_FEATURES.split(",") if f[:1] in "+-" and len(f) > 1}
    else:
        features = ll.get_host_cpu_features()
    bits = 512 if features.get("avx512f") else 256 if features.get("avx2") else 128
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return {"cpu_model": model or platform.processor() or None, "cpu": config.CPU_NAME or ll.get_host_cpu_name(),
            "vector_bits": bits, "cores": cores, "platform": platform.platform()}


def run_benchmarks(*, batch: int = 1000, repeats: int = 3, han: bool = True, xu: bool = True,
                   startup: bool = True, progress=None, xu_batch: int = 1000, cao: bool = True) -> dict:
    """Return single- and batch-robot step rates and the speed-up over solve_ivp.

    ``progress(stage, seconds)`` is called after each stage ("Cao", "solve_ivp", "Han", "Xu", "start-up") with
    its wall time. ``cao``, ``han``, ``xu`` and ``startup`` choose the parts (all by default; solve_ivp runs
    with Cao, whose loop it is the baseline of); a part left out has no keys.

    ``batch`` robots (1 to :data:`MAX_BATCH`) in the batched Cao and Han measurements, ``xu_batch`` in Xu's;
    checked before anything compiles. Keys (issue 12): ``single_steps_per_s``, ``batch_steps_per_s``,
    ``han_single_steps_per_s``, ``han_batch_steps_per_s``, ``xu_single_steps_per_s``, ``xu_batch_steps_per_s``
    with ``xu_batch_size``, ``warm_start_s`` and ``cold_start_s`` (whole processes, :func:`startup_benchmarks`).
    The Xu loop needs the muscle tables (the ``musculo`` extra or a cache file): without them it is left out
    and ``xu_skipped`` says why, before anything compiles.
    """
    batch = check_batch(batch)
    xu_batch = check_batch(xu_batch)
    xu_skipped = None
    if xu:
        from .musculo import load_geometry

        try:
            load_geometry()
        except SetupError as exc:  # no MuJoCo and no cache, or an unwritable cache directory
            xu, xu_skipped = False, str(exc)

    def done(stage, t0):
        if progress is not None:
            progress(stage, time.perf_counter() - t0)

    out = {}
    if cao:
        t0 = time.perf_counter()
        out |= _cao_benchmarks(batch, repeats)
        done("Cao", t0)
        t0 = time.perf_counter()
        ivp = solve_ivp_rate()
        done("solve_ivp", t0)
        single, batched = out["single_steps_per_s"], out["batch_steps_per_s"]
        out |= {
            "solve_ivp_steps_per_s": ivp,
            "speedup_vs_solve_ivp": min(single, batched) / ivp,
            "speedup_single_vs_solve_ivp": single / ivp,
            "speedup_batch_vs_solve_ivp": batched / ivp,
        }
    if han:
        t0 = time.perf_counter()
        out |= han_benchmarks(batch=batch, repeats=repeats)
        done("Han", t0)
    if xu:
        t0 = time.perf_counter()
        out |= xu_benchmarks(batch=xu_batch, repeats=repeats)
        done("Xu", t0)
    elif xu_skipped is not None:
        out["xu_skipped"] = xu_skipped
    if startup:
        t0 = time.perf_counter()
        out |= startup_benchmarks()
        done("start-up", t0)
    from .provenance import provenance

    out["machine"] = machine()
    out["provenance"] = provenance(run="bench", batch=batch, xu_batch=xu_batch, repeats=repeats,
                                   parts=[p for p, on in zip(PARTS, (cao, han, xu, startup)) if on])
    return out
