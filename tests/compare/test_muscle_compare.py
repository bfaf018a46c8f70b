"""Xu's method with τ̂_h from EMG on muscle cohorts in ``aan compare``.

Oracles: each robot of a batch (3 different muscle patients × 2 settings, one simulation) against the same
patient and setting simulated alone; the builder's choice of estimator against the issue's rule (EMG when the
patient has muscles, the GM observer otherwise); a tiny comparison end to end (every run ``ok``, every metric a
finite number).
"""

from __future__ import annotations

import numpy as np
import pytest

from aan._validate import ConfigError
from aan.compare.harness import CompareSpec, Comparison
from aan.compare.methods import Context, get_method, make_robot, make_task
from aan.patients.cohort import Cohort, Population


@pytest.fixture(scope="module")
def setup():
    from aan.patients.muscle_cohort import prepare_subjects

    robot = make_robot("hipknee")
    task = make_task("gait", "hipknee", robot)
    coh = Cohort.draw(Population.lower_limb(muscles=True), 3, seed=2, stream=0)
    return robot, task, coh, prepare_subjects(coh, task.reference, task.trial_period)


def test_muscle_patients_need_the_gait_task_on_the_hip_knee_robot():
    with pytest.raises(ConfigError, match="gait"):
        CompareSpec(robot="arm2", task="reaching", patients="muscle")
    with pytest.raises(ConfigError, match="--patients"):
        CompareSpec(robot="hipknee", task="gait", patients="emg")
    assert CompareSpec(robot="hipknee", task="gait", patients="muscle").to_json()["patients"] == "muscle"


def test_xu_reads_emg_from_muscle_patients_and_the_observer_otherwise(setup):
    from aan.controllers import ObserverEstimate
    from aan.patients.muscle_cohort import EMGEstimate, MuscleCohortPatient

    robot, task, coh, subs = setup
    xu = get_method("xu")
    plain = xu.build(xu.published, Context("hipknee", robot, task, 1e-3))
    assert isinstance(plain.estimate, ObserverEstimate) and not plain.row_estimate
    pt = MuscleCohortPatient(coh, subs, trial_period=task.trial_period)
    emg = xu.build(xu.published, Context("hipknee", robot, task, 1e-3, emg=pt.emg.robots(1, 2)))
    assert isinstance(emg.estimate, EMGEstimate) and emg.row_estimate
    assert [c.A for c in emg.estimate.calibrations] == [s.calibration.A for s in subs[1:]]


def _run(robot, task, coh, subs, idx, settings, trials=2, T=0.3):
    """One simulation: every setting × the patients ``idx`` (as the harness batches them)."""
    from aan.compare.batch import ControllerBatch
    from aan.patients.muscle_cohort import MuscleCohortPatient
    from aan.sim import SimOptions, simulate

    xu = get_method("xu")
    n, k = len(idx), len(settings)
    tile = np.tile(np.asarray(idx), k)
    sub = coh.take(tile)
    pt = MuscleCohortPatient(sub, [subs[j] for j in tile], trial_period=task.trial_period)
    ctrls = [xu.build(v, Context("hipknee", robot, task, 1e-3, emg=pt.emg.robots(c * n, n)))
             for c, v in enumerate(settings)]
    ctrl = ctrls[0] if k == 1 else ControllerBatch(ctrls, n)
    opts = SimOptions(dt=1e-3, trial_period=T, trials=trials, task_signals=True)
    return simulate(robot, pt, task.reference, ctrl, q0=task.q0, qd0=task.qd0, options=opts,
                    robot_params=sub.robot_params(robot))


@pytest.mark.slow  # ~40 s (6 single Xu runs besides the batch); CI keeps the builder and the kernel tests
def test_each_robot_of_a_batch_of_patients_and_settings_is_its_own_run(setup):
    """3 different muscle patients × 2 settings in one batch = 6 single runs (τ̂_h, τ_h, state, records)."""
    robot, task, coh, subs = setup
    settings = [get_method("xu").published, {"lam": 8.0, "KD0": 12.0, "e_star": 0.05}]
    batch = _run(robot, task, coh, subs, [0, 1, 2], settings)
    assert np.all(batch.status == 0)
    cols = ("tau_hat1", "tau_hat2", "tau_h1", "tau_h2", "q1", "q2", "u1", "u2")
    for c, v in enumerate(settings):
        for p in range(3):
            one = _run(robot, task, coh, subs, [p], [v])
            b = c * 3 + p
            for i in range(2):
                np.testing.assert_allclose(batch.stat("rms", *cols)[i, b], one.stat("rms", *cols)[i, 0],
                                           rtol=1e-12, atol=1e-12)
                for key in ("emg_level", "effort", "drive", "KD1"):
                    np.testing.assert_allclose(batch.records[i][key][b], one.records[i][key][0], rtol=1e-12)
    # the EMG estimate differs between patients and follows each one's drive
    lv = batch.records[1]["emg_level"][:3]
    assert len(set(np.round(lv, 12))) == 3 and np.all(lv > 0)


@pytest.mark.slow  # ~40 s compiling the row-estimator law and the muscle patient (factory kernels, not disk-cached)
def test_xu_with_emg_runs_in_a_tiny_comparison():
    spec = CompareSpec(methods=("xu",), robot="hipknee", task="gait", n_train=2, n_test=6, budget=2, trials=2,
                       seed=1, patients="muscle")
    res = Comparison(spec).run()
    assert res.tuning["xu"]["evaluations"] == 2
    rows = res.rows()
    assert {r["method"] for r in rows} == {"xu", "xu@published"} and len(rows) == 2 * 6 * 2
    for r in rows:
        assert r["status"] == 0
        for k, v in r["metrics"].items():
            assert v is not None and np.isfinite(float(v)), (r["method"], k, v)
        assert 0.0 < r["records"]["drive"] and r["records"]["emg_level"] > 0.0
    assert "lower_limb_muscles" in res.population.table()
