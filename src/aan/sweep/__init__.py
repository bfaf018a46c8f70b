"""``aan sweep``: cohort studies on dask.distributed, sharded, resumable and self-describing (``docs/sweeps.md``).

Names load on first use (:mod:`aan._lazy`); nothing here imports dask until a sweep runs.
"""

from .._lazy import lazy

__getattr__, __dir__, __all__ = lazy(__name__, {
    "make_plan": "plan",
    "Plan": "plan",
    "Shard": "plan",
    "run_sweep": "driver",
    "load": "read",
    "summary": "read",
    "summarize": "read",
    "get_target": "targets",
    "ScenarioTarget": "targets",
    "CompareTarget": "targets",
    "draw_patients": "targets",
})
