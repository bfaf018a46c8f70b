"""Hill-type muscle (eqs. (2)-(4), Thelen 2003 curves): closed forms and properties."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from aan._validate import ConfigError
from aan.musculo import MuscleParameters
from aan.musculo import hill

A_F, F_LEN, GAMMA, K_PE, EPS0 = 0.25, 1.4, 0.45, 5.0, 0.6


def test_force_length_closed_forms():
    assert hill.active_force_length(1.0) == 1.0
    np.testing.assert_allclose(hill.active_force_length([1 - math.sqrt(GAMMA), 1 + math.sqrt(GAMMA)]),
                               math.exp(-1.0), rtol=1e-15)
    assert hill.passive_force_length(1.0) == 0.0
    assert hill.passive_force_length(0.7) == 0.0  # slack fibres do not push
    assert hill.passive_force_length(1.0 + EPS0) == pytest.approx(1.0, rel=1e-14)
    x = np.linspace(0.3, 1.8, 31)
    for k, ref in ((hill.nb_active_force_length, hill.active_force_length(x)),
                   (hill.nb_passive_force_length, hill.passive_force_length(x))):
        args = (GAMMA,) if k is hill.nb_active_force_length else (K_PE, EPS0)
        np.testing.assert_allclose([k(v, *args) for v in x], ref, rtol=1e-14, atol=0)


def _thelen_velocity(F):
    """Thelen 2003's published v(F)/v_max at a f_L = 1 (constant v_max): the relation f_V inverts."""
    if F <= 1.0:
        b = 1.0 + F / A_F
    else:
        b = (2.0 + 2.0 / A_F) * (F_LEN - F) / (F_LEN - 1.0)
    return (F - 1.0) / b


@given(st.floats(0.001, F_LEN - 1e-3))
def test_force_velocity_inverts_thelen(F):
    v = _thelen_velocity(F)
    assert hill.nb_force_velocity(v, A_F, F_LEN) == pytest.approx(F, rel=1e-12)
    assert float(hill.force_velocity(v)) == pytest.approx(F, rel=1e-12)


def test_force_velocity_limits_and_slopes():
    fv = lambda v: hill.nb_force_velocity(v, A_F, F_LEN)  # noqa: E731
    assert fv(0.0) == 1.0 and fv(-1.0) == 0.0 and fv(-3.0) == 0.0
    assert fv(1e9) == pytest.approx(F_LEN, rel=1e-6)
    h = 1e-7
    assert (fv(0.0) - fv(-h)) / h == pytest.approx(1 + 1 / A_F, rel=1e-5)  # 5, shortening
    assert (fv(h) - fv(0.0)) / h == pytest.approx(2 + 2 / A_F, rel=1e-5)  # 10, lengthening
    v = np.linspace(-1.5, 3.0, 301)
    f = hill.force_velocity(v)
    assert np.all(np.diff(f) >= 0)
    np.testing.assert_allclose([fv(x) for x in v], f, rtol=1e-14, atol=0)


@given(st.floats(0.05, 0.6), st.floats(0.0, 1.4), st.floats(0.02, 0.4), st.floats(-0.5, 0.5))
def test_fibre_geometry_constant_thickness(l0, phi0, extra, ldot):
    """l_m cos φ = l_mt − l_ts (eq. (3), rigid tendon); l_m sin φ = l0 sin φ0 (eq. (4) corrected)."""
    l_ts = 0.2
    l_mt = l_ts + extra
    h = l0 * math.sin(phi0)
    lm, c, vm = hill.nb_fibre(l_mt, ldot, l_ts, h)
    assert lm * c == pytest.approx(l_mt - l_ts, rel=1e-12)
    assert lm * math.sqrt(max(0.0, 1 - c * c)) == pytest.approx(h, rel=1e-9, abs=1e-15)
    # fibre velocity = d l_m / dt along l_mt(t) = l_mt + ldot t (central difference)
    dt = 1e-6
    lp = hill.nb_fibre(l_mt + ldot * dt, ldot, l_ts, h)[0]
    lmn = hill.nb_fibre(l_mt - ldot * dt, ldot, l_ts, h)[0]
    assert vm == pytest.approx((lp - lmn) / (2 * dt), rel=1e-5, abs=1e-9)


def test_pennation_at_optimal_length_is_phi0():
    l0, phi0, l_ts = 0.1, 0.4, 0.25
    lm, c, _ = hill.nb_fibre(l_ts + l0 * math.cos(phi0), 0.0, l_ts, l0 * math.sin(phi0))
    assert lm == pytest.approx(l0, rel=1e-14)
    assert math.acos(c) == pytest.approx(phi0, rel=1e-12)


def test_slack_tendon_gives_zero_force():
    p = MuscleParameters.default()
    l_mt = p.l_ts - 0.01
    fa, fp = hill.mtu_force_parts(l_mt, np.zeros_like(l_mt), p)
    assert np.all(fa == 0.0) and np.all(fp == 0.0)


def test_force_is_affine_in_activation_and_scaled_by_alpha():
    p = MuscleParameters.default()
    rng = np.random.default_rng(7)
    l_mt = p.l_ts + p.l0 * np.cos(p.phi0) * rng.uniform(0.7, 1.4, p.n_muscles)
    ldot = rng.uniform(-0.3, 0.3, p.n_muscles)
    a1, a2 = rng.uniform(0, 1, p.n_muscles), rng.uniform(0, 1, p.n_muscles)
    F = lambda a, al=1.0: hill.mtu_force(a, l_mt, ldot, p, al)  # noqa: E731
    np.testing.assert_allclose(F(a1 + a2) + F(0 * a1), F(a1) + F(a2), rtol=1e-12)
    np.testing.assert_allclose(F(a1, 1.7), 1.7 * F(a1), rtol=1e-14)
    # numpy vs compiled kernel, muscle by muscle
    k = p.constants
    ref = [hill.nb_mtu_force(a1[m], 1.3, l_mt[m], ldot[m], p.F0[m], p.l0[m], p.l_ts[m], p.thickness[m],
                             p.vmax[m], k.gamma, k.k_pe, k.eps0, k.A_f, k.f_len) for m in range(p.n_muscles)]
    np.testing.assert_allclose(F(a1, 1.3), ref, rtol=1e-13)
    # isometric at optimal length: F_mt = α a F0 cos φ0 (f_L = f_V = 1, f_PE = 0)
    l_opt = p.l_ts + p.l0 * np.cos(p.phi0)
    np.testing.assert_allclose(hill.mtu_force(a1, l_opt, 0 * l_opt, p, 1.3), 1.3 * a1 * p.F0 * np.cos(p.phi0),
                               rtol=1e-12)


def test_numpy_wrappers_reject_nan():
    with pytest.raises(ConfigError, match="finite"):
        hill.force_velocity([0.0, np.nan])
    with pytest.raises(ConfigError, match="finite"):
        hill.fibre(np.nan, 0.0, 0.1, 0.01)
