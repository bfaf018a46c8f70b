"""The report's summary claims: 'holds' follows the numbers, and a failed run never holds."""

import copy

import pytest

from aan.report.claims import CLAIMS, claims_for, claims_table
from aan.report.reproduce import anchor
from aan.scenarios import all_scenarios, get
from aan.scenarios.xu2023 import PAPER_TABLE1


def _cao_rows(errors, K_last=None, w=0.4):
    rows = []
    for i, e in enumerate(errors):
        K = K_last if (K_last is not None and i == len(errors) - 1) else [[1.0, 0.0], [0.0, 1.0]]
        rows.append({"trial": i + 1, "status": "ok", "error_end": [e, 0.0], "stiffness_mean": K,
                     "interaction_mean": [10.0, 0.0], "w": w})
    return rows


def _cao31_data(shift=0.0):
    sc = get("cao2021/3.1")
    data = {}
    for v in ("w=0.4", "w=0.6"):
        paper = sc.expected["values"][v]["cao"]
        data[v] = {"runs": {"cao": _cao_rows([p[0] + shift for p in paper["error_end"]], paper["stiffness_mean_last"])}}
    return sc, data


def _holds(rows, prefix):
    return next(r for r in rows if r["claim"].startswith(prefix))


def test_every_registered_scenario_has_claims():
    assert {sc.id for sc in all_scenarios()} <= set(CLAIMS)


@pytest.mark.parametrize("shift, holds", [(0.0, "yes"), (0.0009, "yes"), (0.0011, "no")])
def test_cao31_values_hold_within_the_stated_tolerance(shift, holds):
    sc, data = _cao31_data(shift)
    rows = claims_for(sc, data)
    assert _holds(rows, "s₁(T) per trial, w=0.4")["holds"] == holds
    assert _holds(rows, "trial-4 mean K")["holds"] == "yes"  # the paper's own K, exactly


def test_cao31_one_trial_off_is_partly_and_a_failed_trial_is_no():
    sc, data = _cao31_data()
    data["w=0.4"]["runs"]["cao"][2]["error_end"][0] += 0.01
    assert _holds(claims_for(sc, data), "s₁(T) per trial, w=0.4")["holds"] == "partly"
    bad = data["w=0.4"]["runs"]["cao"][3]
    bad.update(status="diverged", error_end=None, stiffness_mean=None)
    rows = claims_for(sc, data)
    row = _holds(rows, "s₁(T) per trial, w=0.4")
    assert row["holds"] == "no" and row["ours"] == "DIVERGED (trial 4)"
    assert _holds(rows, "larger w")["holds"] == "no"


def test_cao31_ordering_claim_follows_the_ordering():
    sc, data = _cao31_data()
    assert _holds(claims_for(sc, data), "larger w")["holds"] == "yes"
    data["w=0.6"]["runs"]["cao"] = _cao_rows([0.1, 0.1, 0.1, 0.1], [[1, 0], [0, 1]])
    assert _holds(claims_for(sc, data), "larger w")["holds"] == "no"


def _han_rows(errors, L=None, gamma=None):
    n = len(errors)
    L = L or [2.0] * n
    gamma = gamma or [0.0] * n
    return [{"trial": i + 1, "status": "ok", "cartesian_error_mean": e, "L": [L[i], L[i]], "gamma": gamma[i],
             "eta": 1.0, "energy": 1.0} for i, e in enumerate(errors)]


def test_han_case1_error_must_fall():
    sc = get("han2023/case1")
    falling = _han_rows([0.0345] * 4 + [0.025] * 24 + [0.02006] * 4, L=[2.0] * 16 + [4.0] * 16,
                        gamma=[0.0] * 16 + [-0.5] * 16)
    rows = claims_for(sc, {"default": {"runs": {"han": falling}}})
    assert [r["holds"] for r in rows] == ["yes", "yes", "yes", "yes"]  # the paper's own numbers
    rising = _han_rows([0.010] * 4 + [0.020] * 28)
    rows = claims_for(sc, {"default": {"runs": {"han": rising}}})
    assert _holds(rows, "Cartesian error falls")["holds"] == "no"
    assert _holds(rows, "robust gain")["holds"] == "no" and _holds(rows, "forgetting")["holds"] == "no"


def _table1_data(proposed, admittance):
    return {"runs": {}, "summary": {"methods": {"proposed": proposed, "admittance": admittance}}}


def test_xu_table1_orderings():
    sc = get("xu2023/table1")
    paper = copy.deepcopy(PAPER_TABLE1)
    data = {v: _table1_data(paper["proposed"], paper["admittance"]) for v in ("default", "exact model", "light model")}
    rows = claims_for(sc, data)
    assert all(r["holds"] == "yes" for r in rows), rows  # the paper's own Table 1
    data["light model"] = _table1_data(paper["admittance"], paper["proposed"])  # the ordering reversed
    data["default"] = _table1_data({**paper["proposed"], "dsj": [1.0, 1e13]}, paper["admittance"])
    rows = claims_for(sc, data)
    assert _holds(rows, "DSJ lower")["holds"] == "partly"
    assert _holds(rows, "RMSE lower with the proposed controller at both joints, per model")["holds"] == "partly"
    assert _holds(rows, "EPUD lower")["holds"] == "yes"


def test_xu_gain_adaptation_needs_the_gain_to_move_against_the_effort():
    sc = get("xu2023/gain-adaptation")

    def rows(KD):
        E = [1.0, 2.0, 3.0, 2.0, 1.0]
        return [{"trial": i + 1, "status": "ok", "interaction_mean": [E[i], E[i]], "KD1": KD[i], "KD2": KD[i],
                 "error_mean": [0.05, 0.02]} for i in range(5)]
    data = {"default": {"runs": {"proposed": rows([20, 20, 15, 10, 14])}, "settings": {"e_star": 0.1}}}
    assert _holds(claims_for(sc, data), "K_D moves")["holds"] == "yes"
    data["default"]["runs"]["proposed"] = rows([20, 20, 25, 30, 25])
    assert _holds(claims_for(sc, data), "K_D moves")["holds"] == "no"


def test_summary_table_links_every_scenario_and_escapes_pipes():
    claims = {"cao2021/3.1": [{"claim": "mean |τ|", "paper": "1", "ours": "1", "holds": "yes"},
                              {"claim": "x", "paper": "1", "ours": "2", "holds": "no"}],
              "han2023/case1": []}
    text = claims_table(claims, anchor)
    assert "[`cao2021/3.1`](#cao2021-3-1)" in text and "[`han2023/case1`](#han2023-case1)" in text
    assert "mean \\|τ\\|" in text and "| **no** |" in text
    assert "1 claims hold, 0 partly, 1 do not" in text
