"""Muscle parameters and the EMG channel map, checked against MuJoCo's MyoLeg model."""

from __future__ import annotations

import numpy as np
import pytest

from aan._validate import ConfigError
from aan.musculo import CHANNELS, MUSCLES, HillConstants, MuscleParameters, channel_matrix
from aan.musculo.parameters import MUSCLE_TABLE

#: muscles whose MuJoCo fibre range is not clipped to MyoLeg's [0.1, 1.8]
UNCLIPPED = ("glmax1_r", "glmax2_r", "bfsh_r", "iliacus_r", "psoas_r", "sart_r", "vasmed_r", "semiten_r")


def test_F0_is_myoleg_gainprm(kin):
    info = kin.muscle_info()
    p = MuscleParameters.default()
    np.testing.assert_allclose(p.F0, info["gainprm"][:, 2], rtol=1e-6)  # MuJoCo stores float32-ish text


def test_rajagopal_l0_and_lts_match_myoleg_encoding(kin):
    """MuJoCo's lengthrange/range imply a rigid-tendon L0 and l_ts equal to Rajagopal's numbers."""
    info = kin.muscle_info()
    g, lr = info["gainprm"], info["lengthrange"]
    L0 = (lr[:, 1] - lr[:, 0]) / (g[:, 1] - g[:, 0])
    lts = lr[:, 0] - g[:, 0] * L0
    p = MuscleParameters.default()
    for m in UNCLIPPED:
        i = MUSCLES.index(m)
        assert 0.1 < g[i, 0] and g[i, 1] < 1.8
        assert abs(L0[i] - p.l0[i]) < 1e-4, (m, L0[i], p.l0[i])
        assert abs(lts[i] - p.l_ts[i]) < 1e-4, (m, lts[i], p.l_ts[i])


def test_neutral_fibre_lengths_are_physiological(geometry):
    p = MuscleParameters.default()
    l, _ = geometry.evaluate(0.0, 0.0)
    x = l - p.l_ts
    l_norm = np.sqrt(x * x + p.thickness ** 2) / p.l0
    print("\nnormalised fibre length at q = 0:", dict(zip(MUSCLES, l_norm.round(3))))
    assert np.all((l_norm > 0.5) & (l_norm < 1.5))


def test_parameter_validation_names_the_field():
    p = MuscleParameters.default()
    with pytest.raises(ConfigError, match="F0"):
        MuscleParameters(p.names, -p.F0, p.l0, p.l_ts, p.phi0)
    with pytest.raises(ConfigError, match="phi0"):
        MuscleParameters(p.names, p.F0, p.l0, p.l_ts, p.phi0 + 2.0)
    with pytest.raises(ConfigError, match=r"l0 must have shape \(14,\)"):
        MuscleParameters(p.names, p.F0, p.l0[:3], p.l_ts, p.phi0)
    with pytest.raises(ConfigError, match="l_ts must be finite"):
        MuscleParameters(p.names, p.F0, p.l0, np.full(14, np.nan), p.phi0)
    with pytest.raises(ConfigError, match="f_len"):
        HillConstants(f_len=0.9)
    with pytest.raises(ConfigError, match="no parameters"):
        MuscleParameters.default(("nosuch_r",))
    assert set(MUSCLE_TABLE) == set(MUSCLES)
    np.testing.assert_allclose(p.scaled(F0=0.5).F0, 0.5 * p.F0)


def test_channel_matrix():
    S = channel_matrix()
    assert S.shape == (len(MUSCLES), len(CHANNELS)) == (14, 9)
    np.testing.assert_allclose(S.sum(axis=1), 1.0)
    assert np.all(S.sum(axis=0) >= 1.0)  # every electrode drives at least one muscle
    col = {c: j for j, c in enumerate(CHANNELS)}
    row = {m: i for i, m in enumerate(MUSCLES)}
    for m in ("glmax1_r", "glmax2_r", "glmax3_r"):
        assert S[row[m], col["glmax"]] == 1.0
    assert S[row["bfsh_r"], col["bflh"]] == 1.0
    assert S[row["iliacus_r"], col["iliopsoas"]] == S[row["psoas_r"], col["iliopsoas"]] == 1.0
    assert S[row["vasint_r"], col["vasmed"]] == S[row["vasint_r"], col["vaslat"]] == 0.5
    with pytest.raises(ConfigError, match="needs channel"):
        channel_matrix(channels=CHANNELS[:-1])
