"""Constant set-point reference (Cao 2021 §3: q_d ≡ [1, 0] rad): the kernel's output layout.

Oracle: a constant q_d has q̇_d = q̈_d = 0, and the kernel ABI r = [q_d(n), q̇_d(n), q̈_d(n)]
(aan.sim.kernel) fixes where each goes; a NaN-filled, over-long buffer shows every slot written
and none past 3n."""

from __future__ import annotations

import numpy as np
import pytest

from aan.trajectories.setpoint import Setpoint, _setpoint


def test_default_goal_is_cao2021():
    ref = Setpoint()
    np.testing.assert_array_equal(ref.q_goal, [1.0, 0.0])
    np.testing.assert_array_equal(ref.packed(), [1.0, 0.0])
    assert ref.kernel is _setpoint


@pytest.mark.parametrize("goal", [(0.7, -1.3), (2.0, 0.5, -0.25)])
def test_kernel_writes_goal_and_zero_derivatives_in_the_abi_layout(goal):
    pref = np.array(goal, float)
    n = pref.size
    pad = 5
    for t in (0.0, 3.7):
        r = np.full(3 * n + pad, np.nan)
        _setpoint(pref, t, r)
        np.testing.assert_array_equal(r[:n], pref)
        np.testing.assert_array_equal(r[n:3 * n], np.zeros(2 * n))
        assert np.all(np.isnan(r[3 * n:]))       # nothing written past q̈_d


def test_packed_goal_of_the_class_through_the_kernel():
    ref = Setpoint((0.4, -0.9))
    r = np.full(8, np.nan)
    ref.kernel(ref.packed(), 1.0, r)
    np.testing.assert_array_equal(r[:6], [0.4, -0.9, 0.0, 0.0, 0.0, 0.0])
    assert np.all(np.isnan(r[6:]))
