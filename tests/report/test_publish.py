"""`python -m aan.report.publish`: only a complete, unchanged reproduction is published."""

import json

import pytest

from aan._validate import ConfigError
from aan.outputs import OutputDir
from aan.report.publish import publish


def _fake_results(target, kind="reproduce"):
    with OutputDir(target, provenance={"test": True}, kind=kind) as d:
        (d / "report.md").write_text("# R\n\n![f](a_b/default/figure.png)\n\n[s](#a-b)\n")
        (d / "a_b" / "default").mkdir(parents=True)
        (d / "a_b" / "default" / "figure.png").write_bytes(b"\x89PNG fake")
        (d / "metrics.json").write_text(json.dumps({}))
    return target


def test_publish_copies_report_and_figures(tmp_path):
    res = _fake_results(tmp_path / "results")
    out = publish(res, tmp_path / "docs")
    text = out.read_text()
    assert "![f](reproduction/a_b/default/figure.png)" in text and "[s](#a-b)" in text
    assert (tmp_path / "docs" / "reproduction" / "a_b" / "default" / "figure.png").read_bytes() == b"\x89PNG fake"


def test_publish_refuses_an_incomplete_or_changed_folder(tmp_path):
    partial = tmp_path / "partial"
    partial.mkdir()
    (partial / "report.md").write_text("# old")
    with pytest.raises(ConfigError, match="not a complete"):
        publish(partial, tmp_path / "docs")
    run = _fake_results(tmp_path / "run", kind="run")
    with pytest.raises(ConfigError, match="not a complete"):
        publish(run, tmp_path / "docs")
    res = _fake_results(tmp_path / "results")
    (res / "report.md").write_text("# edited by hand")
    with pytest.raises(ConfigError, match="changed since it was written: changed report.md"):
        publish(res, tmp_path / "docs")
    assert not (tmp_path / "docs").exists()
