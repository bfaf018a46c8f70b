"""Compiled readers of tables sampled on a uniform time grid (shared by tabulated parts)."""

from __future__ import annotations

import numba as nb


@nb.njit(cache=True, inline="always")
def table_cell(t, dt, n):
    """Cell index i and weight a of time t on a grid of n samples, step dt (held at both ends).

    Linear interpolation is then (1 − a)·y[i] + a·y[i + 1].
    """
    s = t / dt
    if s <= 0.0:
        return 0, 0.0
    if s >= n - 1:
        return n - 2, 1.0
    i = int(s)
    return i, s - i
