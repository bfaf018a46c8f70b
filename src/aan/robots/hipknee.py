r"""Hip–knee rehabilitation robot with the subject's leg strapped to it (Xu et al. 2023, §4–5).

The robot of Xu et al. 2023 (a lower-extremity robot with magnetorheological
(MR) actuators, Xu et al. 2019) drives hip and knee flexion/extension in the
sagittal plane. Its dynamics are eq. (14):

.. math::  M(q)\ddot q + C(q,\dot q)\dot q + G(q) + f(\dot q) + \tau_{dis} = \tau_{act} + \tau_h

The subject's thigh and shank are strapped to the robot's links, so the plant's
M, C and G are those of the robot links plus the leg segments (each combined
link is a rigid body with the summed mass, the combined centre of mass and the
parallel-axis inertia). τ_h is then the torque of the subject's muscles at hip
and knee; the passive leg is part of the plant.

Angles (the library's lower-limb convention, also MyoLeg's):

* q1 = hip flexion, the thigh's angle from the downward vertical, forward positive;
* q2 = knee flexion, positive when the shank folds back behind the thigh, so the
  shank's absolute angle is q1 − q2.

The dynamics reuse the 2-link kernel :func:`aan.robots.arm2.mcg` through the
change of coordinates q' = T q, T = diag(1, −1) (q'2 is the arm's relative angle):
M = T M' T, C = T C' T, G = T G'.

Unstated by the paper, chosen here and documented in ``docs/reproduction.md``:

* leg segments from Winter (2009), *Biomechanics and Motor Control of Human
  Movement*, 4th ed., Table 4.1 — thigh 0.100 M, length 0.245 H, centre of
  mass 0.433 from the hip, radius of gyration 0.323 of the length; leg + foot
  0.061 M, length 0.246 H, centre of mass 0.606 from the knee, radius of gyration 0.416;
* robot links: thigh 4 kg and shank 3 kg uniform rods as long as the subject's
  segments (the robot is adjusted to the subject);
* MR-actuator friction f(q̇) = b q̇ + f_c tanh(q̇ / v_s): viscous b = 0.5 N m s/rad,
  Coulomb f_c = 1.0 N m, smoothing speed v_s = 0.01 rad/s, per joint.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba as nb
import numpy as np

from .._validate import ConfigError, nonnegative, pair, positive
from ..sim.components import Robot
from ..sim.layout import (D_C11, D_C12, D_C21, D_C22, D_F1, D_F2, D_G1, D_G2, D_M11, D_M12, D_M22, K_J12,
                          K_J22, N_DYN_ROBOT)
from ..sim.safety import WorkspaceLimits
from .arm2 import N_PARAMS, Arm2Params, mcg, planar_kinematics

# packed layout: arm2 packed (N_PARAMS) | b1 b2 | fc1 fc2 | v_s
P_B = N_PARAMS
P_FC = N_PARAMS + 2
P_VS = N_PARAMS + 4
N_PACKED = N_PARAMS + 5
#: entries of the dynamics cache this robot fills: M, C, G and the friction torque f(q̇)
N_DYN = N_DYN_ROBOT
NX = 4

# Winter (2009) Table 4.1 segment fractions: mass / M, length / H, COM from proximal / length,
# radius of gyration about the COM / length.
WINTER_THIGH = {"mass": 0.100, "length": 0.245, "com": 0.433, "gyration": 0.323}
WINTER_LEG_FOOT = {"mass": 0.061, "length": 0.246, "com": 0.606, "gyration": 0.416}


@dataclass(frozen=True)
class Segment:
    """A rigid link: mass [kg], length [m], centre of mass from the proximal joint [m], inertia about it [kg m²]."""

    mass: float
    length: float
    com: float
    inertia: float

    def __post_init__(self):
        positive("mass", self.mass)
        positive("length", self.length)
        nonnegative("com", self.com)
        nonnegative("inertia", self.inertia)

    @classmethod
    def rod(cls, mass: float, length: float) -> "Segment":
        """A uniform rod pivoting at one end."""
        return cls(mass, length, 0.5 * length, mass * length**2 / 12.0)

    @classmethod
    def winter(cls, fractions: dict, body_mass: float, height: float) -> "Segment":
        """A segment from Winter's anthropometric fractions for a subject of ``body_mass`` [kg], ``height`` [m]."""
        positive("body_mass", body_mass)
        positive("height", height)
        m = fractions["mass"] * body_mass
        L = fractions["length"] * height
        return cls(m, L, fractions["com"] * L, m * (fractions["gyration"] * L) ** 2)


def combine(a: Segment, b: Segment) -> Segment:
    """Two rigid bodies on the same pivot and link length (robot link + strapped leg segment)."""
    m = a.mass + b.mass
    c = (a.mass * a.com + b.mass * b.com) / m
    inertia = a.inertia + a.mass * (a.com - c) ** 2 + b.inertia + b.mass * (b.com - c) ** 2
    return Segment(m, max(a.length, b.length), c, inertia)


@dataclass(frozen=True)
class LegParams:
    """The subject's leg: Winter (2009) segments for body mass and height."""

    body_mass: float = field(default=70.0, metadata={"unit": "kg", "source": "choice (an adult)"})
    height: float = field(default=1.75, metadata={"unit": "m", "source": "choice (an adult)"})

    def __post_init__(self):
        positive("body_mass", self.body_mass)
        positive("height", self.height)

    @property
    def thigh(self) -> Segment:
        return Segment.winter(WINTER_THIGH, self.body_mass, self.height)

    @property
    def shank(self) -> Segment:
        """Leg + foot as one segment (the foot held by the robot's footplate)."""
        return Segment.winter(WINTER_LEG_FOOT, self.body_mass, self.height)


@dataclass(frozen=True)
class FrictionParams:
    """MR-actuator friction f(q̇) = b q̇ + f_c tanh(q̇ / v_s), per joint (values unstated in the paper)."""

    viscous: tuple = field(default=(0.5, 0.5), metadata={"unit": "N m s/rad", "source": "choice"})
    coulomb: tuple = field(default=(1.0, 1.0), metadata={"unit": "N m", "source": "choice"})
    smoothing: float = field(default=0.01, metadata={"unit": "rad/s", "source": "choice"})

    def __post_init__(self):
        for name in ("viscous", "coulomb"):
            object.__setattr__(self, name, pair(f"friction {name}", getattr(self, name), nonnegative))
        positive("friction smoothing", self.smoothing)

    def scaled(self, factor: float) -> "FrictionParams":
        return FrictionParams(tuple(factor * v for v in self.viscous), tuple(factor * v for v in self.coulomb),
                              self.smoothing)


@nb.njit(cache=True, inline="always")
def hipknee_dynamics(p, x, d):
    """M, C, G in hip/knee-flexion coordinates and the friction torque f(q̇) (aan.sim.layout.DYN)."""
    mcg(p, x[0], -x[1], x[2], -x[3], d)
    d[D_M12] = -d[D_M12]
    d[D_C12] = -d[D_C12]
    d[D_C21] = -d[D_C21]
    d[D_G2] = -d[D_G2]
    vs = p[P_VS]
    d[D_F1] = p[P_B] * x[2] + p[P_FC] * math.tanh(x[2] / vs)
    d[D_F2] = p[P_B + 1] * x[3] + p[P_FC + 1] * math.tanh(x[3] / vs)


@nb.njit(cache=True)
def _inverse_dynamics(p, q, qd, qdd, friction, out):
    """out[k] = M q̈ + C q̇ + G (+ f) at sample k (:meth:`HipKneeRobot.inverse_dynamics`)."""
    x = np.empty(4)
    d = np.empty(N_DYN)
    for k in range(q.shape[0]):
        x[0] = q[k, 0]
        x[1] = q[k, 1]
        x[2] = qd[k, 0]
        x[3] = qd[k, 1]
        hipknee_dynamics(p, x, d)
        out[k, 0] = d[D_M11] * qdd[k, 0] + d[D_M12] * qdd[k, 1] + d[D_C11] * qd[k, 0] + d[D_C12] * qd[k, 1] + d[D_G1]
        out[k, 1] = d[D_M12] * qdd[k, 0] + d[D_M22] * qdd[k, 1] + d[D_C21] * qd[k, 0] + d[D_C22] * qd[k, 1] + d[D_G2]
        if friction:
            out[k, 0] += d[D_F1]
            out[k, 1] += d[D_F2]


@nb.njit(cache=True, inline="always")
def hipknee_kinematics(p, q1, q2, out, o):
    """Ankle position [m] (x forward, y up, hip at the origin) and Jacobian in hip/knee-flexion
    coordinates (knee flexion q2 turns the shank back: the arm's angle is −q2), layout KIN."""
    planar_kinematics(p, q1, -q2, out, o)
    out[o + K_J12] = -out[o + K_J12]
    out[o + K_J22] = -out[o + K_J22]


@nb.njit(cache=True, inline="always")
def hipknee_deriv(p, x, u, tau_h, d, dx):
    """ẋ of eq. (14) (τ_dis = 0): M q̈ = τ_act + τ_h − C q̇ − G − f(q̇)."""
    r1 = u[0] + tau_h[0] - d[D_C11] * x[2] - d[D_C12] * x[3] - d[D_G1] - d[D_F1]
    r2 = u[1] + tau_h[1] - d[D_C21] * x[2] - d[D_C22] * x[3] - d[D_G2] - d[D_F2]
    det = d[D_M11] * d[D_M22] - d[D_M12] * d[D_M12]
    dx[0] = x[2]
    dx[1] = x[3]
    dx[2] = (d[D_M22] * r1 - d[D_M12] * r2) / det
    dx[3] = (d[D_M11] * r2 - d[D_M12] * r1) / det


class HipKneeRobot(Robot):
    """The hip–knee robot with the subject's leg strapped to it (plant of Xu 2023).

    Parameters
    ----------
    leg : LegParams
        The subject (Winter segments); ``None`` for the robot alone.
    robot_thigh, robot_shank : Segment
        The robot's links (default uniform rods of 4 kg and 3 kg, as long as the leg's segments).
    friction : FrictionParams
    g : float
        Gravity [m/s²] (sagittal plane).
    """

    n_dof = 2
    nx = NX
    state_names = ("q1", "q2", "qd1", "qd2")
    offers = frozenset({"dynamics", "friction", "kinematics"})
    n_model_params = N_PACKED
    sensor_limits_default = (50.0, 200.0)
    #: the leg's range of motion (hip −20…120°, knee 0…140°; Roaas & Andersson 1982, Soucie et al. 2011)
    #: widened by about 30° each way, and 4π rad/s (720 °/s, several times the knee's peak in gait):
    #: far past what the strapped leg can do. The reproductions stay within hip −0.24…0.92 rad,
    #: knee 0.04…1.24 rad and 1.6 rad/s; the paper-literal pointwise μ reaches hip 3.6 rad, 15 rad/s.
    workspace_limits = WorkspaceLimits((-math.pi / 3, -math.pi / 6), (5 * math.pi / 6, 5 * math.pi / 6),
                                       (4 * math.pi, 4 * math.pi),
                                       source="leg range of motion + ~30°; 720 °/s")

    def __init__(self, leg: LegParams | None = LegParams(), *, robot_thigh: Segment | None = None,
                 robot_shank: Segment | None = None, friction: FrictionParams | None = None, g: float = 9.81):
        self.leg = leg
        ref = leg if leg is not None else LegParams()
        self.robot_thigh = robot_thigh if robot_thigh is not None else Segment.rod(4.0, ref.thigh.length)
        self.robot_shank = robot_shank if robot_shank is not None else Segment.rod(3.0, ref.shank.length)
        self.friction = friction if friction is not None else FrictionParams()
        self.g = nonnegative("g", g)

    def __repr__(self):
        return f"HipKneeRobot(leg={self.leg!r}, friction={self.friction!r})"

    @classmethod
    def leg_alone(cls, leg: "LegParams", g: float = 9.81) -> "HipKneeRobot":
        """The subject's leg without the robot and without friction (its own inverse dynamics)."""
        r = cls(leg, friction=FrictionParams((0.0, 0.0), (0.0, 0.0)), g=g)
        object.__setattr__(r, "_leg_only", True)
        return r

    def links(self) -> tuple[Segment, Segment]:
        """The combined (robot + leg) thigh and shank (the leg's alone for :meth:`leg_alone`)."""
        if getattr(self, "_leg_only", False):
            return self.leg.thigh, self.leg.shank
        if self.leg is None:
            return self.robot_thigh, self.robot_shank
        return combine(self.robot_thigh, self.leg.thigh), combine(self.robot_shank, self.leg.shank)

    def arm_params(self) -> Arm2Params:
        a, b = self.links()
        return Arm2Params(m1=a.mass, m2=b.mass, l1=a.length, l2=b.length, lc1=a.com, lc2=b.com,
                          I1=a.inertia, I2=b.inertia, g=self.g)

    def packed(self) -> np.ndarray:
        f = self.friction
        return np.concatenate([self.arm_params().packed(), f.viscous, f.coulomb, [f.smoothing]])

    @property
    def kernel(self):
        return hipknee_deriv

    @property
    def dynamics_kernel(self):
        return hipknee_dynamics

    @property
    def kinematics_kernel(self):
        """:func:`hipknee_kinematics` (the ankle, as :meth:`forward_kinematics`'s second point)."""
        return hipknee_kinematics

    def jacobian(self, q) -> np.ndarray:
        """∂(ankle)/∂q in hip/knee-flexion coordinates, (..., 2, 2)."""
        q = np.asarray(q, float)
        a, b = self.links()
        th, sh = q[..., 0], q[..., 0] - q[..., 1]
        J = np.empty(q.shape[:-1] + (2, 2))
        J[..., 0, 0] = a.length * np.cos(th) + b.length * np.cos(sh)
        J[..., 0, 1] = -b.length * np.cos(sh)
        J[..., 1, 0] = a.length * np.sin(th) + b.length * np.sin(sh)
        J[..., 1, 1] = -b.length * np.sin(sh)
        return J

    # -- numpy-level helpers --------------------------------------------------
    def dynamics(self, q, qd):
        """M (2,2), C (2,2), G (2,) and friction f (2,) at (q, q̇) in hip/knee-flexion coordinates."""
        d = np.empty(N_DYN)
        hipknee_dynamics(self.packed(), np.r_[np.asarray(q, float), np.asarray(qd, float)], d)
        M = np.array([[d[D_M11], d[D_M12]], [d[D_M12], d[D_M22]]])
        C = np.array([[d[D_C11], d[D_C12]], [d[D_C21], d[D_C22]]])
        return M, C, d[D_G1:D_G2 + 1].copy(), d[D_F1:D_F2 + 1].copy()

    def inverse_dynamics(self, q, qd, qdd, *, friction: bool = True) -> np.ndarray:
        """τ = M q̈ + C q̇ + G (+ f) along a trajectory; arrays (T, 2) → (T, 2) [N m].

        One compiled pass over the samples (:func:`_inverse_dynamics`, the loop's own dynamics kernel): a
        5000-sample gait cycle takes ~0.3 ms (a Python loop over it took ~70 ms, once per trial in Xu's
        adapter)."""
        q, qd, qdd = (np.ascontiguousarray(np.atleast_2d(np.asarray(a, float))) for a in (q, qd, qdd))
        if not (q.shape == qd.shape == qdd.shape) or q.shape[-1] != 2:
            raise ConfigError(f"q, q̇, q̈ must share one shape (T, 2); got {q.shape}, {qd.shape}, {qdd.shape}")
        out = np.empty_like(q)
        _inverse_dynamics(self.packed(), q, qd, qdd, bool(friction), out)
        return out

    def forward_kinematics(self, q) -> np.ndarray:
        """Knee and ankle positions [x forward, y up] [m], shape (..., 2, 2), hip at the origin."""
        q = np.asarray(q, float)
        a, b = self.links()
        th, sh = q[..., 0], q[..., 0] - q[..., 1]
        knee = np.stack([a.length * np.sin(th), -a.length * np.cos(th)], axis=-1)
        ankle = knee + np.stack([b.length * np.sin(sh), -b.length * np.cos(sh)], axis=-1)
        return np.stack([knee, ankle], axis=-2)

    def energy(self, x) -> float:
        """Kinetic + potential energy [J] of x = [q, q̇] (potential zero hanging straight down)."""
        x = np.asarray(x, float)
        M, _, _, _ = self.dynamics(x[:2], x[2:])
        a, b = self.links()
        th, sh = x[0], x[0] - x[1]
        pot = (a.mass * a.com + b.mass * a.length) * self.g * (1 - np.cos(th)) + b.mass * b.com * self.g * (1 - np.cos(sh))
        return 0.5 * x[2:] @ M @ x[2:] + pot
