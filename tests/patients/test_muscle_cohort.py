"""Muscle patients in cohorts (:mod:`aan.patients.muscle_cohort`).

Oracles: the plain lower-limb population's draws (a muscle patient is that patient plus its muscles); Xu's own
subject synthesis (:func:`aan.patients.xu_subjects.prepare_session`) for a patient at full drive: the same true
activations, the same eq. (6) calibration and the same EMG-derived activations; the synthetic EMG chain
(:func:`aan.emg.synthesize_emg`) for the EMG emitted; the cohort's own across-trial model
(:class:`~aan.patients.cohort.CohortPatient`'s adapter) for the effort the drive is scaled by; the
:class:`~aan.patients.muscle.MusclePatient` kernel for the torque.
"""

from __future__ import annotations

import numpy as np
import pytest

from aan.patients.cohort import Cohort, CohortPatient, Population
from aan.sim.components import TrialSummary

SEED = 5


@pytest.fixture(scope="module")
def task():
    from aan.compare.methods import make_robot, make_task

    robot = make_robot("hipknee")
    return robot, make_task("gait", "hipknee", robot)


@pytest.fixture(scope="module")
def full(task):
    """One patient at full drive (ability 1, effort 1, no behaviour) and its subject."""
    from aan.patients.muscle_cohort import prepare_subjects

    coh = Cohort.draw(Population.lower_limb(muscles=True), 1, seed=SEED).with_values(ability=1.0, effort0=1.0)
    return coh, prepare_subjects(coh, task[1].reference, task[1].trial_period)


@pytest.fixture(scope="module")
def three(task):
    from aan.patients.muscle_cohort import prepare_subjects

    coh = Cohort.draw(Population.lower_limb(muscles=True), 3, seed=SEED, stream=1)
    return coh, prepare_subjects(coh, task[1].reference, task[1].trial_period)


def _summary(names, rms, index=0):
    B = rms.shape[0]
    z = np.zeros((B, len(names)))
    return TrialSummary(index, tuple(names), z, rms, z, np.zeros((B, 4)))


def test_the_muscle_population_is_the_lower_limb_one_plus_its_muscles():
    plain, mus = Population.lower_limb(), Population.lower_limb(muscles=True)
    assert mus.name == "lower_limb_muscles" and [p.name for p in mus.params[:len(plain.params)]] == \
        [p.name for p in plain.params]
    a, b = Cohort.draw(plain, 4, seed=SEED), Cohort.draw(mus, 4, seed=SEED)
    for k, v in a.values.items():
        np.testing.assert_array_equal(b.values[k], v)      # the same patient, drawn first
    assert -3.0 <= b.values["emg_A"].min() and b.values["emg_A"].max() <= -0.5
    for p in mus.params[len(plain.params):]:
        assert p.unit and p.source.strip()
    table = mus.table()
    assert "emg_A" in table and "force_alpha" in table and "sEMG" in table and "assumption" in table


def test_at_full_drive_the_patient_is_xu_s_subject(full, task):
    """Truth, calibration and the EMG estimate equal prepare_session's for the same subject and seeds."""
    from aan.patients.muscle_cohort import MAINS, NOISE, MuscleCohortPatient
    from aan.patients.xu_subjects import prepare_session

    coh, (sub,) = full
    ses = prepare_session(sub.spec, participation=(1.0,), period=task[1].reference.period, cycles=1,
                          emg_seed=sub.emg_seed, mains=MAINS, noise=NOISE)
    S = sub.true_model.channel_map
    np.testing.assert_array_equal(sub.plan @ S.T, ses.act_true[0])
    assert sub.calibration.A == ses.estimator.A_ and sub.calibration.alpha == ses.estimator.alpha_
    np.testing.assert_array_equal(sub.calibration.mvc, ses.mvc)
    pt = MuscleCohortPatient(coh, [sub], trial_period=task[1].trial_period, slacking=False, fatigue=False)
    ad = pt.adapter(1)
    rows, rec = ad.before_trial(0, [])
    assert rec["drive"][0] == 1.0
    from aan.patients.muscle_cohort import K_HEADER

    n, M = ses.act_true.shape[1:]
    np.testing.assert_array_equal(rows[0, -n * M:].reshape(n, M), ses.act_true[0])
    est = pt.emg.robots(0, 1).estimate()
    erows, erec = est.adapter(1).before_trial(0, [])
    np.testing.assert_allclose(erows[0, -n * M:].reshape(n, M), ses.act_est[0], rtol=0, atol=1e-12)
    assert erows.shape[1] == est.row_width and erows[0, 3] == ses.estimator.alpha_ and K_HEADER == 6


def test_the_emitted_emg_is_the_synthetic_chain_of_the_drive(three, task):
    from aan.emg import SEMGModel, synthesize_emg
    from aan.patients.muscle_cohort import MAINS, NOISE, MuscleCohortPatient
    from aan.patients.xu_subjects import FS

    coh, subs = three
    pt = MuscleCohortPatient(coh, subs, trial_period=task[1].trial_period)
    pt.adapter(3).before_trial(0, [])
    run = pt._run
    t1 = np.arange(int(round(subs[0].duration * FS))) / FS
    for b in range(3):
        s = subs[b]
        a_ch = pt.channel_activations(b, run.scale(0)[b])
        assert np.all((0 <= a_ch) & (a_ch <= 1)) and a_ch.max() > 0
        a1k = np.stack([np.interp(t1, s.t_act, a_ch[:, c]) for c in range(a_ch.shape[1])])
        want = synthesize_emg(a1k, SEMGModel(fs=FS, shape_factor=s.spec.A, mains_amplitude=MAINS, noise_rms=NOISE),
                              rng=s.emg_seed + 0)
        np.testing.assert_array_equal(run.raw_emg(0, b), want)


def test_slacking_scales_the_drive_by_the_cohort_s_effort_exactly(three, task):
    from aan.patients.muscle_cohort import MuscleCohortPatient

    coh, subs = three
    T = task[1].trial_period
    pt = MuscleCohortPatient(coh, subs, trial_period=T, fatigue=False)
    ref = CohortPatient(coh, trial_period=T, fatigue=False).adapter(3)
    ad = pt.adapter(3)
    rows0, rec0 = ad.before_trial(0, [])
    ref.before_trial(0, [])
    names = ("task_e1", "task_e2", "tau_active1", "tau_active2")
    h = [_summary(names, np.array([[0.01, 0.02, 5, 3], [0.2, 0.1, 5, 3], [0.0, 0.0, 5, 3]]))]
    rows1, rec1 = ad.before_trial(1, h)
    _, rref = ref.before_trial(1, h)
    np.testing.assert_array_equal(rec1["effort"], rref["effort"])       # the cohort's model, bit for bit
    v = coh.values
    want_eps = np.clip(v["slack_f"] * v["effort0"] + v["slack_g"] * np.linalg.norm(h[0].rms[:, :2], axis=1), 0, 1)
    np.testing.assert_allclose(rec1["effort"], want_eps, rtol=1e-15)
    assert rec1["effort"][2] < rec0["effort"][2]                          # no error: it slacks
    for b in range(3):
        s = subs[b]
        n, M = s.t_act.size, s.true_model.n_muscles
        want = np.clip(v["ability"][b] * 1.0 * rec1["effort"][b] * s.plan, 0, 1) @ s.true_model.channel_map.T
        np.testing.assert_array_equal(rows1[b, -n * M:].reshape(n, M), want)
        np.testing.assert_allclose(rec1["drive"][b] / rec0["drive"][b], rec1["effort"][b] / rec0["effort"][b],
                                   rtol=1e-14)


def test_the_torque_kernel_is_the_muscle_patient_s(full):
    """The kernel at full drive equals MusclePatient's (same subject, same activations) bit for bit, at many states
    and times; its voluntary-torque signal is τ_h minus the passive joint moment."""
    from aan.patients.muscle import MusclePatient
    from aan.patients.muscle_cohort import MuscleCohortPatient
    from aan.patients.xu_subjects import ACT_DT

    coh, (sub,) = full
    pt = MuscleCohortPatient(coh, [sub], trial_period=5.0, slacking=False, fatigue=False)
    rows, _ = pt.adapter(1).before_trial(0, [])
    mp = MusclePatient(sub.true_model, (sub.plan @ sub.true_model.channel_map.T)[None], ACT_DT, alpha=sub.spec.alpha)
    rng = np.random.default_rng(0)
    ph, pm = np.ascontiguousarray(rows[0]), mp.packed()
    for _ in range(40):
        t = rng.uniform(0, 5.2)
        x = np.array([rng.uniform(-0.3, 0.7), rng.uniform(0.0, 1.2), rng.uniform(-2, 2), rng.uniform(-3, 3)])
        r = np.zeros(6)
        a, b = np.zeros(6), np.zeros(2)
        pt.kernel(ph, t, 0.0, x, r, a)
        mp.kernel(pm, t, 0.0, x, r, b)
        assert a[0] == b[0] and a[1] == b[1]
        passive = sub.true_model.joint_passive_torque(x[None, :2])[0]
        np.testing.assert_allclose(a[2:4], a[:2] - passive, rtol=0, atol=1e-9)
        assert a[4] == pytest.approx(a[2] * x[2] + a[3] * x[3]) and a[5] == max(a[4], 0.0)


@pytest.mark.slow
def test_a_full_drive_trial_reproduces_the_muscle_patient(full, task):
    """In the loop: a short trial of the muscle cohort patient at full drive equals one of MusclePatient."""
    from aan.controllers import ZeroAssistance
    from aan.patients.muscle import MusclePatient
    from aan.patients.muscle_cohort import MuscleCohortPatient
    from aan.patients.xu_subjects import ACT_DT
    from aan.sim import SimOptions, simulate

    robot, tk = task
    coh, (sub,) = full
    pt = MuscleCohortPatient(coh, [sub], trial_period=tk.trial_period, slacking=False, fatigue=False)
    mp = MusclePatient(sub.true_model, (sub.plan @ sub.true_model.channel_map.T)[None], ACT_DT, alpha=sub.spec.alpha)
    ctrl = ZeroAssistance(gravity=True)
    opts = SimOptions(dt=1e-3, trial_period=0.3, trials=1, record_every=1, task_signals=True)
    kw = dict(q0=tk.q0, qd0=tk.qd0, options=opts, robot_params=coh.robot_params(robot))
    a, b = simulate(robot, pt, tk.reference, ctrl, **kw), simulate(robot, mp, tk.reference, ctrl, **kw)
    for name in ("q1", "q2", "qd1", "qd2", "tau_h1", "tau_h2"):
        np.testing.assert_array_equal(a.signal(name, 0), b.signal(name, 0))
