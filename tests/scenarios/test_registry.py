"""The scenario registry: settings, validation, determinism, and the §3.2 reproduction.

Oracles: the settings' own declared types and ranges; bit-identical reruns; the
closed-form means of the §3.2 torque profile (continuous: 0.5 + 1.25 f;
sampled every 0.05 s including both ends: 0.5 + 2.5 f · 100/201); the
numbers printed in Cao 2021 §3 (read from the paper's text where it is at hand),
at the tolerances of the reproduction report (docs/reproduction.md); and each run's
own recorded time series, which its per-trial summaries must reduce exactly.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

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


def test_hooks_are_entry_points_that_resolve():
    """Every scenario declares its report section and names its hooks as entry points (imported on use, so the
    registry imports nothing heavy); each names a function; a hook that is not 'module:function' is refused."""
    from aan.scenarios.registry import HOOKS, entry_point

    for s in all_scenarios():
        assert s.report, s.id
        for hook in HOOKS:
            ref = getattr(s, hook)
            assert ref is None or callable(entry_point(ref)), (s.id, hook)
    with pytest.raises(ValueError, match="entry point"):
        register(Scenario(id="test/bad-hook", version=1, title="x", paper="x", settings={}, build=lambda v: [],
                          primary="x", report=lambda *a: []))


def test_declared_values_match_the_parts_they_name():
    """What the scenarios declare so that the registry needs no robot, controller or subject module: Han's SEA
    loop defaults and named learning-rate sets, and the Xu subjects' names in the titles."""
    from aan.controllers.han2023 import LEARNING_RATES
    from aan.patients.xu_subjects import SUBJECTS
    from aan.robots import sea

    han = scenarios.get("han2023/case1").settings
    assert han["k_fast"].default == sea.K_FAST_DEFAULT and han["k_t"].default == sea.K_T_DEFAULT
    assert han["inner_loop"].choices == sea.INNER_LOOPS
    assert han["learning_rates"].choices == tuple(LEARNING_RATES)
    for k, spec in enumerate(SUBJECTS):
        assert f" {spec.name}," in scenarios.get(f"xu2023/subject{k + 1}").title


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


# the papers sit in shared/ beside the checkout (as for CI's fresh clone); AAN_PAPERS points elsewhere
PAPERS = Path(os.environ.get("AAN_PAPERS", Path(__file__).resolve().parents[2].parent / "shared" / "papers"))
CAO_TEXT = PAPERS / "cao2021_iterative_aan_interaction_factor.txt"


def _cao_values():
    """Every number stored beside the Cao scenarios: (where, kind, value) with kind "vectors" (per-trial
    2-vectors, e.g. error_end) or "matrix" (stiffness_mean_last, flattened)."""
    out = []
    for sid in ("cao2021/3.1", "cao2021/3.2", "cao2021/3.3", "cao2021/3.4"):
        for variant, runs in scenarios.get(sid).expected["values"].items():
            for run, values in runs.items():
                for key, v in values.items():
                    where = f"{sid}:{variant}:{run}:{key}"
                    if key == "stiffness_mean_last":
                        out.append((where, "matrix", tuple(np.ravel(v).tolist())))
                    else:
                        out.append((where, "vectors", [tuple(x) for x in v]))
    return out


def test_stored_constants_are_the_papers_printed_numbers():
    """The values stored beside the scenarios are the ones printed in Cao 2021 §3: each per-trial list is a run
    of consecutive ``$[a, b]^T$`` vectors of the paper's text, each matrix one of its printed matrices."""
    if not CAO_TEXT.is_file():
        pytest.skip(f"the paper's text is not at {CAO_TEXT} (set AAN_PAPERS)")
    text = CAO_TEXT.read_text(encoding="utf-8")
    num = r"(-?\d+(?:\.\d+)?)"
    vectors = [(float(a), float(b)) for a, b in re.findall(rf"\$\[{num}, {num}\]\^T\$", text)]
    matrices = {tuple(map(float, m)) for m in re.findall(rf"\[{num}, {num}[;,] {num}[;,] {num}\]", text)}
    assert len(vectors) == 32 and (13.048, 0.155, 0.155, 0.956) in matrices  # the parse found the section's numbers
    values = _cao_values()
    assert len(values) >= 15
    for where, kind, v in values:
        if kind == "matrix":
            assert v in matrices, where
        else:
            n = len(v)
            assert any(vectors[k:k + n] == v for k in range(len(vectors) - n + 1)), where


def _metrics(scenario_results, sid, variant):
    """{run: per-trial metrics} of a Cao variant with the paper's settings (4 trials of T = 10 s; the same
    memoised runs as the controller tests'), and the stored paper values of that variant."""
    sc = scenarios.get(sid)
    results = scenario_results(sid, sc.expected["variants"][variant])
    return {name: sc.trial_metrics(res) for name, res in results.items()}, sc.expected["values"][variant]


def _col(rows, key, j=0):
    return np.array([r[key][j] for r in rows])


def _K(rows, i, j):
    return rows[-1]["stiffness_mean"][i][j]


def test_expected_values_are_the_papers(scenario_results):
    """The claims of the reproduction report's summary table that hold (docs/reproduction.md), re-run here with
    the published settings: every number at the table's tolerance, every ordering and trend as stated.

    The trials are not cut: the claims concern all four trials (and trial 4's stiffness), and a 4 × 10 s Cao run
    costs ~40 ms once its kernel is compiled (the runs are the ones other tests of the session use).
    """
    # §3.1: s₁(T) per trial within ±0.001 at w = 0.4 and 0.6 (s₂(T) the paper's 0); trial-4 mean K₁₁, K₂₂ ±5 %
    for variant in ("w=0.4", "w=0.6"):
        m, e = _metrics(scenario_results, "cao2021/3.1", variant)
        np.testing.assert_allclose([r["error_end"] for r in m["cao"]], e["cao"]["error_end"], rtol=0, atol=1e-3)
    m4, e4 = _metrics(scenario_results, "cao2021/3.1", "w=0.4")
    m6, _ = _metrics(scenario_results, "cao2021/3.1", "w=0.6")
    for i in (0, 1):
        assert _K(m4["cao"], i, i) == pytest.approx(e4["cao"]["stiffness_mean_last"][i][i], rel=0.05)
    assert np.all(_col(m6["cao"], "error_end") > _col(m4["cao"], "error_end"))  # larger w, larger error

    # §3.2: trial-mean τ_i within 1 % with the paper's means (offset 2); s₁(T) falls in trial 2, then rises
    m, e = _metrics(scenario_results, "cao2021/3.2", "paper's means (offset 2)")
    np.testing.assert_allclose(_col(m["cao"], "interaction_mean"), np.array(e["cao"]["interaction_mean"])[:, 0],
                               rtol=0.01)
    for variant in ("printed profile (offset 1)", "paper's means (offset 2)"):
        s1 = _col(_metrics(scenario_results, "cao2021/3.2", variant)[0]["cao"], "error_end")
        assert s1[1] < s1[0] and s1[2] > s1[1] and s1[3] > s1[2], variant

    # §3.3: without the observer the run is §3.1's (±0.001 of the paper); the observer lowers s₁(T) in every
    # trial and the trial-4 mean K₁₁
    m, e = _metrics(scenario_results, "cao2021/3.3", "default")
    np.testing.assert_allclose([r["error_end"] for r in m["no_observer"]], e["no_observer"]["error_end"], rtol=0,
                               atol=1e-3)
    assert np.all(_col(m["observer"], "error_end") < _col(m["no_observer"], "error_end"))
    assert _K(m["observer"], 0, 0) < _K(m["no_observer"], 0, 0)

    # §3.4: the published computation (q₁ at the trial end) gives the paper's s₁(T) per trial within ±0.001, the
    # law as written its first trial; with either, the proposed controller ends more compliant than mAAN
    m, e = _metrics(scenario_results, "cao2021/3.4", "published computation (q1 at trial end)")
    np.testing.assert_allclose(_col(m["cao"], "error_end"), np.array(e["cao"]["error_end"])[:, 0], rtol=0, atol=1e-3)
    for variant in ("law as written", "published computation (q1 at trial end)"):
        m, e = _metrics(scenario_results, "cao2021/3.4", variant)
        assert m["cao"][0]["error_end"][0] == pytest.approx(e["cao"]["error_end"][0][0], abs=1e-3)
        for i in (0, 1):
            assert _K(m["cao"], i, i) < _K(m["mann"], i, i), variant


# ---------------------------------------------------------------------------
# running
# ---------------------------------------------------------------------------
#: short runs with every sample recorded; Cao keeps the paper's T = 10 s (s(T) is then the paper's number; a run
#: of 2 × 10 s costs ~20 ms once compiled)
RUN_FAST = {sid: ({"trials": 2} if sid.startswith("cao") else FAST[sid]) | {"record_every": 1} for sid in IDS}
#: (scenario, variant, run) whose s₁(T) the report finds within ±0.001 of the paper, and in which trials
CAO_HOLDS = {("cao2021/3.1", "w=0.4", "cao"): 2, ("cao2021/3.1", "w=0.6", "cao"): 2,
             ("cao2021/3.3", "default", "no_observer"): 2, ("cao2021/3.4", "law as written", "cao"): 1,
             ("cao2021/3.4", "published computation (q1 at trial end)", "cao"): 2}


def _variants():
    out = []
    for sid in IDS:
        for name, overrides in scenarios.get(sid).expected["variants"].items():
            out.append(pytest.param(sid, name, overrides, id=f"{sid}:{name}"))
    return out


def _check_scenario_number(sid, variant, name, res, rows, expected):
    """One number per scenario that a wrong answer would move (cheap: the run's own first two trials)."""
    if sid.startswith("cao"):
        s1 = [r["error_end"][0] for r in rows]
        held = CAO_HOLDS.get((sid, variant, name))
        if held:
            paper = [e[0] for e in expected[variant][name]["error_end"][:held]]
            np.testing.assert_allclose(s1[:held], paper, rtol=0, atol=1e-3, err_msg=name)
        elif name == "observer":
            assert s1[0] < 0.01 and s1[1] < s1[0]  # the estimate cancels the patient's torque
        else:
            assert s1[1] < s1[0], name  # §3.2 (τ below τ* in trial 1) and mAAN: the error falls in trial 2
    elif sid.startswith("han"):
        # learning starts in operation 2: the Cartesian error falls, for every subject of a cohort
        from aan.metrics import han_trial_metrics

        for b in range(res.batch_size):
            e = [r["cartesian_error_mean"] for r in han_trial_metrics(res, robot=b)]
            assert e[1] < 0.95 * e[0], (name, b)
    else:
        # Xu: the proposed controller keeps mean |q − q_d| within e* at both joints
        if name.startswith("proposed"):
            e_star = res.meta["e_star"]
            assert all(e <= e_star for r in rows for e in r["error_mean"]), name


@pytest.mark.parametrize("sid, variant, overrides", _variants())
def test_every_scenario_runs_finite(sid, variant, overrides):
    """Every variant runs (2 trials) with every trial ``ok``; its per-trial summaries are the reductions of its
    recorded time series (every step recorded: mean and RMS over the N + 1 grid samples, final = last sample);
    and one scenario-specific number holds (Cao: s₁(T) within ±0.001 of the paper where the report finds it so;
    Han: the error falls once learning starts; Xu: e* holds, and in Table 1 with the default and the exact model
    the proposed controller's RMSE is below admittance's)."""
    from dataclasses import replace

    sc = scenarios.get(sid)
    runs = sc.runs({**overrides, **RUN_FAST[sid]})
    rmse = {}
    for run in runs:
        run.options = replace(run.options, record_trials="all")  # a cohort's too (its scenario keeps none)
        res = run.execute()
        name = run.name
        assert res.meta["run"] == name
        assert res.n_trials == 2
        assert not res.diverged.any(), name
        assert (res.status == 0).all(), (name, res.status)
        for s in res.summaries:
            for table in (s.mean, s.rms, s.final, s.x_end):
                assert np.isfinite(table).all(), name
        assert np.isfinite(res.traces).all()
        rows = sc.trial_metrics(res)
        assert [r["status"] for r in rows] == ["ok"] * 2, name
        for row in rows:
            assert all(np.isfinite(v).all() for v in row.values() if isinstance(v, (float, list))), row
        N = run.options.steps_per_trial
        assert res.trace_trials == (0, 1) and res.traces.shape[2] == N + 1 == len(res.time)
        for k, i in enumerate(res.trace_trials):
            tr, s = res.traces[k], res.summaries[i]  # (B, N + 1, signals), (B, signals)
            tol = dict(rtol=1e-12, atol=1e-12 * np.abs(tr).max())
            np.testing.assert_allclose(s.mean, tr.mean(axis=1), **tol, err_msg=f"{name}: mean")
            np.testing.assert_allclose(s.rms, np.sqrt(np.mean(tr ** 2, axis=1)), **tol, err_msg=f"{name}: rms")
            np.testing.assert_array_equal(s.final, tr[:, -1], err_msg=f"{name}: final")
        _check_scenario_number(sid, variant, name, res, rows, sc.expected.get("values", {}))
        rmse[name] = np.array([r["rmse"] for r in rows]) if sid == "xu2023/table1" else None
    if sid == "xu2023/table1" and variant in ("default", "exact model"):
        # Table 1 as the report finds it with these models: the proposed controller tracks better than admittance
        # (RMSE, eq. (25), both joints, every task of every subject)
        pairs = [(n, n.replace("proposed", "admittance", 1)) for n in rmse if n.startswith("proposed")]
        assert len(pairs) == 3
        for p, a in pairs:
            assert np.all(rmse[p] < rmse[a]), (p, rmse[p], rmse[a])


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
