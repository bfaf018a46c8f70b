"""EMG channel map of Xu et al. 2023 (Section 2) onto the MyoLeg muscles: the mapping as the module's
docstring states it (one electrode per muscle, the three glmax bundles and the two iliopsoas heads share
one, bfsh takes the biceps femoris electrode, vasint the mean of vasmed and vaslat), checked through
what it does to channel activations, in any channel order and for subsets of muscles."""

from __future__ import annotations

import numpy as np
import pytest

from aan._validate import ConfigError
from aan.musculo.channels import CHANNEL_SOURCES, CHANNELS, channel_matrix
from aan.musculo.geometry import MUSCLES

#: the paper's electrodes (hip: glmax, semimem, bflh, iliopsoas, sart, recfem; knee: recfem, vasmed,
#: vaslat, bflh, semimem, semiten), 9 distinct
PAPER_ELECTRODES = {"glmax", "semimem", "bflh", "iliopsoas", "sart", "recfem", "vasmed", "vaslat", "semiten"}

#: channel activations with distinct values, so that any wrong weight or column shows
A_CH = {"glmax": 0.11, "semimem": 0.23, "bflh": 0.37, "iliopsoas": 0.41, "sart": 0.53, "recfem": 0.61,
        "vasmed": 0.72, "vaslat": 0.86, "semiten": 0.97}

#: the muscle activation each MyoLeg muscle must get from A_CH (docstring of aan.musculo.channels)
EXPECTED = {"glmax1_r": 0.11, "glmax2_r": 0.11, "glmax3_r": 0.11, "semimem_r": 0.23, "bflh_r": 0.37,
            "bfsh_r": 0.37, "iliacus_r": 0.41, "psoas_r": 0.41, "sart_r": 0.53, "recfem_r": 0.61,
            "vasmed_r": 0.72, "vaslat_r": 0.86, "semiten_r": 0.97, "vasint_r": (0.72 + 0.86) / 2}


def _muscle_acts(S, channels):
    return S @ np.array([A_CH[c] for c in channels])


def test_channels_are_the_papers_nine_electrodes():
    assert len(CHANNELS) == 9 and set(CHANNELS) == PAPER_ELECTRODES
    assert set(CHANNEL_SOURCES) == set(MUSCLES)


def test_default_map_sends_each_electrode_to_its_muscles():
    S = channel_matrix()
    assert S.shape == (14, 9)
    got = dict(zip(MUSCLES, _muscle_acts(S, CHANNELS)))
    for m in MUSCLES:
        assert got[m] == pytest.approx(EXPECTED[m], abs=1e-15), m
    # a muscle's activation is a convex combination of channel activations
    assert np.all(S >= 0) and np.allclose(S.sum(axis=1), 1.0, rtol=0, atol=1e-15)
    # every channel drives its namesake muscle(s) with weight 1; only vasint mixes
    assert np.count_nonzero(S) == 15


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_map_follows_the_channel_and_muscle_order(seed):
    rng = np.random.default_rng(seed)
    channels = tuple(rng.permutation(CHANNELS))
    muscles = tuple(rng.permutation(MUSCLES))
    S = channel_matrix(muscles, channels)
    assert S.shape == (14, 9)
    np.testing.assert_allclose(_muscle_acts(S, channels), [EXPECTED[m] for m in muscles], rtol=0, atol=1e-15)


def test_subset_of_muscles_and_extra_channels():
    muscles = ("vasint_r", "bfsh_r", "psoas_r")
    channels = ("extra",) + CHANNELS  # an unused channel gets a zero column
    S = channel_matrix(muscles, channels)
    assert S.shape == (3, 10)
    assert np.all(S[:, 0] == 0.0)
    np.testing.assert_allclose(_muscle_acts(S[:, 1:], CHANNELS), [EXPECTED[m] for m in muscles], rtol=0, atol=1e-15)
    assert channel_matrix((), CHANNELS).shape == (0, 9)


def test_map_is_read_only():
    S = channel_matrix()
    assert not S.flags.writeable
    with pytest.raises(ValueError):
        S[0, 0] = 2.0


def test_unknown_muscle_and_missing_channel_are_refused():
    with pytest.raises(ConfigError, match="no EMG channel mapping for muscle 'nosuch_r'"):
        channel_matrix(("glmax1_r", "nosuch_r"))
    with pytest.raises(ConfigError, match="'vasint_r' needs channel 'vaslat'"):
        channel_matrix(("sart_r", "vasint_r"), ("sart", "vasmed"))
    # the channels a muscle needs suffice, others are not required
    S = channel_matrix(("sart_r", "vasint_r"), ("vaslat", "sart", "vasmed"))
    np.testing.assert_array_equal(S, [[0.0, 1.0, 0.0], [0.5, 0.0, 0.5]])
