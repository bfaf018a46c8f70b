"""Trajectory deformation (Xu 2023 Section 3 / Appendix): hand values of N, the sub-sample peak, the
phase windows of shifted sinusoids, and the input guards.

Oracles: N = p/δ + 1; a parabola sampled at integers has its vertex found exactly by three-point
interpolation; cos(2π(t − t₀)/T) has its maximum at t₀ and its minimum at t₀ + T/2, wherever t₀
sits between samples; windows of a joint tile the cycle and start in [0, T)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from aan._validate import ConfigError
from aan.trajectories.deformation import (DeformationShape, _parabolic_peak, deformation_eval, deformation_field,
                                          pack_shapes, phase_windows, pointwise_assistance_level, waypoint_count,
                                          window_assistance_level)


def test_waypoint_count_hand_values_and_tolerance():
    assert waypoint_count(0.04, 0.01) == 5          # the fewest allowed
    assert waypoint_count(0.3) == 31
    assert waypoint_count(2.5, 0.5) == 6
    assert waypoint_count(0.3 * (1 + 1e-12)) == 31  # float noise in p/δ is tolerated
    with pytest.raises(ConfigError, match="integer"):
        waypoint_count(0.3 * (1 + 1e-7))
    with pytest.raises(ConfigError, match="waypoints"):
        waypoint_count(0.03, 0.01)


@pytest.mark.parametrize("x0", [0.3, -0.45, 0.0, 0.12])
def test_parabolic_peak_is_exact_for_a_parabola(x0):
    k = 5
    x = np.arange(12, dtype=float)
    assert _parabolic_peak(-(x - k - x0) ** 2, k) == pytest.approx(x0, abs=1e-12)
    assert _parabolic_peak(2.0 * (x - k - x0) ** 2 + 1.0, k) == pytest.approx(x0, abs=1e-12)
    # cyclic neighbours at the ends of the sequence
    y = np.roll(-(x - k - x0) ** 2, -k)                 # vertex near index 0; its left neighbour is y[-1]
    assert _parabolic_peak(y, 0) == pytest.approx(x0, abs=1e-12)
    assert _parabolic_peak(np.ones(6), 2) == 0.0        # flat: no curvature


def _shifted_cos(t0, T=4.0, n=40):
    t = np.arange(n) * (T / n)
    w = 2 * np.pi / T
    return np.cos(w * (t - t0)), -w * np.sin(w * (t - t0)), T


@pytest.mark.parametrize("t0", [0.537, 1.262, 3.951])
def test_extrema_windows_find_the_sub_sample_extrema(t0):
    q, v, T = _shifted_cos(t0)          # samples every 0.1 s; extrema between them
    ws = phase_windows(q, T, delta=0.01)
    tmax = round(t0, 2) % T
    tmin = round(t0 + T / 2, 2) % T
    by_kind = {w.kind: w for w in ws}
    assert by_kind["extension"].start == pytest.approx(tmax, abs=1e-9)
    assert by_kind["flexion"].start == pytest.approx(tmin, abs=1e-9)
    for w in ws:
        assert 0.0 <= w.start < T
        assert w.duration == pytest.approx(2.0, abs=1e-9) and w.n_waypoints == 201
    assert [w.start for w in ws] == sorted(w.start for w in ws)


@pytest.mark.parametrize("t0", [0.537, 2.713])
@pytest.mark.parametrize("exact_velocity", [False, True])
def test_monotone_windows_start_at_the_velocity_zero_crossings(t0, exact_velocity):
    q, v, T = _shifted_cos(t0)
    ws = phase_windows(q, T, delta=0.01, mode="monotone", qdot=v[:, None] if exact_velocity else None)
    assert len(ws) == 2
    by_kind = {w.kind: w for w in ws}
    assert by_kind["extension"].start == pytest.approx(round(t0, 2) % T, abs=1e-9)
    assert by_kind["flexion"].start == pytest.approx(round(t0 + T / 2, 2) % T, abs=1e-9)
    assert sum(w.duration for w in ws) == pytest.approx(T, abs=1e-9)


def test_window_starting_at_the_end_of_the_cycle_starts_at_zero():
    # maximum at T − 0.002: rounded to the δ grid it is T, which is t = 0
    q, v, T = _shifted_cos(4.0 - 0.002)
    for mode in ("extrema", "monotone"):
        ws = phase_windows(q, T, delta=0.01, mode=mode)
        ext = next(w for w in ws if w.kind == "extension")
        assert ext.start == 0.0
        assert all(0.0 <= w.start < T for w in ws)


def test_monotone_zero_velocity_plateau_joins_the_preceding_phase():
    # rise 0 → 1 over [0, 1), hold over [1, 2), fall back over [2, 4): the hold belongs to the rise
    T, n = 4.0, 400
    t = np.arange(n) * (T / n)
    q = np.where(t < 1, t, np.where(t < 2, 1.0, 1.0 - (t - 2) / 2))
    v = np.where(t < 1, 1.0, np.where(t < 2, 0.0, -0.5))
    ws = phase_windows(q, T, mode="monotone", qdot=v[:, None])
    assert len(ws) == 2
    by_kind = {w.kind: w for w in ws}
    # the crossings are found between samples, so each start is within one δ of the true one (0 and 2 s)
    for kind, true_start in (("flexion", 0.0), ("extension", 2.0)):
        w = by_kind[kind]
        assert abs((w.start - true_start + T / 2) % T - T / 2) <= 0.01 + 1e-9
        assert w.duration == pytest.approx(2.0, abs=1e-9)


def test_monotone_drops_windows_shorter_than_min_waypoints():
    q, v, T = _shifted_cos(0.537)
    assert len(phase_windows(q, T, delta=0.01, mode="monotone", min_waypoints=201)) == 2
    assert phase_windows(q, T, delta=0.01, mode="monotone", min_waypoints=202) == []
    with pytest.raises(ConfigError, match="min_waypoints"):
        phase_windows(q, T, delta=0.01, min_waypoints=202)


def test_phase_window_guards():
    q, v, T = _shifted_cos(0.537, n=8)
    assert len(phase_windows(q, T, delta=0.01)) == 2               # 8 samples are enough
    with pytest.raises(ConfigError, match="shape"):
        phase_windows(q[:7], T)
    with pytest.raises(ConfigError, match="shape"):
        phase_windows(np.zeros((2, 8, 1)), T)
    with pytest.raises(ConfigError, match="finite"):
        phase_windows(np.r_[q[:-1], np.nan], T)
    with pytest.raises(ConfigError, match="qdot"):
        phase_windows(q, T, mode="monotone", qdot=np.r_[v[:-1], np.inf][:, None])
    with pytest.raises(ConfigError, match="qdot"):
        phase_windows(q, T, mode="monotone", qdot=v[:-1, None])
    with pytest.raises(ConfigError, match="min_excursion"):
        phase_windows(q, T, min_excursion=-0.1)
    assert len(phase_windows(q, T, mode="monotone", min_excursion=0.0)) == 2
    with pytest.raises(ConfigError, match="zero velocity"):
        phase_windows(q, T, mode="monotone", qdot=np.zeros((8, 1)))
    with pytest.raises(ConfigError, match="sign"):
        phase_windows(q, T, mode="monotone", qdot=np.ones((8, 1)))
    with pytest.raises(ConfigError, match="n"):
        phase_windows(q, T, min_waypoints=4)


def test_deformation_eval_clamps_the_last_interval_and_reads_its_rows():
    sh = DeformationShape(0.05)                       # 6 waypoints
    pk = np.concatenate([[np.nan] * 3, sh.packed(), [np.nan] * 6])
    end = (sh.n - 1) * sh.delta
    for s in (end, end * (1 - 1e-16), 0.0, 0.5 * sh.delta, 0.037):
        got = deformation_eval(pk, 3, sh.n, sh.delta, s)
        want = [x.item() for x in sh.evaluate(s)]
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * max(1.0, np.abs(sh.h_ddot).max()))
    assert deformation_eval(pk, 3, sh.n, sh.delta, end + 1e-9) == (0.0, 0.0, 0.0)
    assert deformation_eval(pk, 3, sh.n, sh.delta, -1e-12) == (0.0, 0.0, 0.0)
    p2, off = pack_shapes([sh, DeformationShape(0.1)])
    np.testing.assert_array_equal(off, [0, 3 * sh.n])
    with pytest.raises(ConfigError, match="empty"):
        pack_shapes([])


def test_deformation_field_batch_and_gain():
    base = deformation_field(1.0, 0.1)
    phi = deformation_field([2.0, -1.0], 0.1, mu=[0.5, 0.25], compliance_gain=3.0)
    assert phi.shape == (2, 11)
    np.testing.assert_allclose(phi, [3.0 * base, -0.75 * base], rtol=1e-14)
    assert np.all(base[2:-2] > 0) and np.all(base[[0, 1, -2, -1]] == 0.0)


def test_assistance_levels_hand_values():
    assert window_assistance_level([[1.0, -3.0], [0.5, 0.5]], [[4.0, 4.0], [0.2, 0.2]]).tolist() == [0.5, 0.5]
    assert window_assistance_level([0.0, 0.0], [3.0, 3.0]) == 0.0
    assert isinstance(window_assistance_level([1.0], [2.0]), float)
    with pytest.raises(ConfigError, match="finite"):
        window_assistance_level([1.0, np.nan], [1.0, 1.0])
    with pytest.raises(ConfigError, match="finite"):
        window_assistance_level([1.0, 1.0], [1.0, np.inf])
    with pytest.raises(ConfigError, match="at least one"):
        window_assistance_level(1.0, 1.0)
    assert pointwise_assistance_level(-3.0, 1.5) == -2.0
    np.testing.assert_array_equal(pointwise_assistance_level([1.0, 2.0], [4.0, -1.0]), [0.25, -2.0])
    with pytest.raises(ConfigError, match="finite"):
        pointwise_assistance_level(np.nan, 1.0)
    assert math.isfinite(pointwise_assistance_level(1e-300, 1e-300))


def test_deformation_shape_is_immutable_and_zero_outside_its_window():
    sh = DeformationShape(0.2, beta=np.linspace(0.5, 2.0, 21))
    for arr in (sh.h, sh.h_dot, sh.h_ddot):
        with pytest.raises(ValueError):
            arr[3] = 1.0
    with pytest.raises(AttributeError):
        sh.n = 3
    assert sh.n == 21 and sh.duration == pytest.approx(0.2) and sh.delta == 0.01 and sh.norm == "2"
    for s in (-0.5, -1e-9, 0.2 + 1e-9, 3.0):
        assert [float(x) for x in sh.evaluate(s)] == [0.0, 0.0, 0.0]
