"""mAAN baseline of Cao 2021 eq. (31) (Pehlivan et al. 2016): every term of the law and of the gain update.

Oracles (no value here was copied from a run of the code):

* hand values of eq. (31)'s growth factor 1 + x_{k−1} at points where each term (the sign of the
  exponent, the ratio, the floors) changes the answer, in both the printed and the converging reading;
* hand values of the torque law at one state with a non-symmetric K (K₁₂ ≠ K₂₁), for the passivity
  form and the printed form, from a hand-chosen M, C, G (the law only sees them through ``d``);
* the adapter against a hand-built sequence of trial summaries (every statistic distinct, so
  reading the wrong one changes the answer);
* in the engine: the gain recomputed from the recorded errors by eq. (31) typed here from the paper,
  the steady state K s = τ of M ṡ + C s + K s = τ, and the paper's final gain 12.501 I = τ/r*.
"""

from __future__ import annotations

import inspect

import numpy as np
import pytest

from aan._validate import ConfigError
from aan.controllers import pehlivan2016
from aan.controllers.pehlivan2016 import MinimalAANController, growth_factor, mann_law
from aan.sim import TrialSummary

LAW_ARGS = ("pc", "pst", "t", "trial", "x", "oz", "r", "tau_meas", "kprev", "d", "u", "sig", "pout", "w")


# ---------------------------------------------------------------------------
# eq. (31): K_k = (1 + x_{k−1}) K_{k−1}
# ---------------------------------------------------------------------------
def test_growth_factor_printed_exponent_hand_value():
    """r̄_{k−1} = 1.2, r̄_{k−2} = 1.5, r* = 0.8 (the issue's point), exponent sign(r* − r̄_{k−1}) = sign(−0.4) = −1:

    x = (1.2 − 0.8)/0.8 · (|0.4|/|0.7|)^(−1) = 0.5 · 1.75 = 0.875, so 1 + x = 1.875.
    The converging reading (exponent +1) gives x = 0.5 · 4/7 = 2/7, 1 + x = 9/7.
    """
    assert growth_factor(1.2, 1.5, 0.8, exponent="printed") == pytest.approx(1.875, rel=1e-14)
    assert growth_factor(1.2, 1.5, 0.8) == pytest.approx(1.875, rel=1e-14)  # printed is the function's default
    assert growth_factor(1.2, 1.5, 0.8, exponent="converging") == pytest.approx(9.0 / 7.0, rel=1e-14)


def test_growth_factor_below_r_star_both_readings_agree():
    """r̄_{k−1} = 0.6 < r* = 0.8, r̄_{k−2} = 0.4: sign(0.2) = +1, so both readings give
    x = (−0.2/0.8) · (0.2/0.4)¹ = −0.125, 1 + x = 0.875 (an inverted ratio would give 0.5)."""
    for exponent in ("printed", "converging"):
        assert growth_factor(0.6, 0.4, 0.8, exponent=exponent) == pytest.approx(0.875, rel=1e-14)


def test_growth_factor_first_update_ratio_is_one():
    """No r̄_{k−2}: ratio 1, so 1 + x = 1 + (1.2 − 0.8)/0.8 = 1.5 (and 1 − 0.25 = 0.75 below r*)."""
    np.testing.assert_allclose(growth_factor([1.2, 0.6], None, 0.8), [1.5, 0.75], rtol=1e-14)
    np.testing.assert_allclose(growth_factor([1.2, 0.6], None, 0.8, exponent="converging"), [1.5, 0.75],
                               rtol=1e-14)


def test_growth_factor_ratio_floor():
    """r̄_{k−2} = r* makes the printed denominator 0; floored at 0.1 it is 0.1:

    printed: ratio = (0.4/0.1)^(−1) = 0.25, x = 0.5 · 0.25 → 1.125;
    converging: ratio = 4, x = 2 → 3.
    """
    assert growth_factor(1.2, 0.8, 0.8, ratio_floor=0.1) == pytest.approx(1.125, rel=1e-14)
    assert growth_factor(1.2, 0.8, 0.8, ratio_floor=0.1, exponent="converging") == pytest.approx(3.0, rel=1e-14)
    # default floor 1e-6: printed ratio 2.5e-6, converging ratio 4e5
    assert growth_factor(1.2, 0.8, 0.8) == pytest.approx(1.0 + 0.5 * 2.5e-6, rel=1e-14)
    assert growth_factor(1.2, 0.8, 0.8, exponent="converging") == pytest.approx(1.0 + 0.5 * 4e5, rel=1e-12)


def test_growth_factor_min_growth_floor():
    """r̄_{k−1} = 0, r̄_{k−2} = 1, r* = 0.8: x = −1 · (0.8/0.2)¹ = −4, 1 + x = −3 → floored."""
    assert growth_factor(0.0, 1.0, 0.8) == pytest.approx(1e-3, rel=1e-14)
    assert growth_factor(0.0, 1.0, 0.8, min_growth=0.05) == pytest.approx(0.05, rel=1e-14)
    # a milder drop is not floored: r̄ = 0.4, r̄₂ = 1.2: x = −0.5 · (0.4/0.4) = −0.5
    assert growth_factor(0.4, 1.2, 0.8, min_growth=0.05) == pytest.approx(0.5, rel=1e-14)


def test_growth_factor_is_batched_elementwise():
    got = growth_factor(np.array([1.2, 0.6, 0.0]), np.array([1.5, 0.4, 1.0]), 0.8)
    np.testing.assert_allclose(got, [1.875, 0.875, 1e-3], rtol=1e-14)


# ---------------------------------------------------------------------------
# the torque law
# ---------------------------------------------------------------------------
# hand-chosen M, C, G in the mcg layout [M11, M12, M22, C11, C12, C21, C22, G1, G2]
D_HAND = np.array([2.0, 0.3, 1.0, 0.1, -0.2, 0.4, 0.05, 1.5, -0.7])
X_HAND = np.array([1.2, 0.4, 0.5, -0.3])
R_HAND = np.array([1.0, 0.7, 0.1, 0.2, 0.5, -0.1])   # q_d, q̇_d, q̈_d
K_HAND = (4.0, 1.0, 0.5, 3.0)                           # K11, K12, K21, K22 (non-symmetric on purpose)


def call_mann(law, x=X_HAND, r=R_HAND, K=K_HAND, d=D_HAND):
    pc = np.r_[K, 1.0 if law == "printed" else 0.0]
    u = np.full(2, np.nan)
    sig = np.full(len(pehlivan2016.SIGNALS), np.nan)
    mann_law(pc, np.zeros(1), 0.0, 0.0, np.ascontiguousarray(x, float), 4, np.asarray(r, float), np.zeros(2),
             np.zeros(1), np.asarray(d, float), u, sig, np.zeros(1), np.zeros(1))
    return u, sig


def test_mann_law_kernel_abi():
    assert tuple(inspect.signature(mann_law.py_func).parameters) == LAW_ARGS


def test_mann_law_passivity_form_hand_value():
    """q_e = (0.2, −0.3), q̇_e = (0.4, −0.5), s = (0.6, −0.8), K s = (2.4 − 0.8, 0.3 − 2.4) = (1.6, −2.1).

    Passivity form: q̇_r = q̇_d − q_e = (−0.1, 0.5), q̈_r = q̈_d − q̇_e = (0.1, 0.4);
    M q̈_r = (0.2 + 0.12, 0.03 + 0.4) = (0.32, 0.43); C q̇_r = (−0.01 − 0.1, −0.04 + 0.025) = (−0.11, −0.015);
    τ = −K s + M q̈_r + C q̇_r + G = (−1.6 + 0.32 − 0.11 + 1.5, 2.1 + 0.43 − 0.015 − 0.7) = (0.11, 1.815).
    """
    u, sig = call_mann("passivity")
    np.testing.assert_allclose(u, [0.11, 1.815], rtol=0, atol=1e-13)
    np.testing.assert_allclose(sig, [0.6, -0.8, 1.0, np.sqrt(0.13), *K_HAND], rtol=1e-14, atol=1e-15)


def test_mann_law_printed_form_hand_value():
    """Eq. (31) as printed: M(q̈_d + q̇_e) + C(q̇_d + q_e) + g − K s.

    q̈_d + q̇_e = (0.9, −0.6): M· = (1.8 − 0.18, 0.27 − 0.6) = (1.62, −0.33);
    q̇_d + q_e = (0.3, −0.1): C· = (0.03 + 0.02, 0.12 − 0.005) = (0.05, 0.115);
    τ = (−1.6 + 1.62 + 0.05 + 1.5, 2.1 − 0.33 + 0.115 − 0.7) = (1.57, 1.185).
    """
    u, sig = call_mann("printed")
    np.testing.assert_allclose(u, [1.57, 1.185], rtol=0, atol=1e-13)
    np.testing.assert_allclose(sig[:4], [0.6, -0.8, 1.0, np.sqrt(0.13)], rtol=1e-14)


def test_controller_packs_the_law_flag_and_the_gain_row_major():
    """pc = [K11, K12, K21, K22, printed?] with K₁ = gain_initial (a non-symmetric K₁ pins the order)."""
    K1 = [[2.0, 0.5], [0.3, 1.0]]
    for law, flag in (("passivity", 0.0), ("printed", 1.0)):
        pc, rec = MinimalAANController(gain_initial=K1, law=law).adapter(2).before_trial(0, [])
        np.testing.assert_array_equal(pc, [[2.0, 0.5, 0.3, 1.0, flag]] * 2)
        np.testing.assert_array_equal(rec["gain_growth"], [1.0, 1.0])


# ---------------------------------------------------------------------------
# the adapter: which statistic is r̄, and K_k = (1 + x) K_{k−1} over trials
# ---------------------------------------------------------------------------
def _summary(i, r, decoy=(100.0, 200.0, 300.0)):
    """A trial summary whose ``final s_norm`` is r; every other (statistic, signal) holds a decoy."""
    names = pehlivan2016.SIGNALS
    mean = np.full((1, len(names)), decoy[0])
    rms = np.full((1, len(names)), decoy[1])
    final = np.full((1, len(names)), decoy[2])
    final[0, names.index("s_norm")] = r
    return TrialSummary(i, names, mean, rms, final, np.zeros((1, 4)))


@pytest.mark.parametrize("exponent, growth3", [("printed", 1.875), ("converging", 9.0 / 7.0)])
def test_adapter_multiplies_the_gain_by_eq31_factors(exponent, growth3):
    """r̄ = final ‖s‖ of trials 1–3 = 1.5, 1.2, 0.6 (r* = 0.8):

    trial 2: first update, 1 + 0.7/0.8 = 1.875; trial 3: growth_factor(1.2, 1.5) = 1.875 (printed) or 9/7;
    trial 4: growth_factor(0.6, 1.2): x = −0.25 · (0.2/0.4)¹ = −0.125 → 0.875 (both readings).
    """
    K1 = np.array([[2.0, 0.5], [0.3, 1.0]])
    ad = MinimalAANController(gain_initial=K1, exponent=exponent, error_signal="s_norm_end").adapter(1)
    hist = []
    expected_growth = [1.0, 1.875, growth3, 0.875]
    K = K1.copy()
    for i, r in enumerate([1.5, 1.2, 0.6, None]):
        pc, rec = ad.before_trial(i, hist)
        K = K * expected_growth[i]
        assert rec["gain_growth"][0] == pytest.approx(expected_growth[i], rel=1e-14)
        np.testing.assert_allclose(pc[0, :4], K.ravel(), rtol=1e-14)
        assert rec["K11_trial"][0] == pytest.approx(K[0, 0], rel=1e-14)
        if r is not None:
            hist.append(_summary(i, r))


@pytest.mark.parametrize("error_signal, stat, signal", [("s_norm_end", "final", "s_norm"),
                                                        ("s_norm_mean", "mean", "s_norm"),
                                                        ("s_norm_rms", "rms", "s_norm"),
                                                        ("e_norm_mean", "mean", "e_norm"),
                                                        ("e_norm_end", "final", "e_norm")])
def test_adapter_reads_the_named_error_statistic(error_signal, stat, signal):
    """Only the named (statistic, signal) holds r̄ = 1.2; the first update then gives 1 + 0.4/0.8 = 1.5
    (a decoy ≥ 100 read instead would give ≥ 125)."""
    names = pehlivan2016.SIGNALS
    tables = {k: np.full((1, len(names)), v) for k, v in (("mean", 100.0), ("rms", 200.0), ("final", 300.0))}
    tables[stat][0, names.index(signal)] = 1.2
    summ = TrialSummary(0, names, tables["mean"], tables["rms"], tables["final"], np.zeros((1, 4)))
    ad = MinimalAANController(error_signal=error_signal).adapter(1)
    ad.before_trial(0, [])
    pc, rec = ad.before_trial(1, [summ])
    assert rec["gain_growth"][0] == pytest.approx(1.5, rel=1e-14)
    np.testing.assert_allclose(pc[0, :4], [1.5, 0.0, 0.0, 1.5], rtol=1e-14)


def test_bad_configuration_names_the_field():
    for kw, field in (({"exponent": "inverted"}, "exponent"), ({"law": "literal"}, "law"),
                      ({"error_signal": "q1_end"}, "error_signal"), ({"r_star": 0.0}, "r_star")):
        with pytest.raises(ConfigError, match=field):
            MinimalAANController(**kw)


# ---------------------------------------------------------------------------
# in the engine (Cao 2021 §3.4, τ_i = [10, 0])
# ---------------------------------------------------------------------------
def eq31(r_prev, r_prev2, r_star, printed):
    """Eq. (31) typed from the paper: 1 + (r̄₁ − r*)/r* · (|r̄₁ − r*| / |r̄₂ − r*|)^{sign(r* − r̄₁) or 1}."""
    if r_prev2 is None:
        return 1.0 + (r_prev - r_star) / r_star
    p = np.sign(r_star - r_prev) if printed else 1.0
    return 1.0 + (r_prev - r_star) / r_star * (abs(r_prev - r_star) / abs(r_prev2 - r_star)) ** p


MANN_READINGS = {
    # (overrides, statistic, signal, printed exponent, passivity law)
    "default": ({}, "mean", "e_norm", False, True),
    "end": ({"mann_error_signal": "e_norm_end"}, "final", "e_norm", False, True),
    "printed exponent": ({"mann_exponent": "printed"}, "mean", "e_norm", True, True),
    "literal": ({"mann_law": "printed", "mann_exponent": "printed", "mann_error_signal": "s_norm_mean"},
                "mean", "s_norm", True, False),
}


@pytest.mark.parametrize("reading", list(MANN_READINGS))
def test_engine_gain_follows_eq31_from_the_recorded_errors(scenario_results, reading):
    """K_k = (1 + x_{k−1}) K_{k−1}, K₁ = I, with x from eq. (31) evaluated on the recorded r̄ of the previous
    trials; within a trial K is constant and a multiple of I; at each trial's end the loop is at rest, so
    K s = τ: s₁(T) = 10/K₁₁ (the passivity form from trial 1 on; the printed form, unstable at K = I, from
    trial 2 on, where K ≥ 10 I)."""
    overrides, stat, signal, printed, passivity = MANN_READINGS[reading]
    res = scenario_results("cao2021/3.4", overrides)["mann"]
    r = res.stat(stat, signal)[:, 0, 0]
    K11 = res.record("K11_trial")[:, 0]
    expected = [1.0]
    for k in range(1, 4):
        g = eq31(r[k - 1], r[k - 2] if k >= 2 else None, 0.8, printed)
        assert g > 1e-3  # the min_growth floor is not what is tested here
        expected.append(expected[-1] * g)
    np.testing.assert_allclose(K11, expected, rtol=1e-12)
    K = res.stat("mean", "K11", "K12", "K21", "K22")[:, 0, :]
    np.testing.assert_allclose(K, np.c_[K11, 0 * K11, 0 * K11, K11], rtol=1e-12, atol=0)
    s_end = res.stat("final", "s1", "s2")[:, 0, :]
    first = 0 if passivity else 1
    np.testing.assert_allclose(s_end[first:, 0], 10.0 / K11[first:], rtol=1e-3)
    np.testing.assert_allclose(s_end[first:, 1], 0.0, atol=1e-3)
    if reading == "printed exponent":  # the printed exponent is exercised: r̄ > r* where a ratio exists
        assert np.any(r[1:3] > 0.8)   # (in the literal reading r̄ < r* there, where both readings agree)


@pytest.mark.parametrize("reading", ["end", "literal"])
def test_engine_reaches_the_papers_final_gain_tau_over_r_star(scenario_results, reading):
    """Cao 2021 §3.4: the mAAN run ends at s = [0.800, 0] with mean K = 12.501 I, i.e. K = τ/r* = 10/0.8 I:
    the fixed point of eq. (31) (x = 0 at r̄ = r*) with K s = τ. Two readings get there (docs/reproduction.md)."""
    res = scenario_results("cao2021/3.4", MANN_READINGS[reading][0])["mann"]
    K = res.stat("mean", "K11", "K12", "K21", "K22")[-1, 0, :].reshape(2, 2)
    np.testing.assert_allclose(K, 12.501 * np.eye(2), atol=5e-3)   # paper prints 3 decimals
    np.testing.assert_allclose(res.stat("final", "s1", "s2")[-1, 0, :], [0.800, 0.0], atol=1e-3)
