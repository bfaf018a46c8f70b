"""Both ends of a runtime run from a scenario: the controller side, the simulated device, and limits.

``aan rt run cao2021/3.1`` drives a device with the scenario's controller; ``aan rt device --scenario
cao2021/3.1`` simulates the scenario's robot with its patient. Limits default to bounds derived from the run's
simulation safety stage and the robot's declared workspace (:func:`limits_for_run`): simulation bounds, **not** a
device's risk file — a real device's limits come from a file (``--limits``, :meth:`RtLimits.from_file`).
"""

from __future__ import annotations

import math

import numpy as np

from .._validate import ConfigError, multiple
from .limits import RtLimits

#: the rate limit used when the scenario's safety stage has none (finite, far above any law's change per period)
UNLIMITED_RATE = 1e9  # N m/s
#: staleness limit of the simulation bounds [periods]: a Python loop on a general-purpose kernel (this
#: project's 2-core VM, SCHED_FIFO granted) sees a few 4–6 ms gaps per 10 s at 1 kHz without any fault
#: (benchmarks/bench_rt.py); 3 periods (RtLimits' default) stops such a run within seconds
STALE_PERIODS = 10
#: overruns tolerated per 1000 cycles in the simulation bounds (~13 per 10 s measured there)
OVERRUN_BUDGET = 50


def scenario_run(scenario_id: str, sets: dict | None = None, run: str | None = None):
    """The scenario's run (its primary one, or the one named ``run``) with settings ``sets``."""
    from ..scenarios import get

    sc = get(scenario_id)
    runs = sc.build_runs(sc.resolve(sets or {}))
    if run is None:
        return runs[0]
    for r in runs:
        if r.name == run:
            return r
    raise ConfigError(f"{scenario_id} has no run {run!r}; its runs are {[r.name for r in runs]}")


def one_robot(run):
    """Refuse a cohort run (the runtime drives one robot)."""
    q0 = np.atleast_2d(np.asarray(run.q0, float))
    if q0.shape[0] != 1 or (run.robot_params is not None and np.atleast_2d(run.robot_params).shape[0] != 1):
        raise ConfigError(f"run {run.name!r} is a batch of robots; the runtime drives one")
    return q0[0], np.atleast_2d(np.asarray(run.qd0, float))[0]


def period_of(run, period: float | None) -> float:
    """The control period: ``period``, or the run's step dt (the ``zoh`` equivalent of the papers' loops)."""
    p = float(run.options.dt if period is None else period)
    multiple("the control period", p, "the run's dt", run.options.dt)
    return p


def limits_for_run(run, **overrides) -> RtLimits:
    """Limits from the run's simulation safety stage and its robot's workspace (simulation bounds).

    torque_max = the stage's torque_limit; torque_rate_max = its rate_limit (or :data:`UNLIMITED_RATE`);
    interaction_max = its torque_sensor_limit; hard position and velocity limits = the robot's
    ``workspace_limits``, soft position limits 2 % of the range inside them; a zero-torque stop reaction;
    stale after :data:`STALE_PERIODS` periods and at most :data:`OVERRUN_BUDGET` overruns in 1000 cycles.
    """
    robot, safety = run.robot, run.safety
    n = robot.n_dof
    ws = robot.workspace_limits
    if ws is None:
        raise ConfigError(f"{type(robot).__name__} declares no workspace_limits; give the limits in a file")
    lo, hi = np.asarray(ws.position_lo, float), np.asarray(ws.position_hi, float)
    margin = 0.02 * (hi - lo)
    tl = safety.torque_limit * n if len(safety.torque_limit) == 1 else safety.torque_limit
    rate = safety.rate_limit if math.isfinite(safety.rate_limit) else UNLIMITED_RATE
    kw = dict(position_soft_lo=tuple(lo + margin), position_soft_hi=tuple(hi - margin),
              position_hard_lo=tuple(lo), position_hard_hi=tuple(hi),
              velocity_max=tuple(min(float(v), safety.velocity_limit) for v in ws.velocity),
              torque_max=tuple(float(v) for v in tl), torque_rate_max=(rate,) * n,
              interaction_max=(float(safety.torque_sensor_limit),) * n, stale_periods=STALE_PERIODS,
              overrun_budget=OVERRUN_BUDGET, overrun_window=1000,
              source=(f"simulation bounds: {type(robot).__name__}.workspace_limits ({ws.source}) and the "
                      f"scenario's SafetyConfig; not a risk file"))
    kw.update(overrides)
    return RtLimits(**kw)


def controller_for_run(run, period: float | None = None):
    """The run's controller as an :class:`~aan.rt.controller.RtController` (its robot as the model)."""
    from .controller import RtController

    one_robot(run)
    return RtController(run.robot, run.reference, run.controller, period=period_of(run, period),
                        trial_period=run.options.trial_period)


def device_for_run(run, period: float | None = None, **kw):
    """The run's robot with its patient as a :class:`~aan.rt.device.SimulatedDevice`."""
    from .device import SimulatedDevice

    one_robot(run)
    return SimulatedDevice(run.robot, run.patient, run.reference, dt=run.options.dt, period=period_of(run, period),
                           robot_params=run.robot_params, **kw)
