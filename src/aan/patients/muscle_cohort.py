r"""Muscle patients in cohorts: a cohort's lower-limb patients driven by their own muscles, emitting surface EMG,
and the EMG-driven τ̂_h of Xu et al. 2023 for each of them, all robots of a cohort in one batch.

A muscle patient is one of :mod:`aan.patients.xu_subjects`'s virtual subjects built from a cohort patient's
draws (:meth:`aan.patients.cohort.Population.lower_limb` with ``muscles=True``):

* its leg: Winter (2009) segments of its body mass and height (:class:`~aan.robots.LegParams`);
* its muscles: MyoLeg with its own seeded scatter (:func:`aan.patients.xu_subjects._true_model`: maximum forces
  × [0.85, 1.15], passive joint moment × [0.8, 1.25]; seeded from the patient's seed), its force scale α
  (``force_alpha``) and EMG shape factor A (``emg_A``);
* its neural drive, planned per task: the channel activations that make its muscles produce the torque its own
  leg needs to follow the task's reference alone (static optimisation, as a Xu subject with participation 1),
  a_plan(t). In trial i every channel c is driven at

  .. math:: a_c(t) = \operatorname{clip}\big(s_{i,c}\, a_{plan,c}(t),\ 0,\ 1\big),\qquad
            s_{i,c} = A_i\, m_i\, \varepsilon_i \min_{j \in J_c} c_{i,j}

  with the cohort's ability A, intention multiplier m, effort ε (slacking) and fatigue capacity c_j
  (:mod:`aan.patients.cohort`, the same across-trial model and code, :func:`~aan.patients.cohort.behaviour_step`),
  J_c the joints the channel's muscles cross (a moment arm above 1 mm along the task; from the geometry). A
  patient who slacks lowers its drive, so its muscles carry less of its leg and its EMG falls with it;
* its torque τ_h: its muscles at the actual joint state (:func:`row_muscle_torque`, the computation of
  :class:`~aan.patients.muscle.MusclePatient`), signals ``tau_active1/2`` (τ_h minus the passive joint moment:
  the voluntary torque, which loads the fatigue model), ``p_active``, ``p_active_pos`` as a cohort patient's;
* its EMG: each trial's raw sEMG from its channel activations through the synthetic chain
  (:func:`aan.emg.synthesize_emg` via ``xu_subjects._emg``, 1024 Hz, its true A, 50 Hz pickup and sensor noise),
  seeded per (patient, trial) — the same noise for the same patient in every setting of a batch.

Not modelled for muscle patients: the cohort's voluntary feedback (K_v, B_v), spasticity and tremor (a reflex or a
tremor would be in the drive and so in the EMG; the drive here is planned), and the cohort's passive spring (the
muscle model's passive joint moment stands for it). ``tau_max`` only normalises the fatigue load, as for a cohort
patient.

The EMG estimate (:class:`EMGEstimate`, Xu's τ̂_h)
-------------------------------------------------
Before the run, each patient is calibrated as Xu's subjects are (``prepare_session``'s steps): MVC and rest
recordings, one walk of three cycles with the leg alone, eq. (6) fitted (:class:`~aan.musculo.EMGTorqueEstimator`)
on the generic muscles with the patient's measured passive moment. The estimator keeps only that calibration
(A, α, MVC R, rest baseline, model): in each trial it processes the patient's raw EMG of the trial causally
(:class:`~aan.emg.EMGStream`, one continuous stream per robot over the session after a 2 s rest pre-roll),
normalises it, recovers channel activations by eq. (1) with the *calibrated* A and tabulates muscle activations;
τ̂_h is then the model's torque (calibrated α, generic forces) at the actual joint state. It never reads the
patient's true muscles or drive.

Design (where the data lives; ``docs/comparison.md``)
-----------------------------------------------------
A cohort batch has a different patient on every robot, and a slacking patient's EMG of trial i is known only
once trial i − 1 has ended, so the EMG-derived activations cannot be in the controller's static block (one per
batch, fixed for the run). They are a **per-robot row**: the estimator's block (:data:`ROW_BLOCK`: header, the
estimator model's muscles, an activation table of the trial) follows the Xu law's parameters in the controller's
row, written per trial by the estimator's adapter; the MyoLeg geometry (370 528 floats with its padded stride,
the same for every patient) stays in the static block. The patient's own row holds the same kind of block with
its true muscles and the trial's drive; its geometry is compiled into its kernel (:func:`patient_kernel`:
patients have no static block).
Per robot and trial that is 6 + 92 + 14 n floats per row, n = T/0.01 s + 1 (a 5 s gait trial: 57 kB per row, two
rows per robot).

The EMG travels from the patient to the estimator through :class:`EMGOutput` (the amplifier): the estimator's
adapter asks it for each of its robots' raw EMG of trial i. The engine calls the controller's adapter before the
patient's, so the output advances the patients' across-trial state to trial i on the first request (from trial
i − 1's summaries; every robot once per trial, from its own summary row only) and the patient's adapter reads the
same state: the EMG of trial i is the EMG of the drive the patient walks trial i with.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numba as nb
import numpy as np

from .._validate import ConfigError
from ..musculo.model import H_PASSIVE, H_PASSIVE_SCALE, PASSIVE_MODES, muscle_torque
from ..musculo.passive import nb_riener_edrich_1999
from ..sim._stack import stack_array
from ..sim.components import Patient, PatientAdapter, TrialSummary
from ..sim.layout import Layout
from ..sim.tables import table_cell
from . import fatigue as fz
from .cohort import CohortPatient, PopulationParam, SIGNALS, behaviour_step
from .muscle import MAX_MUSCLES, MOMENT_ARMS

__all__ = ["MUSCLE_PARAMS", "MUSCLE_DERIVED", "MuscleSubject", "EMGCalibration", "prepare_subjects",
           "MuscleCohortPatient", "EMGOutput", "EMGEstimate", "row_muscle_torque", "ROW_BLOCK", "MAINS", "NOISE"]

#: 50 Hz pickup amplitude of the synthetic EMG [mV] (the xu2023 scenarios' default; a choice)
MAINS = 0.1
#: EMG sensor noise RMS [mV] (the xu2023 scenarios' default: 2 µV, a typical amplifier; a choice)
NOISE = 0.002
#: a muscle crosses a joint where its moment arm exceeds this along the task [m] (assumption: real ones are ≥ 1 cm)
SPAN_ARM = 1e-3
#: robots processed per EMG chunk (memory: chunk × channels × samples floats)
CHUNK = 32

MUSCLE_PARAMS = (
    PopulationParam("emg_A", "-", "uniform", lo=-3.0, hi=-0.5,
                    source="Lloyd & Besier 2003 bound eq. (1)'s shape factor to -3 < A < 0; the range is an "
                           "assumption (this project's Xu subjects: -1.5 to -2.5)",
                    doc="true EMG shape factor A of eq. (1)"),
    PopulationParam("force_alpha", "-", "loguniform", lo=0.8, hi=1.25,
                    source="assumption: the patient's muscle force scale α of eq. (2) about the model's 1 (this "
                           "project's Xu subjects: 0.9-1.3)",
                    doc="true force scale α of eq. (2)"),
)
MUSCLE_DERIVED = (
    ("F0 (muscles)", "N", "MyoLeg maximum forces × a seeded factor in [0.85, 1.15] per muscle",
     "assumption (aan.patients.xu_subjects._true_model)"),
    ("passive moment", "N m", "Riener & Edrich 1999 passive joint moment × a seeded factor in [0.8, 1.25]",
     "Riener & Edrich 1999; the factor an assumption (xu_subjects._true_model)"),
    ("neural drive", "-", "static-optimisation channel activations for the leg's own need along the task, "
     "× ability × intention × effort × min capacity of the joints a channel crosses, clipped to [0, 1]",
     "assumption (aan.patients.muscle_cohort)"),
    ("sEMG", "mV", f"synthetic: eq. (1) with the true A, 1024 Hz, {MAINS} mV 50 Hz pickup, {NOISE} mV noise",
     "assumption (aan.emg.synth; the xu2023 scenarios' defaults)"),
)

# ---------------------------------------------------------------------------------------------
# The row block (patient row, and the estimator's part of the controller row) and its torque
# ---------------------------------------------------------------------------------------------
ROW_BLOCK = Layout("patients.muscle_cohort_block")
K_DT = ROW_BLOCK.field("dt", unit="s", doc="activation table step")
K_N = ROW_BLOCK.field("n", doc="samples of the trial's table")
K_M = ROW_BLOCK.field("n_muscles")
K_ALPHA = ROW_BLOCK.field("alpha", doc="force scale α of eq. (2)")
K_MUSCLES = ROW_BLOCK.field("off_muscles", doc="offset of the packed muscles (relative to the block)")
K_TABLE = ROW_BLOCK.field("off_table", doc="offset of the activation table (n, M) (relative to the block)")
K_HEADER = ROW_BLOCK.freeze().size


@nb.njit(cache=True, inline="always")
def row_muscle_torque(pg, pb, ob, t, x, out):
    """τ [N m] into out[0:2] of the muscle block at pb[ob:] (:data:`ROW_BLOCK`) with the packed geometry pg, the
    trial's activations interpolated linearly at t (the arithmetic of :class:`~aan.patients.muscle.MusclePatient`)."""
    dt = pb[ob + K_DT]
    n = int(pb[ob + K_N])
    M = int(pb[ob + K_M])
    alpha = pb[ob + K_ALPHA]
    om = ob + int(pb[ob + K_MUSCLES])
    ot = ob + int(pb[ob + K_TABLE])
    i, a = table_cell(t, dt, n)
    act = stack_array(MAX_MUSCLES)
    l_scr = stack_array(MAX_MUSCLES)
    r_scr = stack_array(MOMENT_ARMS)
    base = ot + (0 * n + i) * M
    for m in range(M):
        act[m] = (1.0 - a) * pb[base + m] + a * pb[base + M + m]
    muscle_torque(pg, pb[om:ot], x[0], x[1], x[2], x[3], act, alpha, out, l_scr, r_scr)


@nb.njit(cache=True, inline="always")
def _estimate_row_kernel(prow, orow, pst, ost, t, trial, x, oz, out):
    """Row-estimator kernel (:func:`aan.controllers.xu2023.make_law` with ``row=True``): the block in the
    controller's row at ``orow``, the geometry in the static block at ``ost`` ([size, geometry...])."""
    ng = int(pst[ost])
    row_muscle_torque(pst[ost + 1:ost + 1 + ng], prow, orow, t, x, out)


@functools.lru_cache(maxsize=None)
def _patient_kernel_for(key):
    pg = np.ascontiguousarray(_GEOMETRIES[key], dtype=np.float64)

    @nb.njit(cache=False, inline="always")
    def muscle_cohort_torque(ph, t, trial, x, r, out):
        row_muscle_torque(pg, ph, 0, t, x, out)
        om = int(ph[K_MUSCLES])
        p1 = 0.0
        p2 = 0.0
        if int(ph[om + H_PASSIVE]) == 1:
            mh, mk = nb_riener_edrich_1999(x[0], x[1], 0.0)
            p1 = ph[om + H_PASSIVE_SCALE] * mh
            p2 = ph[om + H_PASSIVE_SCALE] * mk
        a1 = out[0] - p1
        a2 = out[1] - p2
        out[2] = a1
        out[3] = a2
        p_act = a1 * x[2] + a2 * x[3]
        out[4] = p_act
        out[5] = p_act if p_act > 0.0 else 0.0

    return muscle_cohort_torque


_GEOMETRIES: dict = {}


def patient_kernel(geometry):
    """The muscle patient's kernel with ``geometry`` (a :class:`~aan.musculo.geometry.MuscleGeometry`) compiled in
    as a constant (one kernel per geometry and process; patients have no static block)."""
    pg = np.asarray(geometry.packed(), float)
    key = (id(geometry), pg.size)
    _GEOMETRIES.setdefault(key, pg)
    return _patient_kernel_for(key)


def pack_row(model, alpha: float, table, dt: float) -> np.ndarray:
    """The block :data:`ROW_BLOCK` of ``model``'s muscles (its packed muscles, no geometry) and a table (n, M)."""
    tab = np.asarray(table, float)
    if tab.ndim != 2 or tab.shape[1] != model.n_muscles or tab.shape[0] < 2 or not np.all(np.isfinite(tab)):
        raise ConfigError(f"activation table must be finite, (n >= 2, {model.n_muscles}), got {tab.shape}")
    pm = model.packed_muscles()
    head = np.zeros(K_HEADER)
    head[K_DT], head[K_N], head[K_M], head[K_ALPHA] = dt, tab.shape[0], model.n_muscles, alpha
    head[K_MUSCLES], head[K_TABLE] = K_HEADER, K_HEADER + pm.size
    return np.concatenate([head, pm, tab.ravel()])


# ---------------------------------------------------------------------------------------------
# Subjects: what each patient is (truth) and what its calibration gives the estimator
# ---------------------------------------------------------------------------------------------
@dataclass
class EMGCalibration:
    """What the estimator knows of one patient: eq. (6)'s fit and the EMG normalisation of its calibration."""

    model: object              # generic MyoLeg muscles with the patient's measured passive moment
    A: float                   # calibrated shape factor of eq. (1)
    alpha: float               # calibrated force scale of eq. (2)
    mvc: np.ndarray            # (C,) MVC envelope R [mV]
    base: np.ndarray           # (C,) rest envelope [mV]
    rel_error: float           # eq. (6)'s relative residual on the calibration walk
    at_bound: bool


@dataclass
class MuscleSubject:
    """One cohort patient as a muscle patient (module docstring): its truth, its calibration and its plan."""

    spec: object               # aan.patients.xu_subjects.SubjectSpec
    true_model: object
    plan: np.ndarray           # (n, C) channel activations of the plan (its leg's own need) on ``t_act``
    t_act: np.ndarray          # (n,) [s]
    channel_joints: np.ndarray  # (C, 2) bool: the joints each channel's muscles cross
    emg_seed: int
    calibration: EMGCalibration
    duration: float            # trial period T [s]

    def emg_kw(self):
        return {"mains_amplitude": MAINS, "noise_rms": NOISE}


def _child_int(seed: dict, k: int) -> int:
    ss = np.random.SeedSequence(seed["entropy"], spawn_key=tuple(seed["spawn_key"]) + (int(k),))
    return int(ss.generate_state(1, np.uint32)[0] % (2 ** 30))


def prepare_subject(values: dict, seed: dict, reference, duration: float, name: str = "patient") -> MuscleSubject:
    """A cohort patient's values (name -> scalar or pair) → its :class:`MuscleSubject`: its muscles, its plan
    along ``reference`` over a trial of ``duration`` [s], and its calibration (``prepare_session``'s steps: MVC,
    rest, a walk of three reference cycles with the leg alone, eq. (6))."""
    from ..emg import EMGFilterConfig, EMGProcessor, mvc_from_recording
    from ..musculo.calibration import EMGTorqueEstimator
    from ..musculo.model import MuscleModel
    from ..robots.hipknee import HipKneeRobot, LegParams
    from .xu_subjects import ACT_DT, FS, SubjectSpec, _channel_activations, _emg, _generic_model, _true_model, _upsample

    period = getattr(reference, "period", None)
    if period is None or not hasattr(reference, "joint"):
        raise ConfigError("muscle patients need a periodic joint reference (the gait task): their calibration walks "
                          "three cycles of it")
    spec = SubjectSpec(name, float(values["body_mass"]), float(values["height"]), float(values["ability"]),
                       float(values["emg_A"]), float(values["force_alpha"]), (1.0, 1.0), (0.0, 0.0),
                       _child_int(seed, 1))
    emg_seed = _child_int(seed, 2)
    leg = HipKneeRobot.leg_alone(LegParams(spec.body_mass, spec.height))
    true_model = _true_model(spec, "joint")
    gen = _generic_model("joint")
    model = MuscleModel(gen.geometry, gen.parameters, passive="joint", passive_scale=true_model.passive_scale)
    emg_kw = {"mains_amplitude": MAINS, "noise_rms": NOISE}
    cfg = EMGFilterConfig()
    proc = EMGProcessor(cfg)
    C = model.n_channels
    # as prepare_session: MVC, rest baseline, calibration walk (c = 1, zero-phase), eq. (6)
    R = mvc_from_recording(_emg(np.ones((int(3 * FS), C)), spec, emg_seed + 1000, emg_kw), cfg)
    rest = proc.offline(_emg(np.zeros((int(3 * FS), C)), spec, emg_seed + 3000, emg_kw))
    base = rest[:, int(FS):-int(FS)].mean(axis=1)
    Tc = 3 * period
    tc = np.arange(0.0, Tc, ACT_DT)
    a_cal = _channel_activations(true_model, reference, leg, tc, 1.0, spec.alpha)
    t1k, a1k = _upsample(tc, a_cal, Tc)
    env_cal = np.maximum(proc.offline(_emg(a1k.T, spec, emg_seed + 2000, emg_kw)) - base[:, None], 0.0) \
        / (R - base)[:, None]
    q, qd, qdd = reference.joint(t1k)
    tau_ref = leg.inverse_dynamics(q, qd, qdd, friction=False)
    keep = slice(int(FS), -int(FS), 8)
    est = EMGTorqueEstimator(model).fit(env_cal[:, keep], q[keep], qd[keep], tau_ref[keep])
    t_act = np.arange(0.0, duration + 0.5 * ACT_DT, ACT_DT)
    plan = _channel_activations(true_model, reference, leg, t_act, 1.0, spec.alpha)
    # the joints each channel's muscles cross (moment arm above SPAN_ARM anywhere along the task)
    qa, qda, _ = reference.joint(t_act)
    _, r, _ = true_model.state(qa, qda)
    spans = np.max(np.abs(r), axis=0) > SPAN_ARM                       # (M, 2)
    S = true_model.channel_map                                         # (M, C)
    cj = np.stack([np.any(spans[S[:, c] > 0], axis=0) for c in range(C)])
    cal = EMGCalibration(model, float(est.A_), float(est.alpha_), R, base, float(est.rel_error_), bool(est.at_bound_))
    return MuscleSubject(spec, true_model, plan, t_act, cj, emg_seed, cal, float(duration))


def prepare_subjects(cohort, reference, duration: float) -> list[MuscleSubject]:
    """Every patient of ``cohort`` (of ``Population.lower_limb(muscles=True)``) as a :class:`MuscleSubject`."""
    missing = [k for k in ("emg_A", "force_alpha") if k not in cohort.values]
    if missing:
        raise ConfigError(f"{cohort!r} has no muscle parameters {missing}: draw it from "
                          "Population.lower_limb(muscles=True)")
    out = []
    for i in range(len(cohort)):
        vals = {k: v[i] for k, v in cohort.values.items()}
        out.append(prepare_subject(vals, cohort.seeds[i], reference, duration, name=cohort.ids[i]))
    return out


# ---------------------------------------------------------------------------------------------
# The patient
# ---------------------------------------------------------------------------------------------
def _sub_summary(s: TrialSummary, rows) -> TrialSummary:
    return TrialSummary(s.index, s.names, s.mean[rows], s.rms[rows], s.final[rows], s.x_end[rows])


class MuscleCohortPatient(Patient):
    """The muscle patients of a cohort as one batch (one per robot), changing across trials (module docstring).

    Parameters
    ----------
    cohort : Cohort
        Drawn from ``Population.lower_limb(muscles=True)``; one patient per robot.
    subjects : list of MuscleSubject
        One per patient of ``cohort`` (:func:`prepare_subjects`; repeated patients may share one).
    schedule, cycle, trials_per_session, rest_between_trials, slacking, fatigue, recovery, trial_period, fatigue_dt
        As :class:`~aan.patients.cohort.CohortPatient` (the same across-trial model).
    """

    signal_names = SIGNALS
    needs_task_signals = True
    n_dof = 2

    def __init__(self, cohort, subjects, **behaviour):
        self.behaviour = CohortPatient(cohort, **behaviour)
        self.cohort = cohort
        self.subjects = list(subjects)
        if len(self.subjects) != len(cohort):
            raise ConfigError(f"one subject per patient: {len(self.subjects)} subjects for {len(cohort)} patients")
        first = self.subjects[0]
        geom = first.true_model.geometry
        for s in self.subjects:
            if s.true_model.passive not in ("joint", "none"):
                raise ConfigError(f"muscle patients need passive='joint' or 'none', got {s.true_model.passive!r}")
            if s.true_model.geometry is not geom or s.plan.shape != first.plan.shape:
                raise ConfigError("the muscle patients of a batch must share the geometry and the task")
        self._kernel = patient_kernel(geom)
        self.emg = EMGOutput(self)
        self._run = None

    def __repr__(self):
        return f"MuscleCohortPatient({self.cohort!r})"

    def __len__(self):
        return len(self.cohort)

    @property
    def kernel(self):
        return self._kernel

    def _rows(self, scale: np.ndarray) -> np.ndarray:
        from .xu_subjects import ACT_DT

        return np.stack([pack_row(s.true_model, s.spec.alpha, self.channel_activations(b, scale[b]) @ s.true_model.channel_map.T,
                                  ACT_DT) for b, s in enumerate(self.subjects)])

    def channel_activations(self, b: int, scale) -> np.ndarray:
        """Robot b's channel activations (n, C) at drive scales ``scale`` (C,): clip(s · a_plan, 0, 1)."""
        return np.clip(np.asarray(scale, float)[None, :] * self.subjects[b].plan, 0.0, 1.0)

    def drive(self, effort, ability, capacity, m) -> np.ndarray:
        """s (B, C) = A · m · ε · min_{j ∈ J_c} c_j per robot and channel."""
        return np.stack([_drive_one(self, b, effort[b], ability[b], capacity[b], m) for b in range(len(self.subjects))])

    def packed(self) -> np.ndarray:
        v = self.cohort.values
        return self._rows(self.drive(v["effort0"], v["ability"], np.ones((len(self), 2)), self.behaviour.intention(0)))

    def adapter(self, batch: int) -> "_MuscleAdapter":
        if int(batch) != len(self):
            raise ConfigError(f"MuscleCohortPatient has {len(self)} patients; the run has a batch of {batch}")
        self._run = _Run(self)
        return _MuscleAdapter(self, batch)


class _Run:
    """The patients' across-trial state in one simulation, per robot; each robot advanced once per trial."""

    def __init__(self, patient: MuscleCohortPatient):
        self.pt = patient
        v = patient.cohort.values
        B = len(patient)
        self.effort = v["effort0"].copy()
        self.ability = v["ability"].copy()
        self.state = fz.rested((B, 2))
        self.capacity = np.ones((B, 2))
        self.at = np.zeros(B, dtype=np.int64)
        self._emg: dict = {}
        self._emg_trial = -1
        self._emg_max = max(len({id(s) for s in patient.subjects}), 1)

    def advance(self, i: int, idx: np.ndarray, prev: TrialSummary | None) -> None:
        """Bring robots ``idx`` (global) to trial i; ``prev``: trial i − 1's summary rows of ``idx`` in order."""
        idx = np.asarray(idx)
        todo = np.flatnonzero(self.at[idx] < i)
        if todo.size == 0:
            return
        rob = idx[todo]
        if np.any(self.at[rob] != i - 1) or prev is None:
            raise ConfigError(f"muscle patients asked for trial {i} out of order")
        bh = self.pt.behaviour
        v = {k: a[rob] for k, a in bh.cohort.values.items()}
        e, a, s, c = behaviour_step(bh, v, i, _sub_summary(prev, todo), self.effort[rob], self.ability[rob],
                                    self.state[rob], self.capacity[rob])
        self.effort[rob], self.ability[rob], self.state[rob], self.capacity[rob] = e, a, s, c
        self.at[rob] = i

    def scale(self, i: int) -> np.ndarray:
        if np.any(self.at != i):
            raise ConfigError(f"muscle patients are not all at trial {i}")
        return self.pt.drive(self.effort, self.ability, self.capacity, self.pt.behaviour.intention(i))

    def raw_emg(self, i: int, b: int) -> np.ndarray:
        """Robot b's raw sEMG (C, samples) of trial i [mV] (the state must be at trial i)."""
        from .xu_subjects import _emg, _upsample

        if self.at[b] != i:
            raise ConfigError(f"robot {b} is at trial {self.at[b]}, not {i}")
        s = self.pt.subjects[b]
        sc = _drive_one(self.pt, b, self.effort[b], self.ability[b], self.capacity[b], self.pt.behaviour.intention(i))
        # the same patient at the same drive in another setting of the batch emits the same EMG: kept for the
        # current trial, at most one record per distinct patient (memory: patients × channels × samples)
        if self._emg_trial != i:
            self._emg, self._emg_trial = {}, i
        key = (id(s), sc.tobytes())
        if key not in self._emg:
            a_ch = self.pt.channel_activations(b, sc)
            _, a1k = _upsample(s.t_act, a_ch, s.duration)
            if len(self._emg) >= self._emg_max:
                self._emg.pop(next(iter(self._emg)))
            self._emg[key] = _emg(a1k.T, s.spec, s.emg_seed + i, s.emg_kw())
        return self._emg[key]

    def rest_emg(self, b: int) -> np.ndarray:
        """Robot b's 2 s rest sEMG before the session (the estimator's pre-roll)."""
        from .xu_subjects import FS, _emg

        s = self.pt.subjects[b]
        return _emg(np.zeros((int(2 * FS), s.plan.shape[1])), s.spec, s.emg_seed + 4000, s.emg_kw())


def _drive_one(pt, b, effort, ability, capacity, m):
    """Robot b's drive scales (C,): A · m · ε · min over the channel's joints of c_j."""
    cj = pt.subjects[b].channel_joints
    cap = np.array([np.asarray(capacity, float)[cj[c]].min() if cj[c].any() else 1.0 for c in range(cj.shape[0])])
    return ability * m * effort * cap


class _MuscleAdapter(PatientAdapter):
    def before_trial(self, i, history):
        run = self.patient._run
        run.advance(i, np.arange(self.batch), history[-1] if i > 0 else None)
        sc = run.scale(i)
        rows = self.patient._rows(sc)
        m = self.patient.behaviour.intention(i)
        return rows, {"effort": run.effort.copy(), "capacity1": run.capacity[:, 0].copy(),
                      "capacity2": run.capacity[:, 1].copy(), "ability": run.ability.copy(),
                      "intention": np.full(self.batch, m), "drive": sc.mean(axis=1)}


class EMGOutput:
    """The patients' EMG as the amplifier delivers it: each robot's raw sEMG per trial (module docstring)."""

    def __init__(self, patient: MuscleCohortPatient):
        self.patient = patient

    def robots(self, offset: int, n: int) -> "EMGView":
        """The EMG of robots offset … offset + n − 1 (a setting's robots in a batch of settings)."""
        if offset < 0 or n < 1 or offset + n > len(self.patient):
            raise ConfigError(f"robots {offset}…{offset + n - 1} are not in a batch of {len(self.patient)}")
        return EMGView(self, int(offset), int(n))


class EMGView:
    def __init__(self, out: EMGOutput, offset: int, n: int):
        self.out, self.offset, self.n = out, offset, n

    @property
    def subjects(self):
        return self.out.patient.subjects[self.offset:self.offset + self.n]

    def _run(self) -> _Run:
        run = self.out.patient._run
        if run is None:
            raise ConfigError("the muscle patients' EMG is read before their simulation started")
        return run

    def advance(self, i: int, prev: TrialSummary | None) -> None:
        """Trial i's state of these robots (``prev``: their rows of trial i − 1's summary)."""
        self._run().advance(i, np.arange(self.offset, self.offset + self.n), prev)

    def raw(self, i: int, b: int) -> np.ndarray:
        return self._run().raw_emg(i, self.offset + b)

    def rest(self, b: int) -> np.ndarray:
        return self._run().rest_emg(self.offset + b)

    def estimate(self) -> "EMGEstimate":
        """Xu's τ̂_h from these robots' EMG (an estimator for one setting's controller)."""
        return EMGEstimate(self, [s.calibration for s in self.subjects])


# ---------------------------------------------------------------------------------------------
# The estimator
# ---------------------------------------------------------------------------------------------
class EMGEstimate:
    """τ̂_h of Xu 2023 eq. (5) for each robot of a cohort batch from its patient's EMG (module docstring).

    A *row estimator* of :class:`aan.controllers.xu2023.XuController`: its per-robot block (:data:`ROW_BLOCK`,
    ``row_width`` floats) follows the law's parameters in the controller's row, made per trial by
    :meth:`adapter`; :meth:`packed` (the static block's part) is the MyoLeg geometry.
    """

    kernel = staticmethod(_estimate_row_kernel)

    def __init__(self, view: EMGView, calibrations):
        from .xu_subjects import ACT_DT

        self.view = view
        self.calibrations = list(calibrations)
        if len(self.calibrations) != view.n:
            raise ConfigError(f"one calibration per robot: {len(self.calibrations)} for {view.n}")
        s0 = view.subjects[0]
        self.dt = ACT_DT
        self.t_act = s0.t_act
        self.duration = s0.duration
        self.channel_map = self.calibrations[0].model.channel_map
        self.row_width = K_HEADER + self.calibrations[0].model.packed_muscles().size \
            + s0.t_act.size * self.channel_map.shape[0]
        self._geometry = np.asarray(self.calibrations[0].model.packed_geometry(), float)

    def __repr__(self):
        return f"EMGEstimate({self.view.n} robots)"

    def packed(self) -> np.ndarray:
        return np.concatenate([[float(self._geometry.size)], self._geometry])

    def adapter(self, batch: int) -> "_EMGAdapter":
        if int(batch) != self.view.n:
            raise ConfigError(f"EMGEstimate serves {self.view.n} robots, not {batch}")
        return _EMGAdapter(self)

    def activations(self, env_n: np.ndarray, cal: EMGCalibration) -> np.ndarray:
        """Muscle activations (n, M) on the table grid from one robot's normalised envelope (C, samples) of a
        trial: eq. (1) with the calibrated A, clipped to [0, 1], sampled on the grid, mapped to the muscles."""
        from ..emg import activation
        from .xu_subjects import FS

        t1k = np.arange(int(round(self.duration * FS))) / FS
        a_hat_ch = np.clip(activation(env_n, cal.A), 0.0, 1.0)
        a_hat = np.stack([np.interp(self.t_act, t1k, a_hat_ch[k]) for k in range(a_hat_ch.shape[0])], axis=1)
        return a_hat @ self.channel_map.T


class _EMGAdapter:
    """Per trial: each robot's raw EMG → causal envelope (one stream per robot over the session) → table row."""

    def __init__(self, est: EMGEstimate):
        from ..emg import EMGFilterConfig, EMGProcessor

        self.est = est
        self.proc = EMGProcessor(EMGFilterConfig())
        self.streams = None

    @staticmethod
    def normalise(u, cal: EMGCalibration):
        return np.maximum(u - cal.base[:, None], 0.0) / (cal.mvc - cal.base)[:, None]

    def before_trial(self, i, history):
        est, view = self.est, self.est.view
        view.advance(i, history[-1] if i > 0 else None)
        n = view.n
        chunks = [range(c, min(c + CHUNK, n)) for c in range(0, n, CHUNK)]
        if self.streams is None:
            self.streams = [self.proc.stream() for _ in chunks]
            for st, ch in zip(self.streams, chunks):
                st.process(np.concatenate([view.rest(b) for b in ch]))     # 2 s pre-roll at rest
        rows, level = [], np.zeros(n)
        for st, ch in zip(self.streams, chunks):
            raw = [view.raw(i, b) for b in ch]
            C = raw[0].shape[0]
            env = st.process(np.concatenate(raw))
            for k, b in enumerate(ch):
                cal = est.calibrations[b]
                env_n = self.normalise(env[k * C:(k + 1) * C], cal)
                level[b] = env_n.mean()
                rows.append(pack_row(cal.model, cal.alpha, est.activations(env_n, cal), est.dt))
        return np.stack(rows), {"emg_level": level}
