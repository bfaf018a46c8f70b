"""Constant joint set-point references (Cao 2021 §3: q_d ≡ [1, 0] rad)."""

from __future__ import annotations

import numba as nb
import numpy as np

from .._validate import vector
from ..sim.components import Reference


@nb.njit(cache=True, inline="always")
def _setpoint(pref, t, r):
    n = pref.shape[0]
    for j in range(n):
        r[j] = pref[j]
        r[n + j] = 0.0
        r[2 * n + j] = 0.0


class Setpoint(Reference):
    """q_d(t) ≡ q_goal [rad], q̇_d = q̈_d = 0."""

    #: a constant is cheaper to write than to read from a table
    tabulate = False

    def __init__(self, q_goal=(1.0, 0.0)):
        self.q_goal = vector("q_desired", q_goal, 2)

    def __repr__(self):
        return f"Setpoint({self.q_goal.tolist()})"

    @property
    def kernel(self):
        return _setpoint

    def packed(self):
        return np.array(self.q_goal, float)
