"""The batch-vectorised trial loop (``SimOptions(simd=True)``), compiled per combination of kernels by
:func:`aan.sim.kernel.build_trial_kernel` like :mod:`aan.sim._loop`, whose free names it shares, plus:

* ``W`` (robots per chunk: the lanes), ``shared_all`` (every robot's model is its plant: one dynamics
  evaluation serves both), and per parameter row ``n_<row>`` (its length), ``cp_<row>`` (copied to the
  stack per lane; a long row, e.g. a tabulated reference, is read in place) and ``sh_<row>`` (one row for the
  batch);
* the kernels are the lanes build's copies (:func:`aan.sim._lanes.lane_kernel`: sin/cos without calls).

Shape: ``prange`` over chunks of W robots; per RK4 stage, one **lane loop** evaluates the right-hand side
of every robot of the chunk. Its body has no calls, no early exits and no views of heap arrays (every scratch
array is lane-private on the stack and indexed by constants, so LLVM keeps it in registers; what a lane
carries from stage to stage is in [field][lane] blocks), so LLVM vectorises it across robots. Every address
in a lane loop is a constant offset plus the lane (LLVM vectorises nothing else), so stage 0, which also
keeps the grid point's outputs, has its own lane loop, and stages 1-3 share one in a stage loop: the kernels
are inlined twice (unrolling the four stages reached ~5 % more at four times the compile time). The
bookkeeping (signals, running sums, fault and workspace flags) is a vectorised lane loop too; traces and
profile writes go to the heap one robot at a time. Stage 2 evaluates the reference again (same t, same
value) where the reference loop reuses stage 1's.

The vectorised body handles the common case exactly as :mod:`aan.sim._loop` does, including the rate limit
and saturation of the safety stage and their counters. A robot whose trial meets anything else (a sensor
check that fails, a non-finite command, a latched stop, a non-finite state or one outside the workspace) is
marked ``STATUS_RERUN`` and left to the caller, which re-runs that robot's trial with the reference loop:
statuses, counters and held samples are then the reference loop's own.

Only continuous control (``zoh`` False); the builder refuses the rest.
"""
# flake8: noqa  (free names are bound by the builder)

import math

import numba as nb

from aan.sim._stack import stack_array
from aan.sim.layout import D_F1, D_F2, D_G1, D_G2, D_KIN, D_KIN_REF, N_DYN
from aan.sim._pipeline import SimplifyCompiler
from aan.sim.safety import C_RATE_LIMITED, C_SATURATED, C_STOPPED
from aan.sim.kernel import STATUS_RERUN, fill

_FM = set(FASTMATH) if FASTMATH else False
_PIPE = {} if PARALLEL else {"pipeline_class": SimplifyCompiler}


@nb.njit(cache=CACHE, inline="always", fastmath=_FM)
def load(src, o, n, l, dst):
    """dst[:n] = the lane-l column of an SoA block src[o + j*W + l] (n a compile-time constant)."""
    for j in range(n):
        dst[j] = src[o + j * W + l]


@nb.njit(cache=CACHE, inline="always", fastmath=_FM)
def store(src, n, dst, o, l):
    """dst[o + j*W + l] = src[j] for j < n."""
    for j in range(n):
        dst[o + j * W + l] = src[j]


@nb.njit(cache=CACHE, inline="always", fastmath=_FM)
def stage(t, trial, xs, pprev, pp, pm, ph, pref, pc, pst, ps, u_last, budget,
          dx, u, cs, pout, w, dp, dm, r, th):
    """One right-hand-side evaluation (:func:`aan.sim._loop.evaluate` with continuous control), the safety
    stage without branches. Returns (fault, rate-limited, saturated) of this evaluation as 0/1 floats;
    ``fault`` (sensors out of range or a non-finite command) sends the robot to the reference loop."""
    if has_dk:
        if shared_all:
            dynamics_kin(pp, xs, dp)
        else:
            dynamics(pp, xs, dp)
            dynamics_kin(pm, xs, dm)
    else:
        dynamics(pp, xs, dp)
        if not shared_all:
            dynamics(pm, xs, dm)
    reference(pref, t, r)
    if has_kin:
        if shared_all:
            if not has_dk:
                kinematics(pp, xs[0], xs[1], dp, D_KIN)
            kinematics(pp, r[0], r[1], dp, D_KIN_REF)
        else:
            if not has_dk:
                kinematics(pm, xs[0], xs[1], dm, D_KIN)
            kinematics(pm, r[0], r[1], dm, D_KIN_REF)
    patient_torque(ph, t, trial, xs, r, th)
    # sensors_ok without its early exit (NaN fails every comparison)
    qlim = ps[nu + 1]
    vlim = ps[nu + 2]
    tlim = ps[nu + 3]
    ok = True
    for j in range(n_dof):
        ok = ok & (abs(xs[j]) <= qlim) & (abs(xs[n_dof + j]) <= vlim) & (abs(th[j]) <= tlim)
    if shared_all:
        ctrl_law(pc, pst, t, trial, xs, nxp, r, th, pprev, dp, u, cs, pout, w)
    else:
        ctrl_law(pc, pst, t, trial, xs, nxp, r, th, pprev, dm, u, cs, pout, w)
    # limit_command for a finite command: rate limit (an infinite rate never binds), then saturation
    dmax = ps[nu] * budget
    limited = False
    sat = False
    for j in range(nu):
        ok = ok & math.isfinite(u[j])
        d = u[j] - u_last[j]
        hi = d > dmax
        lo = d < -dmax
        v = (u_last[j] + dmax) if hi else ((u_last[j] - dmax) if lo else u[j])
        limited = limited | hi | lo
        m = ps[j]
        shi = v > m
        slo = v < -m
        u[j] = m if shi else (-m if slo else v)
        sat = sat | shi | slo
    plant_deriv(pp, xs, u, th, dp, dx)
    if has_z:
        if shared_all:
            ctrl_zdot(pc, pst, xs, nxp, u, dp, dx, w)
        else:
            ctrl_zdot(pc, pst, xs, nxp, u, dm, dx, w)
    return (0.0 if ok else 1.0), (1.0 if limited else 0.0), (1.0 if sat else 0.0)


@nb.njit(cache=CACHE, inline="always", fastmath=_FM)
def lane_eval(l, first, ts, hs, budget, wt, B, b0, soa, heap, pst, strides, fk, prv):
    """Lane l of one stage: its state at the stage (x + hs·k_prev, or x when ``first``, a literal), its carried
    values from the [field][lane] blocks, :func:`stage`, and back: the derivative, the RK4 sum (weight ``wt``),
    the command (``first``: the grid point's, the rate limit's reference until the next one). The arrays come
    in tuples (a call of more than 30 arguments compiles to a star-args call, which numba cannot inline)."""
    X, DX, KS, UL, U, CS, PO, WS, PC, PSF, PRS, PP, PM, PH, PREF = soa
    pp, pm, ph, pref, v_pp, v_pm, v_ph, v_pref = heap
    s_pp, s_pm, s_ph, s_pref = strides
    xs, dx, r, th, u, u_last, cs, pout, pprev, w, dp, dm, p_pp, p_pm, p_ph, p_pref, p_pc, p_ps = prv
    for j in range(nx):
        xj = X[j * W + l]
        xs[j] = xj if first else xj + hs * DX[j * W + l]
    load(UL, 0, nu, l, u_last)
    load(U, 0, nu, l, u)
    load(CS, 0, n_cs, l, cs)
    load(PO, 0, n_pf, l, pout)
    load(WS, 0, n_w, l, w)
    load(PC, 0, n_pc, l, p_pc)
    load(PSF, 0, n_ps, l, p_ps)
    if has_prof:
        load(PRS, 0, nprof, l, pprev)
    if cp_pp:
        load(PP, 0, n_pp, l, p_pp)
        q_pp = p_pp
    else:
        q_pp = v_pp if sh_pp else pp[min(b0 + l, B - 1) * s_pp]
    if shared_all:
        q_pm = q_pp  # not read: one evaluation of the plant's dynamics serves the law
    elif cp_pm:
        load(PM, 0, n_pm, l, p_pm)
        q_pm = p_pm
    else:
        q_pm = v_pm if sh_pm else pm[min(b0 + l, B - 1) * s_pm]
    if cp_ph:
        load(PH, 0, n_ph, l, p_ph)
        q_ph = p_ph
    else:
        q_ph = v_ph if sh_ph else ph[min(b0 + l, B - 1) * s_ph]
    if cp_pref:
        load(PREF, 0, n_pref, l, p_pref)
        q_pref = p_pref
    else:
        q_pref = v_pref if sh_pref else pref[min(b0 + l, B - 1) * s_pref]
    dp[D_F1] = 0.0
    dp[D_F2] = 0.0
    dm[D_F1] = 0.0
    dm[D_F2] = 0.0
    f, nr, nsat = stage(ts, fk, xs, pprev, q_pp, q_pm, q_ph, q_pref, p_pc, pst, p_ps, u_last, budget,
                        dx, u, cs, pout, w, dp, dm, r, th)
    for j in range(nx):
        d = dx[j]
        DX[j * W + l] = d
        # k1 + 2 k2 + 2 k3 + k4, summed in that order
        KS[j * W + l] = d if first else KS[j * W + l] + wt * d
    for j in range(nu):
        UL[j * W + l] = u[j] if first else u_last[j]
    store(u, nu, U, 0, l)
    store(cs, n_cs, CS, 0, l)
    store(pout, n_pf, PO, 0, l)
    store(w, n_w, WS, 0, l)
    return f, nr, nsat



@nb.njit(cache=CACHE, inline="always", fastmath=_FM)
def row(src, b, s, n, soa, l):
    """The lane-l copy of parameter row src[b*s] into the SoA block soa (n entries)."""
    for j in range(n):
        soa[j * W + l] = src[b * s, j]


@nb.njit(parallel=PARALLEL, cache=CACHE, fastmath=_FM, error_model="numpy", **_PIPE)
def run_trial(x0, pp, pm, shared, ph, pref, pc, pst, ps, pw, prev, prev_step, cur, trial, dt, n_steps, ctrl_every,
              rec_every, rec, sums, sumsq, final, counters, status, n_samples, x_end):
    B = x0.shape[0]
    do_rec = rec_every > 0
    s_pp = 1 if pp.shape[0] > 1 else 0
    s_pm = 1 if pm.shape[0] > 1 else 0
    s_ph = 1 if ph.shape[0] > 1 else 0
    s_pref = 1 if pref.shape[0] > 1 else 0
    s_ps = 1 if ps.shape[0] > 1 else 0
    n_chunks = (B + W - 1) // W
    fk = float(trial)
    for c in nb.prange(n_chunks):
        b0 = c * W
        # the chunk's state and per-lane persistent values, [field][lane]
        X = stack_array(W_nx)
        XN = stack_array(W_nx)
        DX = stack_array(W_nx)
        KS = stack_array(W_nx)
        UL = stack_array(W_nu)
        U = stack_array(W_nu)
        CS = stack_array(W_cs)
        PO = stack_array(W_pf)
        WS = stack_array(W_w)
        # stage 0's outputs, for the bookkeeping
        TH0 = stack_array(W_th)
        CS0 = stack_array(W_cs)
        PO0 = stack_array(W_pf)
        R0 = stack_array(W_ref)
        G0 = stack_array(W_2)
        PS0 = stack_array(W_psig)
        # fault, rate-limited and saturated evaluations: at stage 0 [:W], in stages 1-3 [W:]
        FLG = stack_array(W_2)
        NRL = stack_array(W_2)
        NSA = stack_array(W_2)
        # the learned profile at the three stage times (t, t + dt/2, t + dt)
        PRF = stack_array(W3_pf)
        PRS = stack_array(W_pf)
        # per-lane bookkeeping
        ACC = stack_array(W_acc)
        SIG = stack_array(W_ns)
        PEAK = stack_array(W)
        BAD = stack_array(W)
        CNT_R = stack_array(W)
        CNT_S = stack_array(W)
        # parameter rows, [field][lane]
        PP = stack_array(W_pp)
        PM = stack_array(W_pm)
        PH = stack_array(W_ph)
        PREF = stack_array(W_pref)
        PC = stack_array(W_pc)
        PSF = stack_array(W_ps)
        for a in (XN, DX, KS, UL, U, CS, PO, WS, TH0, CS0, PO0, R0, G0, PS0, FLG, NRL, NSA, PRF, PRS, ACC, SIG, PEAK, BAD,
                  CNT_R, CNT_S):
            fill(a, 0.0)
        for l in range(W):
            b = min(b0 + l, B - 1)
            for j in range(nx):
                X[j * W + l] = x0[b, j]
            if cp_pp:
                row(pp, b, s_pp, n_pp, PP, l)
            if cp_pm:
                row(pm, b, s_pm, n_pm, PM, l)
            if cp_ph:
                row(ph, b, s_ph, n_ph, PH, l)
            if cp_pref:
                row(pref, b, s_pref, n_pref, PREF, l)
            row(pc, b, 1, n_pc, PC, l)
            row(ps, b, s_ps, n_ps, PSF, l)
            if b0 + l < B and counters[b, C_STOPPED] > 0:
                # a stop latched in an earlier trial: the reference loop applies the stop reaction
                BAD[l] = 1.0
        # lane-private scratch, made once per chunk (an array made inside the lane loop costs a call there)
        xs = stack_array(nx)
        dx = stack_array(nx)
        r = stack_array(n_ref)
        th = stack_array(n_th)
        u = stack_array(nu)
        u_last = stack_array(nu)
        cs = stack_array(n_cs)
        pout = stack_array(n_pf)
        pprev = stack_array(n_pf)
        w = stack_array(n_w)
        dp = stack_array(N_DYN)
        dm = stack_array(N_DYN)
        psig = stack_array(n_psig)
        p_pp = stack_array(n_pp)
        p_pm = stack_array(n_pm)
        p_ph = stack_array(n_ph)
        p_pref = stack_array(n_pref)
        p_pc = stack_array(n_pc)
        p_ps = stack_array(n_ps)
        fill(pprev, 0.0)
        # what a lane evaluation reads and writes (stage 0 reads the profile at t from PRF's first block)
        soa = (X, DX, KS, UL, U, CS, PO, WS, PC, PSF, PRS, PP, PM, PH, PREF)
        soa0 = (X, DX, KS, UL, U, CS, PO, WS, PC, PSF, PRF, PP, PM, PH, PREF)
        # a long row shared by the batch (a tabulated reference, a patient's table) is one view for the chunk:
        # a view made in the lane loop costs reference-count calls there
        b_0 = min(b0, B - 1)
        heap = (pp, pm, ph, pref, pp[b_0 * s_pp], pm[b_0 * s_pm], ph[b_0 * s_ph], pref[b_0 * s_pref])
        strides = (s_pp, s_pm, s_ph, s_pref)
        prv = (xs, dx, r, th, u, u_last, cs, pout, pprev, w, dp, dm, p_pp, p_pm, p_ph, p_pref, p_pc, p_ps)
        h = 0.5 * dt
        budget0 = ctrl_every * dt
        for k in range(n_steps + 1):
            t = k * dt
            kn = min(k + 1, n_steps) * prev_step
            if has_prof:
                # the learned profile at the stage times (a gather across robots, kept out of the lane loop)
                for l in range(W):
                    b = min(b0 + l, B - 1)
                    for j in range(nprof):
                        a0 = prev[b, k * prev_step, j]
                        a1 = prev[b, kn, j]
                        PRF[j * W + l] = a0
                        PRF[W_pf + j * W + l] = 0.5 * (a0 + a1)
                        PRF[2 * W_pf + j * W + l] = a1
            # stage 0 at the grid point k: logged, and the trial ends there (its own lane loop, so that every
            # address in a lane loop is a constant offset plus the lane: LLVM vectorises only that)
            for l in range(W):
                f, nr, nsat = lane_eval(l, True, t, 0.0, budget0, 1.0, B, b0, soa0, heap, pst, strides, fk, prv)
                store(th, n_th, TH0, 0, l)
                store(cs, n_cs, CS0, 0, l)
                store(pout, n_pf, PO0, 0, l)
                if task:
                    store(r, n_ref, R0, 0, l)
                    if shared_all:
                        G0[l] = dp[D_G1]
                        G0[W + l] = dp[D_G2]
                    else:
                        G0[l] = dm[D_G1]
                        G0[W + l] = dm[D_G2]
                if has_ps:
                    if cp_pp:
                        plant_signals(p_pp, xs, u, dp, psig)
                    elif sh_pp:
                        plant_signals(heap[4], xs, u, dp, psig)
                    else:
                        plant_signals(pp[min(b0 + l, B - 1) * s_pp], xs, u, dp, psig)
                    store(psig, n_psig, PS0, 0, l)
                FLG[l] = f
                NRL[l] = nr
                NSA[l] = nsat
            # stages 1 and 2 at t + dt/2, stage 3 at t + dt
            for st in range(1, 1 if k == n_steps else 4):
                hs = dt if st == 3 else h
                wt = 1.0 if st == 3 else 2.0
                if has_prof:
                    o = W_pf if st < 3 else 2 * W_pf
                    for j in range(W_pf):
                        PRS[j] = PRF[o + j]
                for l in range(W):
                    f, nr, nsat = lane_eval(l, False, t + hs, hs, hs, wt, B, b0, soa, heap, pst, strides, fk, prv)
                    first3 = st == 1
                    FLG[W + l] = f if first3 else FLG[W + l] + f
                    NRL[W + l] = nr if first3 else NRL[W + l] + nr
                    NSA[W + l] = nsat if first3 else NSA[W + l] + nsat
            if k < n_steps:
                for j in range(W_nx):
                    XN[j] = X[j] + dt / 6.0 * KS[j]
            # ---- bookkeeping: the grid point's signals and their running sums, vectorised over the lanes (a
            # lane that faulted is re-run by the reference loop, so what is summed for it here is never used) ----
            later = k < n_steps
            for l in range(W):
                for j in range(nxp):
                    SIG[j * W + l] = X[j * W + l]
                for j in range(n_dof):
                    SIG[(o_th + j) * W + l] = TH0[j * W + l]
                for j in range(nu):
                    SIG[(o_u + j) * W + l] = UL[j * W + l]
                for j in range(ncs):
                    SIG[(o_cs + j) * W + l] = CS0[j * W + l]
                if has_ps:
                    for j in range(nps):
                        SIG[(o_ps + j) * W + l] = PS0[j * W + l]
                for j in range(nhs):
                    SIG[(o_hs + j) * W + l] = TH0[(n_dof + j) * W + l]
                if task:
                    p_r = 0.0
                    p_h = 0.0
                    th2 = 0.0
                    for j in range(n_dof):
                        v = X[(n_dof + j) * W + l]
                        tj = TH0[j * W + l]
                        SIG[(o_ts + j) * W + l] = X[j * W + l] - R0[j * W + l]
                        p_r += UL[j * W + l] * v
                        p_h += tj * v
                        th2 += tj * tj
                    # max(peak, ‖τ_h‖) and the positive parts as selects (the builtin max is a call)
                    nrm = math.sqrt(th2)
                    pk = PEAK[l]
                    pk = pk if pk >= nrm else nrm
                    PEAK[l] = pk
                    SIG[(o_ts + n_dof) * W + l] = p_r
                    SIG[(o_ts + n_dof + 1) * W + l] = p_h
                    SIG[(o_ts + n_dof + 2) * W + l] = p_r if p_r >= 0.0 else 0.0
                    SIG[(o_ts + n_dof + 3) * W + l] = p_h if p_h >= 0.0 else 0.0
                    SIG[(o_ts + n_dof + 4) * W + l] = pk
                    p_a = ((UL[l] - G0[l]) * X[n_dof * W + l]
                           + (UL[W + l] - G0[W + l]) * X[(n_dof + 1) * W + l])
                    SIG[(o_ts + n_dof + 5) * W + l] = p_a
                    SIG[(o_ts + n_dof + 6) * W + l] = p_a if p_a >= 0.0 else 0.0
                for j in range(ns):
                    v = SIG[j * W + l]
                    ACC[j * W + l] += v
                    ACC[(ns + j) * W + l] += v * v
                # a fault in this step's evaluations (the later stages' only if the step is taken)
                fault = FLG[l] + (FLG[W + l] if later else 0.0)
                CNT_R[l] += NRL[l] + (NRL[W + l] if later else 0.0)
                CNT_S[l] += NSA[l] + (NSA[W + l] if later else 0.0)
                if later:
                    # the new state: finite and inside the workspace (inside_workspace without its early exit)
                    good = True
                    for j in range(n_dof):
                        q = XN[j * W + l]
                        v = XN[(n_dof + j) * W + l]
                        good = good & (pw[j] <= q) & (q <= pw[n_dof + j]) & (abs(v) <= pw[2 * n_dof + j])
                    for j in range(nx):
                        good = good & math.isfinite(XN[j * W + l])
                    fault += 0.0 if good else 1.0
                BAD[l] = BAD[l] if fault == 0.0 else 1.0
            # traces and the profile: heap writes, one robot at a time
            if (do_rec and k % rec_every == 0) or has_prof:
                i = k // rec_every if do_rec else 0
                for l in range(W):
                    b = b0 + l
                    if b >= B or BAD[l] > 0.0:
                        continue
                    if do_rec and k % rec_every == 0:
                        for j in range(ns):
                            rec[b, i, j] = SIG[j * W + l]
                    if has_prof:
                        for j in range(nprof):
                            cur[b, k, j] = PO0[j * W + l]
            if k < n_steps:
                for j in range(W_nx):
                    X[j] = XN[j]
        for l in range(W):
            b = b0 + l
            if b >= B:
                continue
            if BAD[l] > 0.0:
                status[b] = STATUS_RERUN
                continue
            for j in range(ns):
                final[b, j] = SIG[j * W + l]
                sums[b, j] = ACC[j * W + l]
                sumsq[b, j] = ACC[(ns + j) * W + l]
            for j in range(nx):
                x_end[b, j] = X[j * W + l]
            n_samples[b] = n_steps + 1
            counters[b, C_RATE_LIMITED] += int(CNT_R[l])
            counters[b, C_SATURATED] += int(CNT_S[l])
