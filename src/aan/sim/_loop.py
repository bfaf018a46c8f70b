"""The trial loop's source, compiled per combination of kernels by :func:`aan.sim.kernel.build_trial_kernel`.

Not imported as a module: its text is the body of a generated module (one per kernel combination, cached on
disk by numba, see :mod:`aan.sim.kernel`) or is executed in a namespace that binds the names below. Every
free name is a compile-time constant or a component kernel given by the builder:

* kernels: ``dynamics``, ``plant_deriv``, ``patient_torque``, ``reference``, ``ctrl_law``, ``ctrl_zdot``,
  ``kinematics``, ``plant_signals``, ``dynamics_kin``;
* sizes and switches: ``nx``, ``nxp``, ``n_dof``, ``nz``, ``nu``, ``ncs``, ``nprof``, ``nps``, ``nhs``, ``zoh``,
  ``task``, ``has_kin``, ``has_dk``,
  ``n_w``, ``o_th``, ``o_u``, ``o_cs``, ``o_ps``, ``o_hs``, ``o_ts``, ``ns``, ``has_ps``,
  ``n_th``, ``n_psig``, ``has_prof``, ``has_z``, ``n_ref``, ``n_cs``, ``n_pf``, ``n_kk``, ``n_acc``;
* ``CACHE`` (numba's on-disk cache for a generated module), ``PARALLEL`` (``prange`` over the batch) and
  ``FASTMATH`` (a tuple of LLVM fast-math flags, empty for the strict build).
"""
# flake8: noqa  (free names are bound by the builder)

import math

import numba as nb

from aan.sim._pipeline import SimplifyCompiler
from aan.sim._stack import stack_array
from aan.sim.layout import D_F1, D_F2, D_G1, D_G2, D_KIN, D_KIN_REF, N_DYN, N_KIN
from aan.sim.safety import (C_SENSOR_HOLD, C_STOPPED, hold_command, inside_workspace, limit_command, sensors_ok,
                            stop_command, stop_on_fault)
from aan.sim.kernel import STATUS_DIVERGED, STATUS_OK, STATUS_OUT_OF_WORKSPACE, fill

_FM = set(FASTMATH) if FASTMATH else False
# the serial build copy-propagates the inlined kernels' IR first, as the parallel build's parfor pass does
_PIPE = {} if PARALLEL else {"pipeline_class": SimplifyCompiler}

@nb.njit(cache=CACHE, inline="always", fastmath=_FM)
def evaluate(t, trial, xs, pprev, pp, pm, shared, ph, pref, pc, pst, ps, u_last, budget, do_ctrl, new_t,
             dx, u, cs, pout, w, dp, dm, r, th, counters, rtab, ktab, k, slot):
    """One right-hand-side evaluation: patient, (controller + safety), plant, observer.

    All scratch arrays are stack arrays (no reference count), and no views of
    heap arrays are made here: in numba each such temporary costs an atomic
    reference-count pair per use, which once dominated the step. When the
    controller's model is the plant (``shared``), ``dp`` serves both.
    ``new_t`` is False at RK4 stage 2, whose time is stage 1's: the reference r and its kinematics
    (d[D_KIN_REF:], written by nothing else) are still stage 1's and are not evaluated again.
    Where the law runs and the robot has a fused kernel (``has_dk``), it gives the dynamics and the
    kinematics at the state from one set of trig.
    With tables (``rtab``/``ktab`` of more than one row, filled by :mod:`aan.sim._tabulate`), r and the kinematics at r are
    read from row ``k`` and time ``slot`` (0: t_k, 1: t_k + dt/2, 2: t_k + dt) instead of evaluated.
    """
    if has_dk:
        # (a compile-time constant: a robot without the fused kernel compiles only the branch below)
        if do_ctrl and shared:
            dynamics_kin(pp, xs, dp)
        else:
            dynamics(pp, xs, dp)
        if not shared:
            if do_ctrl:
                dynamics_kin(pm, xs, dm)
            else:
                dynamics(pm, xs, dm)
    else:
        dynamics(pp, xs, dp)
        if not shared:
            dynamics(pm, xs, dm)
    if new_t:
        if rtab.shape[0] > 1:
            for j in range(n_ref):
                r[j] = rtab[k, slot, j]
        else:
            reference(pref, t, r)
    if has_kin and do_ctrl:
        if shared:
            if not has_dk:
                kinematics(pp, xs[0], xs[1], dp, D_KIN)
            if new_t:
                if ktab.shape[0] > 1:
                    for j in range(N_KIN):
                        dp[D_KIN_REF + j] = ktab[k, slot, j]
                else:
                    kinematics(pp, r[0], r[1], dp, D_KIN_REF)
        else:
            if not has_dk:
                kinematics(pm, xs[0], xs[1], dm, D_KIN)
            if new_t:
                if ktab.shape[0] > 1:
                    for j in range(N_KIN):
                        dm[D_KIN_REF + j] = ktab[k, slot, j]
                else:
                    kinematics(pm, r[0], r[1], dm, D_KIN_REF)
    patient_torque(ph, t, trial, xs, r, th)
    if do_ctrl:
        if counters[C_STOPPED] == 0:
            if sensors_ok(ps, nu, xs, n_dof, th):
                ctrl_law(pc, pst, t, trial, xs, nxp, r, th, pprev, dp if shared else dm, u, cs, pout, w)
                limit_command(ps, nu, u, u_last, budget, counters)
            else:
                counters[C_SENSOR_HOLD] += 1
                if stop_on_fault(ps, nu):
                    counters[C_STOPPED] = 1
                else:
                    hold_command(ps, nu, u_last, u)
                    limit_command(ps, nu, u, u_last, budget, counters)
        if counters[C_STOPPED] > 0:
            # latched protective stop (on_fault="stop"): the stop reaction, never the last command
            stop_command(ps, nu, xs, n_dof, u)
    plant_deriv(pp, xs, u, th, dp, dx)
    if has_z and not zoh:
        ctrl_zdot(pc, pst, xs, nxp, u, dp if shared else dm, dx, w)

@nb.njit(cache=CACHE, inline="always", fastmath=_FM)
def accumulate(k, rec_every, b, sig, acc, rec, do_rec):
    """Running sums (acc[:ns]) and sums of squares (acc[ns:]) on the stack; traces to ``rec``."""
    for j in range(ns):
        v = sig[j]
        acc[j] += v
        acc[ns + j] += v * v
    if do_rec and k % rec_every == 0:
        i = k // rec_every
        for j in range(ns):
            rec[b, i, j] = sig[j]

@nb.njit(parallel=PARALLEL, cache=CACHE, fastmath=_FM, error_model="numpy", **_PIPE)
def run_trial(x0, pp, pm, shared, ph, pref, pc, pst, ps, pw, prev, prev_step, cur, trial, dt, n_steps, ctrl_every,
              rec_every, rec, sums, sumsq, final, counters, status, n_samples, x_end, rtab, ktab):
    B = x0.shape[0]
    do_rec = rec_every > 0
    # row strides: 1 for one row per robot, 0 for a single row shared by the batch
    s_pp = 1 if pp.shape[0] > 1 else 0
    s_pm = 1 if pm.shape[0] > 1 else 0
    s_sh = 1 if shared.shape[0] > 1 else 0
    s_ph = 1 if ph.shape[0] > 1 else 0
    s_pref = 1 if pref.shape[0] > 1 else 0
    s_ps = 1 if ps.shape[0] > 1 else 0
    for b in nb.prange(B):
        # scratch on the stack (see _stack.py); re-initialised for every robot
        x = stack_array(nx)
        xs = stack_array(nx)
        x_prev = stack_array(nx)
        kk = stack_array(n_kk)
        dx = stack_array(nx)
        zd = stack_array(nx)
        r = stack_array(n_ref)
        th = stack_array(n_th)
        u = stack_array(nu)
        u_last = stack_array(nu)
        sig = stack_array(ns)
        acc = stack_array(n_acc)
        cs = stack_array(n_cs)
        pout = stack_array(n_pf)
        pprev = stack_array(n_pf)
        w = stack_array(n_w)
        dp = stack_array(N_DYN)
        dm = stack_array(N_DYN)
        psig = stack_array(n_psig)
        for j in range(nx):
            x[j] = x0[b, j]
        for a in (dx, zd, kk, u, u_last, sig, acc, cs, pout, pprev, w):
            fill(a, 0.0)
        # the friction fields read 0 on a robot that does not fill them; zeroed by constant index, not by a
        # loop, so that LLVM keeps the dynamics cache in registers (a loop over it costs ~10 % of a step);
        # the kinematics fields are written by the engine before any law that needs them reads them
        dp[D_F1] = 0.0
        dp[D_F2] = 0.0
        dm[D_F1] = 0.0
        dm[D_F2] = 0.0
        # parameter arrays have one row per robot, or a single row shared by the batch
        pmb = pm[b * s_pm]
        shb = shared[b * s_sh]
        cnt = counters[b]
        ppb = pp[b * s_pp]
        phb = ph[b * s_ph]
        prefb = pref[b * s_pref]
        pcb = pc[b]
        psb = ps[b * s_ps]
        fk = float(trial)
        n_done = 0
        peak = 0.0
        for k in range(n_steps + 1):
            t = k * dt
            # RK4 stages in one loop, so the (inlined) evaluation is compiled once.
            # Stage 0 is at the grid point k: it is logged and writes the profile.
            for st in range(4):
                if st == 0:
                    for j in range(nx):
                        xs[j] = x[j]
                    if has_prof:
                        for j in range(nprof):
                            pprev[j] = prev[b, k * prev_step, j]
                    do_ctrl = ((k % ctrl_every) == 0) if zoh else True
                    ts = t
                    budget = ctrl_every * dt
                else:
                    h = dt if st == 3 else 0.5 * dt
                    o = (st - 1) * nx
                    for j in range(nx):
                        xs[j] = x[j] + h * kk[o + j]
                    if has_prof and not zoh and st != 2:
                        for j in range(nprof):
                            pprev[j] = (0.5 * (prev[b, k * prev_step, j] + prev[b, (k + 1) * prev_step, j])
                                        if st == 1 else prev[b, (k + 1) * prev_step, j])
                    do_ctrl = not zoh
                    ts = t + h
                    budget = h
                evaluate(ts, fk, xs, pprev, ppb, pmb, shb, phb, prefb, pcb, pst, psb, u_last, budget,
                         do_ctrl, st != 2, dx, u, cs, pout, w, dp, dm, r, th, cnt, rtab, ktab, k,
                         0 if st == 0 else (1 if st < 3 else 2))
                o = st * nx
                for j in range(nx):
                    kk[o + j] = dx[j]
                if st == 0:
                    if do_ctrl:
                        for j in range(nu):
                            u_last[j] = u[j]
                    if has_prof:
                        for j in range(nprof):
                            cur[b, k, j] = pout[j]
                    for j in range(nxp):
                        sig[j] = x[j]
                    for j in range(n_dof):
                        sig[o_th + j] = th[j]
                    for j in range(nu):
                        sig[o_u + j] = u[j]
                    for j in range(ncs):
                        sig[o_cs + j] = cs[j]
                    if has_ps:
                        # what the robot reports at the grid point (dp: its dynamics at x, stage 0)
                        plant_signals(ppb, x, u, dp, psig)
                        for j in range(nps):
                            sig[o_ps + j] = psig[j]
                    for j in range(nhs):
                        sig[o_hs + j] = th[n_dof + j]
                    if task:
                        # r, th and u are this grid point's (stage 0 just evaluated them at t)
                        p_r = 0.0
                        p_h = 0.0
                        th2 = 0.0
                        for j in range(n_dof):
                            sig[o_ts + j] = x[j] - r[j]
                            p_r += u[j] * x[n_dof + j]
                            p_h += th[j] * x[n_dof + j]
                            th2 += th[j] * th[j]
                        peak = max(peak, math.sqrt(th2))
                        sig[o_ts + n_dof] = p_r
                        sig[o_ts + n_dof + 1] = p_h
                        sig[o_ts + n_dof + 2] = max(p_r, 0.0)
                        sig[o_ts + n_dof + 3] = max(p_h, 0.0)
                        sig[o_ts + n_dof + 4] = peak
                        # beyond the model's own gravity (stage 0 evaluated the model dynamics at x)
                        if shb:
                            p_a = (u[0] - dp[D_G1]) * x[n_dof] + (u[1] - dp[D_G2]) * x[n_dof + 1]
                        else:
                            p_a = (u[0] - dm[D_G1]) * x[n_dof] + (u[1] - dm[D_G2]) * x[n_dof + 1]
                        sig[o_ts + n_dof + 5] = p_a
                        sig[o_ts + n_dof + 6] = max(p_a, 0.0)
                    accumulate(k, rec_every, b, sig, acc, rec, do_rec)
                    n_done += 1
                    if k == n_steps:
                        break
                    if zoh and has_z and do_ctrl:
                        # device-style discrete observer update at the control instants
                        # (stage 0 just evaluated the dynamics at x: dp when the model is the plant)
                        ctrl_zdot(pcb, pst, x, nxp, u, dp if shb else dm, zd, w)
                        hc = ctrl_every * dt
                        for j in range(nz):
                            x[nxp + j] += hc * zd[nxp + j]
            if k == n_steps:
                break
            finite = True
            for j in range(nx):
                x_prev[j] = x[j]
                x[j] = x[j] + dt / 6.0 * (kk[j] + 2.0 * kk[nx + j] + 2.0 * kk[2 * nx + j] + kk[3 * nx + j])
                if not math.isfinite(x[j]):
                    finite = False
            if finite and not inside_workspace(pw, x, n_dof):
                # a finite state far outside the workspace: stop and report (not a result)
                status[b] = STATUS_OUT_OF_WORKSPACE
            if not finite:
                # keep the last finite state, stop this robot's trial, report it
                for j in range(nx):
                    x[j] = x_prev[j]
                status[b] = STATUS_DIVERGED
            if status[b] != STATUS_OK:
                if has_prof:
                    # the next trial reads this profile: hold its last sample to the end
                    for k2 in range(k + 1, n_steps + 1):
                        for j in range(nprof):
                            cur[b, k2, j] = cur[b, k, j]
                break
        for j in range(ns):
            final[b, j] = sig[j]
            sums[b, j] = acc[j]
            sumsq[b, j] = acc[ns + j]
        for j in range(nx):
            x_end[b, j] = x[j]
        n_samples[b] = n_done

