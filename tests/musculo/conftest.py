"""Fixtures of the aan.musculo tests: the geometry table is built once per session.

The table is built with MuJoCo into a session-private cache directory (so the tests
neither depend on nor touch ~/.cache/aan), and MuJoCo itself is loaded once more for
the direct (oracle) evaluations.
"""

from __future__ import annotations

import os

import numpy as np
import pytest

pytest.importorskip("mujoco")
pytest.importorskip("myo_sim")


@pytest.fixture(scope="session")
def musculo_cache(tmp_path_factory):
    path = str(tmp_path_factory.mktemp("aan_cache"))
    old = os.environ.get("AAN_CACHE_DIR")
    os.environ["AAN_CACHE_DIR"] = path
    yield path
    if old is None:
        os.environ.pop("AAN_CACHE_DIR", None)
    else:
        os.environ["AAN_CACHE_DIR"] = old


@pytest.fixture(scope="session")
def geometry(musculo_cache):
    from aan.musculo import load_geometry

    g = load_geometry()
    assert g.meta["built"], "the session cache must start empty"
    print(f"\ngrid build: MuJoCo load {g.meta['timing']['load_s']:.2f} s, "
          f"tabulation {g.meta['timing']['tabulate_s']:.2f} s")
    return g


@pytest.fixture(scope="session")
def kin():
    from aan.musculo import MyoLegKinematics

    return MyoLegKinematics()


@pytest.fixture(scope="session")
def model(geometry):
    from aan.musculo import MuscleModel

    return MuscleModel(geometry)


@pytest.fixture(scope="session")
def gait():
    """A gait-like hip/knee trajectory (T = 3000 at 100 Hz): t, dt, q, qd."""
    dt = 0.01
    t = np.arange(3000) * dt
    w = 2 * np.pi / 1.1
    q = np.column_stack([0.3 + 0.45 * np.sin(w * t), 0.65 + 0.55 * np.sin(w * t - 1.2)])
    qd = np.column_stack([0.45 * w * np.cos(w * t), 0.55 * w * np.cos(w * t - 1.2)])
    return t, dt, q, qd
