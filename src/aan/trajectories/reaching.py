r"""Point-to-point reaching as a T-periodic joint reference (for Han 2023's reaching task).

One *operation* is a round trip A → B → A: the learning law of Han 2023 (eq. (30))
needs a T-periodic reference. Each leg follows the straight segment at constant
speed with cosine velocity blends of duration ``blend`` at both ends, so velocity
and acceleration are continuous and both vanish at the targets:

.. math::
    v(t) = \frac{v_0}{2}\left(1 - \cos\frac{\pi t}{t_b}\right),\ t < t_b;\qquad
    v_0 = \frac{\|B - A\|}{T_\text{leg} - t_b}.

Han 2023 does not give the targets. The defaults, A = (−0.10, 0.42) m and
B = (0.10, 0.42) m, a 4 s round trip with 0.3 s blends, elbow up, are the
values of an independent simulation of the paper's setup that worked.

Kinematics (this module's planar convention, horizontal plane): q1 from the +x
axis, q2 relative to link 1,
x = l1 cos q1 + l2 cos(q1 + q2), y = l1 sin q1 + l2 sin(q1 + q2).
The joint reference is the closed-form inverse kinematics of the Cartesian path,
with q̇_d = J⁻¹ẋ_d and q̈_d = J⁻¹(ẍ_d − J̇ q̇_d), tabulated on a fine grid and
interpolated (cubic Hermite in the compiled kernel).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .._validate import ConfigError, choice, positive, vector
from ..sim.components import Reference


def planar_fk(q, l1: float, l2: float) -> np.ndarray:
    """End point [x, y] [m] for q (..., 2), planar convention (q1 from +x)."""
    q = np.asarray(q, float)
    a, b = q[..., 0], q[..., 0] + q[..., 1]
    return np.stack([l1 * np.cos(a) + l2 * np.cos(b), l1 * np.sin(a) + l2 * np.sin(b)], axis=-1)


def planar_jacobian(q, l1: float, l2: float) -> np.ndarray:
    """∂[x, y]/∂q, shape (..., 2, 2), planar convention."""
    q = np.asarray(q, float)
    a, b = q[..., 0], q[..., 0] + q[..., 1]
    J = np.empty(q.shape[:-1] + (2, 2))
    J[..., 0, 0] = -l1 * np.sin(a) - l2 * np.sin(b)
    J[..., 0, 1] = -l2 * np.sin(b)
    J[..., 1, 0] = l1 * np.cos(a) + l2 * np.cos(b)
    J[..., 1, 1] = l2 * np.cos(b)
    return J


def planar_ik(p, l1: float, l2: float, elbow: str = "up") -> np.ndarray:
    """Joint angles reaching p (..., 2); ``elbow`` "up" (q2 < 0) or "down" (q2 > 0)."""
    p = np.asarray(p, float)
    x, y = p[..., 0], p[..., 1]
    c2 = (x * x + y * y - l1 * l1 - l2 * l2) / (2 * l1 * l2)
    if np.any(np.abs(c2) > 1.0):
        raise ConfigError(f"a target lies outside the workspace (|c2| > 1): reach is {l1 + l2} m")
    s2 = np.sqrt(1.0 - c2 * c2) * (-1.0 if elbow == "up" else 1.0)
    q2 = np.arctan2(s2, c2)
    q1 = np.arctan2(y, x) - np.arctan2(l2 * s2, l1 + l2 * c2)
    return np.stack([q1, q2], axis=-1)


def _leg_profile(t, T_leg, blend, dist):
    """Arc length, speed and tangential acceleration of one leg at times t in [0, T_leg]."""
    v0 = dist / (T_leg - blend)
    t = np.asarray(t, float)
    s = np.empty_like(t)
    v = np.empty_like(t)
    a = np.empty_like(t)
    up = t < blend
    down = t > T_leg - blend
    mid = ~(up | down)
    w = math.pi / blend
    tu = t[up]
    s[up] = 0.5 * v0 * (tu - np.sin(w * tu) / w)
    v[up] = 0.5 * v0 * (1 - np.cos(w * tu))
    a[up] = 0.5 * v0 * w * np.sin(w * tu)
    s[mid] = 0.5 * v0 * blend + v0 * (t[mid] - blend)
    v[mid] = v0
    a[mid] = 0.0
    td = T_leg - t[down]
    s[down] = dist - 0.5 * v0 * (td - np.sin(w * td) / w)
    v[down] = 0.5 * v0 * (1 - np.cos(w * td))
    a[down] = -0.5 * v0 * w * np.sin(w * td)
    return s, v, a


@nb.njit(cache=True, inline="always")
def hermite_joint(pref, o, t, j):
    """(q_d, q̇_d, q̈_d) of joint ``j`` at time t (periodic) from a table starting at ``pref[o]``
    ([T, h, n, rows of q_d(2), q̇_d(2), q̈_d(2)]): cubic Hermite for positions (with the tabulated
    velocities) and velocities (with the accelerations), linear for accelerations. Returns scalars
    and takes an offset, so callers need neither scratch arrays nor views."""
    T = pref[o]
    h = pref[o + 1]
    n = int(pref[o + 2])
    tt = t - T * math.floor(t / T)
    k = int(tt / h)
    if k >= n - 1:
        k = n - 2
    u = (tt - k * h) / h
    i0 = o + 3 + 6 * k + j
    i1 = i0 + 6
    p0 = pref[i0]
    p1 = pref[i1]
    v0 = pref[i0 + 2]
    v1 = pref[i1 + 2]
    a0 = pref[i0 + 4]
    a1 = pref[i1 + 4]
    u2 = u * u
    u3 = u2 * u
    h00 = 2 * u3 - 3 * u2 + 1
    h10 = u3 - 2 * u2 + u
    h01 = -2 * u3 + 3 * u2
    h11 = u3 - u2
    return (h00 * p0 + h10 * h * v0 + h01 * p1 + h11 * h * v1,
            h00 * v0 + h10 * h * a0 + h01 * v1 + h11 * h * a1,
            (1 - u) * a0 + u * a1)


@nb.njit(cache=True, inline="always")
def _hermite_ref(pref, t, r):
    for j in range(2):
        q, v, a = hermite_joint(pref, 0, t, j)
        r[j] = q
        r[2 + j] = v
        r[4 + j] = a


class RoundTripReaching(Reference):
    """A → B → A at constant speed with cosine blends; one round trip per trial period.

    Parameters
    ----------
    start, target : (2,)
        A and B [m] in the arm's planar frame.
    period : float
        Round-trip duration T [s] (= the trial period).
    blend : float
        Duration of each cosine velocity blend [s], < period / 2.
    l1, l2 : float
        Link lengths [m] (Han 2023 Table I: 0.37, 0.285).
    elbow : {"up", "down"}
        Inverse-kinematics branch.
    table_step : float
        Tabulation step of the joint reference [s].
    """

    def __init__(self, start=(-0.10, 0.42), target=(0.10, 0.42), *, period: float = 4.0, blend: float = 0.3,
                 l1: float = 0.37, l2: float = 0.285, elbow: str = "up", table_step: float = 1e-3):
        self.start = vector("start", start, 2)
        self.target = vector("target", target, 2)
        self.period = positive("period", period)
        self.blend = positive("blend", blend)
        if not self.blend < self.period / 2:
            raise ConfigError(f"blend ({blend}) must be shorter than half the period ({period / 2})")
        self.l1 = positive("l1", l1)
        self.l2 = positive("l2", l2)
        self.elbow = choice("elbow", elbow, ("up", "down"))
        self.table_step = positive("table_step", table_step)
        if np.linalg.norm(self.target - self.start) == 0:
            raise ConfigError("start and target must differ")
        self._table = self._tabulate()
        self._q_start = self.joint([0.0])[0][0]

    def __repr__(self):
        return (f"RoundTripReaching(start={self.start.tolist()}, target={self.target.tolist()}, "
                f"period={self.period}, blend={self.blend}, elbow={self.elbow!r})")

    def cartesian(self, t):
        """Reference position, velocity, acceleration [m, m/s, m/s²], each (len(t), 2)."""
        t = np.mod(np.atleast_1d(np.asarray(t, float)), self.period)
        T_leg = self.period / 2
        d = self.target - self.start
        dist = float(np.linalg.norm(d))
        u = d / dist
        first = t < T_leg
        tl = np.where(first, t, t - T_leg)
        s, v, a = _leg_profile(tl, T_leg, self.blend, dist)
        sign = np.where(first, 1.0, -1.0)[:, None]
        origin = np.where(first[:, None], self.start, self.target)
        return origin + sign * s[:, None] * u, sign * v[:, None] * u, sign * a[:, None] * u

    def tangent(self, t):
        """Unit direction of the current leg (defined at the targets too), (len(t), 2)."""
        t = np.mod(np.atleast_1d(np.asarray(t, float)), self.period)
        d = (self.target - self.start) / np.linalg.norm(self.target - self.start)
        return np.where((t < self.period / 2)[:, None], d, -d)

    def joint(self, t):
        """Exact joint reference (q_d, q̇_d, q̈_d) by inverse kinematics, each (len(t), 2)."""
        p, v, a = self.cartesian(t)
        q = planar_ik(p, self.l1, self.l2, self.elbow)
        J = planar_jacobian(q, self.l1, self.l2)
        qd = np.linalg.solve(J, v[..., None])[..., 0]
        # J̇ q̇ by differentiating J along q̇ (closed form)
        a1, b = q[:, 0], q[:, 0] + q[:, 1]
        w1, wb = qd[:, 0], qd[:, 0] + qd[:, 1]
        Jdot_qd = np.stack([-self.l1 * np.cos(a1) * w1 * w1 - self.l2 * np.cos(b) * wb * wb,
                            -self.l1 * np.sin(a1) * w1 * w1 - self.l2 * np.sin(b) * wb * wb], axis=-1)
        qdd = np.linalg.solve(J, (a - Jdot_qd)[..., None])[..., 0]
        return q, qd, qdd

    def start_joint(self) -> np.ndarray:
        """q_d(0) [rad], (2,): the joint posture at A (``joint([0.0])``, computed once)."""
        return self._q_start.copy()

    def _tabulate(self):
        n = int(round(self.period / self.table_step)) + 1
        t = np.linspace(0.0, self.period, n)
        q, qd, qdd = self.joint(t)
        rows = np.concatenate([q, qd, qdd], axis=1)
        return np.concatenate([[self.period, self.period / (n - 1), n], rows.ravel()])

    @property
    def kernel(self):
        return _hermite_ref

    def packed(self):
        return self._table.copy()
