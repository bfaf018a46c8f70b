"""``aan rt demo``: both ends on loopback, an equivalence check and a real-time run with injected faults.

1. **Equivalence.** A lockstep run over UDP against a device process, no faults, compared with the offline
   ``simulate(control="zoh")`` of the same scenario at the same period: ``equivalence_max_dq`` = max |Δq| [rad].
2. **Real time.** The device process on its own clock (heartbeat watchdog on), the controller at the period with
   absolute deadlines behind the supervisor, the faults injected where they act: sensor faults in the device,
   link faults in a proxy between the two, process faults (kill the device, stall the controller, stop sending
   commands) in the runner. ``commands_over_limit`` counts, independently of the supervisor, the logged commands
   beyond the limits (0 in a correct run).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .._validate import ConfigError

#: the scenario settings that set the length of one trial, by the name scenarios use
_PERIOD_KEYS = ("trial_period", "period")


def _duration_sets(scenario_id: str, duration: float | None, sets: dict | None) -> dict:
    from ..scenarios import get

    sets = dict(sets or {})
    sc = get(scenario_id)
    names = set(sc.settings)
    if "trials" in names:
        sets.setdefault("trials", 1)
    elif "operations" in names:
        sets.setdefault("operations", 1)
    if "cycles" in names:  # Xu: one gait cycle of `period` per task
        sets.setdefault("cycles", 1)
    if duration is not None:
        key = next((k for k in _PERIOD_KEYS if k in names), None)
        if key is None:
            raise ConfigError(f"{scenario_id} has no trial-length setting ({' or '.join(_PERIOD_KEYS)}); "
                              "--duration cannot be applied")
        sets[key] = duration
    return sets


def equivalence(scenario_id: str, sets: dict, period: float | None = None) -> dict:
    """Lockstep HIL over UDP against a device process vs. the offline ``simulate(control="zoh")``."""
    from ..sim import simulate
    from .process import DeviceProcess
    from .runner import Runner, RunnerOptions
    from .setup import controller_for_run, limits_for_run, one_robot, period_of, scenario_run
    from .supervisor import Supervisor
    from .udp import UdpDevice

    run = scenario_run(scenario_id, sets)
    p = period_of(run, period)
    opts = dataclasses.replace(run.options, control="zoh", control_period=p, record_every=1, record_trials="all",
                               parallel=False)
    if int(round(p / run.options.dt)) != 1:
        raise ConfigError("the equivalence check compares every grid point: it needs period = dt")
    res = simulate(run.robot, run.patient, run.reference, run.controller, q0=run.q0, qd0=run.qd0, options=opts,
                   safety=run.safety, robot_params=run.robot_params)
    q0, qd0 = one_robot(run)
    ctl = controller_for_run(run, p)
    sup = Supervisor(limits_for_run(run), run.robot.n_dof, p)
    with DeviceProcess({"scenario": scenario_id, "sets": sets, "period": p, "mode": "lockstep"}) as dp:
        dev = UdpDevice(dp.url, timeout=5.0)
        try:
            rr = Runner(dev, ctl, sup, RunnerOptions(period=p, mode="lockstep"), trials=run.options.trials, q0=q0,
                        qd0=qd0, reset=run.options.reset).run()
        finally:
            dev.shutdown()
            dev.close()
    n = run.robot.n_dof
    q = np.stack([rr.log.column(f"x_{s}") for s in run.robot.state_names[:n]], axis=1)
    tr = rr.log.column("trial")
    worst = 0.0
    for i in range(run.options.trials):
        qi = q[tr == i]
        ref = res.traces[i, 0, :, :n]
        if qi.shape != ref.shape or rr.trials[i]["status"] != "ok":
            raise RuntimeError(f"the lockstep run did not complete trial {i + 1}: {rr.trials[i]} "
                               f"({[e.as_dict() for e in rr.events]})")
        worst = max(worst, float(np.max(np.abs(qi - ref))))
    return {"max_dq": worst, "cycles": rr.timing["cycles"], "trials": run.options.trials, "result": rr}


def realtime(scenario_id: str, sets: dict, *, faults=(), period: float | None = None, limits=None,
             seed: int = 0, stop_reaction: str | None = None, priority: int | None = 80) -> dict:
    """A real-time run of the scenario's first trial(s) against a device process, with ``faults`` injected."""
    from .faults import FaultyProxy, split_faults
    from .process import DeviceProcess
    from .runner import ProcessFault, Runner, RunnerOptions
    from .setup import controller_for_run, limits_for_run, one_robot, period_of, scenario_run
    from .supervisor import Supervisor
    from .udp import UdpDevice

    run = scenario_run(scenario_id, sets)
    p = period_of(run, period)
    plan = split_faults(list(faults), seed=seed)
    lim = limits if limits is not None else limits_for_run(run)
    if stop_reaction is not None:
        lim = dataclasses.replace(lim, stop_reaction=stop_reaction,
                                  damping=lim.damping if any(lim.damping) else (2.0,) * run.robot.n_dof)
    q0, qd0 = one_robot(run)
    ctl = controller_for_run(run, p)
    sup = Supervisor(lim, run.robot.n_dof, p)
    spec = {"scenario": scenario_id, "sets": sets, "period": p, "mode": "realtime",
            "heartbeat_timeout": lim.heartbeat_timeout, "safe_reaction": lim.stop_reaction,
            "damping": list(lim.damping) if lim.stop_reaction == "damping" else 0.0,
            "sensor_faults": [f.text for f in (faults if not isinstance(faults, str) else [faults])
                              if _group(f) == "sensor"], "priority": priority}
    proc_faults = [ProcessFault.from_spec(f) for f in plan.process]
    with DeviceProcess(spec) as dp:
        proxy = None
        url = dp.url
        if plan.needs_proxy:
            proxy = FaultyProxy(target=("127.0.0.1", dp.port), host_to_device=plan.host_to_device or None,
                                device_to_host=plan.device_to_host or None)
            # the fault windows count from the run's start (Runner's on_start rebases them); before it, in the
            # HELLO/INFO handshake, none applies: a slow device start (a cold compile on a loaded machine) must
            # not meet a window meant for the run (a loss from 0.4 s once ate every INFO)
            proxy.start(t0=math.inf)
            url = f"udp://127.0.0.1:{proxy.port}"
        dev = UdpDevice(url, timeout=5.0)
        try:
            runner = Runner(dev, ctl, sup, RunnerOptions(period=p, mode="realtime", priority=priority), trials=1,
                            q0=q0, qd0=qd0, reset=True, faults=proc_faults, on_kill=dp.kill,
                            on_start=None if proxy is None else proxy.rebase)
            rr = runner.run()
        finally:
            try:
                if dp.alive:
                    dev.shutdown()
            finally:
                dev.close()
                if proxy is not None:
                    proxy.stop()
    return {"result": rr, "limits": lim, "link": proxy.stats if proxy is not None else None,
            "host_link": dev.counters.as_dict() if hasattr(dev, "counters") else None}


def _group(f) -> str:
    from .faults import parse_fault

    return (parse_fault(f) if isinstance(f, str) else f).group


def demo(scenario_id: str = "cao2021/3.1", *, faults=(), duration: float | None = 5.0, period: float | None = None,
         seed: int = 0, stop_reaction: str | None = None, check_equivalence: bool = True,
         equivalence_duration: float = 2.0, progress=None) -> dict:
    """Both checks; returns the JSON object of ``aan rt demo --json`` (and the results under ``"_results"``)."""
    say = progress or (lambda msg: None)
    from .faults import parse_fault

    specs = [parse_fault(f) if isinstance(f, str) else f for f in faults]
    out = {"scenario": scenario_id, "faults": [f.text for f in specs]}
    eq = None
    if check_equivalence:
        say(f"lockstep equivalence: {scenario_id}, {equivalence_duration:g} s against simulate(control='zoh') ...")
        eq = equivalence(scenario_id, _duration_sets(scenario_id, equivalence_duration, None), period)
        say(f"  max |dq| = {eq['max_dq']:.3g} rad over {eq['cycles']} cycles")
    say(f"real time: {scenario_id}, {duration:g} s at {1e3 * (period or 1e-3):g} ms"
        + (f", faults {', '.join(out['faults'])}" if specs else ", no faults") + " ...")
    rt = realtime(scenario_id, _duration_sets(scenario_id, duration, None), faults=specs, period=period,
                  seed=seed, stop_reaction=stop_reaction)
    rr = rt["result"]
    lim = rt["limits"]
    out.update({
        "deadline": rr.deadline_json(),
        "jitter": rr.timing["jitter"],
        "supervisor": {"state": rr.state, "events": [e.as_dict() for e in rr.events]},
        "equivalence_max_dq": None if eq is None else eq["max_dq"],
        "commands_over_limit": rr.commands_over_limit(lim.torque_max, lim.torque_rate_max, rr.timing["period_us"] * 1e-6),
        "trials": rr.trials,
        "granted": rr.granted,
        "link": rt["link"],
        "counters": rr.counters,
    })
    out["_results"] = {"realtime": rr, "equivalence": None if eq is None else eq["result"]}
    return out
