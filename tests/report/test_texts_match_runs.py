"""Statements in the settings and the report notes that a run can check."""

import pytest

from aan.report.notes import NOTES
from aan.scenarios import get


def test_cao_torque_limit_binds_from_trial_12_not_in_the_papers_4():
    """The torque_limit text says the 1000 N m limit does not bind in the paper's 4 trials and binds from
    trial 12 with more trials (§3.1, w = 0.4); the run's saturation counters say the same."""
    sc = get("cao2021/3.1")
    doc = sc.settings["torque_limit"].source
    assert "does not bind in the paper's 4 trials" in doc and "binds from trial 12" in doc
    note = NOTES["cao2021/3.1"]
    assert "never binds" not in note and "binds from trial 12" in note
    run, = sc.runs({"trials": 12})
    assert sc.settings["torque_limit"].default == 1000.0 and run.safety.torque_limit[0] == 1000.0
    res = run.execute()
    sat = res.counters[:, 0, res.counter_names.index("saturations")]
    assert sat[:11].sum() == 0 and sat[11] > 0


@pytest.mark.slow
def test_cao_torque_limit_does_not_bind_in_any_section_with_the_papers_4_trials():
    for sid in ("cao2021/3.2", "cao2021/3.3", "cao2021/3.4"):
        for r in get(sid).runs():
            res = r.execute()
            assert res.counters[:, 0, res.counter_names.index("saturations")].sum() == 0, (sid, r.name)
