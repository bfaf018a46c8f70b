r"""Virtual patient cohorts for ``aan compare``: a documented population model, seeded cohorts, and a patient
that changes across trials (slacking, fatigue, recovery, intention levels).

Population model
----------------
A :class:`Population` is a list of :class:`PopulationParam` (name, unit, distribution with its bounds, per
patient or per joint, literature source or ``"assumption: ..."``). :meth:`Population.upper_limb` (shoulder,
elbow: :class:`~aan.robots.Arm2`, :class:`~aan.robots.SEAArm2`) and :meth:`Population.lower_limb` (hip, knee:
:class:`~aan.robots.HipKneeRobot`); :meth:`Population.table` prints it. Quantities derived from the draws:

* the limb on the robot (:meth:`Cohort.robot_params`): upper limb, the forearm + hand, 0.016 + 0.006 of the
  body mass (Winter 2009, Table 4.1), as a point mass at the handle
  (:func:`aan.patients.human.limb_loaded_links`); lower limb, Winter's thigh and leg + foot of the body mass
  and height in the robot's :class:`~aan.robots.LegParams`;
* spasticity: the modified Ashworth grade (0, 1, 1+, 2, 3; Bohannon & Smith 1987) maps to a stretch
  resistance k_s [N m s/rad] above a catch velocity v_c [rad/s] (:data:`MAS_GRADES`, the population's
  ``mas_k_s`` / ``mas_v_c``). **No source gives such a mapping** (the MAS is ordinal; instrumented elbow
  studies find stiffness and damping of a spring-damper fit correlated with it, r ≈ 0.82, PMC3473068): the
  numbers are an assumption, monotone in the grade (a higher grade catches earlier and resists more);
* tremor: a fraction of the cohort has it (``tremor`` = 1); amplitude and phase are 0 for the others.

Cohorts
-------
:meth:`Cohort.draw` gives patient ``i`` of stream ``s`` its own generator from
``np.random.SeedSequence(seed, spawn_key=(s, i))`` (what ``SeedSequence(seed).spawn`` gives as the i-th child
of the s-th child), so a patient's values depend neither on the cohort size nor on the other patients, and a
training cohort (stream 0) and a held-out cohort (stream 1) of one seed never share a patient seed. Each
patient draws one uniform per scalar of the population in declaration order and maps it through the
parameter's inverse CDF.

The patient's torque (kernel :func:`cohort_torque`)
---------------------------------------------------
Per joint j, with the task's reference r (what the person is shown) and the trial's state (effort ε,
residual capacity c_j, ability A, intention multiplier m):

.. math::
    e_j &= q_{d,j} - q_j,\qquad \dot e_j = \dot q_{d,j} - \dot q_j \\
    a_j &= \operatorname{clip}\big(m\,\varepsilon\,(G_{limb,j}(q) + K_{v,j} e_j + B_{v,j}\dot e_j),\
           -c_j A\tau_{max,j},\ +c_j A\tau_{max,j}\big) \\
    \tau_{h,j} &= a_j - k_{p,j}(q_j - q_{rest,j}) - b_{p,j}\dot q_j
                 - k_{s,j}\operatorname{sign}(\dot q_j)\max(|\dot q_j| - v_{c,j}, 0)
                 + A_{tr,j}\sin(2\pi f_{tr} t + \varphi_j)

G_limb(q) is the patient's internal model of its own limb's weight (``limb_gravity``, from
:meth:`Cohort.limb_gravity`; zero when not given): a patient who puts in its full effort carries its own arm
or leg, one who slacks lets it sag onto the robot (the load Emken et al.'s force u compensates). And the
signals ``tau_active1/2`` = a_j, ``p_active`` = Σ_j a_j q̇_j, ``p_active_pos`` = max(p_active, 0)
(the voluntary power; its mean × T is the patient's positive voluntary work). m is 0 (passive), 1 (positive)
or 1.5 (active) (:data:`INTENTION`): a documented choice standing in for Han et al. 2023's levels (no
intention, following, leading with a push).

Across trials (:class:`CohortPatient`'s adapter, plain numpy over the batch), before trial i + 1 from trial
i's summary:

* **slacking** (Emken et al. 2007, J Neurophysiol 97:3997): ε_{i+1} = clip(f ε_i + g ρ_i, 0, 1),
  ρ_i = ‖rms(q − q_d)‖ over the trial [rad] (the task signals ``task_e1``, ``task_e2``). Emken et al. show that
  greedy minimisation of a weighted sum of kinematic error and effort gives the one-state auto-regressive
  learning law u_{i+1} = f u_i + g e_i on the force the person produces, with 0 < f < 1 the retention
  (forgetting) factor. Here the learned quantity is the *fraction* ε of the patient's voluntary feedback it
  puts in (so a force-independent g in 1/rad suits every joint and strength), and the error is the trial's
  RMS error magnitude (non-negative: when the robot keeps the error small the effort decays as f^i,
  "slacking"; a large error raises it). The paper's fitted f, g are for step-height error and force in its
  walking experiment and do not transfer to these units: f and g are population assumptions (not confirmed
  against the paper's values);
* **fatigue** (Xia & Frey Law 2008; :mod:`aan.patients.fatigue`): the three-compartment state of each joint
  is integrated over the trial at the constant load TL_j = clip(rms(a_j) / (A τ_max,j), 0, 1) (a time-varying
  demand replaced by its RMS: the model is nonlinear in TL, so this is an approximation), then
  ``rest_between_trials`` seconds at TL = 0; c_j = 1 − M_F,j for the next trial. The trial's length is the
  ``trial_period`` given to the patient (the summaries do not carry it); a robot whose trial stopped early is
  still charged the whole period;
* **recovery**: at each session start after the first (every ``trials_per_session`` trials) the fatigue state
  resets to rested and A ← A + r_rec (1 − A) (r_rec a population assumption);
* records of trial i: ``effort`` (ε), ``capacity1``, ``capacity2``, ``ability`` (A), ``intention`` (m).

Packed row (:data:`ROW`, one per patient): ``effort``, ``intention``, ``ability``, ``capacity`` (2), ``tau_max``
(2), ``K_v`` (2), ``B_v`` (2), ``k_p`` (2), ``q_rest`` (2), ``b_p`` (2), ``k_s`` (2), ``v_c`` (2), ``tremor_amplitude``
(2), ``tremor_frequency``, ``tremor_phase`` (2), ``limb_gravity`` (3); 29 entries (``ROW.table()``).
"""

from __future__ import annotations

import copy
import dataclasses
import math
from dataclasses import dataclass

import numba as nb
import numpy as np
from scipy.special import ndtr, ndtri

from .._validate import ConfigError, choice, count, excerpt, nonnegative, positive
from ..sim.components import Patient, PatientAdapter
from ..sim.layout import D_G1, D_G2, Layout
from . import fatigue as fz
from .human import limb_loaded_links

__all__ = ["PopulationParam", "Population", "Cohort", "CohortPatient", "ROW", "INTENTION", "MAS_GRADES",
           "MAS_CODES", "WINTER_FOREARM", "WINTER_HAND", "cohort_torque"]

#: intention multiplier m of each participation level (a documented choice, after Han et al. 2023's levels)
INTENTION = {"passive": 0.0, "positive": 1.0, "active": 1.5}
#: modified Ashworth grades (Bohannon & Smith 1987, grade 4 "rigid" left out) and their numeric codes
MAS_GRADES = ("0", "1", "1+", "2", "3")
MAS_CODES = (0.0, 1.0, 1.5, 2.0, 3.0)
#: Winter (2009) Table 4.1 segment mass fractions of the body mass at the handle (forearm, hand)
WINTER_FOREARM, WINTER_HAND = 0.016, 0.006

DISTRIBUTIONS = ("uniform", "loguniform", "truncnormal", "categorical")

# ---------------------------------------------------------------------------------------------
# Packed row of CohortPatient
# ---------------------------------------------------------------------------------------------
ROW = Layout("patients.cohort")
O_EFFORT = ROW.field("effort", doc="ε of the trial (slacking state), in [0, 1]")
O_INTENT = ROW.field("intention", doc="m of the trial's level: passive 0, positive 1, active 1.5")
O_ABILITY = ROW.field("ability", doc="A of the trial, in [0, 1]")
O_CAP = ROW.field("capacity", 2, doc="c_j = 1 − M_F,j of the trial (fatigue)")
O_TMAX = ROW.field("tau_max", 2, unit="N m", doc="maximum voluntary torque")
O_KV = ROW.field("K_v", 2, unit="N m/rad", doc="voluntary feedback stiffness toward the task")
O_BV = ROW.field("B_v", 2, unit="N m s/rad", doc="voluntary feedback damping")
O_KP = ROW.field("k_p", 2, unit="N m/rad", doc="passive joint stiffness about q_rest")
O_QREST = ROW.field("q_rest", 2, unit="rad", doc="passive rest angle (robot joint coordinates)")
O_BP = ROW.field("b_p", 2, unit="N m s/rad", doc="passive joint damping")
O_KS = ROW.field("k_s", 2, unit="N m s/rad", doc="spastic stretch resistance above v_c")
O_VC = ROW.field("v_c", 2, unit="rad/s", doc="spastic catch velocity")
O_TRA = ROW.field("tremor_amplitude", 2, unit="N m", doc="0 without tremor")
O_TRF = ROW.field("tremor_frequency", unit="Hz")
O_TRP = ROW.field("tremor_phase", 2, unit="rad")
O_FF = ROW.field("limb_gravity", 3, doc="c1 [N m], c2 [N m], s: the limb's own gravity "
                 "G1 = c1 sin q1 + c2 sin(q1 + s q2), G2 = s c2 sin(q1 + s q2) (0, 0, 1: none)")
N_ROW = ROW.freeze().size

#: the kernel's voluntary-torque signals and the voluntary power
SIGNALS = ("tau_active1", "tau_active2", "p_active", "p_active_pos")


@nb.njit(cache=True, inline="always")
def cohort_torque(ph, t, trial, x, r, out):
    """τ_h = voluntary + passive + spasticity + tremor per joint (module docstring) into out[0:2]; then
    a_1, a_2, Σ a_j q̇_j and its positive part into out[2:6]."""
    ke = ph[O_INTENT] * ph[O_EFFORT]
    A = ph[O_ABILITY]
    wt = 2.0 * math.pi * ph[O_TRF] * t
    p_act = 0.0
    # the patient's internal model of its own limb's weight (feed-forward of the voluntary torque)
    sg = ph[O_FF + 2]
    s12 = math.sin(x[0] + sg * x[1])
    g_ff1 = ph[O_FF] * math.sin(x[0]) + ph[O_FF + 1] * s12
    g_ff2 = sg * ph[O_FF + 1] * s12
    for j in range(2):
        qd = x[2 + j]
        lim = ph[O_CAP + j] * A * ph[O_TMAX + j]
        ff = g_ff1 if j == 0 else g_ff2
        a = ke * (ff + ph[O_KV + j] * (r[j] - x[j]) + ph[O_BV + j] * (r[2 + j] - qd))
        if a > lim:
            a = lim
        elif a < -lim:
            a = -lim
        tau = a - ph[O_KP + j] * (x[j] - ph[O_QREST + j]) - ph[O_BP + j] * qd
        over = abs(qd) - ph[O_VC + j]
        if over > 0.0:
            tau -= ph[O_KS + j] * over if qd > 0.0 else -ph[O_KS + j] * over
        amp = ph[O_TRA + j]
        if amp != 0.0:
            tau += amp * math.sin(wt + ph[O_TRP + j])
        out[j] = tau
        out[2 + j] = a
        p_act += a * qd
    out[4] = p_act
    out[5] = p_act if p_act > 0.0 else 0.0


# ---------------------------------------------------------------------------------------------
# Population model
# ---------------------------------------------------------------------------------------------
def _pair(name: str, v, size: int) -> np.ndarray | None:
    if v is None:
        return None
    a = np.atleast_1d(np.asarray(v, float))
    if a.size == 1:
        a = np.repeat(a, size)
    if a.shape != (size,) or not np.all(np.isfinite(a)):
        raise ConfigError(f"{name} must be a finite number or {size} numbers, got {excerpt(v)}")
    return a


@dataclass(frozen=True)
class PopulationParam:
    """One drawn parameter of a :class:`Population`.

    Parameters
    ----------
    name, unit : str
        Name (the key of :attr:`Cohort.values`) and unit.
    dist : {"uniform", "loguniform", "truncnormal", "categorical"}
        Distribution; ``lo``, ``hi`` bound the continuous ones (loguniform needs lo > 0), ``mean``, ``sd`` are
        the truncated normal's parent moments; ``categories`` with ``probs`` (and printed ``labels``) define a
        categorical.
    per : {"patient", "joint"}
        One value per patient, or one per joint (bounds and moments may then be pairs, one per joint).
    source : str
        A literature source, or ``"assumption: ..."``.
    gate : str, optional
        Name of a 0/1 parameter drawn earlier: where it is 0 the value is 0 (tremor of patients without it).
    """

    name: str
    unit: str
    dist: str
    lo: object = None
    hi: object = None
    mean: object = None
    sd: object = None
    per: str = "patient"
    source: str = "assumption"
    doc: str = ""
    categories: tuple = ()
    probs: tuple = ()
    labels: tuple = ()
    gate: str | None = None

    def __post_init__(self):
        choice(f"{self.name} distribution", self.dist, DISTRIBUTIONS)
        choice(f"{self.name} per", self.per, ("patient", "joint"))
        if not str(self.source).strip():
            raise ConfigError(f"{self.name} needs a source (a reference or 'assumption: ...')")
        k = self.size
        if self.dist == "categorical":
            cats = np.asarray(self.categories, float)
            p = np.asarray(self.probs, float)
            if cats.ndim != 1 or cats.size < 1 or p.shape != cats.shape or not np.all(np.isfinite(cats)):
                raise ConfigError(f"{self.name}: categories and probs must be equal-length lists of numbers")
            if np.any(p < 0) or abs(p.sum() - 1.0) > 1e-9:
                raise ConfigError(f"{self.name}: probs must be >= 0 and sum to 1, got {list(self.probs)}")
            if self.labels and len(self.labels) != cats.size:
                raise ConfigError(f"{self.name}: one label per category, got {len(self.labels)} for {cats.size}")
            return
        lo, hi = _pair(f"{self.name} lo", self.lo, k), _pair(f"{self.name} hi", self.hi, k)
        if lo is None or hi is None or np.any(lo >= hi):
            raise ConfigError(f"{self.name}: bounds must satisfy lo < hi, got lo={excerpt(self.lo)}, "
                              f"hi={excerpt(self.hi)}")
        if self.dist == "loguniform" and np.any(lo <= 0):
            raise ConfigError(f"{self.name}: a log-uniform range needs lo > 0, got {excerpt(self.lo)}")
        if self.dist == "truncnormal":
            mu, sd = _pair(f"{self.name} mean", self.mean, k), _pair(f"{self.name} sd", self.sd, k)
            if mu is None or sd is None or np.any(sd <= 0):
                raise ConfigError(f"{self.name}: a truncated normal needs a mean and sd > 0, got "
                                  f"mean={excerpt(self.mean)}, sd={excerpt(self.sd)}")

    @property
    def size(self) -> int:
        """Scalars per patient: 2 for a per-joint parameter, else 1."""
        return 2 if self.per == "joint" else 1

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) of the values, each (size,) (a categorical: its smallest and largest category)."""
        if self.dist == "categorical":
            c = np.asarray(self.categories, float)
            return np.full(self.size, c.min()), np.full(self.size, c.max())
        return _pair("lo", self.lo, self.size), _pair("hi", self.hi, self.size)

    def from_uniform(self, u: np.ndarray) -> np.ndarray:
        """The values (size,) of uniforms u ∈ [0, 1) (size,) by the inverse CDF."""
        u = np.asarray(u, float)
        if self.dist == "categorical":
            cdf = np.cumsum(np.asarray(self.probs, float))
            cdf[-1] = 1.0
            idx = np.minimum(np.searchsorted(cdf, u, side="right"), len(cdf) - 1)
            return np.asarray(self.categories, float)[idx]
        lo, hi = self.bounds()
        if self.dist == "uniform":
            return lo + u * (hi - lo)
        if self.dist == "loguniform":
            return np.exp(np.log(lo) + u * (np.log(hi) - np.log(lo)))
        mu, sd = _pair("mean", self.mean, self.size), _pair("sd", self.sd, self.size)
        a, b = ndtr((lo - mu) / sd), ndtr((hi - mu) / sd)
        return np.clip(mu + sd * ndtri(a + u * (b - a)), lo, hi)

    def describe(self, joints=("joint 1", "joint 2")) -> str:
        """The distribution and its range in words (markdown-safe)."""
        def num(v):
            return f"{float(v):.4g}"

        if self.dist == "categorical":
            labels = self.labels or tuple(num(c) for c in self.categories)
            return "categorical: " + ", ".join(f"{lab} ({num(p)})" for lab, p in zip(labels, self.probs))
        lo, hi = self.bounds()
        mu = _pair("mean", self.mean, self.size) if self.dist == "truncnormal" else None
        sd = _pair("sd", self.sd, self.size) if self.dist == "truncnormal" else None

        def one(k):
            rng = f"[{num(lo[k])}, {num(hi[k])}]"
            if self.dist == "truncnormal":
                return f"truncated normal (μ = {num(mu[k])}, σ = {num(sd[k])}) on {rng}"
            return f"{self.dist} on {rng}"

        if self.size == 1 or (np.all(lo == lo[0]) and np.all(hi == hi[0])
                              and (mu is None or (np.all(mu == mu[0]) and np.all(sd == sd[0])))):
            text = one(0) + (" per joint" if self.size == 2 else "")
        else:
            text = "; ".join(f"{joints[k]}: {one(k)}" for k in range(self.size))
        return text + (f"; 0 where {self.gate} = 0" if self.gate else "")

    def to_json(self) -> dict:
        d = {"name": self.name, "unit": self.unit, "dist": self.dist, "per": self.per, "source": self.source,
             "doc": self.doc}
        if self.dist == "categorical":
            d.update(categories=[float(c) for c in self.categories], probs=[float(p) for p in self.probs],
                     labels=list(self.labels))
        else:
            lo, hi = self.bounds()
            d.update(lo=lo.tolist(), hi=hi.tolist())
            if self.dist == "truncnormal":
                d.update(mean=_pair("mean", self.mean, self.size).tolist(),
                         sd=_pair("sd", self.sd, self.size).tolist())
        if self.gate:
            d["gate"] = self.gate
        return d


def _P(name, unit, dist, per="patient", source="assumption", doc="", **kw) -> PopulationParam:
    return PopulationParam(name=name, unit=unit, dist=dist, per=per, source=source, doc=doc, **kw)


def _rates_param(name: str, joints, which: int, spread=(0.75, 1.0 / 0.75)) -> PopulationParam:
    nominal = np.array([fz.JOINT_RATES[j][which] for j in joints])
    srcs = "; ".join(f"{j}: {fz.JOINT_RATES[j][2]}" for j in joints)
    return _P(name, "1/s", "loguniform", "joint", lo=tuple(nominal * spread[0]), hi=tuple(nominal * spread[1]),
              source=f"nominal {'F' if which == 0 else 'R'} = {', '.join(f'{v:g}' for v in nominal)} ({srcs}); "
                     f"assumption: ±25 % individual spread (log-uniform ×0.75…×1.33)",
              doc=f"three-compartment {'fatigue' if which == 0 else 'recovery'} rate")


#: what the table lists beside the drawn parameters (name, unit, how it is derived, source)
DERIVED_UPPER = (
    ("hand_mass", "kg", "(0.016 + 0.006) × body_mass at the handle (forearm + hand)",
     "Winter 2009 Table 4.1; as aan.patients.human.limb_loaded_links"),
)
DERIVED_LOWER = (
    ("thigh, leg + foot", "kg, m", "0.100 M, 0.245 H (thigh); 0.061 M, 0.246 H (leg + foot) in LegParams",
     "Winter 2009 Table 4.1; as aan.robots.hipknee"),
)
DERIVED_COMMON = (
    ("k_s", "N m s/rad", "stretch resistance of the joint's MAS grade (spasticity map)",
     "assumption: no source maps the ordinal MAS to a torque"),
    ("v_c", "rad/s", "catch velocity of the joint's MAS grade (spasticity map)",
     "assumption: no source maps the ordinal MAS to a velocity"),
)


@dataclass(frozen=True)
class Population:
    """A documented population of virtual patients of one limb (see the module docstring).

    Attributes
    ----------
    name : str
    limb : {"upper", "lower"}
    joints : (str, str)
        The two joints, in the robot's order.
    params : tuple of PopulationParam
        The drawn parameters, in drawing order.
    mas_k_s : ((5,), (5,))
        Stretch resistance k_s [N m s/rad] per MAS grade (:data:`MAS_GRADES`), per joint.
    mas_v_c : (5,)
        Catch velocity v_c [rad/s] per MAS grade.
    """

    name: str
    limb: str
    joints: tuple
    params: tuple
    mas_k_s: tuple
    mas_v_c: tuple
    mas_source: str = ("assumption: MAS is ordinal (Bohannon & Smith 1987); no source gives k_s or v_c per "
                       "grade. Monotone choice: higher grade, earlier catch and more resistance")
    #: extra derived quantities the table lists (name, unit, how, source), e.g. a muscle patient's muscles
    derived: tuple = ()

    def __post_init__(self):
        choice("limb", self.limb, ("upper", "lower"))
        names = [p.name for p in self.params]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ConfigError(f"population {self.name} declares {dup} twice")
        for i, p in enumerate(self.params):
            if p.gate is not None and p.gate not in names[:i]:
                raise ConfigError(f"{p.name}'s gate {p.gate!r} must be a parameter declared before it")
        ks = np.asarray(self.mas_k_s, float)
        vc = np.asarray(self.mas_v_c, float)
        if ks.shape != (2, len(MAS_GRADES)) or np.any(ks < 0) or vc.shape != (len(MAS_GRADES),) or np.any(vc < 0):
            raise ConfigError("mas_k_s must be 2 × 5 and mas_v_c 5 non-negative numbers (one per MAS grade)")
        missing = sorted(set(REQUIRED) - set(names))
        if missing:
            raise ConfigError(f"population {self.name} lacks {missing}")

    # -- the two populations ------------------------------------------------------------------------------
    @classmethod
    def upper_limb(cls, **overrides) -> "Population":
        """Stroke survivors' paretic arm, shoulder and elbow (for Arm2 and SEAArm2).

        ``overrides``: ``name=PopulationParam(...)`` or ``name={field: value}`` (e.g.
        ``q_rest={"lo": ..., "hi": ...}`` for a robot whose joint angles use another convention).
        Rest angles are in the Arm2 convention (from the downward vertical; elbow relative).
        """
        J = "joint"
        params = _common_head() + (
            _P("tau_max", "N m", "loguniform", J, lo=(10.0, 5.0), hi=(50.0, 30.0),
               source="assumption: paretic shoulder / elbow maximum voluntary torque, ~20–60 % of healthy "
                      "adults' (shoulder flexion ~50–80, elbow flexion ~50–70 N m)",
               doc="maximum voluntary torque"),
            _P("K_v", "N m/rad", "uniform", J, lo=(6.0, 3.6), hi=(12.0, 7.2),
               source="assumption: the impedance-human stiffness range of this library's han2023/subjects "
                      "(K_h = 6–12 × (1, 0.6)), itself a choice",
               doc="voluntary feedback stiffness toward the task"),
            _P("B_v", "N m s/rad", "uniform", J, lo=(2.0, 1.32), hi=(4.0, 2.64),
               source="assumption: as K_v (D_h = 2–4 × (1, 0.66) of han2023/subjects)",
               doc="voluntary feedback damping"),
            _P("k_p", "N m/rad", "loguniform", J, lo=(1.0, 0.5), hi=(8.0, 6.0),
               source="assumption: passive resistance of the hypertonic arm, a few N m/rad (order of "
                      "instrumented elbow-stretch studies in chronic stroke)",
               doc="passive joint stiffness about q_rest"),
            _P("q_rest", "rad", "uniform", J, lo=(0.1, 0.3), hi=(0.5, 1.0),
               source="assumption: a slightly flexed resting posture (Arm2 angles)",
               doc="passive rest angle, robot joint coordinates"),
            _P("b_p", "N m s/rad", "uniform", J, lo=(0.1, 0.05), hi=(1.0, 0.6),
               source="assumption", doc="passive joint damping"),
            _mas_param(),
        ) + _tremor(0.15, "", 0.1, 1.0) + _common_tail(("shoulder", "elbow"))
        pop = cls("upper_limb", "upper", ("shoulder", "elbow"), params,
                  mas_k_s=((0.0, 0.1, 0.25, 0.5, 1.0), (0.0, 0.05, 0.15, 0.3, 0.6)),
                  mas_v_c=(0.0, 1.5, 1.2, 0.9, 0.6))
        return pop.replace(**overrides) if overrides else pop

    @classmethod
    def lower_limb(cls, muscles: bool = False, **overrides) -> "Population":
        """Stroke survivors' paretic leg, hip and knee flexion (for HipKneeRobot). Angles in the library's
        lower-limb convention (hip flexion; knee flexion positive). ``overrides`` as in :meth:`upper_limb`.

        ``muscles=True``: muscle patients (:mod:`aan.patients.muscle_cohort`), the same parameters (drawn first,
        so a patient's values are those of the plain population's patient of the same seed) plus the muscle
        and EMG ones (:data:`aan.patients.muscle_cohort.MUSCLE_PARAMS`)."""
        J = "joint"
        params = _common_head() + (
            _P("tau_max", "N m", "loguniform", J, lo=(20.0, 15.0), hi=(90.0, 80.0),
               source="assumption: paretic hip / knee flexion-extension maximum torque, ~20–60 % of healthy "
                      "adults' (~100–200 N m)",
               doc="maximum voluntary torque"),
            _P("K_v", "N m/rad", "uniform", J, lo=(20.0, 15.0), hi=(60.0, 45.0),
               source="assumption", doc="voluntary feedback stiffness toward the task"),
            _P("B_v", "N m s/rad", "uniform", J, lo=(2.0, 1.5), hi=(6.0, 4.5),
               source="assumption", doc="voluntary feedback damping"),
            _P("k_p", "N m/rad", "loguniform", J, lo=(2.0, 1.0), hi=(15.0, 10.0),
               source="assumption: passive hip / knee stiffness near mid-range, a few N m/rad",
               doc="passive joint stiffness about q_rest"),
            _P("q_rest", "rad", "uniform", J, lo=(0.0, 0.1), hi=(0.35, 0.6),
               source="assumption: slight hip and knee flexion at passive equilibrium",
               doc="passive rest angle (hip flexion, knee flexion)"),
            _P("b_p", "N m s/rad", "uniform", J, lo=(0.5, 0.3), hi=(3.0, 2.0),
               source="assumption", doc="passive joint damping"),
            _mas_param(),
        ) + _tremor(0.1, " (leg)", 0.2, 2.0) + _common_tail(("hip", "knee"))
        name, derived = "lower_limb", ()
        if muscles:
            from .muscle_cohort import MUSCLE_DERIVED, MUSCLE_PARAMS

            params, name, derived = params + MUSCLE_PARAMS, "lower_limb_muscles", MUSCLE_DERIVED
        pop = cls(name, "lower", ("hip", "knee"), params,
                  mas_k_s=((0.0, 0.4, 1.0, 2.0, 4.0), (0.0, 0.3, 0.8, 1.5, 3.0)),
                  mas_v_c=(0.0, 1.5, 1.2, 0.9, 0.6), derived=derived)
        return pop.replace(**overrides) if overrides else pop

    # -- access -------------------------------------------------------------------------------------------
    def param(self, name: str) -> PopulationParam:
        for p in self.params:
            if p.name == name:
                return p
        raise ConfigError(f"population {self.name} has no parameter {name!r}; it has "
                          f"{', '.join(p.name for p in self.params)}")

    def replace(self, **overrides) -> "Population":
        """A copy with parameters replaced: ``name=PopulationParam`` or ``name={field: value}``."""
        params = list(self.params)
        for name, new in overrides.items():
            old = self.param(name)
            if isinstance(new, PopulationParam):
                if new.name != name:
                    raise ConfigError(f"override {name!r} is a parameter named {new.name!r}")
                p = new
            elif isinstance(new, dict):
                bad = sorted(set(new) - {f.name for f in dataclasses.fields(PopulationParam)} | ({"name"} & set(new)))
                if bad:
                    raise ConfigError(f"override of {name}: unknown or fixed fields {bad}")
                p = dataclasses.replace(old, **new)
            else:
                raise ConfigError(f"override of {name} must be a PopulationParam or a dict of fields, got "
                                  f"{excerpt(new)}")
            params[params.index(old)] = p
        return dataclasses.replace(self, params=tuple(params))

    @property
    def n_uniforms(self) -> int:
        """Uniforms a patient consumes (one per scalar, in declaration order)."""
        return sum(p.size for p in self.params)

    def sample(self, rng: np.random.Generator) -> dict[str, np.ndarray]:
        """One patient's values (name -> (1,) or (2,)), drawn values then the derived k_s, v_c."""
        u = rng.random(self.n_uniforms)
        out: dict[str, np.ndarray] = {}
        o = 0
        for p in self.params:
            v = p.from_uniform(u[o:o + p.size])
            o += p.size
            if p.gate is not None and out[p.gate][0] == 0.0:
                v = np.zeros_like(v)
            out[p.name] = v
        grade = np.searchsorted(MAS_CODES, out["mas"])
        ks = np.asarray(self.mas_k_s, float)
        out["k_s"] = np.array([ks[j, grade[j]] for j in range(2)])
        out["v_c"] = np.asarray(self.mas_v_c, float)[grade]
        return out

    # -- documentation ------------------------------------------------------------------------------------
    def table(self) -> str:
        """The population as a markdown table (name, unit, per, distribution and range, source), then the
        derived quantities and the spasticity map."""
        rows = [f"**{self.name}** ({self.limb} limb: {', '.join(self.joints)})", "",
                "| name | unit | per | distribution and range | source |", "|---|---|---|---|---|"]
        for p in self.params:
            rows.append(f"| `{p.name}` | {p.unit} | {p.per} | {p.describe(self.joints)} | {p.source} |")
        derived = (DERIVED_UPPER if self.limb == "upper" else DERIVED_LOWER) + DERIVED_COMMON + tuple(self.derived)
        for name, unit, how, src in derived:
            rows.append(f"| `{name}` (derived) | {unit} | — | {how} | {src} |")
        rows += ["", "Spasticity map (modified Ashworth grade → stretch resistance above the catch velocity):", "",
                 "| MAS | " + " | ".join(f"k_s {j} [N m s/rad]" for j in self.joints) + " | v_c [rad/s] |",
                 "|---|---|---|---|"]
        ks = np.asarray(self.mas_k_s, float)
        for g, label in enumerate(MAS_GRADES):
            vc = "—" if ks[:, g].max() == 0 else f"{self.mas_v_c[g]:g}"
            rows.append(f"| {label} | {ks[0, g]:g} | {ks[1, g]:g} | {vc} |")
        rows += ["", f"Source: {self.mas_source}."]
        return "\n".join(rows)

    def to_json(self) -> dict:
        derived = (DERIVED_UPPER if self.limb == "upper" else DERIVED_LOWER) + DERIVED_COMMON + tuple(self.derived)
        return {"name": self.name, "limb": self.limb, "joints": list(self.joints),
                "params": [p.to_json() for p in self.params],
                "derived": [{"name": n, "unit": u, "how": h, "source": s} for n, u, h, s in derived],
                "spasticity_map": {"grades": list(MAS_GRADES), "codes": list(MAS_CODES),
                                   "k_s": np.asarray(self.mas_k_s, float).tolist(),
                                   "v_c": list(map(float, self.mas_v_c)), "source": self.mas_source},
                "intention": dict(INTENTION)}


#: the parameters the patient model reads (a population must declare them)
REQUIRED = ("body_mass", "height", "ability", "tau_max", "K_v", "B_v", "k_p", "q_rest", "b_p", "mas", "tremor",
            "tremor_amplitude", "tremor_frequency", "tremor_phase", "effort0", "slack_f", "slack_g", "fatigue_F",
            "fatigue_R", "recovery_rate")


def _common_head() -> tuple:
    return (
        _P("body_mass", "kg", "truncnormal", mean=78.0, sd=15.0, lo=45.0, hi=130.0,
           source="assumption: adult stroke survivors (typical cohort means 75–80 kg)", doc="body mass"),
        _P("height", "m", "truncnormal", mean=1.70, sd=0.09, lo=1.50, hi=1.95,
           source="assumption: adults", doc="body height"),
        _P("ability", "-", "uniform", lo=0.3, hi=0.9,
           source="assumption: the usable fraction of tau_max (impairment), 0 none, 1 unimpaired",
           doc="motor ability A"),
    )


def _mas_param() -> PopulationParam:
    return _P("mas", "grade", "categorical", "joint", categories=MAS_CODES, probs=(0.3, 0.25, 0.2, 0.15, 0.1),
              labels=MAS_GRADES, source="assumption: a mildly to moderately spastic cohort (Bohannon & Smith "
                                        "1987 grades; codes 0, 1, 1.5, 2, 3)",
              doc="modified Ashworth grade")


def _tremor(share: float, which: str, amp_lo: float, amp_hi: float) -> tuple:
    """Whether a patient has a tremor (a ``share`` of the cohort) and its amplitude [N m], frequency and phase
    (zero where it has none)."""
    J = "joint"
    return (
        _P("tremor", "-", "categorical", categories=(0.0, 1.0), probs=(1.0 - share, share), labels=("no", "yes"),
           source=f"assumption: {100 * share:.0f} % of the cohort has a{which} tremor", doc="has a tremor"),
        _P("tremor_amplitude", "N m", "uniform", J, lo=amp_lo, hi=amp_hi, gate="tremor",
           source="assumption", doc="tremor torque amplitude"),
        _P("tremor_frequency", "Hz", "uniform", lo=3.0, hi=8.0, gate="tremor",
           source="assumption: pathological tremors lie in ~3–12 Hz", doc="tremor frequency"),
        _P("tremor_phase", "rad", "uniform", J, lo=0.0, hi=2 * math.pi, gate="tremor",
           source="assumption", doc="tremor phase"),
    )


def _common_tail(joints) -> tuple:
    return (
        _P("effort0", "-", "uniform", lo=0.5, hi=1.0, source="assumption", doc="initial effort ε_0"),
        _P("slack_f", "-", "uniform", lo=0.75, hi=0.95,
           source="Emken et al. 2007: retention factor 0 < f < 1 of u_{i+1} = f u_i + g e_i; range an assumption "
                  "(the paper's fitted values not confirmed here)", doc="retention factor f"),
        _P("slack_g", "1/rad", "loguniform", lo=0.5, hi=5.0,
           source="assumption: error gain of the effort (the paper's g is a force per step-height error, not "
                  "transferable)", doc="error gain g"),
        _rates_param("fatigue_F", joints, 0),
        _rates_param("fatigue_R", joints, 1),
        _P("recovery_rate", "-", "uniform", lo=0.0, hi=0.1,
           source="assumption: fraction of the remaining impairment recovered per session", doc="r_rec"),
    )


# ---------------------------------------------------------------------------------------------
# Cohort
# ---------------------------------------------------------------------------------------------
def _patient_seed(seed: int, stream: int, index: int) -> np.random.SeedSequence:
    return np.random.SeedSequence(seed, spawn_key=(stream, index))


class Cohort:
    """A seeded sample of a :class:`Population` (see the module docstring).

    Attributes
    ----------
    population : Population
    ids : list of str
        ``"s{stream}-p{index:04d}"``.
    seeds : list of dict
        ``{"entropy": seed, "spawn_key": [stream, index]}`` per patient (JSON-able; the patient's generator is
        ``np.random.default_rng(np.random.SeedSequence(entropy, spawn_key=spawn_key))``).
    values : dict
        name -> (n,) (per patient) or (n, 2) (per joint) arrays, the drawn parameters and the derived ``k_s``,
        ``v_c``.
    """

    def __init__(self, population: Population, values: dict, ids, seeds):
        self.population = population
        self.ids = list(ids)
        self.seeds = [dict(s) for s in seeds]
        n = len(self.ids)
        if n < 1 or len(self.seeds) != n:
            raise ConfigError(f"a cohort needs >= 1 patient and one seed per id, got {n} ids, {len(self.seeds)} seeds")
        self.values = {}
        for name, v in values.items():
            a = np.asarray(v, float)
            if a.ndim not in (1, 2) or a.shape[0] != n or (a.ndim == 2 and a.shape[1] != 2):
                raise ConfigError(f"cohort value {name} must be ({n},) or ({n}, 2), got {a.shape}")
            if not np.all(np.isfinite(a)):
                raise ConfigError(f"cohort value {name} contains non-finite values")
            self.values[name] = a.copy()
        missing = sorted(set(REQUIRED) - set(self.values)) + sorted({"k_s", "v_c"} - set(self.values))
        if missing:
            raise ConfigError(f"cohort lacks values {missing}")

    @classmethod
    def draw(cls, population: Population, n: int, *, seed: int, stream: int = 0) -> "Cohort":
        """``n`` patients of ``population``: patient i of ``stream`` from SeedSequence(seed, spawn_key=(stream, i))."""
        n = count("n", n, 1)
        seed = count("seed", seed, 0)
        stream = count("stream", stream, 0)
        draws = [population.sample(np.random.default_rng(_patient_seed(seed, stream, i))) for i in range(n)]
        values = {}
        for name in draws[0]:
            col = np.stack([d[name] for d in draws])
            values[name] = col[:, 0] if col.shape[1] == 1 else col
        return cls(population, values, [f"s{stream}-p{i:04d}" for i in range(n)],
                   [{"entropy": seed, "spawn_key": [stream, i]} for i in range(n)])

    def __len__(self) -> int:
        return len(self.ids)

    def __repr__(self):
        return f"Cohort({self.population.name}, n={len(self)}, ids={self.ids[:3]}{'…' if len(self) > 3 else ''})"

    def take(self, indices) -> "Cohort":
        """The patients at ``indices``, in that order (repeats allowed)."""
        idx = np.asarray(indices)
        if idx.ndim != 1 or idx.size < 1 or not np.issubdtype(idx.dtype, np.integer):
            raise ConfigError(f"indices must be a non-empty 1-D list of integers, got {excerpt(indices)}")
        if np.any(idx < -len(self)) or np.any(idx >= len(self)):
            raise ConfigError(f"indices must lie in [0, {len(self)}), got {excerpt(idx.tolist())}")
        idx = idx % len(self)
        return Cohort(self.population, {k: v[idx] for k, v in self.values.items()},
                      [self.ids[i] for i in idx], [self.seeds[i] for i in idx])

    def with_values(self, **columns) -> "Cohort":
        """A copy with columns replaced (each broadcast to (n,) or (n, 2)). Derived columns (``k_s``, ``v_c``)
        are not re-derived from ``mas``: set them directly."""
        values = dict(self.values)
        for name, v in columns.items():
            if name not in values:
                raise ConfigError(f"cohort has no value {name!r}; it has {', '.join(values)}")
            values[name] = np.broadcast_to(np.asarray(v, float), values[name].shape)
        return Cohort(self.population, values, self.ids, self.seeds)

    @property
    def hand_mass(self) -> np.ndarray:
        """(n,) forearm + hand mass at the handle [kg]: (0.016 + 0.006) × body mass (Winter 2009)."""
        return (WINTER_FOREARM + WINTER_HAND) * self.values["body_mass"]

    def to_rows(self) -> list[dict]:
        """One JSON-able dict per patient: id, seed and every value (pairs as 2-lists)."""
        rows = []
        for i in range(len(self)):
            r = {"id": self.ids[i], "seed": dict(self.seeds[i], spawn_key=list(self.seeds[i]["spawn_key"]))}
            for k, v in self.values.items():
                r[k] = [float(x) for x in v[i]] if v.ndim == 2 else float(v[i])
            rows.append(r)
        return rows

    def to_json(self) -> dict:
        return {"population": self.population.name, "n": len(self), "patients": self.to_rows()}

    def limb_gravity(self, robot) -> np.ndarray:
        """Each patient's limb weight on ``robot``'s joints as rows [c1 [N m], c2 [N m], s] with
        G_limb,1 = c1 sin q1 + c2 sin(q1 + s q2), G_limb,2 = s c2 sin(q1 + s q2) (the planar chains' form:
        s = +1 for the arms' relative elbow, −1 for the hip–knee robot's knee flexion).

        Computed from the robot's own dynamics: G(robot with this limb) − G(robot alone) at q = (π/2, 0)
        gives s c2 (joint 2) and c1 + c2 (joint 1); checked at a second posture (a ConfigError if the robot's
        gravity is not of this form).
        """
        from ..robots import HipKneeRobot, LegParams

        nm = robot.n_model_params
        if isinstance(robot, HipKneeRobot):
            # the device's links are re-fitted per patient (robot_params): take the leg's own dynamics instead
            self.robot_params(robot)   # the limb check
            rows = np.stack([HipKneeRobot.leg_alone(LegParams(float(M), float(H)), g=robot.g).packed()
                             for M, H in zip(self.values["body_mass"], self.values["height"])])
            dev = np.zeros(nm)
            dev_g = lambda q: (0.0, 0.0)
        else:
            rows = self.robot_params(robot)
            dev = np.atleast_2d(robot.packed())[0][:nm]
            dev_g = None

        def G(params, q):
            x = np.zeros((len(params), robot.nx))
            x[:, :2] = q
            d = robot.model_dynamics(params, x)
            return d[:, D_G1], d[:, D_G2]

        g1, g2 = G(rows[:, :nm], (math.pi / 2, 0.0))
        d1, d2 = G(dev[None], (math.pi / 2, 0.0)) if dev_g is None else dev_g(None)
        lg2 = g2 - d2
        s = np.where(lg2 < 0, -1.0, 1.0)
        c2 = np.abs(lg2)
        c1 = (g1 - d1) - c2
        q = np.array([0.7, -0.4])
        h1, h2 = G(rows[:, :nm], q)
        e1, e2 = G(dev[None], q) if dev_g is None else dev_g(q)
        s12 = np.sin(q[0] + s * q[1])
        want1, want2 = c1 * np.sin(q[0]) + c2 * s12, s * c2 * s12
        if not (np.allclose(h1 - e1, want1, rtol=1e-9, atol=1e-9) and np.allclose(h2 - e2, want2, rtol=1e-9, atol=1e-9)):
            raise ConfigError(f"{type(robot).__name__}'s gravity is not of the planar two-link form; no limb model")
        return np.stack([c1, c2, s], axis=1)

    def robot_params(self, robot) -> np.ndarray:
        """The robot's packed rows (n, P) with each patient's limb on it.

        * :class:`~aan.robots.Arm2`, :class:`~aan.robots.SEAArm2` (upper limb): the forearm + hand mass
          (:attr:`hand_mass`) as a point mass at the end of link 2 (:func:`limb_loaded_links`), the rest of the
          robot unchanged;
        * :class:`~aan.robots.HipKneeRobot` (lower limb): the patient's body mass and height in its
          :class:`~aan.robots.LegParams`; robot links that were left at their default (rods as long as the
          leg's segments) are re-fitted to this patient's leg, custom links are kept.

        Raises :class:`ConfigError` for a robot of the other limb or one without a limb model.
        """
        from ..robots import Arm2, HipKneeRobot, LegParams, SEAArm2, Segment

        limb = self.population.limb
        name = type(robot).__name__
        if isinstance(robot, (Arm2, SEAArm2)):
            if limb != "upper":
                raise ConfigError(f"{name} straps an upper limb; this cohort is of the {limb} limb "
                                  f"({self.population.name})")
            rows = []
            for m in self.hand_mass:
                r = copy.copy(robot)
                if isinstance(robot, Arm2):
                    r.params = limb_loaded_links(robot.params, float(m))
                else:
                    r.links = limb_loaded_links(robot.links, float(m))
                rows.append(r.packed())
            return np.stack(rows)
        if isinstance(robot, HipKneeRobot):
            if limb != "lower":
                raise ConfigError(f"{name} straps a lower limb; this cohort is of the {limb} limb "
                                  f"({self.population.name})")
            ref = robot.leg if robot.leg is not None else LegParams()
            thigh = None if robot.robot_thigh == Segment.rod(4.0, ref.thigh.length) else robot.robot_thigh
            shank = None if robot.robot_shank == Segment.rod(3.0, ref.shank.length) else robot.robot_shank
            rows = []
            for M, H in zip(self.values["body_mass"], self.values["height"]):
                leg = LegParams(body_mass=float(M), height=float(H))
                if getattr(robot, "_leg_only", False):
                    r = HipKneeRobot.leg_alone(leg, g=robot.g)
                else:
                    r = HipKneeRobot(leg, robot_thigh=thigh, robot_shank=shank, friction=robot.friction, g=robot.g)
                rows.append(r.packed())
            return np.stack(rows)
        raise ConfigError(f"no limb model for robot {name}; the cohort fits Arm2, SEAArm2 (upper limb) and "
                          f"HipKneeRobot (lower limb)")


# ---------------------------------------------------------------------------------------------
# The patient
# ---------------------------------------------------------------------------------------------
def _levels(schedule) -> tuple[str, ...]:
    items = [schedule] if isinstance(schedule, str) else list(schedule)
    if not items:
        raise ConfigError("schedule must not be empty")
    out: list[str] = []
    for i, item in enumerate(items):
        if isinstance(item, str):
            n, lev = 1, item
        else:
            try:
                n, lev = item
            except (TypeError, ValueError):
                raise ConfigError(f"schedule[{i}] must be a level or (n_trials, level), got {excerpt(item)}") from None
        choice(f"schedule[{i}] level", lev, tuple(INTENTION))
        n = count(f"schedule[{i}] count", n, 1)
        out += [lev] * n
    return tuple(out)


class CohortPatient(Patient):
    """The patients of a :class:`Cohort` as one batch (one row per robot), changing across trials.

    Parameters
    ----------
    cohort : Cohort
    schedule : sequence of levels or (n_trials, level)
        Participation levels (``"passive"``, ``"positive"``, ``"active"``) by trial; after the schedule's end
        the last level holds (as Han et al. 2023's) or, with ``cycle=True``, the schedule repeats.
    trials_per_session : int, optional
        Trials of one session; at each later session's first trial the fatigue resets and the ability recovers
        (``recovery``). None: one session.
    rest_between_trials : float
        Rest [s] at zero load after each trial (fatigue recovers in it).
    slacking, fatigue, recovery : bool
        Switch the across-trial changes on or off (off: ε = ε_0; c = 1; no session effects).
    trial_period : float
        T [s] of the run's trials (``SimOptions.trial_period``), over which fatigue is integrated; required
        with ``fatigue=True`` (the trial summaries do not carry it).
    fatigue_dt : float
        RK4 step of the fatigue integration [s] (:func:`aan.patients.fatigue.step`).
    limb_gravity : array (n, 3) or None
        The patient's internal model of its limb's own weight, per patient [c1, c2, s] (:data:`O_FF`,
        :meth:`Cohort.limb_gravity`): the voluntary torque carries ε·G_limb(q) besides its feedback, so a
        patient who does not slack holds its own limb and one who slacks lets it sag onto the robot. None: no
        feed-forward (the voluntary torque is feedback on the task error only).
    """

    signal_names = SIGNALS
    needs_task_signals = True
    n_dof = 2

    def __init__(self, cohort: Cohort, *, schedule=("positive",), cycle: bool = False, trials_per_session=None,
                 rest_between_trials: float = 0.0, slacking: bool = True, fatigue: bool = True,
                 recovery: bool = True, trial_period: float | None = None, fatigue_dt: float = fz.DT_DEFAULT,
                 limb_gravity=None):
        if not isinstance(cohort, Cohort):
            raise ConfigError(f"CohortPatient needs a Cohort, got {type(cohort).__name__}")
        self.cohort = cohort
        self.levels = _levels(schedule)
        self.cycle = bool(cycle)
        self.trials_per_session = None if trials_per_session is None else count("trials_per_session",
                                                                                trials_per_session, 1)
        self.rest_between_trials = nonnegative("rest_between_trials", rest_between_trials)
        self.slacking, self.fatigue, self.recovery = bool(slacking), bool(fatigue), bool(recovery)
        if self.fatigue and trial_period is None:
            raise ConfigError("CohortPatient with fatigue=True needs trial_period= (SimOptions.trial_period [s]) "
                              "to integrate fatigue over a trial; pass it, or fatigue=False")
        self.trial_period = None if trial_period is None else positive("trial_period", trial_period)
        self.fatigue_dt = positive("fatigue_dt", fatigue_dt)
        if limb_gravity is None:
            lg = np.tile([0.0, 0.0, 1.0], (len(cohort), 1))
        else:
            lg = np.asarray(limb_gravity, float)
            if lg.shape != (len(cohort), 3) or not np.all(np.isfinite(lg)) or not np.all(np.abs(lg[:, 2]) == 1.0):
                raise ConfigError(f"limb_gravity must be ({len(cohort)}, 3) finite rows [c1, c2, ±1], "
                                  f"got shape {lg.shape}")
        self.limb_gravity = lg

    def __repr__(self):
        return (f"CohortPatient({self.cohort!r}, schedule={self.levels[:4]}{'…' if len(self.levels) > 4 else ''}, "
                f"slacking={self.slacking}, fatigue={self.fatigue}, recovery={self.recovery})")

    def __len__(self) -> int:
        return len(self.cohort)

    @property
    def kernel(self):
        """:func:`cohort_torque`."""
        return cohort_torque

    def level_of(self, trial: int) -> str:
        """The participation level of a zero-based trial."""
        n = len(self.levels)
        return self.levels[trial % n] if self.cycle else self.levels[min(trial, n - 1)]

    def intention(self, trial: int) -> float:
        """m of a zero-based trial (:data:`INTENTION`)."""
        return INTENTION[self.level_of(trial)]

    def session_start(self, trial: int) -> bool:
        """True at the first trial of every session after the first."""
        tps = self.trials_per_session
        return tps is not None and trial > 0 and trial % tps == 0

    def static_rows(self) -> np.ndarray:
        """(n, P) rows with the patients' fixed parameters (the per-trial fields at their trial-0 values)."""
        v = self.cohort.values
        n = len(self.cohort)
        p = np.zeros((n, N_ROW))
        p[:, O_EFFORT] = v["effort0"]
        p[:, O_INTENT] = self.intention(0)
        p[:, O_ABILITY] = v["ability"]
        p[:, O_CAP:O_CAP + 2] = 1.0
        for o, name in ((O_TMAX, "tau_max"), (O_KV, "K_v"), (O_BV, "B_v"), (O_KP, "k_p"), (O_QREST, "q_rest"),
                        (O_BP, "b_p"), (O_KS, "k_s"), (O_VC, "v_c"), (O_TRA, "tremor_amplitude"),
                        (O_TRP, "tremor_phase")):
            p[:, o:o + 2] = v[name]
        p[:, O_TRF] = v["tremor_frequency"]
        p[:, O_FF:O_FF + 3] = self.limb_gravity
        return p

    def packed(self) -> np.ndarray:
        """(n, P) rows of trial 0 (rested, ε_0, the schedule's first level); layout :data:`ROW`."""
        return self.static_rows()

    def adapter(self, batch: int) -> "_CohortAdapter":
        if int(batch) != len(self.cohort):
            raise ConfigError(f"CohortPatient has {len(self.cohort)} patients; the run has a batch of {batch}")
        return _CohortAdapter(self, batch)


def behaviour_step(pt: "CohortPatient", v: dict, i: int, prev, effort, ability, state, capacity):
    """The patients' state for trial ``i`` > 0 from trial i − 1's summary ``prev``: slacking, fatigue and recovery
    (module docstring), elementwise over the rows of ``v`` (the cohort's values, or a subset of its rows) and of
    ``prev``. Returns (effort (n,), ability (n,), fatigue state (n, 2, 3), capacity (n, 2))."""
    n = effort.shape[0]
    if pt.slacking:
        rho = np.linalg.norm(prev.get("rms", "task_e1", "task_e2"), axis=1)
        effort = np.clip(v["slack_f"] * effort + v["slack_g"] * rho, 0.0, 1.0)
    if pt.fatigue:
        peak = ability[:, None] * v["tau_max"]
        with np.errstate(divide="ignore", invalid="ignore"):
            TL = np.where(peak > 0, prev.get("rms", "tau_active1", "tau_active2") / peak, 0.0)
        TL = np.clip(np.nan_to_num(TL, nan=1.0, posinf=1.0), 0.0, 1.0)
        F, R = v["fatigue_F"], v["fatigue_R"]
        state = fz.step(state, TL, F, R, pt.trial_period, dt=pt.fatigue_dt)
        if pt.rest_between_trials > 0:
            state = fz.rest(np.maximum(state, 0.0), F, R, pt.rest_between_trials)
    if pt.recovery and pt.session_start(i):
        state = fz.rested((n, 2))
        ability = ability + v["recovery_rate"] * (1.0 - ability)
    if pt.fatigue:
        capacity = np.clip(fz.residual_capacity(state), 0.0, 1.0)
    return effort, ability, state, capacity


class _CohortAdapter(PatientAdapter):
    """Slacking, fatigue and recovery across trials (module docstring), vectorised over the batch."""

    def __init__(self, patient: CohortPatient, batch: int):
        super().__init__(patient, batch)
        v = patient.cohort.values
        self.base = patient.static_rows()
        self.effort = v["effort0"].copy()
        self.ability = v["ability"].copy()
        self.state = fz.rested((batch, 2))
        self.capacity = np.ones((batch, 2))

    def before_trial(self, i, history):
        pt: CohortPatient = self.patient
        if i > 0:
            self.effort, self.ability, self.state, self.capacity = behaviour_step(
                pt, pt.cohort.values, i, history[-1], self.effort, self.ability, self.state, self.capacity)
        m = pt.intention(i)
        rows = self.base.copy()
        rows[:, O_EFFORT] = self.effort
        rows[:, O_INTENT] = m
        rows[:, O_ABILITY] = self.ability
        rows[:, O_CAP:O_CAP + 2] = self.capacity
        return rows, {"effort": self.effort.copy(), "capacity1": self.capacity[:, 0].copy(),
                      "capacity2": self.capacity[:, 1].copy(), "ability": self.ability.copy(),
                      "intention": np.full(self.batch, m)}
