r"""Impedance human for reaching (Han 2023 eq. (3)): τ_h = τ₀ + K_h e_h + D_h ė_h (+ perturbations).

The human acts around its own intended motion q_h(t): e_h = q_h − q,
ė_h = q̇_h − q̇ (Han's sign). Participation levels:

* ``passive`` — no intention: q_h is the rest posture (the start of the reach) and
  q̇_h = 0, so the limb's passive stiffness and damping resist the motion (the
  tangential force is negative on average);
* ``positive`` — the human follows the reference: q_h(t) = q_d(t), small forces;
* ``active`` — the human leads the reference by ``lead`` seconds and pushes ahead
  (a positive tangential force).

A ``schedule`` switches the level between operations (Han 2023 Case III), and
``pulses`` add force pulses normal to the straight path at the handle (Case II):
τ = Jᵀ(q) F with F = a n̂ during each pulse (planar kinematics).

Modelling choice (documented in docs/reproduction.md): the limb's inertia is part
of the plant (a point mass at the handle, see :func:`limb_loaded_links`), and the
measured handle force is the viscoelastic, voluntary and perturbation part. The
inertial reaction a real sensor would add has zero mean over a rest-to-rest reach,
and the evaluation factors of eqs. (26)–(27) are operation means.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from .._validate import ConfigError, choice, finite, nonnegative, vector
from ..robots.arm2 import Arm2Params
from ..sim.components import Patient
from ..sim.layout import Layout
from ..trajectories.reaching import RoundTripReaching, hermite_joint

LEVELS = ("passive", "positive", "active")
# packed row: this head, then the schedule (one mode per operation) and the intention table
PARAMS = Layout("patients.impedance_human")
O_KH = PARAMS.field("K_h", 2, unit="N m/rad", doc="stiffness toward the intention, eq. (3)")
O_DH = PARAMS.field("D_h", 2, unit="N m s/rad", doc="damping toward the intention")
O_TAU0 = PARAMS.field("tau0", 2, unit="N m", doc="constant torque of the level")
O_NSCHED = PARAMS.field("n_schedule", doc="operations in the schedule")
O_LEAD = PARAMS.field("lead", unit="s", doc="how far the active human's intention runs ahead")
O_REST = PARAMS.field("q_rest", 2, unit="rad", doc="the passive human's rest posture")
O_TABLE_AT = PARAMS.field("table_offset", doc="offset of the intention table")
O_PULSE = PARAMS.field("pulse", 5, doc="normal-force pulses: amplitude [N], width [s], first [s], spacing [s], count")
O_NORMAL = PARAMS.field("normal", 2, doc="unit normal of the task line")
O_LINKS = PARAMS.field("links", 2, unit="m", doc="l1, l2 of the arm the pulses act through")
O_BRACE = PARAMS.field("brace", 4, doc="lo, hi (interior elbow angle, rad), stiffness, damping")
O_SCHED = PARAMS.freeze().size


@nb.njit(cache=True, inline="always")
def _human(ph, t, trial, x, r, out):
    n = int(ph[O_NSCHED])
    k = int(trial)
    if k > n - 1:
        k = n - 1
    mode = ph[O_SCHED + k]
    if mode > 0.5:
        o = int(ph[O_TABLE_AT])
        lead = ph[O_LEAD] if mode > 1.5 else 0.0
        qh1, vh1, _ = hermite_joint(ph, o, t + lead, 0)
        qh2, vh2, _ = hermite_joint(ph, o, t + lead, 1)
        eh1 = qh1 - x[0]
        eh2 = qh2 - x[1]
        ed1 = vh1 - x[2]
        ed2 = vh2 - x[3]
    else:
        eh1 = ph[O_REST] - x[0]
        eh2 = ph[O_REST + 1] - x[1]
        ed1 = -x[2]
        ed2 = -x[3]
    t1 = ph[O_TAU0] + ph[O_KH] * eh1 + ph[O_DH] * ed1
    t2 = ph[O_TAU0 + 1] + ph[O_KH + 1] * eh2 + ph[O_DH + 1] * ed2
    a = ph[O_PULSE]
    if a != 0.0:
        width = ph[O_PULSE + 1]
        first = ph[O_PULSE + 2]
        spacing = ph[O_PULSE + 3]
        count = ph[O_PULSE + 4]
        j = np.floor((t - first) / spacing) if spacing > 0 else 0.0
        if t >= first and j < count and t - first - j * spacing < width:
            Fx = a * ph[O_NORMAL]
            Fy = a * ph[O_NORMAL + 1]
            l1 = ph[O_LINKS]
            l2 = ph[O_LINKS + 1]
            s1 = np.sin(x[0])
            c1 = np.cos(x[0])
            s12 = np.sin(x[0] + x[1])
            c12 = np.cos(x[0] + x[1])
            # τ = Jᵀ F, planar convention
            t1 += (-l1 * s1 - l2 * s12) * Fx + (l1 * c1 + l2 * c12) * Fy
            t2 += -l2 * s12 * Fx + l2 * c12 * Fy
    kb = ph[O_BRACE + 2]
    if kb > 0.0:
        # brace: a stiff, damped limit on the interior elbow angle π − |q2|
        ang = np.pi - abs(x[1])
        sgn = 1.0 if x[1] >= 0.0 else -1.0  # d(ang)/d(q2) = −sgn
        over = 0.0
        if ang < ph[O_BRACE]:
            over = ang - ph[O_BRACE]
        elif ang > ph[O_BRACE + 1]:
            over = ang - ph[O_BRACE + 1]
        if over != 0.0:
            dang = -sgn * x[3]
            # torque on q2 pushing the angle back into range: −(k over + d anġ) · d(ang)/d(q2)
            t2 += sgn * (kb * over + ph[O_BRACE + 3] * dang)
    out[0] = t1
    out[1] = t2


class ImpedanceHuman(Patient):
    """A virtual patient for the reaching task.

    Parameters
    ----------
    task : RoundTripReaching
        The task (the human's intention follows it for ``positive``/``active``).
    level : {"passive", "positive", "active"}
        Participation level of every operation, unless ``schedule`` is given.
    schedule : sequence of (n_operations, level), optional
        Levels by operation, e.g. ``[(6, "passive"), (6, "positive"), ...]``; the last
        level holds after the schedule ends.
    K_h, D_h : (2,)
        Joint stiffness [N m/rad] and damping [N m s/rad] of the limb.
    lead : float
        How far ahead of the reference an active human aims [s].
    tau0 : (2,)
        Constant voluntary torque τ₀ [N m].
    pulses : dict, optional
        Normal force pulses at the handle: ``amplitude`` [N], ``width`` [s], ``first`` [s]
        (time in the operation of the first pulse), ``spacing`` [s], ``count``.
    brace : (lo, hi, stiffness, damping), optional
        An elbow brace (Han 2023 §IV-B: 90°–120°) as a stiff, damped limit on the interior
        elbow angle π − |q₂| [rad, rad, N m/rad, N m s/rad]. The human's elbow is taken as
        the robot's (the forearm along link 2), a modelling choice.
    """

    def __init__(self, task: RoundTripReaching, *, level: str = "passive", schedule=None, K_h=(10.0, 6.0),
                 D_h=(3.0, 2.0), lead: float = 0.3, tau0=(0.0, 0.0), pulses: dict | None = None, brace=None):
        self.task = task
        self.level = choice("level", level, LEVELS)
        sched = [(1, self.level)] if schedule is None else list(schedule)
        if not sched:
            raise ConfigError("schedule must not be empty")
        modes = []
        for i, item in enumerate(sched):
            try:
                count, lev = item
            except (TypeError, ValueError):
                raise ConfigError(f"schedule[{i}] must be (n_operations, level), got {item!r}") from None
            choice(f"schedule[{i}] level", lev, LEVELS)
            if int(count) != count or count < 1:
                raise ConfigError(f"schedule[{i}] count must be a positive integer, got {count!r}")
            modes += [float(LEVELS.index(lev))] * int(count)
        self.schedule = tuple(sched)
        self._modes = np.array(modes)
        self.K_h = vector("K_h", K_h, 2)
        self.D_h = vector("D_h", D_h, 2)
        for name, v in (("K_h", self.K_h), ("D_h", self.D_h)):
            if np.any(v < 0):
                raise ConfigError(f"{name} must be >= 0, got {v.tolist()}")
        self.lead = nonnegative("lead", lead)
        self.tau0 = vector("tau0", tau0, 2)
        p = dict(amplitude=0.0, width=0.2, first=1.0, spacing=2.0, count=2.0) | dict(pulses or {})
        unknown = set(p) - {"amplitude", "width", "first", "spacing", "count"}
        if unknown:
            raise ConfigError(f"unknown pulse keys {sorted(unknown)}; valid: amplitude, width, first, spacing, count")
        self.pulses = {k: finite(f"pulses[{k}]", v) for k, v in p.items()}
        for k in ("width", "first", "spacing", "count"):
            nonnegative(f"pulses[{k}]", self.pulses[k])
        self.brace = (0.0, 0.0, 0.0, 0.0) if brace is None else tuple(float(b) for b in brace)
        if len(self.brace) != 4 or not (self.brace[0] <= self.brace[1]) or min(self.brace[2:]) < 0:
            raise ConfigError(f"brace must be (lo <= hi, stiffness >= 0, damping >= 0), got {brace!r}")

    def __repr__(self):
        return f"ImpedanceHuman(schedule={self.schedule!r}, K_h={self.K_h.tolist()}, D_h={self.D_h.tolist()})"

    def level_of(self, operation: int) -> str:
        """Participation level of a zero-based operation index."""
        return LEVELS[int(self._modes[min(operation, len(self._modes) - 1)])]

    @property
    def kernel(self):
        return _human

    def packed(self):
        task = self.task
        q_rest = task.start_joint()
        d = task.target - task.start
        normal = np.array([-d[1], d[0]]) / np.linalg.norm(d)
        p = self.pulses
        head = np.zeros(O_SCHED)
        for o, v in ((O_KH, self.K_h), (O_DH, self.D_h), (O_TAU0, self.tau0), (O_NSCHED, [len(self._modes)]),
                     (O_LEAD, [self.lead]), (O_REST, q_rest), (O_TABLE_AT, [O_SCHED + len(self._modes)]),
                     (O_PULSE, [p["amplitude"], p["width"], p["first"], p["spacing"], p["count"]]),
                     (O_NORMAL, normal), (O_LINKS, [task.l1, task.l2]), (O_BRACE, self.brace)):
            v = np.asarray(v, float)
            head[o:o + v.size] = v
        return np.concatenate([head, self._modes, task.packed()])


class HumanCohort(Patient):
    """Several :class:`ImpedanceHuman` as one batch (one parameter row per robot).

    Their schedules are padded to a common length with each one's last level.
    """

    def __init__(self, humans):
        self.humans = list(humans)
        if not self.humans:
            raise ConfigError("a cohort needs at least one human")
        n = max(len(h._modes) for h in self.humans)
        for h in self.humans:
            if len(h._modes) < n:
                h._modes = np.r_[h._modes, np.full(n - len(h._modes), h._modes[-1])]

    @property
    def kernel(self):
        return _human

    def packed(self):
        return np.stack([h.packed() for h in self.humans])


def limb_loaded_links(links: Arm2Params, hand_mass: float) -> Arm2Params:
    """The links with a point mass ``hand_mass`` [kg] at the end of link 2 (the limb at the handle)."""
    m = nonnegative("hand_mass", hand_mass)
    m2 = links.m2 + m
    lc2 = (links.m2 * links.lc2 + m * links.l2) / m2
    I2 = links.I2 + links.m2 * (links.lc2 - lc2) ** 2 + m * (links.l2 - lc2) ** 2
    return Arm2Params(m1=links.m1, m2=m2, l1=links.l1, l2=links.l2, lc1=links.lc1, lc2=lc2, I1=links.I1, I2=I2,
                      g=links.g)
