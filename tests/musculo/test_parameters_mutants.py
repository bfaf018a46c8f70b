"""Muscle parameters (Xu 2023 eqs. (2)-(4)): the table against its sources, Thelen 2003's constants,
the derived quantities and the validation bounds, at their edges."""

from __future__ import annotations

import math

import numpy as np
import pytest

from aan._validate import ConfigError
from aan.musculo.geometry import MUSCLES
from aan.musculo.parameters import MUSCLE_TABLE, HillConstants, MuscleParameters

#: optimal_fiber_length, tendon_slack_length, pennation_angle_at_optimal of the right-leg
#: Millard2012EquilibriumMuscle entries of Rajagopal2015.osim (github.com/stanfordnmbl/coupled-exo-sim,
#: read from the file at commit de55d59; the same numbers as at 1e6a6ba)
RAJAGOPAL = {
    "bflh_r": (0.0976, 0.325226647516457, 0.17591823),
    "bfsh_r": (0.1103, 0.105817218589115, 0.26422317),
    "glmax1_r": (0.147, 0.0488408889462853, 0.35401178),
    "glmax2_r": (0.157, 0.0678871511792641, 0.36738206),
    "glmax3_r": (0.167, 0.0697166058843707, 0.38241613),
    "iliacus_r": (0.1066, 0.0961207083983258, 0.27991397),
    "psoas_r": (0.1169, 0.0995431658555083, 0.21552513),
    "recfem_r": (0.0759, 0.448493537399412, 0.2170149),
    "sart_r": (0.403, 0.123999830194402, 0.02613542),
    "semimem_r": (0.069, 0.347585979533214, 0.25456146),
    "semiten_r": (0.193, 0.24719894503751, 0.241295),
    "vasint_r": (0.0993, 0.202210670345763, 0.06309973),
    "vaslat_r": (0.0994, 0.220601284834603, 0.25286729),
    "vasmed_r": (0.0968, 0.199904270842317, 0.42222253),
}


def test_table_lengths_and_pennation_are_rajagopals():
    assert set(MUSCLE_TABLE) == set(RAJAGOPAL)
    p = MuscleParameters.default()
    for i, m in enumerate(p.names):
        l0, lts, phi0 = RAJAGOPAL[m]
        assert p.l0[i] == pytest.approx(l0, rel=1e-12), m
        assert p.l_ts[i] == pytest.approx(lts, rel=1e-12), m
        assert p.phi0[i] == pytest.approx(phi0, rel=1e-12), m
    # MyoLeg forces: a few hundred N (sartorius) to several kN (vastus lateralis)
    assert np.all((p.F0 > 200.0) & (p.F0 < 6000.0))
    assert p.F0[p.names.index("vaslat_r")] == pytest.approx(5318.07, rel=1e-12)
    assert p.F0[p.names.index("sart_r")] == pytest.approx(245.514, rel=1e-12)


def test_default_follows_the_requested_names_and_order():
    names = ("vasmed_r", "sart_r", "glmax1_r")
    p = MuscleParameters.default(names)
    assert p.names == names and p.n_muscles == 3
    for i, m in enumerate(names):
        np.testing.assert_array_equal([p.F0[i], p.l0[i], p.l_ts[i], p.phi0[i]], MUSCLE_TABLE[m])
    assert MuscleParameters.default().names == MUSCLES
    k = HillConstants(gamma=0.5)
    assert MuscleParameters.default(names, k).constants is k
    assert MuscleParameters.default(names).constants == HillConstants()


def test_thelen_2003_young_adult_constants():
    k = HillConstants()
    assert (k.gamma, k.k_pe, k.eps0, k.A_f, k.f_len, k.vmax_per_l0) == (0.45, 5.0, 0.6, 0.25, 1.4, 10.0)


def test_thickness_and_vmax():
    p = MuscleParameters(("a", "b"), [100.0, 200.0], [0.1, 0.2], [0.3, 0.4], [0.0, math.pi / 6],
                         HillConstants(vmax_per_l0=7.0))
    np.testing.assert_allclose(p.thickness, [0.0, 0.1], rtol=1e-15, atol=1e-18)   # l0 sin φ0
    np.testing.assert_allclose(p.vmax, [0.7, 1.4], rtol=1e-15)                     # 7 l0 per second


def test_scaled_multiplies_F0_only():
    p = MuscleParameters.default(("sart_r", "vaslat_r"))
    s = p.scaled(F0=[0.5, 2.0])
    np.testing.assert_allclose(s.F0, [0.5 * 245.514, 2.0 * 5318.07], rtol=1e-15)
    for f in ("l0", "l_ts", "phi0"):
        np.testing.assert_array_equal(getattr(s, f), getattr(p, f))
    assert s.names == p.names and s.constants is p.constants
    np.testing.assert_array_equal(p.scaled().F0, p.F0)


def _p(**kw):
    base = dict(names=("a", "b"), F0=[100.0, 200.0], l0=[0.1, 0.2], l_ts=[0.3, 0.4], phi0=[0.1, 0.2])
    base.update(kw)
    return MuscleParameters(**base)


def test_bounds_at_their_edges():
    # φ0 = 0 is allowed (parallel fibres), φ0 just below π/2 too; φ0 = π/2 and < 0 are not
    assert _p(phi0=[0.0, 1.5]).phi0[0] == 0.0
    assert _p(phi0=[0.0, math.pi / 2 - 1e-9]).phi0[1] < math.pi / 2
    for bad in ([0.0, math.pi / 2], [-1e-12, 0.2], [0.1, 1.6], [0.1, 2.0]):
        with pytest.raises(ConfigError, match="phi0 must lie in"):
            _p(phi0=bad)
    # F0, l0, l_ts must be strictly positive: zero is refused, tiny positive accepted
    for f in ("F0", "l0", "l_ts"):
        with pytest.raises(ConfigError, match=f"{f} must be > 0"):
            _p(**{f: [0.0, 1.0]})
        with pytest.raises(ConfigError, match=f"{f} must be > 0"):
            _p(**{f: [1.0, -1.0]})
        assert _p(**{f: [1e-9, 1.0]}).n_muscles == 2
    with pytest.raises(ConfigError, match=r"F0 must have shape \(2,\)"):
        _p(F0=[1.0, 2.0, 3.0])
    with pytest.raises(ConfigError, match="phi0 must be finite"):
        _p(phi0=[0.1, np.inf])


def test_names_distinct_and_non_empty():
    with pytest.raises(ConfigError, match="distinct and non-empty"):
        _p(names=("a", "a"))
    with pytest.raises(ConfigError, match="distinct and non-empty"):
        MuscleParameters((), [], [], [], [])
    assert _p(names=["x", "y"]).names == ("x", "y")   # a list becomes a tuple
    with pytest.raises(ConfigError, match="constants must be HillConstants"):
        _p(constants={"gamma": 0.45})
    with pytest.raises(ConfigError, match="no parameters"):
        MuscleParameters.default(("sart_r", "nosuch_r"))


def test_columns_are_read_only_copies():
    F0 = np.array([100.0, 200.0])
    p = _p(F0=F0)
    F0[0] = 5.0
    assert p.F0[0] == 100.0
    for f in ("F0", "l0", "l_ts", "phi0"):
        assert not getattr(p, f).flags.writeable


def test_hill_constants_validation_edges():
    with pytest.raises(ConfigError, match="f_len must be > 1"):
        HillConstants(f_len=1.0)
    assert HillConstants(f_len=1.0 + 1e-9).f_len > 1.0
    for name in ("gamma", "k_pe", "eps0", "A_f", "vmax_per_l0", "f_len"):
        with pytest.raises(ConfigError, match=name):
            HillConstants(**{name: 0.0})
        with pytest.raises(ConfigError, match=name):
            HillConstants(**{name: -1.0})
    assert isinstance(HillConstants(gamma=1).gamma, float)


def test_parameters_compare_by_identity_and_hash():
    """Array fields have no scalar ==: parameter sets compare by identity and can key a dict (a cache)."""
    p, q = MuscleParameters.default(), MuscleParameters.default()
    assert p == p and p != q and not (p == q)
    cache = {p: "p", q: "q"}
    assert cache[p] == "p" and cache[q] == "q" and len({p, q, p}) == 2
