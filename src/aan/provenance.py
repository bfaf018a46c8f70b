"""Where a result came from: project version and commit, package versions, scenario, settings, seeds.

Every file the CLI writes (Parquet schema metadata under the key ``b"aan"``, ``metrics.json``,
``manifest.json``) carries :func:`provenance`. Nothing here is slow or touches a cache: the git
commit is read once per process from the package's own checkout, when there is one.
"""

from __future__ import annotations

import functools
import json
import os
import subprocess
from importlib import metadata
from pathlib import Path
from typing import Any

#: the packages whose versions change numbers (``myo-sim`` and ``mujoco`` only for the Xu system)
PACKAGES = ("numpy", "scipy", "numba", "llvmlite", "pyarrow", "mujoco", "myo-sim")
#: key of the provenance JSON in a Parquet file's schema metadata
PARQUET_KEY = b"aan"


@functools.lru_cache(maxsize=None)
def package_versions() -> dict[str, str | None]:
    """Installed version of each package in :data:`PACKAGES` (``None`` when not installed)."""
    out = {}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


@functools.lru_cache(maxsize=None)
def project_version() -> dict[str, Any]:
    """``{"version", "commit", "dirty"}``: the package version, and the git commit of the checkout it runs
    from (``None`` for an installed wheel or when git is missing)."""
    from . import __version__

    root = Path(__file__).resolve().parents[2]
    commit, dirty = None, None
    if (root / ".git").exists():
        try:
            env = dict(os.environ, GIT_OPTIONAL_LOCKS="0")
            commit = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True,
                                    text=True, timeout=5, env=env).stdout.strip() or None
            status = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                                    capture_output=True, text=True, timeout=5, env=env)
            dirty = bool(status.stdout.strip()) if status.returncode == 0 else None
        except (OSError, subprocess.SubprocessError):
            commit, dirty = None, None
    return {"version": __version__, "commit": commit, "dirty": dirty}


def seeds_of(settings: dict[str, Any] | None) -> dict[str, Any]:
    """The settings that seed random numbers (every key containing ``seed``)."""
    return {k: v for k, v in (settings or {}).items() if "seed" in k}


def provenance(scenario=None, settings: dict[str, Any] | None = None, **extra) -> dict[str, Any]:
    """A JSON-able record of what produced a result.

    Parameters
    ----------
    scenario : :class:`aan.scenarios.Scenario` or None
        Gives ``scenario`` (id) and ``scenario_version``.
    settings : dict or None
        Every setting's value, defaults included (``Scenario.resolve``).
    extra : JSON-able values added as they are (e.g. ``run="cao"``, ``options={...}``).
    """
    rec: dict[str, Any] = {"aan": project_version(), "packages": package_versions()}
    if scenario is not None:
        rec["scenario"] = scenario.id
        rec["scenario_version"] = scenario.version
    if settings is not None:
        rec["settings"] = settings
        rec["seeds"] = seeds_of(settings)
    rec.update(extra)
    json.dumps(rec, allow_nan=False)  # fail here, not in a writer, if something is not JSON-able
    return rec
