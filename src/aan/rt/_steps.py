"""The real-time steps' source, compiled per combination of kernels by :func:`aan.rt.kernels.build_steps`.

Not imported as a module (like :mod:`aan.sim._loop`): its text is the body of a generated module whose header
binds the component kernels and the constants below. The three functions split one step of the simulator's
``control="zoh"`` loop at the boundary between a controller and a device, with the same kernels and the same
arithmetic, so a lockstep run reproduces ``simulate(control="zoh")``:

* ``control_law`` (controller side): the model's dynamics at the sensed state, the task's reference, the
  kinematics a law needs, and the law itself (the raw command, before the supervisor);
* ``observer_update`` (controller side): forward Euler of the controller's own states over one control
  period with the command that left the supervisor (the engine's device-style update under ``zoh``);
* ``device_advance`` (device side): ``n_sub`` RK4 steps of the plant and the patient with the command held,
  then the patient's torque at the new grid point (what the interaction-torque sensor reads).

Free names: kernels ``dynamics``, ``plant_deriv``, ``patient_torque``, ``reference``, ``ctrl_law``,
``ctrl_zdot``, ``kinematics``, ``dynamics_kin``; constants ``nxp``, ``n_dof``, ``nz``, ``nu``, ``has_kin``, ``has_dk``,
``has_z``, ``n_ref``,
``n_th``, ``n_kk`` (4·nxp); ``CACHE``.
"""
# flake8: noqa  (free names are bound by the builder)

import math

import numba as nb

from aan.sim._stack import stack_array
from aan.sim.layout import D_F1, D_F2, D_KIN, D_KIN_REF, N_DYN
from aan.sim.safety import inside_workspace


@nb.njit(cache=CACHE, error_model="numpy")
def control_law(xc, t, trial, pm, pref, pc, pst, tau_meas, pprev, dm, r, u, cs, pout, w):
    """u (raw), the law's signals cs and its profile sample pout at one control instant.

    xc = [sensed plant state (nxp) | controller states (nz)]; dm (N_DYN) receives the model's dynamics at xc
    (kept for ``observer_update``); its friction fields must be zeroed once by the caller.
    """
    if has_dk:
        # the robot's fused kernel: dynamics and the kinematics at the state from one set of trig (as the loop)
        dynamics_kin(pm, xc, dm)
    else:
        dynamics(pm, xc, dm)
    reference(pref, t, r)
    if has_kin:
        if not has_dk:
            kinematics(pm, xc[0], xc[1], dm, D_KIN)
        kinematics(pm, r[0], r[1], dm, D_KIN_REF)
    ctrl_law(pc, pst, t, trial, xc, nxp, r, tau_meas, pprev, dm, u, cs, pout, w)


@nb.njit(cache=CACHE, error_model="numpy")
def observer_update(xc, pc, pst, u, dm, zd, w, hc):
    """x_c[nxp:] += hc · ż with the command u that left the supervisor and dm from ``control_law``."""
    if has_z:
        ctrl_zdot(pc, pst, xc, nxp, u, dm, zd, w)
        for j in range(nz):
            xc[nxp + j] += hc * zd[nxp + j]


@nb.njit(cache=CACHE, error_model="numpy")
def device_advance(x, u, k0, n_sub, dt, trial, pp, ph, pref, pw, th):
    """Advance the plant state x (nxp) by ``n_sub`` RK4 steps of dt from grid step k0 (t = k·dt) with u held.

    Writes the patient's output at the new grid point into th (n_th). Returns 0 (ok), 1 (the state became
    non-finite: x keeps the last finite state) or 2 (left the workspace pw).
    """
    xs = stack_array(nxp)
    x_prev = stack_array(nxp)
    kk = stack_array(n_kk)
    dx = stack_array(nxp)
    r = stack_array(n_ref)
    dp = stack_array(N_DYN)
    for j in range(nxp):
        dx[j] = 0.0
    dp[D_F1] = 0.0
    dp[D_F2] = 0.0
    for i in range(n_sub):
        k = k0 + i
        t = k * dt
        for st in range(4):
            if st == 0:
                for j in range(nxp):
                    xs[j] = x[j]
                ts = t
            else:
                h = dt if st == 3 else 0.5 * dt
                o = (st - 1) * nxp
                for j in range(nxp):
                    xs[j] = x[j] + h * kk[o + j]
                ts = t + h
            dynamics(pp, xs, dp)
            reference(pref, ts, r)
            patient_torque(ph, ts, trial, xs, r, th)
            plant_deriv(pp, xs, u, th, dp, dx)
            o = st * nxp
            for j in range(nxp):
                kk[o + j] = dx[j]
        finite = True
        for j in range(nxp):
            x_prev[j] = x[j]
            x[j] = x[j] + dt / 6.0 * (kk[j] + 2.0 * kk[nxp + j] + 2.0 * kk[2 * nxp + j] + kk[3 * nxp + j])
            if not math.isfinite(x[j]):
                finite = False
        if not finite:
            for j in range(nxp):
                x[j] = x_prev[j]
            return 1
        if not inside_workspace(pw, x, n_dof):
            return 2
    t = (k0 + n_sub) * dt
    reference(pref, t, r)
    patient_torque(ph, t, trial, x, r, th)
    return 0


@nb.njit(cache=CACHE, error_model="numpy")
def patient_at(x, k, dt, trial, ph, pref, th):
    """The patient's output at grid step k for the plant state x (the first sample of a trial)."""
    r = stack_array(n_ref)
    t = k * dt
    reference(pref, t, r)
    patient_torque(ph, t, trial, x, r, th)
