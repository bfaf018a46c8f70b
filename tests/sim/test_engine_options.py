"""SimOptions: validation, zoh vs continuous control, what is recorded, reset, divergence handling."""

from __future__ import annotations

import numba as nb
import numpy as np
import pytest

from aan._validate import ConfigError
from aan.controllers import CaoController, FixedFactor, TorqueFactor
from aan.metrics import trial_metrics
from aan.patients import ConstantTorque
from aan.robots import Arm2
from aan.sim import SafetyConfig, SimOptions, simulate
from aan.trajectories import Setpoint

SAFETY = SafetyConfig(torque_limit=(1000.0, 1000.0))


def cao_run(options, ctrl=None, safety=SAFETY, **kw):
    ctrl = ctrl if ctrl is not None else CaoController(factor=FixedFactor(0.4))
    return simulate(Arm2(), ConstantTorque([10.0, 0.0]), Setpoint([1.0, 0.0]), ctrl, q0=[3, 2], qd0=[1, 0],
                    options=options, safety=safety, **kw)


def no_nan(res):
    """Summaries are NaN-free; traces are NaN-free up to where a robot's trial stopped, and NaN after
    it (a stopped trial has no samples there: NaN, never zeros that would plot as perfect tracking)."""
    for s in res.summaries:
        for table in (s.mean, s.rms, s.final, s.x_end):
            if np.isnan(table).any():
                return False
    every = res.options.record_every
    for t_i, i in enumerate(res.trace_trials):
        for b in range(res.batch_size):
            n_rec = -(-int(res.samples[i, b]) // every)
            tr = res.traces[t_i, b]
            if np.isnan(tr[:n_rec]).any() or not np.isnan(tr[n_rec:]).all():
                return False
    return True


# ---------------------------------------------------------------------------
# validation
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("kw, field", [
    ({"dt": 0.0}, "dt"), ({"dt": -1e-3}, "dt"), ({"dt": float("nan")}, "dt"),
    ({"trial_period": 0.0}, "trial_period"),
    ({"trial_period": 1.0005}, "trial_period"),                 # not a multiple of dt = 1 ms
    ({"dt": 0.3, "trial_period": 1.0}, "trial_period"),
    ({"trials": 0}, "trials"), ({"trials": 2.5}, "trials"),
    ({"control": "rk4"}, "control"),
    ({"control": "zoh", "control_period": 1.5e-3}, "control_period"),   # not a multiple of dt
    ({"control": "zoh", "control_period": 0.5e-3}, "control_period"),   # shorter than dt
    ({"control": "zoh", "control_period": -1e-3}, "control_period"),
    ({"control": "continuous", "control_period": 2e-3}, "control_period"),
    ({"record_every": -1}, "record_every"), ({"record_every": 1.5}, "record_every"),
    ({"record_trials": "some"}, "record_trials"),
    ({"record_trials": 3}, "record_trials"),
    ({"record_trials": ("first",)}, "record_trials"),
])
def test_options_reject_bad_values_naming_the_field(kw, field):
    with pytest.raises(ConfigError, match=rf"^{field}\b"):
        SimOptions(**kw)


def test_options_accept_valid_values():
    o = SimOptions(dt=0.1, trial_period=0.3, control="zoh", control_period=0.2, record_trials=[0, 2], trials=3)
    assert o.steps_per_trial == 3 and o.control_every == 2
    assert o.record_trials == (0, 2)
    assert [o.records(i) for i in range(3)] == [True, False, True]
    assert [SimOptions(trials=3, record_trials="last").records(i) for i in range(3)] == [False, False, True]
    assert not any(SimOptions(trials=3, record_every=0).records(i) for i in range(3))
    assert SimOptions(control="continuous", control_period=1e-3).control_every == 1


# ---------------------------------------------------------------------------
# zoh vs continuous
# ---------------------------------------------------------------------------
def zoh_gap(dt):
    opts = dict(dt=dt, trial_period=2.0, trials=1, record_every=0)
    a = cao_run(SimOptions(control="continuous", **opts)).summaries[0].x_end[0]
    b = cao_run(SimOptions(control="zoh", **opts)).summaries[0].x_end[0]
    return np.abs(a - b).max()


def test_zoh_and_continuous_differ_but_agree_as_dt_shrinks():
    g1, g2 = zoh_gap(1e-3), zoh_gap(5e-4)
    assert g1 > 1e-9          # they are different discretisations
    assert g1 < 1e-2          # but both approximate the same closed loop
    # a zero-order hold is first-order accurate: halving dt about halves the gap
    assert 0.3 < g2 / g1 < 0.7, (g1, g2)


def test_zoh_holds_the_command_over_the_control_period():
    n = 5
    res = cao_run(SimOptions(trial_period=0.5, trials=1, record_every=1, control="zoh", control_period=n * 1e-3))
    for j in ("u1", "u2"):
        u = res.signal(j, 0)
        k = np.arange(1, u.size)
        changed = u[1:] != u[:-1]
        assert not changed[k % n != 0].any()
        assert changed[k % n == 0].mean() > 0.9


# ---------------------------------------------------------------------------
# recording, reset, progress
# ---------------------------------------------------------------------------
def test_record_trials_selection_and_time_axis():
    res = cao_run(SimOptions(trial_period=0.5, trials=3, record_every=7, record_trials=(0, 2)))
    assert res.trace_trials == (0, 2)
    n_rec = 500 // 7 + 1
    assert res.traces.shape == (2, 1, n_rec, len(res.names))
    np.testing.assert_allclose(res.time, np.arange(n_rec) * 7e-3, rtol=1e-15)
    with pytest.raises(KeyError, match="not recorded"):
        res.signal("s1", 1)
    # the recorded samples are grid points k·record_every: the first one is the initial state
    assert res.signal("q1", 0)[0] == 3.0 and res.signal("qd1", 2)[0] == 1.0
    none = cao_run(SimOptions(trial_period=0.5, trials=3, record_trials="none"))
    assert none.traces.shape[0] == 0 and none.trace_trials == ()
    # summaries do not depend on what is recorded
    for a, b in zip(res.summaries, none.summaries):
        np.testing.assert_array_equal(a.mean, b.mean)


def test_reset_false_continues_from_the_previous_trial_end():
    res = cao_run(SimOptions(trial_period=0.5, trials=3, record_every=1, reset=False))
    for i in (1, 2):
        start = [res.signal(n, i)[0] for n in ("q1", "q2", "qd1", "qd2")]
        np.testing.assert_array_equal(start, res.summaries[i - 1].x_end[0, :4])
    reset = cao_run(SimOptions(trial_period=0.5, trials=2, record_every=1))
    assert [reset.signal(n, 1)[0] for n in ("q1", "q2", "qd1", "qd2")] == [3.0, 2.0, 1.0, 0.0]


def test_summary_statistics_are_grid_sample_statistics():
    """mean / rms / final of a trial = sample statistics over the N + 1 grid points (both endpoints)."""
    res = cao_run(SimOptions(trial_period=0.5, trials=2, record_every=1))
    for i, s in enumerate(res.summaries):
        for name in ("s1", "K11", "u1", "qd2"):
            x = res.signal(name, i)
            j = res.names.index(name)
            assert s.mean[0, j] == pytest.approx(x.mean(), rel=1e-12, abs=1e-15)
            assert s.rms[0, j] == pytest.approx(np.sqrt(np.mean(x * x)), rel=1e-12, abs=1e-15)
            assert s.final[0, j] == x[-1]


def test_progress_is_called_after_every_trial():
    calls = []
    cao_run(SimOptions(trial_period=0.1, trials=3), progress=lambda i, n: calls.append((i, n)))
    assert calls == [(1, 3), (2, 3), (3, 3)]


# ---------------------------------------------------------------------------
# divergence
# ---------------------------------------------------------------------------
def test_brief_torque_factor_configuration_has_no_nan(scenario_results):
    """§3.2 with TorqueFactor(3.0, w_first=0.047) at dt = 1 ms: very stiff first trial."""
    res = scenario_results("cao2021/3.2", {"tau_star": 3.0, "w_first": 0.047})["cao"]
    assert no_nan(res)
    assert res.record("w")[0, 0] == 0.047


def test_unstable_configuration_is_flagged_and_has_no_nan():
    """w = 0.01 (c ≈ 98) with dt = 10 ms and no effective torque limit: RK4 is unstable every trial."""
    res = cao_run(SimOptions(dt=0.01, trial_period=10.0, trials=3, record_every=1),
                  ctrl=CaoController(factor=FixedFactor(0.01)),
                  safety=SafetyConfig(torque_limit=(1e200, 1e200), workspace="off"))
    assert res.diverged.all()
    assert (res.samples < res.options.steps_per_trial + 1).all()  # every trial stopped early
    assert no_nan(res)
    for s in res.summaries:
        assert np.isfinite(s.x_end).all()  # the last finite state is kept
    rows = trial_metrics(res)
    assert all(r["diverged"] for r in rows)
    # no number that looks like a result: the first trial is DIVERGED, the later ones follow a fault
    assert [r["status"] for r in rows] == ["diverged", "after_fault", "after_fault"]
    assert all(r[k] is None for r in rows for k in ("error_end", "error_mean", "stiffness_mean", "w"))
    stop = rows[0]["stopped"]
    assert stop["status"] == "diverged" and stop["trial"] == 1
    assert stop["time"] == pytest.approx(res.samples[0, 0] * 0.01) and 0 < stop["time"] < 10.0
    # every summary (RMS included, whose running sum of squares overflows here) stays finite,
    # so a diverged run can still be written as strict JSON and Parquet
    for s in res.summaries:
        assert np.isfinite(s.mean).all() and np.isfinite(s.rms).all() and np.isfinite(s.final).all()
    import json

    json.dumps(rows, allow_nan=False)


def _diverge_then_recover():
    """Trial 1 diverges (w₁ = 1e-6, c ≈ 1e6); trial 2 (w₂ = σ(10 − 10) = 0.5) is stable and runs to T."""
    ctrl = CaoController(factor=TorqueFactor(tau_star=10.0, w_first=1e-6))
    return cao_run(SimOptions(trial_period=2.0, trials=2, record_every=1), ctrl=ctrl,
                   safety=SafetyConfig(torque_limit=(1e200, 1e200), workspace="off"))


def _dirty_heap(value, nbytes):
    """Allocate and free buffers of a given size filled with ``value`` (what np.empty may hand out next)."""
    junk = [np.full(nbytes // 8, value) for _ in range(16)]
    del junk


def test_trial_after_a_divergence_is_deterministic_and_nan_free():
    """After a robot diverges at step k of trial i, trial i+1 reads K(t − T) for t > k too.

    Those samples must be defined (not whatever memory the profile buffer held), so
    the next trial's results cannot depend on the heap's contents, and cannot be NaN.
    """
    nbytes = (2000 + 1) * 6 * 8  # the (B, N + 1, 6) profile buffer of this run
    _dirty_heap(np.nan, nbytes)
    a = _diverge_then_recover()
    _dirty_heap(7.5e3, nbytes)
    b = _diverge_then_recover()
    assert a.diverged[:, 0].tolist() == [True, False]
    assert no_nan(a) and no_nan(b), "NaN in a trial following a divergence (uninitialised K(t − T) profile)"
    for sa, sb in zip(a.summaries, b.summaries):
        np.testing.assert_array_equal(sa.mean, sb.mean, err_msg="results depend on uninitialised memory")


@nb.njit(cache=False)
def _dividing(ph, t, trial, x, r, out):
    """τ_h = ph[0] / (ph[1] − [t ≥ ph[2]]·ph[1]): finite until t reaches ph[2], then a division by zero."""
    d = ph[1] - (ph[1] if t >= ph[2] else 0.0)
    out[0] = ph[0] / d
    out[1] = 0.0


class _DividingPatient(ConstantTorque):
    """A patient whose kernel divides by zero from t = ``at`` on (``num`` = 0: 0/0 = NaN, else ±inf)."""

    def __init__(self, num, at):
        super().__init__([0.0, 0.0])
        self.row = np.array([num, 2.0, at])

    @property
    def kernel(self):
        return _dividing

    def packed(self):
        return self.row


@pytest.mark.parametrize("num", [1.0, 0.0])
def test_a_division_by_zero_in_a_kernel_is_a_non_finite_value_not_an_exception(num):
    """The loops compile with error_model="numpy": a kernel's division by zero gives IEEE inf (1/0) or NaN (0/0), and
    the run reports it as any non-finite value: the trial is diverged from that step on, and no summary is NaN.
    Numba's default error model raised ZeroDivisionError out of the loop instead."""
    opts = SimOptions(dt=1e-3, trial_period=0.5, trials=2, record_every=1)
    res = simulate(Arm2(), _DividingPatient(num, 0.2), Setpoint([1.0, 0.0]), CaoController(factor=FixedFactor(0.4)),
                   q0=[0.5, 0.2], qd0=[0.0, 0.0], options=opts, safety=SafetyConfig(torque_limit=(1e200, 1e200),
                                                                                     workspace="off"))
    assert res.diverged[0, 0] and no_nan(res)
    assert 0.2 <= res.samples[0, 0] * 1e-3 <= 0.2 + 2e-3  # stopped at the step that divided
    assert [r["status"] for r in trial_metrics(res)] == ["diverged", "after_fault"]


def test_parallel_auto_compiles_the_serial_loop_for_a_small_run_and_the_parallel_one_for_a_batch_or_a_long_run(
        monkeypatch):
    """``parallel="auto"``: the parallel loop for at least PARALLEL_MIN_BATCH robots or PARALLEL_MIN_WORK
    robot-steps, the serial one below both (what ``aan run`` and the bench's single-robot figures get)."""
    from aan.sim import engine

    class Chosen(Exception):
        pass

    def trial_kernel(*args, parallel, **kwargs):
        raise Chosen(parallel)

    monkeypatch.setattr(engine, "trial_kernel", trial_kernel)
    nb_min, work_min = engine.PARALLEL_MIN_BATCH, engine.PARALLEL_MIN_WORK
    cases = [(1, 4, 10_000, False), (nb_min - 1, 1, 1000, False), (nb_min, 1, 1000, True),
             (1, work_min // 10_000, 10_000, True), (1, work_min // 10_000 - 1, 10_000, False)]
    for B, trials, steps, want in cases:
        opts = SimOptions(dt=1e-3, trial_period=steps * 1e-3, trials=trials, parallel="auto")
        with pytest.raises(Chosen) as got:
            simulate(Arm2(), ConstantTorque(np.zeros((B, 2))), Setpoint([0.0, 0.0]),
                     CaoController(factor=FixedFactor(0.4)), q0=np.zeros((B, 2)), qd0=np.zeros(2), options=opts)
        assert got.value.args[0] is want, (B, trials, steps)
