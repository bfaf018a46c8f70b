"""``aan sweep`` on the command line, without a cluster: one-line errors and exit 2 before any work, the
missing extra, the default command, the lead's mount line, and that nothing imports dask until a sweep runs."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest
import typer
from typer.testing import CliRunner

from aan.sweep.cli import sweep_app


def sweep(*args, env=None, timeout=120):
    return subprocess.run([sys.executable, "-m", "aan.sweep", *args], capture_output=True, text=True,
                          env=env or dict(os.environ), timeout=timeout)


def one_line_error(r) -> str:
    assert r.returncode == 2, (r.returncode, r.stderr[-2000:])
    assert "Traceback" not in r.stderr and r.stdout == ""
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), r.stderr[-2000:]
    return lines[0]


def test_without_dask_distributed_the_sweep_says_what_to_install(tmp_path):
    stub = tmp_path / "stubs" / "distributed"
    stub.mkdir(parents=True)
    (stub / "__init__.py").write_text("raise ImportError('stub: distributed is not installed')\n")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tmp_path / "stubs"), os.environ.get("PYTHONPATH", "")]))
    line = one_line_error(sweep("run", "cao2021/3.1", "--out", str(tmp_path / "o"), env=env))
    assert "install the sweep extra: pip install 'aan[sweep]'" in line
    assert not (tmp_path / "o").exists()
    r = subprocess.run([sys.executable, "-m", "aan.cli", "list"], capture_output=True, text=True, env=env, timeout=120)
    assert r.returncode == 0 and "cao2021/3.1" in r.stdout


@pytest.mark.parametrize("args, text", [
    (["cao2021/3.1", "--grid", "gamma=0.01,-2"], "gamma must be > 0"),
    (["run", "cao2021/3.1", "--grid", "nope=1"], "unknown setting 'nope'"),
    (["cao2021/3.1", "--seeds", "0:2"], "no seed setting"),
    (["compare:cao", "--set", "task=gait"], "does not fit robot"),
    (["nope/1"], "unknown scenario"),
    (["cao2021/3.1", "--cohort", "0"], "--cohort"),
])
def test_bad_input_is_one_line_and_exit_2_before_any_work(tmp_path, args, text):
    line = one_line_error(sweep(*args, "--out", str(tmp_path / "o")))
    assert text in line
    assert not (tmp_path / "o").exists()


def test_summarize_needs_a_sweep_folder(tmp_path):
    assert "holds no sweep" in one_line_error(sweep("summarize", str(tmp_path)))


def test_mounted_like_the_lead_will_and_sweep_target_means_run(tmp_path):
    app = typer.Typer()

    @app.command()
    def other():  # pragma: no cover
        pass

    app.add_typer(sweep_app, name="sweep")           # the line for aan.cli
    r = CliRunner().invoke(app, ["sweep", "cao2021/3.1", "--grid", "gamma=-1", "--out", str(tmp_path / "o")])
    assert r.exit_code == 2 and "gamma must be > 0" in r.output
    r = CliRunner().invoke(app, ["sweep", "--help"])
    assert r.exit_code == 0 and "summarize" in r.output and "run" in r.output


def test_nothing_imports_dask_until_a_sweep_runs():
    code = ("import sys\nimport aan, aan.sweep, aan.sweep.cli\nfrom aan.cli import app\n"
            "app(['list'], standalone_mode=False)\n"
            "print(sorted(m for m in sys.modules if m.startswith(('dask', 'distributed', 'numba'))))\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.strip().splitlines()[-1] == "[]"
