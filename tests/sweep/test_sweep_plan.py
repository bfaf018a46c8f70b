"""The sweep's plan and its pieces without a cluster: grid parsing and validation, shard identities, the
folder check, patient draws per shard, typed rows with nulls for failed robots, deterministic shard bytes."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest

from aan._validate import ConfigError
from aan.sweep.driver import payload_of
from aan.sweep.plan import check_sweep_dir, make_plan, parse_grid, parse_seeds, split_values
from aan.sweep.worker import run_shard

TINY = {"trial_period": "0.2", "trials": "2"}


def test_split_values_keeps_brackets_together():
    assert split_values("0.1,0.2") == ["0.1", "0.2"]
    assert split_values("[1,0],[2, 0]") == ["[1,0]", "[2, 0]"]
    assert parse_grid(["q0=[1,0],[2,0]", "gamma=0.01"]) == {"q0": ["[1,0]", "[2,0]"], "gamma": ["0.01"]}


@pytest.mark.parametrize("items, text", [
    (["gamma"], "KEY=V1,V2"), (["gamma=0.1", "gamma=0.2"], "given twice"), (["gamma=0.1,,0.2"], "empty value"),
    (["gamma=0.1,0.1"], "repeats"),
])
def test_grid_syntax_errors(items, text):
    with pytest.raises(ConfigError, match=text):
        parse_grid(items)


def test_seeds_syntax():
    assert parse_seeds("2:5") == [2, 3, 4] and parse_seeds("7") == [7] and parse_seeds(None) is None
    for bad in ("5:2", "a:b", "-1:2"):
        with pytest.raises(ConfigError, match="--seeds"):
            parse_seeds(bad)


def test_every_grid_point_is_validated_before_any_work_naming_the_setting():
    with pytest.raises(ConfigError, match=r"gamma must be > 0.*grid point gamma=-1"):
        make_plan("cao2021/3.1", grid={"gamma": ["0.01", "-1"]}, sets=TINY)
    with pytest.raises(ConfigError, match="unknown setting 'gama'"):
        make_plan("cao2021/3.1", grid={"gama": ["0.01"]})
    # a setting the mode does not use, found on the second point only
    with pytest.raises(ConfigError, match="tau_star is used only with factor=torque"):
        make_plan("cao2021/3.1", grid={"tau_star": ["4", "5"]})
    with pytest.raises(ConfigError, match="no seed setting"):
        make_plan("cao2021/3.1", seeds=[0, 1])
    with pytest.raises(ConfigError, match="does not fit robot"):
        make_plan("compare:cao", sets={"robot": "hipknee", "task": "reaching"})
    with pytest.raises(ConfigError, match="unknown method"):
        make_plan("compare:nope")
    with pytest.raises(ConfigError, match="unknown scenario"):
        make_plan("nope/1")
    with pytest.raises(ConfigError, match="both in --grid and --set"):
        make_plan("cao2021/3.1", grid={"gamma": ["0.1"]}, sets={"gamma": "0.2"})
    with pytest.raises(ConfigError, match="set by --seeds"):
        make_plan("compare:cao", grid={"seed": ["1"]}, seeds=[0])


def test_shards_cover_the_cohort_and_their_ids_are_their_identity():
    p = make_plan("compare:cao", grid={"gamma": ["0.01", "0.02"]}, cohort=5, shard_size=2, seeds=[3, 4])
    assert len(p.shards) == 2 * 2 * 3
    assert [(s.start, s.stop) for s in p.shards[:3]] == [(0, 2), (2, 4), (4, 5)]
    assert {(s.point, s.seed) for s in p.shards} == {(0, 3), (0, 4), (1, 3), (1, 4)}
    assert all(s.settings["seed"] == s.seed for s in p.shards)
    assert len({s.id for s in p.shards}) == len(p.shards)
    q = make_plan("compare:cao", grid={"gamma": ["1e-2", "0.02"]}, cohort=5, shard_size=2, seeds=[3, 4])
    assert [s.id for s in q.shards] == [s.id for s in p.shards] and q.sweep_id == p.sweep_id
    # the same shard in a larger cohort is the same shard; another setting is another shard
    r = make_plan("compare:cao", grid={"gamma": ["0.01"]}, cohort=9, shard_size=2, seeds=[3])
    assert r.shards[0].id == p.shards[0].id and r.sweep_id != p.sweep_id
    s = make_plan("compare:cao", grid={"gamma": ["0.01"]}, sets={"trials": "5"}, cohort=2, shard_size=2, seeds=[3])
    assert s.shards[0].id != p.shards[0].id


def test_a_scenario_whose_run_is_a_batch_keeps_its_own_cohort():
    with pytest.raises(ConfigError, match="already is a batch of 8"):
        make_plan("han2023/subjects", cohort=4)


def test_out_folder_checks(tmp_path):
    p = make_plan("cao2021/3.1", grid={"gamma": ["0.01", "0.02"]}, sets=TINY, cohort=2)
    assert check_sweep_dir(tmp_path / "new", p) is None
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("mine")
    with pytest.raises(ConfigError, match="holds no sweep"):
        check_sweep_dir(tmp_path / "mine", p)
    (tmp_path / "file").write_text("x")
    with pytest.raises(ConfigError, match="existing file"):
        check_sweep_dir(tmp_path / "file", p)
    from aan.sweep.plan import MANIFEST, manifest_of, write_json_atomic

    d = tmp_path / "sweep"
    d.mkdir()
    write_json_atomic(d / MANIFEST, manifest_of(p, {}, {}, complete=False))
    assert check_sweep_dir(d, p)["sweep_id"] == p.sweep_id          # the same command resumes
    other = make_plan("cao2021/3.1", grid={"gamma": ["0.01", "0.03"]}, sets=TINY, cohort=2)
    with pytest.raises(ConfigError, match="another sweep.*differs in grid"):
        check_sweep_dir(d, other)
    m = json.loads((d / MANIFEST).read_text())
    m["code"]["source_sha256"] = "0" * 64
    m["sweep_id"] = "x"
    (d / MANIFEST).write_text(json.dumps(m))
    with pytest.raises(ConfigError, match="made by other code"):
        check_sweep_dir(d, p)


def test_a_shards_patients_are_the_cohorts_whatever_the_shard():
    from aan.patients.cohort import Cohort, Population
    from aan.sweep.targets import draw_patients

    pop = Population.upper_limb()
    whole = Cohort.draw(pop, 7, seed=5)
    part = draw_patients(pop, 5, 3, 7)
    want = whole.take(range(3, 7))
    assert part.ids == want.ids and part.seeds == want.seeds
    for k, v in want.values.items():
        np.testing.assert_array_equal(part.values[k], v)


def _table(payload_bytes):
    import pyarrow.parquet as pq

    return pq.read_table(io.BytesIO(payload_bytes))


def test_shard_bytes_are_a_function_of_the_shard_and_carry_provenance():
    p = make_plan("cao2021/3.1", grid={"gamma": ["0.01", "0.02"]}, sets=TINY, cohort=4, shard_size=2)
    s = p.shards[3]
    a = run_shard(payload_of(p, s, sweep_provenance={}))
    b = run_shard(payload_of(p, s, sweep_provenance={}))
    assert a == b
    t = _table(a)
    assert t.num_rows == 2 * 2  # 2 robots x 2 trials
    assert t.column("patient").to_pylist() == [2, 2, 3, 3] and set(t.column("setting.gamma").to_pylist()) == {0.02}
    prov = json.loads(t.schema.metadata[b"aan"])
    assert prov["scenario"] == "cao2021/3.1" and prov["scenario_version"] == 1
    assert prov["settings"]["gamma"] == 0.02 and prov["settings"]["trial_period"] == 0.2
    assert prov["shard"] == {"index": 3, "id": s.id, "start": 2, "stop": 4}
    assert prov["sweep_id"] == p.sweep_id and prov["code"]["source_sha256"] == p.code["source_sha256"]
    assert {"numpy", "numba", "pyarrow"} <= set(prov["packages"]) and "commit" in prov["aan"]
    # replicas of one robot: the same numbers as the scenario's own run
    from aan.scenarios import get

    res = get("cao2021/3.1").runs({**TINY, "gamma": 0.02})[0].execute()
    assert t.column("error_end_1").to_pylist()[:2] == [row["error_end"][0] for row in
                                                       get("cao2021/3.1").trial_metrics(res)]


def test_a_failed_robots_numbers_are_null_never_a_number():
    p = make_plan("cao2021/3.1", sets={**TINY, "q0": "[60, 0]"}, cohort=2)
    t = _table(run_shard(payload_of(p, p.shards[0], sweep_provenance={})))
    rows = t.to_pylist()
    assert rows and all(r["status"] != "ok" for r in rows)
    assert all(r["error_end_1"] is None and r["stiffness_mean_11"] is None and r["w"] is None for r in rows)
    assert all(r["stopped_status"] == rows[0]["status"] or r["status"] == "after_fault" for r in rows)
    # typed columns: a shard of failures has the schema of a shard of results
    ok = _table(run_shard(payload_of(make_plan("cao2021/3.1", sets=TINY, cohort=2),
                                     make_plan("cao2021/3.1", sets=TINY, cohort=2).shards[0], sweep_provenance={})))
    assert {f.name: f.type for f in ok.schema} == {f.name: f.type for f in t.schema}


@pytest.mark.slow
def test_cohort_shards_equal_one_batch_of_the_whole_cohort():
    """(slow: ~30 s of compiling the comparison's loops; CI keeps the shard identity and byte tests above)"""
    p = make_plan("compare:cao", sets=TINY, cohort=4, shard_size=2)
    whole = make_plan("compare:cao", sets=TINY, cohort=4)
    parts = [_table(run_shard(payload_of(p, s, sweep_provenance={}))) for s in p.shards]
    one = _table(run_shard(payload_of(whole, whole.shards[0], sweep_provenance={})))
    import pyarrow as pa

    got = pa.concat_tables([x.replace_schema_metadata(None) for x in parts])
    assert got.equals(one.replace_schema_metadata(None))
    assert got.column("patient_id").to_pylist()[::2] == [f"s0-p{i:04d}" for i in range(4)]
    # real per-patient variation
    assert len(set(got.column("rms_error").to_pylist())) == got.num_rows
