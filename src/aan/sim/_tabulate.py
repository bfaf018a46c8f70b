"""The reference table's source, compiled per (reference, kinematics) by :func:`aan.sim.kernel.build_tabulator`.

Not imported as a module (like :mod:`aan.sim._loop`): its text is the body of a generated module whose header
binds the kernels ``reference`` and ``kinematics`` and the constants ``n_ref``, ``has_kin``, ``FASTMATH`` (the
loop's, so that a table equals what that build's stages evaluate) and ``CACHE``. It is a function of its own,
not part of the trial loop, so that the loop's compile does not grow with it.
"""
# flake8: noqa  (free names are bound by the builder)

import numba as nb

from aan.sim._stack import stack_array
from aan.sim.layout import D_KIN_REF, N_DYN, N_KIN

_FM = set(FASTMATH) if FASTMATH else False


@nb.njit(cache=CACHE, fastmath=_FM, error_model="numpy")
def tabulate(pp, pm, shared, pref, dt, n_steps, rtab, ktab):
    """The reference r into ``rtab`` and, with a ``ktab`` of more than one row, the kinematics at r into ``ktab``,
    at every time the RK4 stages evaluate them: t_k = k·dt, t_k + dt/2 and t_k + dt for k = 0..n_steps
    (slots 0, 1, 2), computed as the stages compute them, so reading them is bit for bit evaluating them.
    The kinematics read ``pp`` where the model is the plant (``shared``), else ``pm``, as the loop's do."""
    r = stack_array(n_ref)
    d = stack_array(N_DYN)
    for k in range(n_steps + 1):
        t = k * dt
        for slot in range(3):
            ts = t if slot == 0 else t + (0.5 * dt if slot == 1 else dt)
            reference(pref, ts, r)
            for j in range(n_ref):
                rtab[k, slot, j] = r[j]
            if has_kin and ktab.shape[0] > 1:
                if shared:
                    kinematics(pp, r[0], r[1], d, D_KIN_REF)
                else:
                    kinematics(pm, r[0], r[1], d, D_KIN_REF)
                for j in range(N_KIN):
                    ktab[k, slot, j] = d[D_KIN_REF + j]
