"""Xu et al. 2023 reproductions: ``xu2023/subject1..3``, ``xu2023/table1`` and ``xu2023/gain-adaptation``.

Settings, builders, published values and registration. The virtual subjects (synthesis and EMG
calibration) are :mod:`aan.patients.xu_subjects`, the per-task metrics :mod:`aan.metrics.xu`, the report
:mod:`aan.report.xu2023`; the builders import them, the engine and the controllers when called (the
registry is lazy).
"""

from __future__ import annotations

import json

import numpy as np

from .._validate import ConfigError, excerpt
from .registry import Run, Scenario, Setting, register

PAPER = "Xu et al. 2023, rehabilitation robot control with adaptation of training tasks and robotic assistance"
S = Setting
METRICS = "aan.metrics.xu:xu_trial_metrics"
SUBJECT_REPORT = "aan.report.xu2023:subject_section"


def _model_of(plant, error: float):
    """The controller's model: masses/inertias and friction scaled by (1 − error)."""
    from ..robots.hipknee import HipKneeRobot, LegParams, Segment

    def scale(sg):
        return Segment(sg.mass * (1 - error), sg.length, sg.com, sg.inertia * (1 - error))

    leg = plant.leg
    return HipKneeRobot(LegParams(leg.body_mass * (1 - error), leg.height), robot_thigh=scale(plant.robot_thigh),
                        robot_shank=scale(plant.robot_shank), friction=plant.friction.scaled(1 - error), g=plant.g)


def _runs_for(session, v: dict, methods, tag: str = ""):
    """The runs of one subject's session (:class:`aan.patients.xu_subjects.Session`): one per method
    (``proposed``, ``admittance``), named ``METHOD`` + ``tag``; each run's ``meta["method"]`` says which."""
    from ..controllers.admittance import AdmittanceController, AdmittanceGains
    from ..controllers.xu2023 import XuController, XuGains
    from ..patients.muscle import MuscleEstimate, MusclePatient
    from ..patients.xu_subjects import ACT_DT, joint_emg
    from ..sim import SafetyConfig, SimOptions

    spec = session.spec
    patient = MusclePatient(session.true_model, session.act_true, ACT_DT, alpha=spec.alpha)
    model = _model_of(session.plant, v["model_error"])
    T_task = v["cycles"] * v["period"]
    opts = SimOptions(dt=v["dt"], trial_period=T_task, trials=len(v["participation"]), reset=True,
                      record_every=v["record_every"], control=v["control"])
    q0, qd0, _ = session.reference.joint([0.0])
    meta = {"normalized_emg": joint_emg(session.norm_emg).tolist(),
            "calibration": {"A": session.estimator.A_, "alpha": session.estimator.alpha_,
                            "A_true": spec.A, "alpha_true": spec.alpha, "rel_error": session.estimator.rel_error_,
                            "at_bound": session.estimator.at_bound_},
            "e_star": v["e_star"], "subject": spec.name}
    info = {"session": session}
    runs = []
    if "proposed" in methods:
        est = MuscleEstimate(session.model, session.act_est, ACT_DT, alpha=session.estimator.alpha_)
        gains = XuGains(lam=(v["lam"],) * 2, KD0=(v["KD0"],) * 2, compliance_gain=v["compliance_gain"],
                        mu_mode=v["mu_mode"], norm=v["norm"], tau_exp=v["tau_exp"], omega_nom=v["omega_nom"],
                        e_star=v["e_star"], adapt=v["adapt"], deformation=v["deformation"], KD_min=v["KD_min"],
                        compensation=v["compensation"])
        ctrl = XuController(model=model, reference=session.reference, required_torque=session.required_torque,
                            estimate=est, gains=gains, cycles=v["cycles"])
        runs.append(Run(f"proposed{tag}", f"proposed ({spec.name})", session.plant, patient, session.reference,
                        ctrl, q0[0], qd0[0], opts, SafetyConfig(), info=dict(info),
                        meta=dict(meta, method="proposed")))
    if "admittance" in methods:
        # the admittance is regulated by an EMG estimate of participation: each task's EMG per joint relative
        # to the subject's EMG when its leg walks the task alone (the calibration walk)
        a_level = joint_emg(session.norm_emg) / np.maximum(joint_emg(session.norm_emg_alone[None, :]), 1e-9)
        ctrl = AdmittanceController(model=model, gains=AdmittanceGains(lam=(v["lam"],) * 2, KD=(v["KD0"],) * 2),
                                    activation_level=lambda i: a_level[i][None, :])
        runs.append(Run(f"admittance{tag}", f"admittance ({spec.name})", session.plant, patient,
                        session.reference, ctrl, q0[0], qd0[0], opts, SafetyConfig(), info=dict(info),
                        meta=dict(meta, method="admittance")))
    return runs


def _session(spec, v, emg_seed):
    from ..patients.xu_subjects import prepare_session

    return prepare_session(spec, participation=tuple(v["participation"]), period=v["period"], cycles=v["cycles"],
                           emg_seed=emg_seed, mains=v["mains"], noise=v["emg_noise"], passive=v["passive"])


#: the deformation settings apply with deformation on, the gain-adaptation ones with adapt on
_DEFORMING, _ADAPTING = {"deformation": (True,)}, {"adapt": (True,)}
#: at most this many tasks (trials) per session: each task is `cycles` gait cycles of muscle tables and EMG
MAX_TASKS = 100


def _participation_list(key: str, value) -> list[float]:
    """The participation setting as a list of fractions [-]: a JSON list (a string) of at most
    :data:`MAX_TASKS` numbers in [0, 1.5]; an empty string or list gives []. Errors name ``key``."""
    p = value
    if isinstance(value, str):
        if not value.strip():
            return []
        try:
            p = json.loads(value)
        except RecursionError:
            raise ConfigError(f"{key}: {excerpt(value)} is nested too deeply") from None
        except ValueError:
            raise ConfigError(f"{key} must be a JSON list of numbers, e.g. [0.3, 0.5]; cannot parse "
                              f"{excerpt(value)}") from None
    if (not isinstance(p, (list, tuple))
            or any(isinstance(x, bool) or not isinstance(x, (int, float)) for x in p)):
        raise ConfigError(f"{key} must be a list of numbers in [0, 1.5], e.g. [0.3, 0.5]; got {excerpt(value)}")
    if len(p) > MAX_TASKS:
        raise ConfigError(f"{key} has {len(p)} tasks; at most {MAX_TASKS}")
    try:
        p = [float(x) for x in p]
    except OverflowError:
        raise ConfigError(f"{key} values must lie in [0, 1.5], got {excerpt(value)}") from None
    bad = [x for x in p if not 0.0 <= x <= 1.5]
    if bad:
        raise ConfigError(f"{key} values must lie in [0, 1.5], got {excerpt(bad)}")
    return p


def _check_participation(key: str, value):
    """Setting.check of the participation settings: the string stays as given, once it parses."""
    _participation_list(key, value)
    return value


def _settings(**overrides):
    base = {
        "participation": S("[0.5, 0.5, 0.5]", "-", "not given; subject's spec by default",
                           "voluntary torque per task as a fraction of the leg's need, a JSON list of at most "
                           f"{MAX_TASKS} numbers in [0, 1.5] (empty list: subject's)", kind="str",
                           check=_check_participation),
        "cycles": S(2, "-", "not given", "gait cycles per task", kind="int", lo=1, hi=6),
        "period": S(5.0, "s", "not given (slow rehabilitation gait)", "gait cycle period", lo=1.0, hi=20.0),
        "dt": S(1e-3, "s", "choice", "integration step", lo=1e-5, hi=1e-2),
        "record_every": S(5, "-", "choice", "record every n-th step", kind="int", lo=1),
        "control": S("continuous", "-", "not given; 'continuous' (the law at every RK4 stage, as a Simulink model) "
                     "reproduces the figures", "where the law and its EMG estimate run: 'continuous' or 'zoh' (once "
                     "per dt from the sampled state, held over the step, as the device's controller would; ~1.3× "
                     "faster: one estimate per step instead of four)", kind="str", choices=("continuous", "zoh")),
        "lam": S(5.0, "1/s", "not given (independent check)", "Λ of e = q̃̇ + Λq̃", lo=0.0, open_interval=True),
        "KD0": S(20.0, "N m s/rad", "not given; Fig. 7 starts near 20", "initial feedback gain", lo=0.0,
                 open_interval=True),
        "model_error": S(-0.2, "-", "not given; 20 % as in the independent check, the sign chosen to agree with "
                         "Table 1's RMSE ordering (a light model, +0.2, reverses it: shown in xu2023/table1)",
                         "relative error of M̂, Ĉ, Ĝ, f̂: the model's masses, inertias and friction are "
                         "(1 − model_error) times the plant's (negative: the model is heavy)", lo=-0.9, hi=0.9),
        "compensation": S(1.0, "-", "eq. (17)", "weight on −τ̂_h", lo=0.0),
        "deformation": S(True, "-", "Xu 2023 §3", "trajectory deformation on", kind="bool"),
        "adapt": S(True, "-", "Xu 2023 eq. (21)", "feedback-gain modification on", kind="bool"),
        "compliance_gain": S(3.0, "rad/(N m)", "not given; chosen so 10 N m deforms a gait window by ~0.2 rad",
                             "explicit factor of eq. (10) (deformation=true)", lo=0.0, applies=_DEFORMING),
        "mu_mode": S("window", "-", "see controllers/xu2023.py", "assistance level μ reading (deformation=true)",
                     kind="str", choices=("window", "pointwise", "one"), applies=_DEFORMING),
        "norm": S("2", "-", "‖G‖ unstated", "matrix norm in eq. (11) (deformation=true)", kind="str",
                  choices=("2", "fro", "max"), applies=_DEFORMING),
        "tau_exp": S(0.1, "-", "dimensionless reading (see docs)", "τ^exp of eq. (22) (adapt=true)", lo=0.0,
                     open_interval=True, applies=_ADAPTING),
        "omega_nom": S(0.3, "-", "not given; chosen (by trying 0.5 first) so that e* holds, as §4 asks",
                       "ω_nom of eq. (22) (adapt=true)", lo=0.0, applies=_ADAPTING),
        "KD_min": S(5.0, "N m s/rad", "not given; a floor that keeps e* with the EMG-estimate error",
                    "lower bound of K_D (adapt=true)", lo=0.0, open_interval=True, applies=_ADAPTING),
        "e_star": S(0.1, "rad", "not given", "maximum allowable mean tracking error e*", lo=0.0,
                    open_interval=True),
        "mains": S(0.1, "mV", "choice", "50 Hz pickup amplitude", lo=0.0),
        "emg_noise": S(0.002, "mV", "choice (2 µV RMS, a typical amplifier)", "EMG sensor noise RMS", lo=0.0),
        "emg_seed": S(0, "-", "choice", "seed of the synthetic EMG", kind="int", lo=0),
        "passive": S("joint", "-", "eq. (2) has F_pe; its size is not given",
                     "passive torque of the subject and the model: 'joint' (measured moments, Riener & Edrich "
                     "1999), 'fibre' (eq. (2)'s F_pe with rigid tendons: 16-28× the measured hip moment at hip "
                     "flexion with a straight knee) or 'none'", kind="str",
                     choices=("joint", "fibre", "none")),
    }
    base.update(overrides)
    return base


def _participation(v, spec):
    """The tasks' participation [-]: the setting's list, or the subject's own for three tasks."""
    return _participation_list("participation", v["participation"]) or [spec.participation] * 3


def _build_subject(k):
    def build(v):
        from ..patients.xu_subjects import SUBJECTS

        spec = SUBJECTS[k]
        v = dict(v, participation=_participation(v, spec))
        return _runs_for(_session(spec, v, v["emg_seed"]), v, ("proposed",))
    return build


def _build_table1(v):
    from ..patients.xu_subjects import SUBJECTS

    runs = []
    for spec in SUBJECTS:
        vs = dict(v, participation=_participation(v, spec))
        for rep in range(v["repetitions"]):
            session = _session(spec, vs, v["emg_seed"] + 100 * rep)
            runs += _runs_for(session, vs, ("proposed", "admittance"), tag=f"-{spec.name}-{rep + 1}")
    return runs


def _build_gain(v):
    from ..patients.xu_subjects import SUBJECTS

    spec = SUBJECTS[1]
    v = dict(v, participation=_participation(v, spec))
    return _runs_for(_session(spec, v, v["emg_seed"]), v, ("proposed",))


PAPER_TABLE1 = {"proposed": {"dsj": [7.66e8, 3.1e8], "epud": [13.24, 13.58], "rmse": [0.07, 0.05],
                             "normalized_emg": [0.87, 0.91]},
                "admittance": {"dsj": [3.78e12, 1.24e12], "epud": [16.37, 16.61], "rmse": [0.19, 0.16],
                               "normalized_emg": [0.48, 0.53]}}


register(Scenario(
    id="xu2023/table1", version=1, title="Table 1: proposed vs admittance, 3 subjects × 3 repetitions",
    paper=PAPER, settings=_settings(participation=S("[]", "-", "each subject's own", "participation per task (JSON list)",
                                                    kind="str", check=_check_participation),
                                    repetitions=S(3, "-", "Xu 2023 §5 (each trial 3 times)", "repetitions",
                                                  kind="int", lo=1, hi=10)),
    build=_build_table1, primary="proposed-subject1-1",
    expected={"values": {v: {"table1": PAPER_TABLE1} for v in ("default", "exact model", "light model")},
              "variants": {"default": {}, "exact model": {"model_error": 0.0}, "light model": {"model_error": 0.2}}},
    metrics=METRICS, report="aan.report.xu2023:table1_section", run_summary="aan.metrics.xu:table1_summary",
))
for _k in range(3):
    register(Scenario(
        id=f"xu2023/subject{_k + 1}", version=1, title=f"Figs. 4–6: subject{_k + 1}, proposed controller",
        paper=PAPER, settings=_settings(participation=S("[]", "-", "the subject's own", "participation per task (JSON list)",
                                                        kind="str", check=_check_participation)),
        build=_build_subject(_k), primary="proposed", metrics=METRICS, report=SUBJECT_REPORT,
        # subject 1 also shows the paper-literal pointwise μ = τ_h/τ̂_h (the windowed reading is the default)
        expected={"variants": {"default": {}, **({"pointwise μ (as printed)": {"mu_mode": "pointwise"}}
                                                 if _k == 0 else {})}},
    ))
register(Scenario(
    id="xu2023/gain-adaptation", version=1, title="Fig. 7: K_D follows a rise and fall of voluntary effort",
    paper=PAPER, settings=_settings(participation=S("[0.3, 0.45, 0.6, 0.45, 0.3]", "-",
                                                    "not given; a rise and fall (Fig. 7)",
                                                    "participation per task", kind="str",
                                                    check=_check_participation)),
    build=_build_gain, primary="proposed", metrics=METRICS, report=SUBJECT_REPORT,
    expected={"variants": {"default": {}}},
))

