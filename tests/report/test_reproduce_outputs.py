"""`aan reproduce` output folders: complete or untouched, deterministic, with provenance everywhere."""

import json
import re

import pyarrow.parquet as pq
import pytest

from aan._validate import ConfigError
from aan.outputs import read_manifest, verify
from aan.provenance import PARQUET_KEY
from aan.report.claims import claims_for
from aan.report.reproduce import Progress, reproduce
from aan.scenarios import get

SID = "cao2021/3.1"


class Interrupt(Progress):
    """Ctrl-C after ``after`` runs have started."""

    def __init__(self, after=0):
        self.after = after

    def run_started(self, scenario, variant, run):
        if self.after == 0:
            raise KeyboardInterrupt
        self.after -= 1


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory):
    """The same reduced reproduction (cao2021/3.1 without the extra analyses) written twice."""
    a, b = tmp_path_factory.mktemp("a") / "out", tmp_path_factory.mktemp("b") / "out"
    reproduce(a, scenario_ids=[SID], extras=False)
    reproduce(b, scenario_ids=[SID], extras=False)
    return a, b


def test_two_runs_of_one_commit_give_identical_report_and_metrics(two_runs):
    a, b = two_runs
    for name in ("report.md", "metrics.json"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    # the wall times that differ between the runs are in timing.json, not in the report
    text = (a / "report.md").read_text()
    assert not re.search(r"(?i)wall time[^`\n]*?\d", text) and "_Wall time" not in text
    timing = json.loads((a / "timing.json").read_text())
    assert timing["scenarios"][SID]["wall_s"] > 0 and set(timing["scenarios"][SID]["variants"]) == {"w=0.4", "w=0.6"}


def test_folder_is_complete_and_listed_in_its_manifest(two_runs):
    a, _ = two_runs
    m = read_manifest(a)
    assert m is not None and m["kind"] == "reproduce" and m["provenance"]["scenarios"] == [SID]
    assert verify(a) == []
    listed = {f["path"] for f in m["files"]}
    assert {"report.md", "metrics.json", "timing.json"} <= listed
    assert {"cao2021_3_1/w_0_4/cao_trials.parquet", "cao2021_3_1/w_0_6/figure.png"} <= listed
    assert not list(a.parent.glob(".out.partial-*")), "no staging folder is left behind"


def test_metrics_and_parquet_carry_the_provenance(two_runs):
    a, _ = two_runs
    sc = get(SID)
    entry = json.loads((a / "metrics.json").read_text())["scenarios"][SID]
    prov = entry["provenance"]
    assert prov["scenario"] == SID and prov["scenario_version"] == sc.version
    assert set(prov["aan"]) >= {"version", "commit"} and "numpy" in prov["packages"]
    for vlabel, overrides in sc.expected["variants"].items():
        assert prov["variants"][vlabel]["settings"] == sc.resolve(overrides)
        assert prov["variants"][vlabel]["overrides"] == overrides
    t = pq.read_table(a / "cao2021_3_1" / "w_0_6" / "cao_trials.parquet")
    pp = json.loads(t.schema.metadata[PARQUET_KEY])
    assert pp["scenario"] == SID and pp["variant"] == "w=0.6" and pp["settings"]["interaction_factor"] == 0.6
    assert t.num_rows == 4


def test_report_opens_with_summary_and_contents_whose_links_resolve(two_runs):
    a, _ = two_runs
    text = (a / "report.md").read_text()
    assert text.index("## Summary") < text.index("## Contents") < text.index(f"## `{SID}`")
    summary = text[text.index("## Summary"):text.index("## Contents")]
    row = next(ln for ln in summary.splitlines() if "s₁(T) per trial, w=0.4" in ln)
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[2] == "1.513 1.072 0.896 0.798" and cells[4] == "yes"
    anchors = set(re.findall(r'<a id="([^"]+)"></a>', text))
    links = set(re.findall(r"\]\(#([^)]+)\)", text))
    assert links and links <= anchors


def test_claims_are_computed_from_the_numbers(two_runs):
    """The same claim turns to 'no' when our numbers move by more than the stated ±0.001."""
    a, _ = two_runs
    sc = get(SID)
    entry = json.loads((a / "metrics.json").read_text())["scenarios"][SID]
    data = entry["variants"]
    assert claims_for(sc, data) == entry["claims"]
    for r in data["w=0.4"]["runs"]["cao"]:
        r["error_end"][0] += 2e-3
    row = next(c for c in claims_for(sc, data) if c["claim"].startswith("s₁(T) per trial, w=0.4"))
    assert row["holds"] == "no"


def test_interrupted_run_leaves_the_earlier_complete_run_as_it_was(two_runs, tmp_path):
    a, _ = two_runs
    before = {p.relative_to(a): p.read_bytes() for p in a.rglob("*") if p.is_file()}
    for after in (0, 1):  # before any simulation; after the first variant's figures and tables are written
        with pytest.raises(KeyboardInterrupt):
            reproduce(a, scenario_ids=[SID], extras=False, progress=Interrupt(after))
        assert {p.relative_to(a): p.read_bytes() for p in a.rglob("*") if p.is_file()} == before
        assert verify(a) == []
        assert not [p for p in a.parent.iterdir() if p.name.startswith(".out.")], "staging folder left behind"
    # a new folder that was interrupted does not appear at all
    fresh = tmp_path / "fresh"
    with pytest.raises(KeyboardInterrupt):
        reproduce(fresh, scenario_ids=[SID], extras=False, progress=Interrupt(1))
    assert not fresh.exists() and not list(tmp_path.glob(".fresh.*"))


def test_bad_out_dir_or_scenario_fails_before_any_work(tmp_path):
    started = []

    class Spy(Progress):
        def scenario_started(self, scenario, index, total):
            started.append(scenario.id)

    user = tmp_path / "mine"
    user.mkdir()
    (user / "notes.txt").write_text("keep me")
    with pytest.raises(ConfigError, match="no earlier aan output"):
        reproduce(user, scenario_ids=[SID], progress=Spy())
    assert (user / "notes.txt").read_text() == "keep me" and len(list(user.iterdir())) == 1
    afile = tmp_path / "afile"
    afile.write_text("x")
    with pytest.raises(ConfigError, match="existing file"):
        reproduce(afile, scenario_ids=[SID], progress=Spy())
    with pytest.raises(ConfigError, match="unknown scenario 'cao2021/9.9'"):
        reproduce(tmp_path / "new", scenario_ids=[SID, "cao2021/9.9"], progress=Spy())
    assert not (tmp_path / "new").exists()
    assert started == []
