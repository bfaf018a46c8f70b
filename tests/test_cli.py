"""The CLI contract that outside checks rely on (`aan run ... --json`, `--set`, errors)."""

import json
import math

import pytest
from typer.testing import CliRunner

from aan.cli import app

runner = CliRunner()


def _run(*args):
    return runner.invoke(app, list(args))


def test_list_and_show():
    r = _run("list")
    assert r.exit_code == 0, r.output
    for sid in ("cao2021/3.1", "cao2021/3.2", "cao2021/3.3", "cao2021/3.4"):
        assert sid in r.output
    r = _run("show", "cao2021/3.1")
    assert r.exit_code == 0
    assert "interaction_factor" in r.output and "N m" in r.output


def test_run_json_contract_and_paper_numbers():
    r = _run("run", "cao2021/3.1", "--json", "--set", "trials=2")
    assert r.exit_code == 0, r.output
    lines = [ln for ln in r.stdout.splitlines() if ln.strip()]
    assert len(lines) == 1, "exactly one JSON object on stdout"
    d = json.loads(lines[0])
    assert d["scenario"] == "cao2021/3.1"
    assert len(d["trials"]) == 2
    t = d["trials"][0]
    assert len(t["error_end"]) == 2 and len(t["error_mean"]) == 2 and len(t["interaction_mean"]) == 2
    assert [len(row) for row in t["stiffness_mean"]] == [2, 2]
    assert isinstance(t["w"], float) and t["w"] == pytest.approx(0.4)
    # paper §3.1, w = 0.4: 1.513, 1.072 (±2e-3)
    assert [tr["error_end"][0] for tr in d["trials"]] == pytest.approx([1.513, 1.072], abs=2e-3)


def test_set_keys_are_applied():
    r = _run("run", "cao2021/3.1", "--json", "--set", "interaction_factor=0.6", "--set", "gamma=0.01",
             "--set", "interaction_torque=[10, 0]", "--set", "stiffness_initial=1", "--set", "trials=1",
             "--set", "trial_period=10", "--set", "dt=0.001", "--set", "q0=[3, 2]", "--set", "qd0=[1, 0]",
             "--set", "q_desired=[1, 0]")
    assert r.exit_code == 0, r.output
    d = json.loads(r.stdout)
    assert d["trials"][0]["w"] == pytest.approx(0.6)
    assert d["trials"][0]["error_end"][0] == pytest.approx(1.723, abs=2e-3)


def test_stiffness_initial_matrix_form():
    r = _run("run", "cao2021/3.1", "--json", "--set", "stiffness_initial=[[1, 0], [0, 1]]",
             "--set", "trials=1", "--set", "trial_period=1")
    assert r.exit_code == 0, r.output
    r2 = _run("run", "cao2021/3.1", "--json", "--set", "stiffness_initial=1", "--set", "trials=1",
              "--set", "trial_period=1")
    assert json.loads(r.stdout)["trials"] == json.loads(r2.stdout)["trials"]


@pytest.mark.parametrize("item, key", [
    ("nonsense=1", "nonsense"),
    ("interaction_factor=1.5", "interaction_factor"),
    ("dt=-1", "dt"),
    ("q0=[1]", "q0"),
    ("trials=0", "trials"),
    ("stiffness_initial=[[1, 2]]", "stiffness_initial"),
    ("gamma=abc", "gamma"),
])
def test_bad_settings_exit_nonzero_and_name_the_key(item, key):
    r = _run("run", "cao2021/3.1", "--set", item)
    assert r.exit_code != 0
    assert key in r.output


def test_unknown_key_lists_valid_keys():
    r = _run("run", "cao2021/3.1", "--set", "nonsense=1")
    assert r.exit_code != 0
    for valid in ("interaction_factor", "gamma", "interaction_torque", "stiffness_initial", "trials",
                  "trial_period", "dt", "q0", "qd0", "q_desired"):
        assert valid in r.output


def test_unknown_scenario():
    r = _run("run", "nope/1.0")
    assert r.exit_code != 0 and "unknown scenario" in r.output


def test_run_out_dir_writes_tables(tmp_path):
    r = _run("run", "cao2021/3.4", "--set", "trials=2", "--set", "trial_period=2", "--out", str(tmp_path))
    assert r.exit_code == 0, r.output
    import pyarrow.parquet as pq

    t = pq.read_table(tmp_path / "mann_trials.parquet")
    assert t.num_rows == 2 and "final_s1" in t.column_names
    assert (tmp_path / "figure.png").stat().st_size > 1000
    d = json.loads((tmp_path / "metrics.json").read_text())
    assert set(d["runs"]) == {"cao", "mann"}


def _strict_json(text):
    """Exactly one JSON object on stdout, with no NaN or infinity anywhere."""
    lines = [ln for ln in text.splitlines() if ln.strip()]
    assert len(lines) == 1, "exactly one JSON object on stdout"

    def bad(c):
        raise AssertionError(f"non-finite number {c} in the JSON")

    return json.loads(lines[0], parse_constant=bad)


HAN_TRIAL_KEYS = {"cartesian_error_mean", "cartesian_rms", "energy", "r_tangential", "r_vertical", "L", "gamma", "eta"}


def _in_process(sid, **overrides):
    """The same scenario and settings run in this process: (result, per-trial metrics)."""
    from aan.scenarios import get

    sc = get(sid)
    run, = sc.runs(overrides)
    res = run.execute()
    return res, sc.trial_metrics(res)


def _check_han_trials(trials, expected):
    """The JSON's per-operation rows are the library's metrics of the same run (deterministic: to the bit)."""
    assert len(trials) == len(expected)
    for t, e in zip(trials, expected):
        assert HAN_TRIAL_KEYS <= set(t) and t["status"] == "ok"
        assert len(t["L"]) == 2
        for k in HAN_TRIAL_KEYS - {"L"}:
            assert isinstance(t[k], float) and math.isfinite(t[k])
        for k in HAN_TRIAL_KEYS:
            assert t[k] == e[k], k
        assert t["cartesian_error_mean"] > 0 and t["energy"] > 0
        # the distance varies over a round trip, so its RMS exceeds its mean by far more than rounding (Jensen)
        assert t["cartesian_rms"] > 1.01 * t["cartesian_error_mean"]


def test_han_case1_json_contract():
    r = _run("run", "han2023/case1", "--json", "--set", "operations=2")
    assert r.exit_code == 0, r.output
    d = _strict_json(r.stdout)
    _, expected = _in_process("han2023/case1", operations=2)
    _check_han_trials(d["trials"], expected)
    assert d["trials"][1]["cartesian_error_mean"] < d["trials"][0]["cartesian_error_mean"]  # learning from op. 2
    assert "subjects" not in d  # only the subjects scenario adds per-subject statistics


def test_han_subjects_json_has_per_subject_statistics():
    """Per-subject statistics: those of the same run in process, and subject 1's recomputed with scipy from the
    per-operation rows of the same JSON object (one-way ANOVA and Tukey HSD, first 4 vs last 4 operations)."""
    from scipy.stats import f_oneway, tukey_hsd

    from aan.metrics.han import subject_statistics

    r = _run("run", "han2023/subjects", "--json", "--set", "operations=8")
    assert r.exit_code == 0, r.output
    d = _strict_json(r.stdout)
    res, expected = _in_process("han2023/subjects", operations=8)
    _check_han_trials(d["trials"], expected)  # subject 1's operations, as for the cases
    subjects = d["subjects"]
    assert [s["subject"] for s in subjects] == list(range(1, 9))
    stats = subject_statistics(res)
    for s, e in zip(subjects, stats):
        for name in ("error", "effort"):
            for stat in ("first4", "last4", "p_anova", "p_tukey"):
                key = f"{name}_{stat}"
                assert math.isfinite(s[key]) and s[key] == e[key], key
        assert s["diverged"] is False and s["holds"] == 0 and s["status"] == "ok"
    assert d["subjects_excluded"] == 0
    # subject 1's statistics are those of its trials in the same object
    for name, key in (("error", "cartesian_error_mean"), ("effort", "energy")):
        x = [t[key] for t in d["trials"]]
        first, last = x[:4], x[-4:]
        s1 = subjects[0]
        assert s1[f"{name}_first4"] == pytest.approx(sum(first) / 4, rel=1e-12)
        assert s1[f"{name}_last4"] == pytest.approx(sum(last) / 4, rel=1e-12)
        assert s1[f"{name}_p_anova"] == pytest.approx(f_oneway(first, last).pvalue, rel=1e-10)
        assert s1[f"{name}_p_tukey"] == pytest.approx(tukey_hsd(first, last).pvalue[0, 1], rel=1e-10)
    # the subjects differ: a statistic of the wrong subject would not pass
    assert len({s["error_p_anova"] for s in subjects}) == 8


def test_han_text_output_prints_the_han_metrics():
    """Without --json a scenario's own metrics are tabled (not Cao's columns): the values of the JSON, 4 digits."""
    r = _run("run", "han2023/case1", "--set", "operations=1")
    assert r.exit_code == 0, r.output
    t = _strict_json(_run("run", "han2023/case1", "--json", "--set", "operations=1").stdout)["trials"][0]
    assert "gamma" in r.stdout and "energy" in r.stdout
    assert f"{t['cartesian_error_mean']:.4g}" in r.stdout and f"{t['energy']:.4g}" in r.stdout


#: reduced settings of `aan run --out` per paper: a couple of short trials
OUT_REDUCED = {"cao2021": {"trials": 2, "trial_period": 1.0}, "han2023": {"operations": 2},
               "xu2023": {"participation": "[0.5]", "cycles": 1}}
#: run in CI: one scenario per report section (Cao's pair of runs, a Han case, the Han cohort with its per-subject
#: summary, one Xu subject with its gain figure, Table 1 with its summary); the others draw the same sections
OUT_FAST = {"cao2021/3.3", "han2023/case1", "han2023/subjects", "xu2023/subject1", "xu2023/table1"}


def _out_params():
    from aan.scenarios import all_scenarios

    return [pytest.param(s.id, marks=() if s.id in OUT_FAST else pytest.mark.slow, id=s.id) for s in all_scenarios()]


@pytest.mark.parametrize("sid", _out_params())
def test_run_out_writes_the_scenarios_report(sid, tmp_path):
    """`aan run SCENARIO --out` works for every registered scenario: the folder is complete (manifest verified),
    holds each run's table and metrics, and a report.md whose every figure link names a written PNG (the same
    section `aan reproduce` writes; before, --out drew Cao's figure for every scenario and crashed on Han's)."""
    import re

    from aan.outputs import read_manifest, verify
    from aan.scenarios import get

    reduced = dict(OUT_REDUCED[sid.split("/")[0]], **({"repetitions": 1} if sid == "xu2023/table1" else {}))
    out = tmp_path / "out"
    r = _run("run", sid, "--out", str(out), *[x for k, v in reduced.items() for x in ("--set", f"{k}={v}")])
    assert r.exit_code == 0, r.output[-3000:]
    assert verify(out) == [] and read_manifest(out)["kind"] == "run"
    d = json.loads((out / "metrics.json").read_text())
    assert d["scenario"] == sid and d["ok"] and d["runs"]
    for name in d["runs"]:
        assert (out / f"{name}_trials.parquet").is_file()
    text = (out / "report.md").read_text()
    assert text.startswith(f"# {sid}\n") and get(sid).report
    figures = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text)
    assert figures and all((out / f).is_file() and f.endswith(".png") for f in figures), figures
    assert "|---|" in text  # the section's table (ours beside the paper's where it has values), not only figures
