"""`aan run` never gives a result that misleads (issue: trustworthy runs), checked as a user runs it: in a
subprocess, with exit codes, stdout/stderr and the files it leaves."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from aan.outputs import MANIFEST, read_manifest, verify

FAST = ["--set", "trials=2", "--set", "trial_period=1"]


def aan(*args, timeout=300, **kw):
    return subprocess.run([sys.executable, "-m", "aan.cli", *args], capture_output=True, text=True,
                          timeout=timeout, **kw)


def test_diverged_run_reports_null_and_exits_3():
    r = aan("run", "cao2021/3.1", "--set", "q0=[1e308,1e308]", "--json", *FAST)
    assert r.returncode == 3, r.stderr
    d = json.loads(r.stdout)
    assert d["ok"] is False and len(d["failures"]) == 1
    for t in d["trials"]:
        assert t["error_end"] is None and t["stiffness_mean"] is None and t["w"] is None
        assert t["status"] in ("out_of_workspace", "after_fault")
        assert t["stopped"] == {"status": "out_of_workspace", "trial": 1, "time": pytest.approx(1e-3)}
    assert d["runs"]["cao"]["status"] == {"robots": 1, "ok": 0, "diverged": 0, "out_of_workspace": 1, "held": 0,
                                                  "protective_stop": 0}
    assert "OUT OF WORKSPACE in trial 1" in r.stderr


def test_diverged_run_in_text_mode_says_so_and_may_be_allowed():
    r = aan("run", "cao2021/3.1", "--set", "q0=[1e308,1e308]", "--allow-diverged", *FAST)
    assert r.returncode == 0, r.stderr
    assert "OUT OF WORKSPACE" in r.stdout and "0.0000" not in r.stdout
    assert "robot(s) failed" in r.stderr and "exit code 3" not in r.stderr


@pytest.fixture(scope="module")
def cao_out(tmp_path_factory):
    """One complete `aan run cao2021/3.1 --out` folder (copied by the tests that change it)."""
    out = tmp_path_factory.mktemp("cao") / "res"
    r = aan("run", "cao2021/3.1", "--json", "--out", str(out), *FAST)
    assert r.returncode == 0, r.stderr
    return out, json.loads(r.stdout)


def _copy(src: Path, tmp_path: Path) -> Path:
    import shutil

    dst = tmp_path / "res"
    shutil.copytree(src, dst)
    return dst


def test_good_run_exits_0_with_provenance(cao_out):
    out, d = cao_out
    assert d["ok"] is True and d["failures"] == []
    assert all(t["status"] == "ok" for t in d["trials"])
    prov = d["provenance"]
    assert prov["scenario"] == "cao2021/3.1" and prov["scenario_version"] == 1
    # every setting, defaults included, with the overrides applied
    assert prov["settings"]["trials"] == 2 and prov["settings"]["gamma"] == 0.01
    assert set(prov["packages"]) >= {"numpy", "scipy", "numba", "mujoco", "myo-sim"}
    assert prov["aan"]["version"]
    # the folder: complete, every file listed with its hash, the same provenance in every file
    assert verify(out) == []
    m = read_manifest(out)
    assert {f["path"] for f in m["files"]} == {"cao_trials.parquet", "figure.png", "report.md", "metrics.json"}
    assert json.loads((out / "metrics.json").read_text())["provenance"] == prov
    meta = json.loads(pq.read_table(out / "cao_trials.parquet").schema.metadata[b"aan"])
    assert meta["scenario"] == "cao2021/3.1" and meta["settings"] == prov["settings"] and meta["run"] == "cao"
    assert meta["options"]["trials"] == 2


@pytest.mark.parametrize("make, what", [
    (lambda p: p.write_text("x"), "is an existing file"),
    (lambda p: (p.mkdir(), (p / "mine.txt").write_text("x")), "holds no earlier aan output"),
    (lambda p: p.parent.joinpath("blocker").write_text("x"), "cannot create"),
])
def test_bad_out_is_rejected_before_any_work(tmp_path, make, what):
    target = tmp_path / "out"
    make(target)
    if what == "cannot create":
        target = tmp_path / "blocker" / "sub" / "out"  # below a regular file: mkdir fails, even as root
    r = aan("run", "cao2021/3.1", "--out", str(target), *FAST)
    assert r.returncode == 2
    assert what in r.stderr and "Traceback" not in r.stderr
    assert "running" not in r.stderr  # nothing ran
    assert len(r.stderr.strip().splitlines()) == 1


def test_out_replaces_an_earlier_run_and_han_writes_its_own_figures(cao_out, tmp_path):
    """--out into an earlier complete folder replaces it whole; a Han run writes its own report figure
    (before, --out always drew Cao's figure and raised KeyError: no signal 's1')."""
    out = _copy(cao_out[0], tmp_path)
    r = aan("run", "han2023/case1", "--set", "operations=2", "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert verify(out) == []
    names = {f["path"] for f in read_manifest(out)["files"]}
    assert "han_trials.parquet" in names and "figure.png" in names and "report.md" in names
    assert not (out / "cao_trials.parquet").exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no staging folder left


def test_interrupted_run_leaves_the_earlier_output_untouched(cao_out, tmp_path):
    out = _copy(cao_out[0], tmp_path)
    before = (out / MANIFEST).read_text()
    p = subprocess.Popen([sys.executable, "-m", "aan.cli", "run", "cao2021/3.1", "--out", str(out),
                          "--set", "trials=100000", "--set", "trial_period=1"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         # a suite started in the background (`make test &`, nohup) ignores SIGINT, and a child
                         # inherits that: give the run Ctrl-C's default, as in a terminal
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        deadline = time.monotonic() + 120
        line = ""
        while "running" not in line and time.monotonic() < deadline:
            line = p.stderr.readline()
        assert "running" in line
        time.sleep(2.0)  # inside the simulation
        p.send_signal(signal.SIGINT)
        # read what it still writes (its progress and the interrupt message): a full pipe would block it
        p.communicate(timeout=60)
        rc = p.returncode
    finally:
        if p.poll() is None:
            p.kill()
    assert rc == 130
    assert (out / MANIFEST).read_text() == before and verify(out) == []
    assert not [q for q in tmp_path.iterdir() if q.name.startswith(".")]


def _peak_rss_kib(trials: int) -> int:
    code = ("import resource, sys\n"
            "from aan.cli import app\n"
            "try:\n"
            f"    app(['run', 'cao2021/3.1', '--json', '--set', 'trials={trials}', '--set', 'trial_period=2'])\n"
            "except SystemExit as e:\n"
            "    assert not e.code, e.code\n"
            "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, file=sys.stderr)\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600,
                       env=dict(os.environ, NUMBA_NUM_THREADS="1"))
    assert r.returncode == 0, r.stderr
    return int(r.stderr.strip().splitlines()[-1])


def test_memory_does_not_grow_with_trials():
    """Peak RSS at 2400 trials stays within 20 % of 100 trials: the CLI keeps the time series of at most
    10 trials (each 2 s trial's series is ≈ 57 KB, so keeping all 2400 would add ≈ 137 MB).

    Both runs load the same compiled loop: a first run compiles it (compiling takes far more memory than
    loading, which would mask growth in a first small run or fake it in a first big one), and 2400 trials of
    2000 steps stay below ``PARALLEL_MIN_WORK``, so ``parallel="auto"`` gives both the serial loop."""
    from aan.sim.engine import PARALLEL_MIN_WORK

    assert 2400 * 2000 < PARALLEL_MIN_WORK
    _peak_rss_kib(1)
    small, big = _peak_rss_kib(100), _peak_rss_kib(2400)
    assert big <= 1.2 * small, (small, big)


def test_record_choice_is_validated():
    r = aan("run", "cao2021/3.1", "--record", "some", *FAST)
    assert r.returncode == 2 and "--record" in r.stderr


def test_readme_documents_exit_codes_and_pyarrow_reading():
    text = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    assert "--allow-diverged" in text and "exit code 3" in text.lower()
    assert "pq.read_table" in text and 'metadata[b"aan"]' in text
    assert ".venv/bin/aan" in text


def test_bench_states_its_duration_and_each_stage(monkeypatch):
    """`aan bench` says how long it takes (measured: ~5 min on a quiet 2-core machine, not the ~30 s it once said) and
    reports each stage as it finishes. The measurement itself is replaced: speed is for benchmarks."""
    from typer.testing import CliRunner

    import aan.bench as bench
    from aan.cli import app

    def fake(*, batch, progress, **parts):
        assert parts == {"cao": True, "han": True, "xu": True, "startup": True}
        for stage in ("Cao", "solve_ivp", "Han", "Xu"):
            progress(stage, 1.0)
        return {"single_steps_per_s": 1.0, "batch_steps_per_s": 2.0, "batch_size": batch,
                "speedup_vs_solve_ivp": 3.0}

    monkeypatch.setattr(bench, "run_benchmarks", fake)
    r = CliRunner().invoke(app, ["bench", "--json", "--batch", "7"])
    assert r.exit_code == 0, r.output
    assert "about 5 minutes" in r.stderr and bench.ESTIMATE in r.stderr
    assert all(f"{s} done" in r.stderr for s in ("Cao", "Han", "Xu"))
    assert json.loads(r.stdout)["batch_size"] == 7


def test_bench_only_runs_the_parts_named_and_refuses_an_unknown_one_before_any_work(monkeypatch):
    """`aan bench --only xu,han` runs those parts alone (in run order, whatever the order given) and its JSON has
    only their keys; an unknown or empty part list is a one-line error (exit 2) and nothing runs."""
    from typer.testing import CliRunner

    import aan.bench as bench
    from aan.cli import app

    calls = []

    def fake(*, batch, progress, **parts):
        calls.append(parts)
        progress("Han", 1.0)
        return {"han_single_steps_per_s": 1.0, "xu_single_steps_per_s": 2.0}

    monkeypatch.setattr(bench, "run_benchmarks", fake)
    r = CliRunner().invoke(app, ["bench", "--json", "--only", " xu, han"])
    assert r.exit_code == 0, r.output
    assert calls == [{"cao": False, "han": True, "xu": True, "startup": False}]
    assert json.loads(r.stdout) == {"han_single_steps_per_s": 1.0, "xu_single_steps_per_s": 2.0}
    assert "the Han loop, the Xu loop" in r.stderr and "a part of the whole bench" in r.stderr
    for bad, says in (("xu,cow", "unknown part 'cow'"), (",", "name at least one of")):
        r = CliRunner().invoke(app, ["bench", "--only", bad])
        assert r.exit_code == 2 and says in r.stderr and "Traceback" not in r.output, r.output
    assert len(calls) == 1
    assert bench.check_parts(["startup", "cao"]) == ("cao", "startup")
