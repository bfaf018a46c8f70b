"""Test support: a zero-torque controller following the kernel ABI of aan.sim.kernel, and a compiled
loop over :func:`aan.musculo.muscle_torque` (the kernel path the simulations use)."""

from __future__ import annotations

import numba as nb
import numpy as np

from aan.musculo.model import muscle_torque
from aan.robots import Arm2Params
from aan.sim import Adapter, Controller


# ---------------------------------------------------------------------------
# A zero-torque controller, following the kernel ABI of aan.sim.kernel
# ---------------------------------------------------------------------------
@nb.njit(cache=False)
def _zero_law(pc, pst, t, trial, x, oz, r, tau_meas, prof_prev, d, u, sig, prof_out, w):
    u[0] = 0.0
    u[1] = 0.0


@nb.njit(cache=False)
def _zero_zdot(pc, pst, x, oz, u, d, dx, w):
    pass


class _ZeroAdapter(Adapter):
    def __init__(self, batch):
        self.batch = batch

    def before_trial(self, i, history):
        return np.zeros((self.batch, 1)), {}


class ZeroController(Controller):
    """τ_c ≡ 0: the arm moves freely under gravity and the patient's torque."""

    signal_names = ()

    def __init__(self, model: Arm2Params | None = None):
        self.model = model  # None: the robot's own parameters

    @property
    def kernels(self):
        return _zero_law, _zero_zdot

    def adapter(self, batch):
        return _ZeroAdapter(batch)




# ---------------------------------------------------------------------------
# A periodic sinusoidal joint reference (closed-form derivatives)
# ---------------------------------------------------------------------------
@nb.njit(cache=False)
def _sinusoid(pref, t, r):
    w = pref[0]
    for j in range(2):
        a = pref[1 + j]
        c = pref[3 + j]
        ph = pref[5 + j]
        s = np.sin(w * t + ph)
        co = np.cos(w * t + ph)
        r[j] = c + a * s
        r[2 + j] = a * w * co
        r[4 + j] = -a * w * w * s


class Sinusoid:
    """q_d,j(t) = offset_j + amp_j sin(2π t / period + phase_j) [rad]."""

    def __init__(self, period=4.0, amp=(0.3, 0.4), offset=(0.2, 0.5), phase=(0.0, 1.0)):
        self.period = float(period)
        self.amp = np.asarray(amp, float)
        self.offset = np.asarray(offset, float)
        self.phase = np.asarray(phase, float)

    @property
    def kernel(self):
        return _sinusoid

    def packed(self):
        return np.r_[2 * np.pi / self.period, self.amp, self.offset, self.phase]

    def joint(self, t):
        t = np.asarray(t, float)[:, None]
        w = 2 * np.pi / self.period
        s = np.sin(w * t + self.phase)
        c = np.cos(w * t + self.phase)
        return self.offset + self.amp * s, self.amp * w * c, -self.amp * w * w * s


# ---------------------------------------------------------------------------
# The compiled muscle-torque kernel over a trajectory (against the numpy path)
# ---------------------------------------------------------------------------
@nb.njit(cache=False)
def kernel_muscle_torques(pg, pm, q, qd, a, alpha):
    """τ (T, 2) from :func:`muscle_torque` sample by sample (packed geometry pg, packed muscles pm)."""
    M = a.shape[1]
    out = np.empty((q.shape[0], 2))
    tau = np.empty(2)
    l_ = np.empty(M)
    r_ = np.empty(2 * M)
    for k in range(q.shape[0]):
        muscle_torque(pg, pm, q[k, 0], q[k, 1], qd[k, 0], qd[k, 1], a[k], alpha, tau, l_, r_)
        out[k, 0] = tau[0]
        out[k, 1] = tau[1]
    return out


def held_direction(v):
    """Unit vectors of the rows of ``v`` (N, 2), the last one held where |v| vanishes and zeros before the
    first motion: the direction onto which Han 2023 eqs. (24)–(25) project the handle force (the oracle of
    the Han metric tests, typed independently of the controller's kernel)."""
    direction = np.zeros_like(v)
    last = np.zeros(2)
    for k, vk in enumerate(v):
        n = np.linalg.norm(vk)
        if n > 1e-9:
            last = vk / n
        direction[k] = last
    return direction
