"""Shared fixtures.

Numba compiles the composed trial loop once per combination of kernels and per
process (~5-7 s each), and a full 4 x 10 s Cao run takes ~40 ms afterwards. So
the expensive part is the compile: runs of the paper scenarios are memoised
for the whole session through :func:`scenario_results`.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import settings

import aan.scenarios as scenarios

# reproducible property tests that write nothing outside tests/ (no example database)
settings.register_profile("aan", database=None, derandomize=True, deadline=None)
settings.load_profile("aan")


def pytest_collection_modifyitems(config, items):
    """Every test under tests/rt is ``realtime``: its loops keep wall-clock deadlines, so ``make test`` runs them in
    a process of their own after the rest of the suite (which runs on two workers)."""
    for item in items:
        if item.path.parent.name == "rt":
            item.add_marker(pytest.mark.realtime)


class _ScenarioCache:
    def __init__(self):
        self._cache = {}

    def __call__(self, scenario_id: str, overrides: dict | None = None) -> dict:
        """``{run.name: SimulationResult}`` of a registered scenario (memoised per session).

        Callers must not mutate the returned results.
        """
        key = (scenario_id, json.dumps(overrides or {}, sort_keys=True))
        if key not in self._cache:
            runs = scenarios.get(scenario_id).runs(overrides)
            self._cache[key] = {run.name: run.execute() for run in runs}
        return self._cache[key]


@pytest.fixture(scope="session")
def scenario_results():
    return _ScenarioCache()


@pytest.fixture
def rng():
    return np.random.default_rng(20210401)


# make the oracle helpers (tests/paper_model.py) importable from every test directory
import os as _os
import sys as _sys

_here = _os.path.dirname(_os.path.abspath(__file__))
if _here not in _sys.path:
    _sys.path.insert(0, _here)
