"""Xu et al. 2023's virtual subjects: synthesis and EMG calibration, before any simulation.

All choices are documented in ``docs/reproduction.md``:

* a Winter (2009) leg strapped to the hip–knee robot (:mod:`aan.robots.hipknee`);
* MyoLeg muscles (:mod:`aan.musculo`); the subject's true maximum forces differ from
  the model's by a seeded ±15 % scatter and its true α and A from the model's guess;
* per task, a voluntary torque c·τ_req (c its participation, τ_req the torque its leg
  needs to walk the reference alone), shared among the muscles by static
  optimisation along the reference; the activations drive the subject's torque in
  the loop (at the actual joint state, :class:`aan.patients.muscle.MusclePatient`);
* surface EMG synthesised from the channel activations (eq. (1) with the true A),
  with 50 Hz pickup and sensor noise, at 1024 Hz;
* calibration, eq. (6): one task walked by the subject alone (robot passive), zero-phase
  envelopes, τ_ref = the leg's inverse dynamics (the paper's AnyBody torque);
* during training the EMG chain runs causally (streaming) and the calibrated model
  gives τ̂_h in the loop.

:func:`prepare_session` does all of this for one subject and returns a :class:`Session`; the
``xu2023/*`` scenarios wire sessions into runs.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, replace

import numpy as np

from ..robots.hipknee import HipKneeRobot, LegParams

ACT_DT = 0.01          # activation table step [s]
FS = 1024.0            # EMG sampling rate [Hz]


@dataclass(frozen=True)
class SubjectSpec:
    """One virtual subject (none of these is given by the paper: choices, seeded)."""

    name: str
    body_mass: float          # [kg]
    height: float             # [m]
    participation: float      # c [-]: voluntary torque as a fraction of the leg's need
    A: float                  # true EMG shape factor of eq. (1) [-]
    alpha: float              # true force scale of eq. (2) [-]
    amplitude: tuple          # hip, knee reference scaling [-] (three reference trajectories, §5)
    offset: tuple             # hip, knee reference offset [rad]
    seed: int                 # seed of the subject's force scatter and passive-moment factor


SUBJECTS = (
    SubjectSpec("subject1", 62.0, 1.68, 0.3, -1.5, 1.15, (1.0, 1.0), (0.0, 0.0), 11),
    SubjectSpec("subject2", 74.0, 1.76, 0.5, -2.0, 0.90, (0.85, 0.9), (0.05, 0.0), 12),
    SubjectSpec("subject3", 81.0, 1.83, 0.7, -2.5, 1.30, (1.1, 1.05), (-0.03, 0.05), 13),
)


@functools.lru_cache(maxsize=None)
def _generic_model(passive: str = "joint"):
    from ..musculo.model import MuscleModel

    return MuscleModel(passive=passive)


def _true_model(spec: SubjectSpec, passive: str = "joint"):
    """The subject's muscles: the model's maximum forces × a seeded factor in [0.85, 1.15], and (``passive="joint"``)
    the published passive joint moment × a seeded factor in [0.8, 1.25]."""
    from ..musculo.model import MuscleModel

    gen = _generic_model(passive)
    rng = np.random.default_rng(spec.seed)
    F0 = gen.parameters.F0 * np.exp(rng.uniform(np.log(0.85), np.log(1.15), gen.n_muscles))
    scale = float(np.exp(rng.uniform(np.log(0.8), np.log(1.25))))
    return MuscleModel(gen.geometry, replace(gen.parameters, F0=F0), passive=passive, passive_scale=scale)


@dataclass
class Session:
    """Everything derived for one subject before the simulation."""

    spec: SubjectSpec
    reference: object
    plant: HipKneeRobot
    leg: HipKneeRobot
    true_model: object
    model: object
    estimator: object
    mvc: np.ndarray             # (channels,) MVC envelope of each EMG channel [mV]
    act_true: np.ndarray        # (tasks, n, M) muscle activations of the subject
    act_est: np.ndarray         # (tasks, n, M) recovered from the causal EMG chain
    norm_emg: np.ndarray        # (tasks, channels) mean normalised envelope
    t_act: np.ndarray           # (n,) sample times of the activation tables within a task [s]
    norm_emg_alone: np.ndarray  # (channels,) mean normalised envelope of the calibration walk (leg alone, c = 1)

    def required_torque(self, t):
        q, qd, qdd = self.reference.joint(np.atleast_1d(t))
        return self.leg.inverse_dynamics(q, qd, qdd, friction=False)


def _reference(spec, period):
    from ..trajectories.gait import GaitReference

    return GaitReference(period=period, amplitude=spec.amplitude, offset=spec.offset)


def _channel_activations(model, reference, leg, t, c, alpha):
    """Channel activations (T, C) producing c·τ_req along the reference (static optimisation)."""
    q, qd, qdd = reference.joint(t)
    tau = c * leg.inverse_dynamics(q, qd, qdd, friction=False)
    return model.activations_for_torque(q, qd, tau, alpha=alpha, level="channel")


def _emg(act_ch_1k, spec, rng_seed, emg_kw):
    from ..emg import SEMGModel, synthesize_emg

    model = SEMGModel(fs=FS, shape_factor=spec.A, **emg_kw)
    return synthesize_emg(act_ch_1k.T, model, rng=rng_seed)


def _upsample(t, a, duration):
    """(T, C) activations on ``t`` → (C, n) at 1024 Hz over [0, duration)."""
    t1 = np.arange(int(round(duration * FS))) / FS
    return t1, np.stack([np.interp(t1, t, a[:, k]) for k in range(a.shape[1])])


def prepare_session(spec: SubjectSpec, *, participation, period: float, cycles: int, emg_seed: int,
                    mains: float, noise: float, passive: str = "joint") -> Session:
    """Build the subject, calibrate its EMG model and precompute every task's activations.

    ``participation``: c [-] per task (one task per entry); ``period`` [s]: gait cycle; ``cycles``: gait
    cycles per task; ``emg_seed``: seed of the synthetic EMG; ``mains`` [mV]: 50 Hz pickup amplitude;
    ``noise`` [mV]: sensor noise RMS; ``passive``: the passive-torque mode of both muscle models
    (:class:`aan.musculo.model.MuscleModel`). Activations are tabulated every :data:`ACT_DT` s.
    """
    from ..emg import EMGFilterConfig, EMGProcessor, activation, mvc_from_recording
    from ..musculo.calibration import EMGTorqueEstimator
    from ..musculo.model import MuscleModel

    reference = _reference(spec, period)
    legp = LegParams(spec.body_mass, spec.height)
    plant = HipKneeRobot(legp)
    leg = HipKneeRobot.leg_alone(legp)
    true_model = _true_model(spec, passive)
    # the model: generic muscles; the subject's own passive joint moment, as a robot measures it by moving the
    # relaxed leg (Riener & Edrich's protocol) — eq. (6)'s A and α cannot absorb a passive mismatch
    gen = _generic_model(passive)
    model = MuscleModel(gen.geometry, gen.parameters, passive=passive, passive_scale=true_model.passive_scale)
    emg_kw = {"mains_amplitude": mains, "noise_rms": noise}
    cfg = EMGFilterConfig()
    T_task = cycles * period
    t_act = np.arange(0.0, T_task + 0.5 * ACT_DT, ACT_DT)
    C = model.n_channels
    S_map = true_model.channel_map

    # MVC: a 3 s maximal contraction of every channel (activation 1); rest: 3 s at activation 0.
    # The rest envelope (sensor noise and mains residue after rectification) is the baseline that
    # is subtracted before normalising, as in EMG practice: u_n = max(u − u_rest, 0) / (R − u_rest).
    proc = EMGProcessor(cfg)
    R = mvc_from_recording(_emg(np.ones((int(3 * FS), C)), spec, emg_seed + 1000, emg_kw), cfg)
    rest = proc.offline(_emg(np.zeros((int(3 * FS), C)), spec, emg_seed + 3000, emg_kw))
    base = rest[:, int(FS):-int(FS)].mean(axis=1)

    def normalise(u):
        return np.maximum(u - base[:, None], 0.0) / (R - base)[:, None]

    # calibration: the leg alone walks three reference cycles (c = 1), offline zero-phase chain; the
    # first and last second are dropped (notch and padding transients at the record's edges)
    Tc = 3 * period
    tc = np.arange(0.0, Tc, ACT_DT)
    a_cal = _channel_activations(true_model, reference, leg, tc, 1.0, spec.alpha)
    t1k, a1k = _upsample(tc, a_cal, Tc)
    env_cal = normalise(proc.offline(_emg(a1k.T, spec, emg_seed + 2000, emg_kw)))
    q, qd, qdd = reference.joint(t1k)
    tau_ref = leg.inverse_dynamics(q, qd, qdd, friction=False)
    keep = slice(int(FS), -int(FS), 8)  # 128 Hz samples inside the trimmed record
    est = EMGTorqueEstimator(model).fit(env_cal[:, keep], q[keep], qd[keep], tau_ref[keep])

    # training tasks: activations per distinct participation, EMG streamed causally over the session
    cs = [float(c) for c in participation]
    cache = {}
    stream = proc.stream()
    stream.process(_emg(np.zeros((int(2 * FS), C)), spec, emg_seed + 4000, emg_kw))  # 2 s pre-roll at rest
    act_true, act_est, norm_emg = [], [], []
    for i, c in enumerate(cs):
        if c not in cache:
            cache[c] = _channel_activations(true_model, reference, leg, t_act, c, spec.alpha)
        a_ch = cache[c]
        act_true.append(a_ch @ S_map.T)
        t1k, a1k = _upsample(t_act, a_ch, T_task)
        env = normalise(stream.process(_emg(a1k.T, spec, emg_seed + i, emg_kw)))
        a_hat_ch = np.clip(activation(env, est.A_), 0.0, 1.0)
        a_hat = np.stack([np.interp(t_act, t1k, a_hat_ch[k]) for k in range(C)], axis=1)
        act_est.append(a_hat @ S_map.T)
        norm_emg.append(env.mean(axis=1))
    return Session(spec, reference, plant, leg, true_model, model, est, R, np.stack(act_true), np.stack(act_est),
                   np.stack(norm_emg), t_act, env_cal[:, keep].mean(axis=1))


def joint_emg(norm_emg):
    """Mean normalised EMG per joint (hip: glmax, semimem, bflh, iliopsoas, sart, recfem; knee: recfem,
    vasmed, vaslat, bflh, semimem, semiten — the paper's electrode lists)."""
    from ..musculo.channels import CHANNELS

    hip = [CHANNELS.index(c) for c in ("glmax", "semimem", "bflh", "iliopsoas", "sart", "recfem")]
    knee = [CHANNELS.index(c) for c in ("recfem", "vasmed", "vaslat", "bflh", "semimem", "semiten")]
    return np.stack([norm_emg[:, hip].mean(axis=1), norm_emg[:, knee].mean(axis=1)], axis=1)

