"""Lockstep runs of the runtime reproduce the offline simulate(control="zoh") trajectory (acceptance: max |Δq| ≤
1e-9 rad; the split step uses the same kernels and arithmetic, so the trajectories agree bit for bit).

The oracle is the engine: an independent loop (aan.sim._loop) over the same component kernels."""

import dataclasses

import numpy as np
import pytest

from aan.rt.runner import Runner, RunnerOptions
from aan.rt.setup import controller_for_run, device_for_run, limits_for_run, one_robot, scenario_run
from aan.rt.supervisor import Supervisor
from aan.sim import simulate


def _offline(run):
    opts = dataclasses.replace(run.options, control="zoh", record_every=1, record_trials="all", parallel=False)
    return simulate(run.robot, run.patient, run.reference, run.controller, q0=run.q0, qd0=run.qd0, options=opts,
                    safety=run.safety, robot_params=run.robot_params)


def _lockstep(run, device=None):
    ctl = controller_for_run(run)
    dev = device if device is not None else device_for_run(run)
    sup = Supervisor(limits_for_run(run), run.robot.n_dof, ctl.period)
    q0, qd0 = one_robot(run)
    rr = Runner(dev, ctl, sup, RunnerOptions(period=ctl.period, mode="lockstep"), trials=run.options.trials,
                q0=q0, qd0=qd0, reset=run.options.reset).run()
    return rr, ctl


def _max_dq(run, res, rr):
    n = run.robot.n_dof
    q = np.stack([rr.log.column(f"x_{s}") for s in run.robot.state_names[:n]], axis=1)
    tr = rr.log.column("trial")
    out = []
    for i in range(run.options.trials):
        qi = q[tr == i]
        assert qi.shape == res.traces[i, 0, :, :n].shape
        out.append(float(np.max(np.abs(qi - res.traces[i, 0, :, :n]))))
    return max(out)


@pytest.mark.parametrize("sid, sets", [
    # two trials: the second reads the first's learned K profile and the adapter's interaction factor
    ("cao2021/3.1", {"trials": 2, "trial_period": 1.5}),
    # the SEA arm (plant state beyond q, q̇), kinematics (the fused kernel) in the law, reset=False between
    # operations (slow: ~22 s of compiling three SEA loops; tests/robots checks the fused kernel in CI)
    pytest.param("han2023/case1", {"operations": 2, "period": 1.0}, marks=pytest.mark.slow),
    # the muscle patient, the EMG estimate, the deformation latched in the law's scratch row (slow: the
    # subject's synthesis and calibration take ~30 s; test_lockstep_xu_law_with_an_observer is the fast one)
    pytest.param("xu2023/subject1", {"cycles": 1, "period": 1.0, "participation": "[0.5, 0.8]"},
                 marks=pytest.mark.slow),
])
def test_lockstep_reproduces_simulate_zoh(sid, sets):
    run = scenario_run(sid, sets)
    res = _offline(run)
    rr, ctl = _lockstep(run)
    assert rr.state == "RUNNING" and [t["status"] for t in rr.trials] == ["ok"] * run.options.trials
    assert _max_dq(run, res, rr) <= 1e-9
    # the adapter saw the same summaries: the next trial's parameters are the engine's
    for i in range(run.options.trials):
        for k, v in res.records[i].items():
            assert ctl.records[i][k] == pytest.approx(float(v[0]), rel=1e-12, abs=1e-12), (i, k)


def test_lockstep_over_udp_with_a_device_process():
    """Acceptance: HIL over the wire protocol, the device in a process of its own (spawned, nothing shared)."""
    from aan.rt.process import DeviceProcess
    from aan.rt.udp import UdpDevice

    sets = {"trials": 1, "trial_period": 1.0}
    run = scenario_run("cao2021/3.1", sets)
    res = _offline(run)
    with DeviceProcess({"scenario": "cao2021/3.1", "sets": sets, "mode": "lockstep"}) as dp:
        dev = UdpDevice(dp.url, timeout=5.0)
        try:
            rr, _ = _lockstep(run, dev)
        finally:
            dev.shutdown()
            dev.close()
    assert rr.trials[0]["status"] == "ok"
    assert _max_dq(run, res, rr) <= 1e-9
    assert rr.commands_over_limit(run.safety.torque_limit, 1e9, 1e-3) == 0


@pytest.mark.slow  # ~20 s of compiling; Cao and the UDP run are the CI subset
def test_lockstep_xu_law_with_an_observer():
    """Xu's law (deformation, gain modification, τ̂_h from the GM observer: controller states, Euler-updated at
    the control instants) on the hip–knee robot, as ``aan compare`` builds it, with a constant patient."""
    from aan.compare.methods import Context, get_method, make_robot, make_task
    from aan.patients import ConstantTorque
    from aan.scenarios import Run
    from aan.sim import SafetyConfig, SimOptions

    robot = make_robot("hipknee")
    task = make_task("gait", "hipknee", robot)
    ctx = Context("hipknee", robot, task, 1e-3)
    m = get_method("xu")
    ctrl = m.build(m.published, ctx)
    assert ctrl.nz > 0  # the observer's states ride along
    run = Run("xu", "Xu law, GM observer", robot, ConstantTorque([3.0, -2.0]), task.reference, ctrl, task.q0,
              task.qd0, SimOptions(dt=1e-3, trial_period=1.0, trials=2), SafetyConfig(torque_limit=(150.0, 150.0)))
    res = _offline(run)
    rr, ctl = _lockstep(run)
    assert [t["status"] for t in rr.trials] == ["ok", "ok"]
    assert _max_dq(run, res, rr) <= 1e-9
    for k, v in res.records[1].items():
        assert ctl.records[1][k] == pytest.approx(float(v[0]), rel=1e-12, abs=1e-12), k


def test_profile_instants_without_a_sample_take_the_next_sample_s_value():
    """Real time can skip a control instant (two samples in one cycle): the profile buffer the next trial reads
    gets the next sample's value there, never an older trial's entry (the buffers are reused)."""
    run = scenario_run("cao2021/3.1", {"trials": 1, "trial_period": 0.01})
    ctl = controller_for_run(run)
    dev = device_for_run(run)
    q0, qd0 = one_robot(run)
    ctl.params_for(0)
    dev.reset(0, np.r_[q0, qd0])
    s = dev.read()
    ctl.begin_trial(0, s)
    ctl._cur[:] = -12345.0  # what an older trial left in the reused buffer
    for m in (0, 1, 4, 5, 9, 10):  # instants 2, 3, 6, 7, 8 had no sample
        ctl.compute(s, m)
        ctl.commit(ctl.u.copy(), m, advance=m < 10)
    assert not np.any(ctl._cur == -12345.0)
    np.testing.assert_array_equal(ctl._cur[2], ctl._cur[4])  # instants 2, 3 take instant 4's value
    np.testing.assert_array_equal(ctl._cur[6], ctl._cur[9])


@pytest.mark.parametrize("value, step, n", [(1.0, 1e-3, 1000), (3e-3, 1e-3, 3), (1e-3, 1e-3, 1), (0.3, 0.1, 3)])
def test_period_multiples(value, step, n):
    from aan._validate import multiple

    assert multiple("T", value, "dt", step) == n


@pytest.mark.parametrize("value, step", [(1.5e-3, 1e-3), (5e-4, 1e-3), (0.0, 1e-3), (1e-3, -1.0)])
def test_periods_that_are_not_multiples_are_refused(value, step):
    from aan._validate import ConfigError, multiple

    with pytest.raises(ConfigError, match="T|dt"):
        multiple("T", value, "dt", step)



def test_a_device_period_that_is_not_a_multiple_of_dt_is_refused():
    from aan._validate import ConfigError

    run = scenario_run("cao2021/3.1", {"trials": 1, "trial_period": 1.0})
    with pytest.raises(ConfigError, match="must be an integer multiple"):
        device_for_run(run, period=1.5e-3)
