"""The scenario registry: settings, validation, determinism, and the §3.2 reproduction.

Oracles: the settings' own declared types and ranges; bit-identical reruns; the
closed-form means of the §3.2 torque profile (continuous: 0.5 + 1.25 f;
sampled every 0.05 s including both ends: 0.5 + 2.5 f · 100/201) and the
numbers printed in Cao 2021 §3.2.
"""

from __future__ import annotations

import numpy as np
import pytest

import aan.scenarios as scenarios
from aan._validate import ConfigError
from aan.patients import CaoPiecewiseTorque
from aan.scenarios import Scenario, all_scenarios, register

IDS = ["cao2021/3.1", "cao2021/3.2", "cao2021/3.3", "cao2021/3.4", "han2023/case1", "han2023/case2",
       "han2023/case3", "han2023/subjects", "xu2023/gain-adaptation", "xu2023/subject1", "xu2023/subject2",
       "xu2023/subject3", "xu2023/table1"]
CAO_FAST = {"trials": 2, "trial_period": 2.0}
XU_FAST = {"participation": "[0.5, 0.5]", "cycles": 1}
FAST = {sid: CAO_FAST if sid.startswith("cao") else XU_FAST if sid.startswith("xu") else {"operations": 2}
        for sid in IDS}
FAST["xu2023/table1"] = dict(XU_FAST, repetitions=1)


def test_registered_ids():
    assert [s.id for s in all_scenarios()] == IDS
    for s in all_scenarios():
        assert s.version >= 1 and s.paper and s.title
        assert s.primary in {r.name for r in s.runs(FAST[s.id])}


@pytest.mark.parametrize("sid", IDS)
def test_every_setting_resolves_and_defaults_reparse_to_themselves(sid):
    sc = scenarios.get(sid)
    values = sc.resolve()
    assert set(values) == set(sc.settings)
    for key, setting in sc.settings.items():
        assert setting.unit and setting.source and setting.doc, key
        assert sc.resolve({key: values[key]})[key] == values[key], key
    for name, overrides in sc.expected["variants"].items():
        resolved = sc.resolve(overrides)
        for k, v in overrides.items():
            assert resolved[k] == v, (name, k)


def test_unknown_key_names_it_and_lists_valid_keys():
    sc = scenarios.get("cao2021/3.1")
    with pytest.raises(ConfigError) as err:
        sc.resolve({"interaction_factr": 0.5})
    msg = str(err.value)
    assert "interaction_factr" in msg
    for valid in ("interaction_factor", "dt", "q0", "stiffness_initial"):
        assert valid in msg


@pytest.mark.parametrize("key, value", [
    ("interaction_factor", 1.5), ("interaction_factor", 0.0), ("interaction_factor", "abc"),
    ("dt", -1), ("dt", 0.0), ("dt", float("nan")),
    ("q0", [1]), ("q0", [1.0, float("inf")]), ("qd0", "[1, 2, 3]"),
    ("trials", 0), ("trials", 2.5), ("trials", True),
    ("stiffness_initial", [[1, 2]]), ("stiffness_initial", [[1, 2], [3]]),
    ("factor", "magic"), ("observer", "maybe"), ("observer", 1),
    ("torque_limit", 0.0), ("gamma", -0.01), ("record_every", -1),
])
def test_bad_values_raise_config_error_naming_the_key(key, value):
    with pytest.raises(ConfigError, match=rf"^{key}\b"):
        scenarios.get("cao2021/3.1").resolve({key: value})


def test_bad_combinations_fail_when_the_runs_are_built():
    sc = scenarios.get("cao2021/3.1")
    with pytest.raises(ConfigError, match="stiffness_initial"):
        sc.runs({"stiffness_initial": [[1.0, 2.0], [3.0, 4.0]]})   # not symmetric
    with pytest.raises(ConfigError, match="stiffness_initial"):
        sc.runs({"stiffness_initial": [[1.0, 2.0], [2.0, 1.0]]})   # indefinite
    with pytest.raises(ConfigError, match="trial_period"):
        sc.runs({"trial_period": 1.0005})                           # not a multiple of dt


def test_cli_style_strings_are_parsed():
    v = scenarios.get("cao2021/3.1").resolve({"q0": "[1, 2]", "observer": "true", "trials": "3",
                                             "tau_star": "0.25", "stiffness_initial": "2",
                                             "factor": "torque"})
    assert v["q0"] == [1.0, 2.0] and v["observer"] is True and v["trials"] == 3
    assert v["tau_star"] == 0.25 and v["factor"] == "torque"
    assert v["stiffness_initial"] == [[2.0, 0.0], [0.0, 2.0]]


def test_unknown_scenario_and_duplicate_registration():
    with pytest.raises(KeyError, match="cao2021/3.1"):
        scenarios.get("cao2021/9.9")
    sc = scenarios.get("cao2021/3.1")
    with pytest.raises(ValueError, match="already registered"):
        register(Scenario(id=sc.id, version=1, title="x", paper="x", settings={}, build=lambda v: [], primary="x"))


def test_expected_values_are_the_papers():
    """The values stored beside the scenarios are the ones printed in Cao 2021 §3."""
    v31 = scenarios.get("cao2021/3.1").expected["values"]
    assert [e[0] for e in v31["w=0.4"]["cao"]["error_end"]] == [1.513, 1.072, 0.896, 0.798]
    assert [e[0] for e in v31["w=0.6"]["cao"]["error_end"]] == [1.723, 1.231, 1.034, 0.924]
    assert v31["w=0.4"]["cao"]["stiffness_mean_last"] == [[13.048, 0.155], [0.155, 0.956]]
    v32 = scenarios.get("cao2021/3.2").expected["values"]["printed profile (offset 1)"]["cao"]
    assert [m[0] for m in v32["interaction_mean"]] == [2.988, 4.231, 5.475, 6.719]
    v34 = scenarios.get("cao2021/3.4").expected["values"]["law as written"]
    assert [e[0] for e in v34["cao"]["error_end"]] == [1.513, 1.666, 1.348, 1.131]
    assert v34["mann"]["stiffness_mean_last"] == [[12.501, 0], [0, 12.501]]


# ---------------------------------------------------------------------------
# running
# ---------------------------------------------------------------------------
def _variants():
    out = []
    for sid in IDS:
        for name, overrides in scenarios.get(sid).expected["variants"].items():
            out.append(pytest.param(sid, overrides, id=f"{sid}:{name}"))
    return out


@pytest.mark.parametrize("sid, overrides", _variants())
def test_every_scenario_runs_finite(scenario_results, sid, overrides):
    results = scenario_results(sid, {**overrides, **FAST[sid]})
    sc = scenarios.get(sid)
    for name, res in results.items():
        assert res.n_trials == 2
        assert not res.diverged.any(), name
        for s in res.summaries:
            for table in (s.mean, s.rms, s.final, s.x_end):
                assert np.isfinite(table).all(), name
        assert np.isfinite(res.traces).all()
        for row in sc.trial_metrics(res):
            assert all(np.isfinite(v).all() for v in row.values() if isinstance(v, (float, list))), row
        assert res.meta["run"] == name


@pytest.mark.parametrize("sid", ["cao2021/3.3", "cao2021/3.4"])
def test_runs_are_bit_identical(sid):
    sc = scenarios.get(sid)
    a = {r.name: r.execute() for r in sc.runs(FAST[sid])}
    b = {r.name: r.execute() for r in sc.runs(FAST[sid])}
    for name in a:
        for sa, sb in zip(a[name].summaries, b[name].summaries):
            for table in ("mean", "rms", "final", "x_end"):
                np.testing.assert_array_equal(getattr(sa, table), getattr(sb, table))
        np.testing.assert_array_equal(a[name].traces, b[name].traces)
        assert a[name].records[-1].keys() == b[name].records[-1].keys()


# ---------------------------------------------------------------------------
# §3.2
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("offset", [1.0, 2.0])
def test_piecewise_profile_continuous_means(offset):
    p = CaoPiecewiseTorque(offset=offset)
    t = np.linspace(0.0, 10.0, 20001)  # t = 5 (the kink) is a grid point: trapezoid is exact
    for i in range(4):
        tau = p.profile(t, i)
        f = i + offset
        assert p.factor(i) == f
        assert np.trapezoid(tau[:, 0], t) / 10.0 == pytest.approx(0.5 + 1.25 * f, rel=1e-12)
        np.testing.assert_array_equal(tau[:, 1], 0.0)
        assert tau[0, 0] == 0.5 and tau[10000, 0] == pytest.approx(2.5 * f + 0.5)
    if offset == 1.0:
        means = [np.trapezoid(p.profile(t, i)[:, 0], t) / 10 for i in range(4)]
        np.testing.assert_allclose(means, [1.75, 3.0, 4.25, 5.5], rtol=1e-12)


def test_piecewise_profile_discrete_means_are_the_papers():
    """The paper's means 2.988, 4.231, 5.475, 6.719: offset 2, sampled every 0.05 s, both ends."""
    p = CaoPiecewiseTorque(offset=2.0)
    t = np.linspace(0.0, 10.0, 201)
    means = np.array([p.profile(t, i)[:, 0].mean() for i in range(4)])
    np.testing.assert_allclose(means, [0.5 + 2.5 * (i + 2) * 100 / 201 for i in range(4)], rtol=1e-12)
    np.testing.assert_allclose(means, [2.988, 4.231, 5.475, 6.719], atol=5e-4)  # printed to 3 decimals


def test_piecewise_profile_rescales_with_trial_period():
    a = CaoPiecewiseTorque(trial_period=10.0)
    b = CaoPiecewiseTorque(trial_period=2.0)
    t = np.linspace(0, 10, 101)
    np.testing.assert_allclose(b.profile(t / 5, 2), a.profile(t, 2), rtol=1e-13)


@pytest.fixture(scope="module")
def run_32(scenario_results):
    return scenario_results("cao2021/3.2")["cao"]


def test_engine_mean_torque_is_the_grid_mean_of_the_profile(run_32):
    res = run_32
    N = res.options.steps_per_trial
    t = np.linspace(0.0, res.options.trial_period, N + 1)
    p = CaoPiecewiseTorque()
    got = res.stat("mean", "tau_h1")[:, 0, 0]
    np.testing.assert_allclose(got, [p.profile(t, i)[:, 0].mean() for i in range(4)], rtol=1e-12)
    np.testing.assert_allclose(got, [1.75, 3.0, 4.25, 5.5], atol=1e-3)


def test_paper_32_stiffness_rises_then_falls(run_32):
    """§3.2: K grows while the mean torque is below τ*, and 'the stiffness parameters decrease when
    the mean value of the interaction force exceeds τ*'."""
    res = run_32
    tau_star = scenarios.get("cao2021/3.2").resolve()["tau_star"]
    K11 = res.stat("mean", "K11")[:, 0, 0]
    tau = res.stat("mean", "tau_h1")[:, 0, 0]
    w = res.record("w")[:, 0]
    assert tau[0] < tau_star and w[1] < 0.5
    assert K11[1] > K11[0]
    assert K11[2] < K11[1] and K11[3] < K11[2]
    # w follows the torque through τ*: below → w < 1/2 (stiffer), above → w > 1/2 (more compliant)
    for i in range(1, 4):
        assert (w[i] > 0.5) == (tau[i - 1] > tau_star)
