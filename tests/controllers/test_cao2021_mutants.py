"""Cao 2021 interaction factors: what the mutation run (docs/mutation.md) found untested.

The library defaults of the factors, which the scenario registry does not pass through when
a factor is built directly: TorqueFactor's τ* = 4 N m (the scenario's default too, "not
given in the paper") and ErrorFactor's first-trial w₁ = 0.4 (Cao §3.4, see its docstring).

Oracles by hand: σ(x) = 1 / (1 + e^−x); σ(0) = 1/2, σ(−4) = 1 / (1 + e⁴) = 0.0179862099620915...
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from aan.controllers import ErrorFactor, TorqueFactor
from aan.sim import TrialSummary


def _torque_summary(t1, t2):
    return TrialSummary(0, ("tau_h1", "tau_h2"), np.array([[t1, t2]]), np.zeros((1, 2)), np.zeros((1, 2)),
                        np.zeros((1, 4)))


def test_torque_factor_default_tau_star_is_4():
    # a trial-mean torque of (0, 4) N m has norm 4 = τ*: w = σ(0) = 1/2
    assert TorqueFactor().update(_torque_summary(0.0, 4.0))[0] == pytest.approx(0.5, rel=1e-15)
    assert TorqueFactor().first(1)[0] == pytest.approx(1.0 / (1.0 + math.e ** 4), rel=1e-14)
    assert TorqueFactor().first(1)[0] == pytest.approx(0.017986209962091559, rel=1e-12)


def test_error_factor_default_first_w_is_04():
    assert ErrorFactor().first(3).tolist() == [0.4, 0.4, 0.4]


def test_fixed_factor_default_is_cao_31_w_04():
    from aan.controllers import FixedFactor

    assert FixedFactor().first(2).tolist() == [0.4, 0.4]


@pytest.mark.parametrize("w_first", [0.0, 1.0, 1.5])
def test_error_factor_w_first_must_lie_in_the_open_unit_interval(w_first):
    from aan._validate import ConfigError

    with pytest.raises(ConfigError, match="w_first"):
        ErrorFactor(w_first=w_first)


def test_torque_factor_w_first_must_lie_in_the_open_unit_interval():
    from aan._validate import ConfigError

    for w_first in (0.0, 1.0):
        with pytest.raises(ConfigError, match="w_first"):
            TorqueFactor(4.0, w_first=w_first)


def test_factors_are_immutable():
    # a factor is a shared strategy: CaoController keeps the one it is given
    import dataclasses

    from aan.controllers import FixedFactor

    for f, field in ((FixedFactor(0.4), "w"), (TorqueFactor(4.0), "tau_star"), (ErrorFactor(), "r_star")):
        with pytest.raises(dataclasses.FrozenInstanceError):
            setattr(f, field, 0.5)


def test_initial_stiffness_symmetry_tolerance_has_an_absolute_floor():
    # |K0| <= 1: the tolerance is 1e-12 absolute, so an asymmetry of 5e-13 is rounding, not an error
    from aan._validate import ConfigError
    from aan.controllers import CaoController

    CaoController(stiffness_initial=[[2e-3, 5e-13], [0.0, 1e-3]])
    with pytest.raises(ConfigError, match="symmetric"):
        CaoController(stiffness_initial=[[2e-3, 5e-12], [0.0, 1e-3]])
