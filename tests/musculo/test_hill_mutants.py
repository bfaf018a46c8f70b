"""Hill-type muscle of Xu 2023 eqs. (2)-(4) with Thelen 2003's curves: every constant and branch pinned at
points where it changes the answer, with non-default curve constants, for the compiled kernels and their
numpy counterparts alike.

Oracles: Thelen 2003's curves written from the paper (f_L gaussian, f_PE exponential, f_V from Thelen's
published v(F) solved for F); the fibre geometry built forwards from a chosen fibre length l_m and
pennation φ (l_mt = l_ts + l_m cos φ, h = l_m sin φ), the inverse of what the module computes."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from aan.musculo import hill
from aan.musculo.parameters import HillConstants, MuscleParameters

#: non-default constants, so that a constant typed into a formula instead of the argument shows
G, KPE, E0, AF, FLEN = 0.3, 4.0, 0.5, 0.4, 1.6


def _thelen_v(F, A_f, f_len):
    """Thelen 2003's v/v_max at force F (a f_L = 1): shortening for F < 1, lengthening for F > 1."""
    if F <= 1.0:
        return (F - 1.0) / (1.0 + F / A_f)
    return (F - 1.0) / ((2.0 + 2.0 / A_f) * (f_len - F) / (f_len - 1.0))


def test_active_force_length_uses_gamma():
    for l, ref in ((1.0, 1.0), (1.3, math.exp(-0.09 / G)), (0.6, math.exp(-0.16 / G))):
        assert hill.nb_active_force_length(l, G) == pytest.approx(ref, rel=1e-14)
        assert float(hill.active_force_length(l, G)) == pytest.approx(ref, rel=1e-14)
    # default γ = 0.45 of the numpy function
    assert float(hill.active_force_length(1.3)) == pytest.approx(math.exp(-0.09 / 0.45), rel=1e-14)


@pytest.mark.parametrize("l", [1.05, 1.3, 1.5, 1.9, 2.4])
def test_passive_force_length_uses_k_pe_and_eps0(l):
    ref = (math.exp(KPE * (l - 1.0) / E0) - 1.0) / (math.exp(KPE) - 1.0)
    assert hill.nb_passive_force_length(l, KPE, E0) == pytest.approx(ref, rel=1e-13)
    assert float(hill.passive_force_length(l, KPE, E0)) == pytest.approx(ref, rel=1e-13)
    dflt = (math.exp(5.0 * (l - 1.0) / 0.6) - 1.0) / (math.exp(5.0) - 1.0)
    assert float(hill.passive_force_length(l)) == pytest.approx(dflt, rel=1e-13)


def test_passive_is_zero_for_slack_fibres():
    x = np.array([-0.5, 0.0, 0.4, 0.999, 1.0])
    np.testing.assert_array_equal(hill.passive_force_length(x, KPE, E0), 0.0)
    assert [hill.nb_passive_force_length(v, KPE, E0) for v in x] == [0.0] * 5
    # at ε0 strain the passive force is F0 (f_PE = 1)
    assert hill.nb_passive_force_length(1.0 + E0, KPE, E0) == pytest.approx(1.0, rel=1e-14)


@pytest.mark.parametrize("F", [0.05, 0.3, 0.7, 0.95, 1.05, 1.3, 1.55])
def test_force_velocity_inverts_thelen_with_other_constants(F):
    v = _thelen_v(F, AF, FLEN)
    assert hill.nb_force_velocity(v, AF, FLEN) == pytest.approx(F, rel=1e-12)
    assert float(hill.force_velocity(v, AF, FLEN)) == pytest.approx(F, rel=1e-12)


def test_force_velocity_branches_and_limits():
    v = np.array([-5.0, -1.5, -1.0, -0.999, 0.0, 1e-3, 0.5, 3.0, 1e9])
    f_nb = np.array([hill.nb_force_velocity(x, AF, FLEN) for x in v])
    f_np = hill.force_velocity(v, AF, FLEN)
    # faster than v_max: no force; at v = 0: isometric; very fast lengthening: f_len
    for f in (f_nb, f_np):
        assert f[0] == f[1] == f[2] == 0.0
        assert f[4] == 1.0
        assert f[8] == pytest.approx(FLEN, rel=1e-6)
        assert 0.0 < f[3] < 1e-2 and 1.0 < f[5] < f[6] < f[7] < FLEN
    np.testing.assert_allclose(f_np, f_nb, rtol=1e-14, atol=0)
    # slopes at 0: 1 + 1/A_f shortening, 2 + 2/A_f lengthening (Thelen)
    h = 1e-8
    assert (1.0 - hill.nb_force_velocity(-h, AF, FLEN)) / h == pytest.approx(1 + 1 / AF, rel=1e-6)
    assert (hill.nb_force_velocity(h, AF, FLEN) - 1.0) / h == pytest.approx(2 + 2 / AF, rel=1e-6)


def _forward(l_m, phi, l_ts, ldot):
    """l_mt, h and the expected (l_m, cos φ, v_m) of a fibre of length l_m at pennation φ."""
    return l_ts + l_m * math.cos(phi), l_m * math.sin(phi), (l_m, math.cos(phi), math.cos(phi) * ldot)


@pytest.mark.parametrize("l_m,phi,ldot", [(0.1, 0.3, 0.2), (0.08, 0.6, -0.4), (0.2, 0.0, 0.1), (0.05, 1.2, 0.7)])
def test_fibre_from_a_forward_construction(l_m, phi, ldot):
    l_ts = 0.25
    l_mt, h, ref = _forward(l_m, phi, l_ts, ldot)
    np.testing.assert_allclose(hill.nb_fibre(l_mt, ldot, l_ts, h), ref, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose([float(v) for v in hill.fibre(l_mt, ldot, l_ts, h)], ref, rtol=1e-12, atol=1e-15)


def test_fibre_slack_tendon_and_degenerate_fibre():
    # slack tendon (l_mt < l_ts): the fibre stands at 90°, l_m = h, no velocity
    for out in (hill.nb_fibre(0.2, 0.3, 0.25, 0.04), hill.fibre(0.2, 0.3, 0.25, 0.04)):
        np.testing.assert_allclose([float(v) for v in out], [0.04, 0.0, 0.0], rtol=1e-15, atol=0)
    # no length at all: the tiny floor, no cosine
    for out in (hill.nb_fibre(0.25, 0.3, 0.25, 0.0), hill.fibre(0.25, 0.3, 0.25, 0.0)):
        assert [float(v) for v in out] == [1e-12, 0.0, 0.0]
    # a fibre exactly at the floor (1e-12 m, parallel) is a real one: cos φ = 1
    for out in (hill.nb_fibre(1e-12, 0.3, 0.0, 0.0), hill.fibre(1e-12, 0.3, 0.0, 0.0)):
        np.testing.assert_allclose([float(v) for v in out], [1e-12, 1.0, 0.3], rtol=1e-12)


def _params():
    names = ("m1", "m2", "m3")
    return MuscleParameters(names, F0=[800.0, 1500.0, 300.0], l0=[0.1, 0.08, 0.2], l_ts=[0.25, 0.3, 0.1],
                            phi0=[0.2, 0.35, 0.05],
                            constants=HillConstants(gamma=G, k_pe=KPE, eps0=E0, A_f=AF, f_len=FLEN, vmax_per_l0=8.0))


def _expected_parts(p, l_m, ldot):
    """(F_a, F_p, l_mt) per muscle at fibre lengths l_m, from the forward geometry and Thelen's curves."""
    h = p.l0 * np.sin(p.phi0)
    phi = np.arcsin(h / l_m)
    c = np.cos(phi)
    l_mt = p.l_ts + l_m * c
    ln = l_m / p.l0
    fl = np.exp(-(ln - 1) ** 2 / G)
    fpe = np.where(ln > 1, (np.exp(KPE * (ln - 1) / E0) - 1) / (np.exp(KPE) - 1), 0.0)
    # f_V by solving Thelen's v(F) = ṽ for F (0 < F < f_len)
    fv = np.array([brentq(lambda F: _thelen_v(F, AF, FLEN) - v, 1e-12, FLEN - 1e-12, xtol=1e-15, rtol=1e-15)
                   for v in c * ldot / (8.0 * p.l0)])
    return p.F0 * fl * fv * c, p.F0 * fpe * c, l_mt


def test_force_parts_and_eq2_numpy_and_kernel():
    p = _params()
    l_m = np.array([0.12, 0.07, 0.25])          # stretched (passive on), short, stretched
    ldot = np.array([-0.3, 0.2, 0.5])            # shortening, lengthening, lengthening
    fa_ref, fp_ref, l_mt = _expected_parts(p, l_m, ldot)
    assert np.all(fp_ref[[0, 2]] > 0) and fp_ref[1] == 0
    fa, fp = hill.mtu_force_parts(l_mt, ldot, p)
    np.testing.assert_allclose(fa, fa_ref, rtol=1e-11)
    np.testing.assert_allclose(fp, fp_ref, rtol=1e-11)
    a, alpha = np.array([0.3, 0.8, 0.5]), 1.7
    F_ref = alpha * (a * fa_ref + fp_ref)
    np.testing.assert_allclose(hill.mtu_force(a, l_mt, ldot, p, alpha), F_ref, rtol=1e-11)
    np.testing.assert_allclose(hill.mtu_force(a, l_mt, ldot, p), F_ref / alpha, rtol=1e-11)
    k = p.constants
    for m in range(3):
        args = (l_mt[m], ldot[m], p.F0[m], p.l0[m], p.l_ts[m], p.thickness[m], p.vmax[m],
                k.gamma, k.k_pe, k.eps0, k.A_f, k.f_len)
        np.testing.assert_allclose(hill.nb_mtu_force_parts(*args), [fa_ref[m], fp_ref[m]], rtol=1e-11)
        assert hill.nb_mtu_force(a[m], alpha, *args) == pytest.approx(F_ref[m], rel=1e-11)


def test_force_of_a_slack_tendon_is_zero_in_the_kernel():
    p = _params()
    k = p.constants
    for m in range(3):
        args = (p.l_ts[m] - 0.02, 0.4, p.F0[m], p.l0[m], p.l_ts[m], p.thickness[m], p.vmax[m],
                k.gamma, k.k_pe, k.eps0, k.A_f, k.f_len)
        assert hill.nb_mtu_force_parts(*args) == (0.0, 0.0)
        assert hill.nb_mtu_force(0.7, 1.3, *args) == 0.0
