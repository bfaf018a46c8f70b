"""`aan reproduce` on the command line: input checked before any work, progress lines, Ctrl-C."""

import pytest
from typer.testing import CliRunner

import aan.report.reproduce as rep
from aan.cli import app

runner = CliRunner()


@pytest.fixture
def no_work(monkeypatch):
    """Replace the reproduction by a recorder: what the CLI asked for, and the progress it passed."""
    calls = []

    def fake(out_dir, *, scenario_ids=None, progress=None, extras=True):
        calls.append((out_dir, scenario_ids, progress))
        for k, sid in enumerate(scenario_ids):
            sc = rep.get(sid)
            progress.scenario_started(sc, k, len(scenario_ids))
            progress.scenario_done(sc, 1.25 + k)
        return out_dir / "report.md"
    monkeypatch.setattr(rep, "reproduce", fake)
    return calls


@pytest.mark.parametrize("args, needle", [
    (["--scenario", "cao2021/9.9"], "unknown scenario 'cao2021/9.9'"),
    (["--scenario", "cao2021/3.1", "--scenario", "nope"], "unknown scenario 'nope'"),
])
def test_unknown_scenario_is_a_one_line_error_before_any_work(tmp_path, no_work, args, needle):
    r = runner.invoke(app, ["reproduce", "--out", str(tmp_path / "o"), *args])
    assert r.exit_code == 2
    assert needle in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert no_work == [] and not (tmp_path / "o").exists()


def test_bad_out_dir_is_a_one_line_error_before_any_work(tmp_path, no_work):
    (tmp_path / "f").write_text("x")
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "data.csv").write_text("1,2")
    for out in (tmp_path / "f", mine):
        r = runner.invoke(app, ["reproduce", "--out", str(out), "--scenario", "cao2021/3.1"])
        assert r.exit_code == 2, r.output
        assert str(out) in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert no_work == [] and (mine / "data.csv").read_text() == "1,2"


def test_not_a_terminal_one_line_per_finished_scenario_with_its_wall_time(tmp_path, no_work):
    r = runner.invoke(app, ["reproduce", "--out", str(tmp_path / "o"), "--scenario", "cao2021/3.2",
                            "--scenario", "han2023/case2"])
    assert r.exit_code == 0, r.output
    (_, ids, _), = no_work
    assert ids == ["cao2021/3.2", "han2023/case2"]
    lines = r.stderr.splitlines()
    assert "[1/2] cao2021/3.2: 1.2 s" in lines and "[2/2] han2023/case2: 2.2 s" in lines
    assert lines[-1].startswith("wrote ")


def test_ctrl_c_exits_130_and_says_the_folder_was_left_as_it_was(tmp_path, monkeypatch):
    def interrupted(out_dir, **kw):
        raise KeyboardInterrupt
    monkeypatch.setattr(rep, "reproduce", interrupted)
    r = runner.invoke(app, ["reproduce", "--out", str(tmp_path / "o"), "--scenario", "cao2021/3.1"])
    assert r.exit_code == 130
    assert "left as it was" in r.stderr
