"""``aan compare``: tune every method the same way on a training cohort, evaluate on a held-out one.

Protocol (declared before any run, recorded in the output):

1. Two cohorts of the robot's limb population (:mod:`aan.patients.cohort`): training (stream 0) and test
   (stream 1) of the same seed, so no patient seed is shared (``CompareResult.check_held_out``). With
   ``CompareSpec(patients="muscle")`` (hip–knee robot, gait) the patients are muscle patients emitting EMG
   (:mod:`aan.patients.muscle_cohort`), and Xu's τ̂_h comes from each one's EMG (``Context.emg``).
2. Each method with free parameters is tuned by the same procedure (``tuning``: a Sobol design or
   differential evolution) with the same ``budget`` of settings; every setting runs on every training
   patient, all of them in one batched simulation (:class:`~aan.compare.batch.ControllerBatch`). The
   objective (:class:`Objective`) is the mean over patients and trials of the AAN cost; a setting that fails
   any patient (diverged, held, out of workspace) scores +inf.
3. The tuned setting and the paper's own values ("as published") run on the test cohort, with the bounds
   (zero and full assistance) and the baselines. Nothing from the test cohort feeds back into a choice.
4. Metrics per (method, patient, trial) (:data:`METRICS`), paired statistics over the test patients
   (:mod:`aan.compare.stats`) on each patient's mean over trials.

These are simulated patients: what the comparison shows is how the methods behave against this population
model, not how they serve people.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import asdict, dataclass, field

import numpy as np

from .._validate import ConfigError, count
from .batch import ControllerBatch
from .methods import DEFAULT_METHODS, LIMB, Context, Task, get_method, make_robot, make_task
from .stats import paired_comparisons, ranking, summary
from .tuning import TuningResult, tune

#: metric -> (unit, higher is better, description)
METRICS = {
    "rms_error": ("rad", False, "RMS over the trial of ‖q − q_d‖"),
    "final_error": ("rad", False, "‖q − q_d‖ at the trial's end"),
    "success": ("-", True, "the task's error (final for a set-point, RMS for tracking) ≤ tolerance"),
    "effort": ("N² m² s", False, "robot effort ∫ ‖u‖² dt"),
    "robot_work": ("J", False, "positive assistance work ∫ max((u − Ĝ_device)·q̇, 0) dt: the command beyond "
                               "carrying the device itself"),
    "human_work": ("J", True, "positive voluntary work of the patient ∫ max(a·q̇, 0) dt"),
    "participation": ("-", True, "human_work / (human_work + robot_work)"),
    "peak_interaction": ("N m", False, "peak ‖τ_h‖ over the trial"),
    "dsj": ("-", False, "dimensionless squared jerk of q (Xu 2023 eq. (23)), mean over joints"),
    "safety_events": ("-", False, "safety-stage events (holds, rate limits, saturations) in the trial"),
    "assistance": ("N m", False, "RMS robot torque ‖rms(u)‖ (the assistance given)"),
}


#: the patient models of a comparison (``CompareSpec.patients``)
PATIENT_MODELS = ("cohort", "muscle")

#: half-width of the passive rest-angle range about a tracking task's start posture [rad]
REST_SPAN = 0.2


@dataclass(frozen=True)
class Objective:
    """The AAN cost a tuning minimises, per (patient, trial), averaged:

    J = max(0, ε − tol)/tol + λ · effort / (τ_ref² T) − κ · participation,

    with ε the task's error (final for a set-point, RMS for tracking), tol the task's tolerance, effort
    = ∫‖u‖² dt, τ_ref a torque scale and participation the human's share of the positive work. λ and κ
    are settings (declared before the run, recorded with the results).
    """

    lam: float = 0.2
    kappa: float = 1.0
    torque_ref: float = 10.0

    def __post_init__(self):
        for k in ("lam", "kappa"):
            v = getattr(self, k)
            if not (np.isfinite(v) and v >= 0):
                raise ConfigError(f"objective weight {k} must be finite and >= 0, got {v!r}")
        if not (np.isfinite(self.torque_ref) and self.torque_ref > 0):
            raise ConfigError(f"objective torque_ref must be > 0, got {self.torque_ref!r}")

    def per_trial(self, m: dict, task: Task) -> np.ndarray:
        err = m["final_error"] if task.error_stat == "final" else m["rms_error"]
        part = np.nan_to_num(m["participation"], nan=0.0)
        return (np.maximum(err - task.tolerance, 0.0) / task.tolerance
                + self.lam * m["effort"] / (self.torque_ref ** 2 * task.trial_period) - self.kappa * part)

    @classmethod
    def parse(cls, text: str | None) -> "Objective":
        """``"lam=0.2,kappa=1,torque_ref=10"`` (any subset) -> Objective."""
        if not text:
            return cls()
        kw = {}
        for item in text.split(","):
            k, _, v = item.partition("=")
            k = k.strip()
            if k not in ("lam", "kappa", "torque_ref") or not v:
                raise ConfigError(f"--objective takes lam=, kappa=, torque_ref= (comma-separated), got {item!r}")
            try:
                kw[k] = float(v)
            except ValueError:
                raise ConfigError(f"--objective {k} must be a number, got {v!r}") from None
        return cls(**kw)


@dataclass
class CompareSpec:
    """Everything a comparison is: declared before it runs, recorded with its results."""

    methods: tuple = DEFAULT_METHODS
    robot: str = "arm2"
    task: str = "reaching"
    n_train: int = 50
    n_test: int = 50
    seed: int = 0
    budget: int = 64
    tuning: str = "sobol"
    trials: int = 8
    dt: float = 1e-3
    objective: Objective = field(default_factory=Objective)
    tolerance: float | None = None
    published: bool = True
    #: trials per session (fatigue resets and ability recovers at each new session); None: one session
    trials_per_session: int | None = None
    #: the patients' intention levels by trial (Han 2023's passive / positive / active; the last one holds)
    schedule: tuple = ("positive",)
    #: the patient model: "cohort" (:class:`~aan.patients.cohort.CohortPatient`) or "muscle" (muscle patients
    #: emitting EMG, :mod:`aan.patients.muscle_cohort`; hip–knee robot, gait task; Xu reads τ̂_h from their EMG)
    patients: str = "cohort"

    def __post_init__(self):
        self.methods = tuple(self.methods)
        self.schedule = tuple(self.schedule)
        from ..patients.cohort import INTENTION

        bad = [x for x in self.schedule if x not in INTENTION]
        if not self.schedule or bad:
            raise ConfigError(f"--schedule takes levels {', '.join(INTENTION)} (comma-separated), got "
                              f"{', '.join(map(str, bad)) or 'none'}")
        if self.trials_per_session is not None:
            self.trials_per_session = count("--sessions (trials per session)", self.trials_per_session, 1)
        if not self.methods:
            raise ConfigError("--methods names no method")
        for m in self.methods:
            get_method(m)
        if len(set(self.methods)) != len(self.methods):
            raise ConfigError(f"--methods repeats a method: {', '.join(self.methods)}")
        for k, lo in (("n_train", 2), ("n_test", 6), ("budget", 1), ("trials", 1), ("seed", 0)):
            setattr(self, k, count(k, getattr(self, k), lo))
        if self.patients not in PATIENT_MODELS:
            raise ConfigError(f"--patients takes {' or '.join(PATIENT_MODELS)}, got {self.patients!r}")
        if self.patients == "muscle" and (self.robot != "hipknee" or self.task != "gait"):
            raise ConfigError(f"muscle patients walk the gait task on the hip–knee robot (--robot hipknee --task "
                              f"gait), not {self.task!r} on {self.robot!r}")
        if self.tuning not in ("sobol", "de"):
            raise ConfigError(f"tuning must be 'sobol' or 'de', got {self.tuning!r}")
        if not (np.isfinite(self.dt) and 0 < self.dt <= 0.01):
            raise ConfigError(f"dt must lie in (0, 0.01] s, got {self.dt!r}")

    def to_json(self) -> dict:
        d = asdict(self)
        d["methods"] = list(self.methods)
        d["schedule"] = list(self.schedule)
        return d


def _summary_col(s, stat, name):
    return getattr(s, stat)[:, s.column(name)]


def trial_metrics(result, task: Task, *, dsj: bool = False) -> dict[str, np.ndarray]:
    """The comparison's metrics of every (trial, robot) of a run, each (trials, B); NaN where the robot's
    trial is not ``ok`` (its numbers are not results)."""
    T = task.trial_period
    S = result.summaries
    n_tr, B = len(S), S[0].mean.shape[0]
    out = {k: np.full((n_tr, B), np.nan) for k in METRICS}
    has_active = "p_active_pos" in S[0].names
    for i, s in enumerate(S):
        e_rms = np.sqrt(_summary_col(s, "rms", "task_e1") ** 2 + _summary_col(s, "rms", "task_e2") ** 2)
        e_fin = np.hypot(_summary_col(s, "final", "task_e1"), _summary_col(s, "final", "task_e2"))
        out["rms_error"][i] = e_rms
        out["final_error"][i] = e_fin
        err = e_fin if task.error_stat == "final" else e_rms
        out["success"][i] = (err <= task.tolerance).astype(float)
        u_rms2 = _summary_col(s, "rms", "u1") ** 2 + _summary_col(s, "rms", "u2") ** 2
        out["effort"][i] = T * u_rms2
        out["assistance"][i] = np.sqrt(u_rms2)
        w_r = T * _summary_col(s, "mean", "task_p_assist_pos")
        w_h = T * _summary_col(s, "mean", "p_active_pos" if has_active else "task_p_human_pos")
        out["robot_work"][i] = w_r
        out["human_work"][i] = w_h
        tot = w_r + w_h
        out["participation"][i] = np.where(tot > 0, w_h / np.where(tot > 0, tot, 1.0), np.nan)
        out["peak_interaction"][i] = _summary_col(s, "final", "task_tau_h_peak")
        out["safety_events"][i] = result.counters[i].sum(axis=1)
    if dsj and result.traces.shape[0]:
        from ..metrics.xu import dimensionless_squared_jerk

        dt_rec = result.options.record_every * result.options.dt
        k1, k2 = result.names.index("q1"), result.names.index("q2")
        for ti, trial in enumerate(result.trace_trials):
            q = np.stack([result.traces[ti, :, :, k1], result.traces[ti, :, :, k2]], axis=1)  # (B, 2, n)
            ok = np.all(np.isfinite(q), axis=(1, 2)) & (np.ptp(q, axis=-1).min(axis=1) > 0)
            if ok.any():
                out["dsj"][trial, ok] = np.mean(dimensionless_squared_jerk(q[ok], dt_rec), axis=-1)
    bad = result.status != 0
    for k in out:
        out[k][bad] = np.nan
    return out


@dataclass
class Evaluation:
    """One method variant on one cohort: metrics (trials, n_patients) and the patient records."""

    method: str
    variant: str                   # "tuned", "published" or "fixed"
    params: dict
    metrics: dict
    records: list
    status: np.ndarray


class Comparison:
    """Runs a :class:`CompareSpec`. ``run(progress)`` returns a :class:`CompareResult`."""

    def __init__(self, spec: CompareSpec):
        from ..patients.cohort import Cohort, CohortPatient, Population

        self.spec = spec
        self.robot = make_robot(spec.robot)
        self.task = make_task(spec.task, spec.robot, self.robot, tolerance=spec.tolerance)
        for m in spec.methods:
            if not get_method(m).fits(spec.task):
                raise ConfigError(f"method {m!r} does not fit task {spec.task!r} (it fits "
                                  f"{', '.join(get_method(m).tasks)}); leave it out of --methods")
        # passive rest angles: the population's (Arm2 convention, from the downward vertical) for a set-point
        # from rest; for a tracking task, near the task's start posture (the robot's frame is not the limb's
        # anatomical one there, and springs 2 rad off would dominate every method alike)
        over = {} if self.task.name == "setpoint" else {
            "q_rest": {"lo": tuple(self.task.q0 - REST_SPAN), "hi": tuple(self.task.q0 + REST_SPAN)}}
        pop = (Population.upper_limb(**over) if LIMB[spec.robot] == "upper"
               else Population.lower_limb(muscles=spec.patients == "muscle", **over))
        self.population = pop
        self.train = Cohort.draw(pop, spec.n_train, seed=spec.seed, stream=0)
        self.test = Cohort.draw(pop, spec.n_test, seed=spec.seed, stream=1)
        self._patient_type = CohortPatient
        self._limb_cache: dict[int, tuple] = {}
        self._subject_cache: dict[int, tuple] = {}
        self.ctx = Context(spec.robot, self.robot, self.task, spec.dt)
        self.options_tune = self._options(record=False)
        self.options_eval = self._options(record=True)

    def _options(self, record: bool):
        from ..sim import SimOptions

        return SimOptions(dt=self.spec.dt, trial_period=self.task.trial_period, trials=self.spec.trials,
                          record_every=10 if record else 0, task_signals=True)

    def check_held_out(self) -> None:
        """Raise if a test patient's seed was used for tuning (the split is by seed stream)."""
        shared = set(map(str, self.train.seeds)) & set(map(str, self.test.seeds))
        if shared:
            raise ConfigError(f"test patients share seeds with the training cohort: {sorted(shared)[:3]}")

    def simulate(self, method, settings: list[dict], cohort, *, record: bool):
        """Every setting × every patient of ``cohort`` in one batched simulation."""
        from ..sim import simulate

        k, n = len(settings), len(cohort)
        limb, rp = self._limbs(cohort)        # per patient, once per cohort: tiled over the settings
        tile = np.tile(np.arange(n), k)
        behaviour = dict(trial_period=self.task.trial_period, schedule=self.spec.schedule,
                         trials_per_session=self.spec.trials_per_session)
        if self.spec.patients == "muscle":
            from ..patients.muscle_cohort import MuscleCohortPatient

            subjects = self.subjects(cohort)
            patient = MuscleCohortPatient(cohort.take(tile), [subjects[j] for j in tile], **behaviour)
            # setting c drives robots c·n … (c+1)·n − 1: its estimator reads their EMG
            ctrls = [method.build(v, dataclasses.replace(self.ctx, emg=patient.emg.robots(c * n, n)))
                     for c, v in enumerate(settings)]
        else:
            patient = self._patient_type(cohort.take(tile), limb_gravity=np.tile(limb, (k, 1)), **behaviour)
            ctrls = [method.build(v, self.ctx) for v in settings]
        ctrl = ctrls[0] if k == 1 else ControllerBatch(ctrls, n)
        rp = np.tile(rp, (k, 1))
        safety = self.safety()
        return simulate(self.robot, patient, self.task.reference, ctrl, q0=self.task.q0, qd0=self.task.qd0,
                        options=self.options_eval if record else self.options_tune, safety=safety,
                        robot_params=rp)

    def subjects(self, cohort):
        """The muscle subjects of a cohort's patients (synthesis and EMG calibration), prepared once per cohort."""
        from ..patients.muscle_cohort import prepare_subjects

        key = id(cohort)
        if key not in self._subject_cache:
            self._subject_cache[key] = (cohort, prepare_subjects(cohort, self.task.reference, self.task.trial_period))
        return self._subject_cache[key][1]

    def _limbs(self, cohort):
        """(limb gravity rows, robot parameter rows) of a cohort's patients on the robot, computed once."""
        key = id(cohort)
        if key not in self._limb_cache:   # the cohort is kept with its rows, so its id stays its own
            self._limb_cache[key] = (cohort, cohort.limb_gravity(self.robot), cohort.robot_params(self.robot))
        return self._limb_cache[key][1:]

    def safety(self):
        """The robot's actuator limits where it states finite ones (the SEA arm's motors), else the safety
        stage's default saturation (200 N m per joint): the same for every method."""
        from ..sim import SafetyConfig

        tl = tuple(getattr(self.robot, "torque_limits", (np.inf, np.inf)))
        return SafetyConfig(torque_limit=tl) if np.all(np.isfinite(tl)) else SafetyConfig()

    def objective_of(self, method, X: np.ndarray) -> np.ndarray:
        """The objective of each row of X (a setting) over the training cohort; +inf if any patient failed."""
        settings = method.space.as_dicts(X)
        res = self.simulate(method, settings, self.train, record=False)
        m = trial_metrics(res, self.task)
        J = self.spec.objective.per_trial(m, self.task)               # (trials, k·n)
        k, n = len(settings), len(self.train)
        J = J.reshape(J.shape[0], k, n)
        failed = ~np.all(np.isfinite(J), axis=(0, 2))
        val = J.mean(axis=(0, 2))
        val[failed] = np.inf
        return val

    def evaluate(self, method, params: dict, variant: str) -> Evaluation:
        res = self.simulate(method, [params], self.test, record=True)
        m = trial_metrics(res, self.task, dsj=True)
        return Evaluation(method.name if variant != "published" else f"{method.name}@published", variant,
                          dict(params), m, res.records, res.status)

    def run(self, progress=None) -> "CompareResult":
        self.check_held_out()
        say = progress or (lambda msg: None)
        t0 = time.perf_counter()
        tuning: dict[str, dict] = {}
        evals: list[Evaluation] = []
        for name in self.spec.methods:
            method = get_method(name)
            if method.space.dim:
                say(f"tuning {name}: {self.spec.budget} settings × {len(self.train)} training patients "
                    f"({self.spec.tuning})")
                t = time.perf_counter()
                tr: TuningResult = tune(method.space, lambda X: self.objective_of(method, X),
                                        budget=self.spec.budget, method=self.spec.tuning, seed=self.spec.seed)
                tuning[name] = {"params": tr.best, "evaluations": tr.evaluations, "objective": tr.best_value,
                                "n_failed": tr.n_failed, "method": tr.method, "budget": tr.budget,
                                "seconds": time.perf_counter() - t,
                                "published": method.published, "space": method.space.to_json()}
                say(f"  {name}: best {tr.best} (objective {tr.best_value:.3g}, {tr.n_failed} failed settings)")
                evals.append(self.evaluate(method, tr.best, "tuned"))
                if self.spec.published and method.published:
                    evals.append(self.evaluate(method, method.published, "published"))
            else:
                say(f"evaluating {name} (nothing to tune)")
                evals.append(self.evaluate(method, {}, "fixed"))
        return CompareResult(self, tuning, evals, time.perf_counter() - t0)


class CompareResult:
    """The comparison's record: spec, cohorts, tuning, per-(method, patient, trial) metrics, statistics."""

    def __init__(self, comp: Comparison, tuning: dict, evals: list[Evaluation], seconds: float):
        self.spec = comp.spec
        self.task = comp.task
        self.population = comp.population
        self.train, self.test = comp.train, comp.test
        self.tuning = tuning
        self.evals = evals
        self.seconds = seconds
        self.stats, self.ranking, self.summary = self._statistics()

    @property
    def names(self) -> list[str]:
        return [e.method for e in self.evals]

    def per_patient(self, metric: str) -> dict[str, np.ndarray]:
        """Each variant's per-patient mean over trials of ``metric`` (NaN where any trial failed)."""
        return {e.method: np.mean(e.metrics[metric], axis=0) for e in self.evals}

    def _statistics(self):
        stats, ranks, summ = [], {}, {}
        for k, (unit, higher, _) in METRICS.items():
            vals = self.per_patient(k)
            stats += paired_comparisons(vals, k, seed=self.spec.seed)
            ranks[k] = ranking(vals, higher_is_better=higher)
            summ[k] = summary(vals)
        return stats, ranks, summ

    def rows(self) -> list[dict]:
        out = []
        for e in self.evals:
            n_tr, n = e.metrics["rms_error"].shape
            for p in range(n):
                for i in range(n_tr):
                    m = {}
                    for k in METRICS:
                        v = e.metrics[k][i, p]
                        m[k] = None if not np.isfinite(v) else (bool(v) if k == "success" else
                                                                 int(v) if k == "safety_events" else float(v))
                    rec = {k: (None if not np.isfinite(v[p]) else float(v[p])) for k, v in e.records[i].items()
                           if np.ndim(v) == 1}
                    out.append({"method": e.method, "variant": e.variant, "patient": p,
                                "patient_id": self.test.ids[p], "split": "test", "trial": i + 1,
                                "status": int(e.status[i, p]), "metrics": m, "records": rec})
        return out

    def to_json(self) -> dict:
        return {"methods": self.names, "robot": self.spec.robot, "task": self.spec.task,
                "cohort": {"n_train": len(self.train), "n_test": len(self.test), "seed": self.spec.seed},
                "spec": self.spec.to_json(), "task_detail": self.task.to_json(),
                "tuning": self.tuning,
                "results": [{k: r[k] for k in ("method", "patient", "split", "trial", "metrics")} for r in self.rows()],
                "stats": self.stats, "ranking": self.ranking, "seconds": self.seconds}
