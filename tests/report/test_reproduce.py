"""`aan reproduce`: report, figures, tables and metrics are written and agree with the runs."""

import json

import pyarrow.parquet as pq
import pytest

from aan.report.reproduce import reproduce
from aan.scenarios import all_scenarios


def _check(out, ids):
    text = (out / "report.md").read_text()
    metrics = json.loads((out / "metrics.json").read_text())["scenarios"]
    for sid in ids:
        assert f"`{sid}`" in text
        assert sid in metrics
        assert metrics[sid]["claims"], f"{sid}: no summary claims"
        for variant, entry in metrics[sid]["variants"].items():
            for run, rows in entry["runs"].items():
                key = {"han2023": "cartesian_error_mean", "xu2023": "rmse"}.get(sid.split("/")[0], "error_end")
                assert rows and all(key in r for r in rows)
    pngs = list(out.rglob("figure.png"))
    assert pngs and all(p.stat().st_size > 5000 for p in pngs)
    for p in out.rglob("*_trials.parquet"):
        assert pq.read_table(p).num_rows >= 1
    return text, metrics


def test_reproduce_31_writes_report_that_matches_the_paper(tmp_path):
    reproduce(tmp_path, scenario_ids=["cao2021/3.1"])
    text, metrics = _check(tmp_path, ["cao2021/3.1"])
    rows = metrics["cao2021/3.1"]["variants"]["w=0.4"]["runs"]["cao"]
    # the report's numbers are the runs' numbers; the paper's §3.1 values within ±2e-3
    assert [r["error_end"][0] for r in rows] == pytest.approx([1.513, 1.072, 0.896, 0.798], abs=2e-3)
    assert "Closed-form check" in text and "Deviations" in text


@pytest.mark.slow
def test_reproduce_everything(tmp_path):
    ids = [s.id for s in all_scenarios()]
    reproduce(tmp_path)
    text, metrics = _check(tmp_path, ids)
    assert metrics["cao2021/3.4"]["variants"]["published computation (q1 at trial end)"]["runs"]["cao"][-1][
        "error_end"][0] == pytest.approx(1.131, abs=2e-3)
    # every Xu section states its calibration in one line; the explanation and the assumptions come once
    assert text.count("Where A ends on its bound") == 1
    assert text.count("**Readings of the printed paper.**") == 1
    assert text.count("EMG calibration of ") >= 8


def test_han_case1_analyses_compare_loops_rates_and_the_issue_scan():
    """The report's Han analyses: both inner loops, both learning-rate sets, and the issue's scan reproduced by the
    light limb (its row, against the issue's −4.7, −2.4, +0.7)."""
    from aan.report.notes import EXTRA_ANALYSES, NOTES

    text = EXTRA_ANALYSES["han2023/case1"]()
    for row in ("| velocity, eq. (9)", "| torque, K_t = 3", "| paper (Q = 50/10/20)", "| memory (Q = 0.5/0.1/0.2)",
                "| memory, with the paper rates' L bound"):
        assert row in text
    light = next(ln for ln in text.splitlines() if ln.startswith("| **light limb"))
    values = [float(c) for c in light.strip("|").split("|")[1:]]
    assert values == pytest.approx([-4.7, -2.4, 0.7], abs=0.05)
    assert "light" in NOTES["han2023/case1"] and "memory factor" in NOTES["han2023/case1"]
