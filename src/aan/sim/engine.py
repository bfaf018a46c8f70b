"""The engine: trials of period T, fixed-step RK4, a batch axis first.

>>> from aan.robots import Arm2
>>> from aan.patients import ConstantTorque
>>> from aan.trajectories import Setpoint
>>> from aan.controllers import CaoController, FixedFactor
>>> res = simulate(Arm2(), ConstantTorque([10.0, 0.0]), Setpoint([1.0, 0.0]),
...                CaoController(factor=FixedFactor(0.4)), q0=[3, 2], qd0=[1, 0],
...                options=SimOptions(trials=1))                                   # doctest: +SKIP
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from .._validate import ConfigError, choice, positive
from ..provenance import provenance
from .components import Controller, Patient, Reference, TrialSummary, check_compatible, static_block
from .kernel import (STATUS_RERUN, build_tabulator, build_trial_kernel, dynamics_kin_none, kin_none,
                     plant_signals_none, task_signal_names)
from .layout import N_KIN
from .result import SimulationResult
from .safety import C_STOPPED, COUNTER_NAMES, N_COUNTERS, SafetyConfig


#: ``SimOptions(parallel="auto")`` compiles the parallel loop for a batch of at least this many robots ...
PARALLEL_MIN_BATCH = 16
#: ... or a run of at least this many robot-steps (on 2 cores the parallel loop saves ~0.4 s there)
PARALLEL_MIN_WORK = 5_000_000

#: The reference and its kinematics are tabulated once per run on the RK4 stages' times when their rows are
#: shared by the batch (see :func:`_reference_tables`), up to this size (3 samples per step; 64 MB is ~230 000
#: steps of a 2-DOF reference with kinematics); a longer trial evaluates them in the loop
REFERENCE_TABLE_MAX_BYTES = 64 * 2**20

#: Upper bound on trial_period / dt (1e8 steps is ~3 min of one robot; a larger count is a typo in dt).
MAX_STEPS_PER_TRIAL = 100_000_000


@dataclass(frozen=True)
class SimOptions:
    """How a run is integrated and what it keeps.

    Attributes
    ----------
    dt : float
        Integration step [s] (Cao 2021 uses MATLAB ode4, fixed-step RK4, at 1 ms).
    trial_period : float
        T [s]; must be an integer multiple of ``dt``.
    trials : int
        Number of trials (iterations).
    reset : bool
        Reset the plant to (q0, q̇0) at every trial start (Cao 2021 §3). Otherwise
        each trial starts where the last one ended.
    control : {"continuous", "zoh"}
        ``continuous`` evaluates the control law at every RK4 stage, as a Simulink
        ode4 model does (reproduces the papers). ``zoh`` evaluates it every
        ``control_period`` and holds it, as a device does.
    control_period : float or None
        Control period for ``zoh`` [s], an integer multiple of ``dt`` (default dt).
    record_every : int
        Keep every n-th grid sample of the time series (0 keeps none).
    record_trials : "all", "last", "none" or tuple of int
        Which trials' time series to keep. Per-trial summaries are always kept;
        memory for time series grows with trials only when asked for here.
    parallel : "auto", True or False
        Spread the batch over threads (numba ``prange``). ``False`` compiles a serial loop, ~2.3× faster to
        compile (~6 s against ~14 s for Cao's loop, cold cache) and, for one robot, as fast per step
        (5.6–6.2e6 steps/s for Cao: it copy-propagates the inlined kernels' IR as the parallel build's parfor
        pass does, :mod:`aan.sim._pipeline`; before that it ran at 1.5e6). ``"auto"`` (default) takes the
        parallel loop for a batch of at least :data:`PARALLEL_MIN_BATCH` robots or a run of at least
        :data:`PARALLEL_MIN_WORK` robot-steps, where the second core pays for its compile, and the serial one
        for small runs. The numbers are the same either way (robots are independent rows;
        tests/sim/test_batch.py checks bit equality).
    task_signals : bool
        Also record the task signals, the same for every controller and robot
        (:func:`aan.sim.kernel.task_signal_names`: q − q_d, u·q̇, τ_h·q̇ and their positive
        parts, the running peak of ‖τ_h‖), as ``aan compare`` does. On whenever the patient
        needs them (``Patient.needs_task_signals``); off, the loop is the papers' as before.
    fastmath : bool
        Compile the loop (every kernel it inlines) with the floating-point relaxations
        :data:`aan.sim.kernel.FASTMATH_FLAGS` (``contract``: fused multiply-add; ``nsz``: the sign of a zero;
        ``arcp``: x/y as x·(1/y)), never the ones that assume finite values, so the divergence check still
        sees NaN and inf. Default False: the strict reference build, which the papers' reproductions use.
        The fast build differs from the strict one by rounding only: tests/sim/test_fastmath.py holds a cohort
        of each paper's loop to 1e-9 relative of it; ``aan bench`` reports the speed ratio.
    simd : bool
        The batch-vectorised loop (:mod:`aan.sim._loop_lanes`): chunks of
        :data:`~aan.sim.kernel.SIMD_LANES` robots advance in lockstep, so LLVM vectorises each step across
        robots, with a sin/cos made of FMA and selects (:func:`aan.sim._lanes.sincos_vec`, within 2 ulp of
        libm's). A robot whose trial meets a fault, a stop, divergence or the workspace bound is re-run by the
        reference loop, so statuses and counters are the reference loop's. Continuous control only. Default
        False (the reproductions use the reference loop); results differ from it by rounding only, held to
        1e-9 relative by tests/sim/test_lanes.py. Pays for a batch whose lane loop vectorises: Cao at
        B = 1000, 3.0e7 robot-steps/s against 1.2e7 on 2 cores; Han's does not yet (0.7×, table gathers), and
        it compiles in 30-100 s (docs/architecture.md).
    """

    dt: float = field(default=1e-3, metadata={"unit": "s"})
    trial_period: float = field(default=10.0, metadata={"unit": "s"})
    trials: int = 4
    reset: bool = True
    control: str = "continuous"
    control_period: float | None = None
    record_every: int = 10
    record_trials: object = "all"
    task_signals: bool = False
    parallel: object = "auto"
    fastmath: bool = False
    simd: bool = False

    def __post_init__(self):
        positive("dt", self.dt)
        positive("trial_period", self.trial_period)
        if isinstance(self.trials, bool) or not isinstance(self.trials, (int, np.integer)) or self.trials < 1:
            raise ConfigError(f"trials must be an integer >= 1, got {self.trials!r}")
        choice("control", self.control, ("continuous", "zoh"))
        n = self.trial_period / self.dt
        if not n >= 1.0 - 1e-9:
            raise ConfigError(f"trial_period ({self.trial_period}) must be at least one step dt ({self.dt}): "
                              "a trial needs >= 1 step")
        if n > MAX_STEPS_PER_TRIAL:
            raise ConfigError(f"trial_period / dt = {n:.3g} steps per trial; at most {MAX_STEPS_PER_TRIAL:.0e} "
                              f"are allowed (dt = {self.dt} s is too small)")
        if abs(n - round(n)) > 1e-9 * max(1.0, n):
            raise ConfigError(f"trial_period ({self.trial_period}) must be an integer multiple of dt ({self.dt})")
        if self.control_period is not None:
            positive("control_period", self.control_period)
            m = self.control_period / self.dt
            if abs(m - round(m)) > 1e-9 * max(1.0, m) or round(m) < 1:
                raise ConfigError(
                    f"control_period ({self.control_period}) must be an integer multiple of dt ({self.dt})")
            if self.control == "continuous" and round(m) != 1:
                raise ConfigError("control_period other than dt needs control='zoh'")
        if (isinstance(self.record_every, bool) or not isinstance(self.record_every, (int, np.integer))
                or self.record_every < 0):
            raise ConfigError(f"record_every must be an integer >= 0, got {self.record_every!r}")
        if not (self.parallel == "auto" or isinstance(self.parallel, (bool, np.bool_))):
            raise ConfigError(f"parallel must be 'auto', True or False, got {self.parallel!r}")
        if not isinstance(self.task_signals, (bool, np.bool_)):
            raise ConfigError(f"task_signals must be True or False, got {self.task_signals!r}")
        if not isinstance(self.fastmath, (bool, np.bool_)):
            raise ConfigError(f"fastmath must be True or False, got {self.fastmath!r}")
        if not isinstance(self.simd, (bool, np.bool_)):
            raise ConfigError(f"simd must be True or False, got {self.simd!r}")
        if self.simd and self.control != "continuous":
            raise ConfigError("simd=True runs continuous control only (the batch-vectorised loop has no "
                              "zero-order hold); use control='continuous' or simd=False")
        rt = self.record_trials
        if isinstance(rt, str):
            choice("record_trials", rt, ("all", "last", "none"))
        else:
            try:
                idx = tuple(int(i) for i in rt)
            except (TypeError, ValueError):
                raise ConfigError(f"record_trials must be 'all', 'last', 'none' or a tuple of ints, got {rt!r}")
            bad = [i for i in idx if not 0 <= i < self.trials]
            if bad:
                raise ConfigError(f"record_trials indices must lie in [0, {self.trials}), got {bad}")
            object.__setattr__(self, "record_trials", idx)

    @property
    def steps_per_trial(self) -> int:
        return int(round(self.trial_period / self.dt))

    @property
    def control_every(self) -> int:
        return 1 if self.control_period is None else int(round(self.control_period / self.dt))

    def records(self, i: int) -> bool:
        if self.record_every == 0:
            return False
        rt = self.record_trials
        if rt == "all":
            return True
        if rt == "none":
            return False
        if rt == "last":
            return i == self.trials - 1
        return i in rt


def _batched(name: str, a, width: int | None = None) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    if a.ndim == 1:
        a = a[None, :]
    if a.ndim != 2:
        raise ConfigError(f"{name} must have shape (P,) or (B, P), got {a.shape}")
    if width is not None and a.shape[1] != width:
        raise ConfigError(f"{name} must have {width} columns, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ConfigError(f"{name} contains non-finite values")
    return a


class Workspace:
    """Learned-profile buffers kept between runs of the same size.

    A run with learned profiles needs two (B, N+1, n_profile) buffers; for a
    cohort of 1000 robots and 10 s trials at 1 ms that is 2 x 240 MB, and the first
    touch of fresh memory costs as much as a trial's computation. Pass the same
    ``Workspace`` to repeated :func:`simulate` calls (parameter sweeps, cohorts)
    to reuse the buffers; results are identical with or without it.
    """

    def __init__(self):
        self._buffers: list[np.ndarray] = []

    def buffer(self, i: int, shape: tuple[int, ...]) -> np.ndarray:
        """Buffer ``i`` (0 or 1) of ``shape``, reused when the shape matches, contents undefined."""
        while len(self._buffers) <= i:
            self._buffers.append(np.empty(0))
        if self._buffers[i].shape != shape:
            self._buffers[i] = np.empty(shape)
        return self._buffers[i]

    def release(self) -> None:
        self._buffers.clear()


def _rows(a: np.ndarray, B: int) -> np.ndarray:
    """A writable, C-contiguous float64 (B, P) array: the kernel's numba signature stays one and the same
    (a read-only broadcast view would compile a second specialisation). ``a`` itself when it is one already
    (the loop never writes its parameter rows; a muscle patient's row is 2.7 MB, and copying it cost ~1 ms a
    call), otherwise a copy."""
    if (a.ndim == 2 and a.shape[0] == B and a.dtype == np.float64 and a.flags.c_contiguous and a.flags.writeable
            and a.flags.aligned):
        return a
    return np.array(np.broadcast_to(a, (B,) + a.shape[1:]), dtype=float, order="C", copy=True)


def _broadcast(arrays: dict[str, np.ndarray]) -> int:
    sizes = {k: v.shape[0] for k, v in arrays.items() if v.shape[0] != 1}
    if len(set(sizes.values())) > 1:
        raise ConfigError(f"batch sizes disagree: {sizes}")
    return next(iter(sizes.values()), 1)


def kinematics_kernels(robot, controller):
    """(kinematics, fused dynamics + kinematics) kernels of a loop: ``kin_none`` and ``dynamics_kin_none`` unless
    the controller needs ``"kinematics"``; then the robot's kinematics kernel, and its fused kernel if it has one
    (:attr:`~aan.sim.components.Robot.dynamics_kinematics_kernel`). The trial loop and the real-time controller
    step choose them alike, so both compute the law's inputs with the same arithmetic."""
    if "kinematics" not in controller.needs:
        return kin_none, dynamics_kin_none
    dk = robot.dynamics_kinematics_kernel
    return robot.kinematics_kernel, dynamics_kin_none if dk is None else dk


def trial_kernel(robot, patient: Patient, reference: Reference, controller: Controller, *, zoh: bool = False,
                 task: bool = False, parallel: bool = True, fastmath: bool = False, simd: tuple | None = None):
    """The compiled trial loop of this combination of parts and its number of signals (see
    :func:`aan.sim.kernel.build_trial_kernel`; cached per combination for the process). ``simd``: the
    batch-vectorised loop's ``(shared_all, row lengths, single rows)``, or None."""
    law, zdot = controller.kernels
    kin, dk = kinematics_kernels(robot, controller)
    nps = len(robot.signal_names)
    return build_trial_kernel(robot.dynamics_kernel, robot.kernel, patient.kernel, reference.kernel, law, zdot,
                              robot.nx, robot.n_dof, controller.nz, controller.nu, len(controller.signal_names),
                              controller.n_profile, bool(zoh), kinematics=kin, n_scratch=controller.scratch.size,
                              plant_signals=robot.signals_kernel if nps else plant_signals_none, nps=nps,
                              nhs=len(getattr(patient, "signal_names", ())), task=bool(task),
                              parallel=bool(parallel), dynamics_kin=dk,
                              fastmath=bool(fastmath), simd=simd)


def signal_names(robot, patient: Patient, controller: Controller, *, task: bool = False) -> tuple[str, ...]:
    """The recorded signals in the loop's order: plant state, τ_h, u, the controller's, the robot's, the
    patient's and (``task``) the task signals. Raises :class:`ConfigError` if two parts use one name."""
    n = robot.n_dof
    names = (tuple(robot.state_names) + tuple(f"tau_h{j + 1}" for j in range(n))
             + tuple(f"u{j + 1}" for j in range(controller.nu)) + tuple(controller.signal_names)
             + tuple(robot.signal_names) + tuple(getattr(patient, "signal_names", ()))
             + (task_signal_names(n) if task else ()))
    dup = sorted(k for k, c in Counter(names).items() if c > 1)
    if dup:
        raise ConfigError(f"signal names used twice by the parts ({type(robot).__name__}, {type(patient).__name__}, "
                          f"{type(controller).__name__}): {dup}")
    return names


def simulate(robot, patient: Patient, reference: Reference, controller: Controller, *,
             q0, qd0, options: SimOptions = SimOptions(), safety: SafetyConfig = SafetyConfig(),
             robot_params=None, progress=None, workspace: Workspace | None = None) -> SimulationResult:
    """Run ``options.trials`` trials of the closed loop and return a :class:`SimulationResult`.

    Parameters
    ----------
    robot : plant object (e.g. :class:`aan.robots.Arm2`)
    patient, reference, controller : the other parts
    q0, qd0 : array (n,) or (B, n)
        Initial joint positions [rad] and velocities [rad/s]; reset to at each trial if
        ``options.reset``.
    robot_params : array (B, P), optional
        Per-robot packed plant parameters (a cohort of plants); default ``robot.packed()``.
    progress : callable(i, n) or None
        Called after every trial (the CLI draws a progress bar with it).
    workspace : Workspace, optional
        Reuse learned-profile buffers across calls (see :class:`Workspace`).
    """
    check_compatible(robot, controller, patient)
    n = robot.n_dof
    nxp = robot.nx
    arrays = {
        "q0": _batched("q0", q0, n),
        "qd0": _batched("qd0", qd0, n),
        "robot": _batched("robot params", robot.packed() if robot_params is None else robot_params),
        "patient": _batched("patient params", patient.packed()),
        "reference": _batched("reference params", reference.packed()),
    }
    B = _broadcast(arrays)
    # shared parameter rows stay single rows (a tabulated reference is large); per-robot rows stay B
    arrays = {k: _rows(v, v.shape[0]) for k, v in arrays.items()}
    q0s, qd0s = _rows(arrays["q0"], B), _rows(arrays["qd0"], B)
    # the plant's full state at a trial start (an SEA adds θ, θ̇); q, q̇ always come first
    arrays["x0"] = _rows(_batched("initial state", robot.initial_state(q0s, qd0s, _rows(arrays["robot"], B)),
                                  nxp), B)
    nu = controller.nu
    ps = _rows(safety.packed(nu)[None, :], 1)
    pw = np.ascontiguousarray(safety.workspace_packed(robot), dtype=float)

    n_model = robot.n_model_params
    pm_given = controller.model_packed()
    if pm_given is None:
        # an exact model: the robot's own parameters (one evaluation per stage serves both)
        pm = _rows(arrays["robot"][:, :n_model], arrays["robot"].shape[0])
    else:
        pm = np.asarray(pm_given, dtype=float)
        if pm.shape[-1] != n_model:
            raise ConfigError(f"{type(controller).__name__}'s model has {pm.shape[-1]} parameters; "
                              f"{type(robot).__name__}'s dynamics read {n_model} (a model of another robot?)")
        pm = _batched("controller model params", pm, n_model)
        pm = _rows(pm, pm.shape[0])
    pst = static_block(controller)
    # one dynamics evaluation per stage serves plant and controller when the model is exact
    # (the dynamics kernel reads the first n_model entries of the plant's parameters)
    shared = np.all(pm == arrays["robot"][:, :n_model], axis=1)  # (1,) or (B,) by broadcasting

    task = bool(options.task_signals or getattr(patient, "needs_task_signals", False))
    names = signal_names(robot, patient, controller, task=task)
    if options.parallel == "auto":
        work = B * options.steps_per_trial * options.trials
        parallel = B >= PARALLEL_MIN_BATCH or work >= PARALLEL_MIN_WORK
    else:
        parallel = bool(options.parallel)
    run_trial, ns = trial_kernel(robot, patient, reference, controller, zoh=options.control == "zoh", task=task,
                                 parallel=parallel, fastmath=options.fastmath)
    assert len(names) == ns

    N = options.steps_per_trial
    npf = controller.n_profile
    if npf:
        prof0 = _batched("initial profile", controller.initial_profile(B), npf)
        # trial 1 reads a constant profile: one sample per robot, read at every phase (step 0)
        prev = _rows(prof0[:, None, :], B)
        ws = workspace if workspace is not None else Workspace()
        cur = ws.buffer(0, (B, N + 1, npf))
    else:
        prev = np.zeros((B, 1, 1))
        cur = np.zeros((B, 1, 1))

    adapter = controller.adapter(B)
    p_adapter = patient.adapter(B) if hasattr(patient, "adapter") else None
    history: list[TrialSummary] = []
    records: list[dict[str, np.ndarray]] = []
    counters_all, status_all, steps_all, traces, trace_trials = [], [], [], [], []
    x_start = arrays["x0"].copy()
    # the model dynamics at the trial start, for controllers with states (an observer's p̂ = M q̇)
    model_d = (lambda x: robot.model_dynamics(pm, x)) if controller.nz else (lambda x: None)
    z = controller.initial_z(x_start, None, model_d(x_start))
    n_rec = N // options.record_every + 1 if options.record_every else 0
    for i in range(options.trials):
        pc, rec_vals = adapter.before_trial(i, history)
        pc = _rows(_batched("controller params", pc), B)
        if p_adapter is not None:
            # a patient that changes across trials: its rows for this trial, from the finished ones
            ph_i, p_rec = p_adapter.before_trial(i, history)
            ph_i = _batched("patient params", ph_i)
            if ph_i.shape[0] not in (1, B):
                raise ConfigError(f"{type(patient).__name__}'s adapter returned {ph_i.shape[0]} rows for a batch of {B}")
            arrays["patient"] = _rows(ph_i, ph_i.shape[0])
            clash = sorted(set(p_rec) & set(rec_vals))
            if clash:
                raise ConfigError(f"patient and controller both record {clash}")
            rec_vals = {**rec_vals, **p_rec}
        if i > 0:
            x_start = arrays["x0"].copy() if options.reset else history[-1].x_end[:, :nxp].copy()
            z = controller.initial_z(x_start, history[-1].x_end[:, nxp:], model_d(x_start))
        xz = np.ascontiguousarray(np.concatenate([x_start, z], axis=1))
        keep = options.records(i)
        rec = np.zeros((B, n_rec, ns)) if keep else np.zeros((B, 1, ns))
        sums = np.zeros((B, ns))
        sumsq = np.zeros((B, ns))
        final = np.zeros((B, ns))
        counters = np.zeros((B, N_COUNTERS), dtype=np.int64)
        if counters_all:
            # a latched protective stop (SafetyConfig(on_fault="stop")) stays latched in every later trial
            counters[:, C_STOPPED] = counters_all[-1][:, C_STOPPED]
        status = np.zeros(B, dtype=np.int64)
        n_samples = np.zeros(B, dtype=np.int64)
        x_end = np.zeros_like(xz)
        prev_step = 1 if prev.shape[1] > 1 else 0
        if i == 0:
            rtab, ktab = _reference_tables(robot, reference, controller, arrays, pm, shared, N,
                                           B * options.trials, simd=options.simd, fastmath=options.fastmath,
                                           dt=options.dt)
        named = dict(x0=xz, pp=arrays["robot"], pm=pm, shared=shared, ph=arrays["patient"], pref=arrays["reference"],
                     pc=pc, pst=pst, ps=ps, pw=pw, prev=prev, prev_step=prev_step, cur=cur, trial=i, dt=options.dt,
                     n_steps=N, ctrl_every=options.control_every, rec_every=options.record_every if keep else 0,
                     rec=rec, sums=sums, sumsq=sumsq, final=final, counters=counters, status=status,
                     n_samples=n_samples, x_end=x_end, rtab=rtab, ktab=ktab)
        args = [named[name] for name in LOOP_ARGS]
        if options.simd:
            rows = (bool(np.all(shared)),
                    (arrays["robot"].shape[1], pm.shape[1], arrays["patient"].shape[1], arrays["reference"].shape[1],
                     pc.shape[1], ps.shape[1]),
                    tuple(a.shape[0] == 1 for a in (arrays["robot"], pm, arrays["patient"], arrays["reference"])))
            lanes, _ = trial_kernel(robot, patient, reference, controller, task=task, parallel=parallel,
                                    fastmath=options.fastmath, simd=rows)
            lanes(*args[:_N_LANES_ARGS])
            _rerun_on_reference(run_trial, args, B)
        else:
            run_trial(*args)
        cnt = n_samples[:, None].astype(float)
        mean = sums / cnt
        rms = np.sqrt(np.maximum(sumsq / cnt, 0.0))
        if not (np.isfinite(mean).all() and np.isfinite(rms).all()):
            # a diverging robot can overflow its running sums: keep every summary finite
            big = np.finfo(float).max
            mean = np.nan_to_num(mean, nan=0.0, posinf=big, neginf=-big)
            rms = np.nan_to_num(rms, nan=big, posinf=big)
        history.append(TrialSummary(i, names, mean, rms, final, x_end))
        records.append({k: _per_robot(v, B) for k, v in rec_vals.items()})
        counters_all.append(counters)
        status_all.append(status)
        steps_all.append(n_samples)
        if keep:
            # a robot's trial that stopped early has no samples after the stop: NaN, never zeros
            # (a zero trace would plot as perfect tracking)
            for b in np.flatnonzero(status):
                rec[b, -(-int(n_samples[b]) // options.record_every):, :] = np.nan
            traces.append(rec)
            trace_trials.append(i)
        if npf:
            # double buffer: the spare one is allocated once, untouched by Python (no copy per trial)
            prev, cur = cur, (prev if prev.shape[1] == N + 1 else ws.buffer(1, (B, N + 1, npf)))
        if progress is not None:
            progress(i + 1, options.trials)

    time = np.arange(n_rec) * options.record_every * options.dt if n_rec else np.zeros(0)
    return SimulationResult(
        names=names,
        time=time,
        traces=np.stack(traces) if traces else np.zeros((0, B, n_rec, ns)),
        trace_trials=tuple(trace_trials),
        summaries=history,
        records=records,
        counters=np.stack(counters_all),
        counter_names=COUNTER_NAMES,
        kernel_status=np.stack(status_all),
        samples=np.stack(steps_all),
        options=options,
        # a controller may state what its metrics must know of it (e.g. Han's r^vertical reading)
        meta={**(controller.result_meta() if hasattr(controller, "result_meta") else {}),
              "provenance": provenance(options=_options_json(options), safety=_safety_json(safety),
                                       robot=repr(robot), batch_size=B)},
    )


def _per_robot(v, B: int) -> np.ndarray:
    """A record's value as a fresh (B,) float array (a scalar is broadcast)."""
    a = np.asarray(v, dtype=float)
    return a.copy() if a.shape == (B,) else np.broadcast_to(a, (B,)).copy()


def _reference_tables(robot, reference, controller, arrays, pm, shared, n_steps: int, runs: int, *,
                      simd: bool = False, fastmath: bool = False, dt: float | None = None):
    """``(rtab, ktab)`` for the trial loop: the reference r, and the kinematics at r where the controller needs
    them, at every RK4 stage time of a trial, shape (n_steps + 1, 3, ·), filled here (by
    :func:`~aan.sim.kernel.build_tabulator`'s kernel) when ``dt`` is given.

    The reference depends on its row and the phase t only, and t runs over the same grid in every trial, so
    where the reference row is one for the batch (and, for ``ktab``, the row the kinematics read), one table
    serves every robot and trial. It is filled at the stages' own times by the same kernels, so reading it is
    bit for bit evaluating them in the strict build, which every reproduction uses.

    Dummies (one row: evaluate in the loop) for a reference that says it is not worth it
    (``Reference.tabulate``, e.g. a constant set-point), a per-robot reference row, a single robot's
    single trial (nothing to share), a trial longer than :data:`REFERENCE_TABLE_MAX_BYTES` allows, or the
    batch-vectorised loop (it evaluates r in its lanes)."""
    none = np.zeros((1, 1, 1))
    n_ref = 3 * robot.n_dof
    kin, _ = kinematics_kernels(robot, controller)
    has_kin = kin is not kin_none
    width = n_ref + (N_KIN if has_kin else 0)
    if (simd or runs < 2 or not getattr(reference, "tabulate", True) or arrays["reference"].shape[0] != 1
            or (n_steps + 1) * 3 * width * 8 > REFERENCE_TABLE_MAX_BYTES):
        return none, none
    rtab = np.zeros((n_steps + 1, 3, n_ref))
    # the kinematics at r read the plant's row where the model is the plant, else the model's
    one_row = shared.shape[0] == 1 and (arrays["robot"] if shared[0] else pm).shape[0] == 1
    ktab = np.zeros((n_steps + 1, 3, N_KIN)) if has_kin and one_row else none
    if dt is not None:
        tabulate = build_tabulator(reference.kernel, kin if ktab.shape[0] > 1 else kin_none, robot.n_dof,
                                   fastmath=fastmath)
        tabulate(arrays["robot"][0], pm[0], bool(shared[0]), arrays["reference"][0], float(dt), int(n_steps),
                 rtab, ktab)
    return rtab, ktab


#: the trial loop's arguments, in order (``run_trial`` of :mod:`aan.sim._loop`; a test holds the two equal)
LOOP_ARGS = ("x0", "pp", "pm", "shared", "ph", "pref", "pc", "pst", "ps", "pw", "prev", "prev_step", "cur", "trial",
             "dt", "n_steps", "ctrl_every", "rec_every", "rec", "sums", "sumsq", "final", "counters", "status",
             "n_samples", "x_end", "rtab", "ktab")
#: the batch-vectorised loop's (:mod:`aan.sim._loop_lanes`): the same without the reference tables, which come last
LANES_ARGS = LOOP_ARGS[:LOOP_ARGS.index("rtab")]
_N_LANES_ARGS = len(LANES_ARGS)
#: the outputs that a re-run robot's trial rewrites (the learned profile ``cur`` among them), and every argument
#: with one row per robot or a single row shared by the batch (never the static block ``pst`` or the workspace)
OUT_ARGS = ("cur", "rec", "sums", "sumsq", "final", "counters", "status", "n_samples", "x_end")
ROW_ARGS = ("x0", "pp", "pm", "shared", "ph", "pref", "pc", "ps", "prev") + OUT_ARGS
_OUT_ARGS = tuple(LOOP_ARGS.index(n) for n in OUT_ARGS)
_ROW_ARGS = tuple(LOOP_ARGS.index(n) for n in ROW_ARGS)
_STATUS = LOOP_ARGS.index("status")


def _rerun_on_reference(run_trial, args: list, B: int) -> None:
    """Re-run, with the reference loop ``run_trial``, the robots that the batch-vectorised loop marked
    ``STATUS_RERUN``, on their rows of every per-robot argument, and write their outputs back."""
    status = args[_STATUS]
    bad = np.flatnonzero(status == STATUS_RERUN)
    if bad.size == 0:
        return
    sub = [a[bad] if j in _ROW_ARGS and a.shape[0] == B else a for j, a in enumerate(args)]
    sub[_STATUS] = np.zeros(bad.size, dtype=np.int64)
    run_trial(*sub)
    for j in _OUT_ARGS:
        if args[j].shape[0] == B:
            args[j][bad] = sub[j]


def _options_json(options: SimOptions) -> dict:
    d = dict(options.__dict__)
    if isinstance(d["record_trials"], tuple):
        d["record_trials"] = list(d["record_trials"])
    return d


def _safety_json(safety: SafetyConfig) -> dict:
    import math

    d = {k: v for k, v in safety.__dict__.items() if k != "workspace"}
    d = {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in d.items()}
    ws = safety.workspace
    d["workspace"] = ws if isinstance(ws, str) else {"position_lo": ws.position_lo, "position_hi": ws.position_hi,
                                                      "velocity": ws.velocity, "source": ws.source}
    return d
