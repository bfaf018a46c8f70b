"""Sweeps on a real LocalCluster of 2 worker processes: a driver killed with SIGKILL resumes to the same bytes
as an uninterrupted run; a shard that raises is retried once, then recorded, and never stops the sweep;
summaries and plots of the result."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

pytest.importorskip("distributed")

from aan.sweep import load, make_plan, run_sweep, summarize  # noqa: E402
from aan.sweep.worker import DELAY_ENV, FAIL_ENV  # noqa: E402

ARGS = ["cao2021/3.1", "--grid", "gamma=0.01,0.05", "--set", "trial_period=0.2", "--set", "trials=2",
        "--cohort", "6", "--shard-size", "2"]


def plan_of_args():
    return make_plan("cao2021/3.1", grid={"gamma": ["0.01", "0.05"]}, sets={"trial_period": "0.2", "trials": "2"},
                     cohort=6, shard_size=2)


@pytest.fixture(scope="module")
def client():
    from distributed import Client, LocalCluster

    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)
    c = Client(cluster)
    yield c
    c.close()
    cluster.close()


def _set_worker_env(client, **env):
    def apply(env=env):
        for k, v in env.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    client.run(apply)


def _files(d):
    return {p.name: p.read_bytes() for p in sorted((d / "shards").glob("*.parquet"))}


def test_a_driver_killed_partway_resumes_to_the_uninterrupted_bytes(tmp_path, client):
    whole = tmp_path / "whole"
    res = run_sweep(plan_of_args(), whole, client=client)
    assert res["complete"] and res["done"] == 6 and not res["failed"]

    killed = tmp_path / "killed"
    env = dict(os.environ, **{DELAY_ENV: "0.4"})
    cmd = [sys.executable, "-m", "aan.sweep", *ARGS, "--workers", "2", "--out", str(killed)]
    p = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while not list((killed / "shards").glob("*.parquet")):
            assert p.poll() is None, p.stderr.read().decode()[-2000:]
            assert time.monotonic() < deadline
            time.sleep(0.02)
        p.send_signal(signal.SIGKILL)
        p.wait(30)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    time.sleep(0.5)
    partial = _files(killed)
    assert 1 <= len(partial) < 6, "the kill came too late to test a resume"
    m = json.loads((killed / "sweep.json").read_text())            # the manifest is whole after a SIGKILL
    assert m["kind"] == "aan-sweep" and not m["complete"]

    r = subprocess.run([sys.executable, "-m", "aan.sweep", *ARGS, "--workers", "2", "--out", str(killed), "--json"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    out = json.loads(r.stdout)
    assert out["complete"] and out["skipped"] == len(partial) and out["ran"] == 6 - len(partial)
    assert _files(killed) == _files(whole)                        # bit for bit, file by file
    a, b = load(killed), load(whole)
    assert a.num_rows == 6 * 2 * 2 and a.equals(b)
    assert json.loads((killed / "sweep.json").read_text())["complete"]
    # a different command into the same folder is refused before any work
    r = subprocess.run([sys.executable, "-m", "aan.sweep", *ARGS[:-2], "--shard-size", "3", "--out", str(killed)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "another sweep" in r.stderr and "shard_size" in r.stderr


def test_a_failing_shard_is_retried_once_then_recorded_and_the_sweep_finishes(tmp_path, client):
    plan = plan_of_args()
    _set_worker_env(client, **{FAIL_ENV: "2"})
    try:
        res = run_sweep(plan, tmp_path / "s", client=client)
    finally:
        _set_worker_env(client, **{FAIL_ENV: None})
    assert not res["complete"] and res["done"] == 5
    assert [f["index"] for f in res["failed"]] == [2] and "fails on purpose (attempt 2)" in res["failed"][0]["error"]
    m = json.loads((tmp_path / "s" / "sweep.json").read_text())
    rec = m["shards"][2]
    assert rec["status"] == "failed" and rec["attempts"] == 2 and len(rec["errors"]) == 2
    assert "attempt 1" in rec["errors"][0] and "attempt 2" in rec["errors"][1]
    assert m["counts"] == {"done": 5, "failed": 1, "pending": 0}
    assert not (tmp_path / "s" / rec["file"]).exists()
    t = load(tmp_path / "s")
    pairs = set(zip(t.column("point").to_pylist(), t.column("patient").to_pylist()))
    assert t.num_rows == 5 * 2 * 2 and pairs == {(p, i) for p in (0, 1) for i in range(6)} - {(0, 4), (0, 5)}
    # a rerun retries the failure and completes the sweep
    res = run_sweep(plan, tmp_path / "s", client=client)
    assert res["complete"] and res["ran"] == 1 and res["skipped"] == 5


def test_a_shard_failing_once_succeeds_on_its_retry(tmp_path, client):
    _set_worker_env(client, **{FAIL_ENV: "1:once"})
    try:
        res = run_sweep(plan_of_args(), tmp_path / "s", client=client)
    finally:
        _set_worker_env(client, **{FAIL_ENV: None})
    assert res["complete"] and not res["failed"]
    rec = json.loads((tmp_path / "s" / "sweep.json").read_text())["shards"][1]
    assert rec["status"] == "done" and rec["attempts"] == 2 and "attempt 1" in rec["errors"][0]


@pytest.mark.slow  # ~22 s: the workers compile compare:cao's loop; CI keeps the plan's compare:cao shard tests
def test_summary_of_a_cohort_study(tmp_path, client):
    plan = make_plan("compare:cao", grid={"gamma": ["0.01", "0.1"]}, sets={"trial_period": "0.3", "trials": "2"},
                     cohort=6, shard_size=3, seeds=[0, 1])
    res = run_sweep(plan, tmp_path / "c", client=client)
    assert res["complete"]
    t = load(tmp_path / "c")
    assert t.num_rows == 2 * 2 * 6 * 2
    s = summarize(tmp_path / "c")
    assert s["swept"] == ["gamma"] and "rms_error" in s["metrics"] and "patient" not in s["metrics"]
    assert (tmp_path / "c" / "summary_gamma.png").stat().st_size > 1000 and s["figures"] == ["summary_gamma.png"]
    # the oracle: per patient (seed, index) the mean over trials, then median and quartiles over patients
    rows = t.to_pylist()
    for p in s["points"]:
        per = {}
        for r in rows:
            if r["point"] == p["point"]:
                per.setdefault((r["seed"], r["patient"]), []).append(r["rms_error"])
        means = [np.mean(v) for v in per.values()]
        assert p["patients"] == 12 and p["failed_patients"] == 0
        got = p["metrics"]["rms_error"]
        assert got["median"] == pytest.approx(np.median(means), rel=1e-12)
        assert got["iqr"] == pytest.approx(np.percentile(means, 75) - np.percentile(means, 25), rel=1e-12)
    assert s["points"][0]["values"] == {"gamma": 0.01}
    ds = load(tmp_path / "c", dataset=True)
    assert ds.to_table().num_rows == t.num_rows
