"""Environment faults: an unwritable cache directory, MuJoCo / myo-sim missing.

`aan list` and `aan show` build nothing and never touch the cache; every Cao and Han scenario works
without the `musculo` extra; a Xu scenario says, in one line and before any work, which directory it
could not write (and how to choose another) or what to install. Tests run as root, for whom file
permissions do not stop writes, so a cache directory is made unwritable by putting it below a regular
file; MuJoCo is made missing by modules, first on the path, that raise ImportError when imported.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from aan._validate import ConfigError, MissingExtra, UnwritableDirectory
from aan.scenarios import all_scenarios

XU = [s.id for s in all_scenarios() if s.id.startswith("xu2023/")]
CAO_HAN = [s.id for s in all_scenarios() if s.id.startswith(("cao2021/", "han2023/"))]


def aan(*args, env, timeout=180):
    return subprocess.run([sys.executable, "-m", "aan.cli", *args], capture_output=True, text=True, env=env,
                          timeout=timeout)


def environ(**changes):
    """os.environ with ``changes`` (None removes a variable), at rich's default width (80 columns)."""
    env = {k: v for k, v in os.environ.items() if k != "COLUMNS"}
    for k, v in changes.items():
        if v is None:
            env.pop(k, None)
        else:
            env[k] = str(v)
    return env


def setup_error(r) -> str:
    assert r.returncode == 2, (r.returncode, r.stderr[-2000:])
    assert "Traceback" not in r.stderr and r.stdout == ""
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), r.stderr[-2000:]
    return lines[0]


@pytest.fixture
def below_a_file(tmp_path):
    """A directory path that cannot be created (its parent is a regular file), even by root."""
    (tmp_path / "file").write_text("not a directory")
    return tmp_path / "file" / "cache"


# ---------------------------------------------------------------------------
# unwritable cache directory
# ---------------------------------------------------------------------------
def test_list_and_show_never_touch_the_cache(tmp_path, below_a_file):
    fresh = tmp_path / "fresh" / "cache"  # creatable: listing must still not create it
    for cache in (fresh, below_a_file):
        env = environ(AAN_CACHE_DIR=cache)
        r = aan("list", env=env)
        assert r.returncode == 0, r.stderr[-2000:]
        for sc in all_scenarios():
            assert sc.id in r.stdout
        r = aan("show", "xu2023/table1", env=env)
        assert r.returncode == 0 and "participation" in r.stdout, r.stderr[-2000:]
    assert not (tmp_path / "fresh").exists()


def test_list_and_show_import_no_numba_scipy_or_mujoco():
    """The registry is lazy: `aan list` and `aan show` of every scenario import no heavy module (numba, scipy,
    MuJoCo, matplotlib, pyarrow) and none of the engine, parts, metrics or report; these imports were what made
    listing slow (~1.4 s, now ~0.3 s of imports). Checked by what is imported, not by a wall time."""
    code = ("import sys\n"
            "from aan.cli import app\n"
            "from aan.scenarios import all_scenarios\n"
            "app(['list'], standalone_mode=False)\n"
            "for sc in all_scenarios():\n"
            "    app(['show', sc.id], standalone_mode=False)\n"
            "heavy = ('numba', 'scipy', 'mujoco', 'myo_sim', 'matplotlib', 'pyarrow', 'aan.sim', 'aan.controllers',\n"
            "         'aan.robots', 'aan.patients', 'aan.musculo', 'aan.metrics', 'aan.report')\n"
            "print(sorted(m for m in sys.modules if m.startswith(heavy)), file=sys.stderr)\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=environ(), timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stderr.strip().splitlines()[-1] == "[]"
    for sc in all_scenarios():
        assert sc.id in r.stdout


@pytest.mark.parametrize("sid", XU)
def test_xu_names_the_unwritable_cache_directory_and_aan_cache_dir(sid, below_a_file):
    pytest.importorskip("mujoco")  # without MuJoCo the missing extra is reported instead (tested below)
    line = setup_error(aan("run", sid, env=environ(AAN_CACHE_DIR=below_a_file)))
    assert str(below_a_file) in line and "AAN_CACHE_DIR" in line


def test_unwritable_home_names_the_default_cache_directory(tmp_path):
    pytest.importorskip("mujoco")
    (tmp_path / "home").write_text("not a directory")
    line = setup_error(aan("run", "xu2023/subject1", env=environ(HOME=tmp_path / "home", AAN_CACHE_DIR=None)))
    assert str(tmp_path / "home" / ".cache" / "aan") in line and "AAN_CACHE_DIR" in line


def test_load_geometry_checks_the_cache_before_tabulating(below_a_file, monkeypatch):
    pytest.importorskip("mujoco")
    import aan.musculo.geometry as geo

    def never(*a, **k):
        raise AssertionError("tabulated although the table could not be saved")

    monkeypatch.setenv("AAN_CACHE_DIR", str(below_a_file))
    monkeypatch.setattr(geo, "_tabulate", never)
    with pytest.raises(UnwritableDirectory, match="AAN_CACHE_DIR") as err:
        geo.load_geometry()
    assert isinstance(err.value, ConfigError) and isinstance(err.value, OSError)
    assert str(below_a_file) in str(err.value)


# ---------------------------------------------------------------------------
# MuJoCo / myo-sim missing
# ---------------------------------------------------------------------------
def _stubs(root, names):
    for name in names:
        d = root / name
        d.mkdir(parents=True)
        (d / "__init__.py").write_text(f"raise ImportError('stub: {name} is not installed')\n")
    return root


@pytest.fixture
def no_musculo(tmp_path):
    """An environment where `import mujoco` and `import myo_sim` fail, with an empty cache directory
    (a cache file from earlier runs would let the geometry load without MuJoCo)."""
    stubs = _stubs(tmp_path / "stubs", ("mujoco", "myo_sim"))
    path = os.pathsep.join(p for p in (str(stubs), os.environ.get("PYTHONPATH", "")) if p)
    (tmp_path / "cache").mkdir()
    return environ(PYTHONPATH=path, AAN_CACHE_DIR=tmp_path / "cache")


def test_stubs_do_hide_mujoco(no_musculo):
    r = subprocess.run([sys.executable, "-c", "import mujoco"], capture_output=True, text=True, env=no_musculo)
    assert r.returncode != 0 and "stub: mujoco" in r.stderr


def test_list_and_show_work_without_mujoco(no_musculo):
    r = aan("list", env=no_musculo)
    assert r.returncode == 0, r.stderr[-2000:]
    for sc in all_scenarios():
        assert sc.id in r.stdout
    r = aan("show", "xu2023/table1", env=no_musculo)
    assert r.returncode == 0, r.stderr[-2000:]


def test_cao_and_han_scenarios_build_without_mujoco(no_musculo):
    code = ("import sys\n"
            "from aan.scenarios import get\n"
            f"for sid in {CAO_HAN!r}:\n"
            "    over = {'trials': 1} if sid.startswith('cao') else {'operations': 1}\n"
            "    assert get(sid).runs(over), sid\n"
            "assert 'mujoco' not in sys.modules\n"
            "print('built')\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=no_musculo, timeout=180)
    assert r.returncode == 0 and "built" in r.stdout, r.stderr[-3000:]


def test_a_cao_scenario_runs_without_mujoco(no_musculo):
    r = aan("run", "cao2021/3.1", "--json", "--set", "trials=1", "--set", "trial_period=0.1", env=no_musculo)
    assert r.returncode == 0, r.stderr[-3000:]
    assert '"scenario": "cao2021/3.1"' in r.stdout


@pytest.mark.slow
def test_a_han_scenario_runs_without_mujoco(no_musculo):
    r = aan("run", "han2023/case1", "--json", "--set", "operations=1", "--set", "period=1", env=no_musculo)
    assert r.returncode == 0, r.stderr[-3000:]
    assert '"scenario": "han2023/case1"' in r.stdout


@pytest.mark.parametrize("sid", XU)
def test_xu_says_to_install_the_musculo_extra(sid, no_musculo):
    line = setup_error(aan("run", sid, env=no_musculo))
    assert "musculo" in line
    assert "pip install 'aan[musculo]'" in line and ".venv/bin/pip install -e '.[musculo]'" in line


@pytest.mark.parametrize("missing", [("myo_sim",), ("mujoco",)])
def test_either_module_missing_is_reported(tmp_path, missing):
    stubs = _stubs(tmp_path / "stubs", missing)
    (tmp_path / "cache").mkdir()
    env = environ(PYTHONPATH=os.pathsep.join(p for p in (str(stubs), os.environ.get("PYTHONPATH", "")) if p),
                  AAN_CACHE_DIR=tmp_path / "cache")
    line = setup_error(aan("run", "xu2023/subject1", env=env))
    assert "pip install 'aan[musculo]'" in line


def test_missing_extra_without_metadata_is_an_import_and_config_error(tmp_path, monkeypatch):
    """Not installed at all (no package metadata either): the same hint, as an ImportError the CLI reports."""
    import builtins

    import aan.musculo.geometry as geo

    real_import = builtins.__import__

    def fake_import(name, *args, **kwargs):
        if name in ("mujoco", "myo_sim"):
            raise ImportError(f"No module named {name!r}")
        return real_import(name, *args, **kwargs)

    monkeypatch.setenv("AAN_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(geo, "_versions", lambda: None)
    monkeypatch.setattr(builtins, "__import__", fake_import)
    with pytest.raises(MissingExtra, match=r"pip install 'aan\[musculo\]'") as err:
        geo.load_geometry()
    assert isinstance(err.value, ImportError) and isinstance(err.value, ConfigError)


@pytest.mark.slow
def test_bench_leaves_xu_out_without_mujoco(no_musculo):
    code = ("import json\n"
            "from aan.bench import run_benchmarks\n"
            "print(json.dumps(run_benchmarks(batch=2, repeats=1, han=False)))\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=no_musculo, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    res = json.loads(r.stdout.strip().splitlines()[-1])
    assert "pip install 'aan[musculo]'" in res["xu_skipped"] and "xu_single_steps_per_s" not in res
    assert res["single_steps_per_s"] > 0
