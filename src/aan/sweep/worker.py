"""What runs on a worker: one shard → the bytes of its Parquet file (the driver writes it).

Only plain values come in (the target's name, the settings, the robot range) and only bytes go out, so a
worker needs no shared file system and a shard's bytes depend on nothing but its identity.
"""

from __future__ import annotations

import io
import json
import os

import numpy as np

#: test hook: ``AAN_SWEEP_TEST_FAIL=K`` makes shard K raise on every attempt, ``K:once`` on its first only
FAIL_ENV = "AAN_SWEEP_TEST_FAIL"
#: test hook: ``AAN_SWEEP_TEST_DELAY=S`` sleeps S seconds in every shard (a test kills a driver partway)
DELAY_ENV = "AAN_SWEEP_TEST_DELAY"

_WORKSPACE = None
#: columns typed whatever their values (a shard whose every robot failed has them all null)
STR_COLUMNS = frozenset({"run", "status", "patient_id", "stopped_status"})
INT_COLUMNS = frozenset({"point", "seed", "patient", "trial", "stopped_trial"})


def _one_thread() -> None:
    """One numba thread per worker process (a worker is one process with one thread)."""
    try:
        import numba

        numba.set_num_threads(1)
    except (ImportError, ValueError):  # pragma: no cover
        pass


def _test_hook(index: int, attempt: int) -> None:
    if os.environ.get(DELAY_ENV):
        import time

        time.sleep(float(os.environ[DELAY_ENV]))
    spec = os.environ.get(FAIL_ENV)
    if not spec:
        return
    k, _, mode = spec.partition(":")
    if k.strip() == str(index) and (mode != "once" or attempt == 1):
        raise RuntimeError(f"{FAIL_ENV}: shard {index} fails on purpose (attempt {attempt})")


def _counter_names() -> tuple:
    from ..sim.safety import COUNTER_NAMES

    return COUNTER_NAMES


def _column(name: str, values):
    """A typed arrow column: the same type in every shard whatever its values (a column of nulls is float64,
    or a string for the bookkeeping strings)."""
    import pyarrow as pa

    if isinstance(values, np.ndarray):
        if values.dtype.kind == "f":
            return pa.array(values, type=pa.float64(), mask=np.isnan(values))
        if values.dtype.kind in "iu":
            return pa.array(values, type=pa.int64())
        if values.dtype.kind == "b":
            return pa.array(values, type=pa.bool_())
        values = values.tolist()
    kinds = {type(v) for v in values if v is not None}
    if name in STR_COLUMNS or kinds == {str}:
        return pa.array([None if v is None else str(v) for v in values], type=pa.string())
    if kinds == {bool}:
        return pa.array(values, type=pa.bool_())
    if name in INT_COLUMNS or name in _counter_names() or (kinds and kinds <= {int}):
        return pa.array(values, type=pa.int64())
    if kinds <= {int, float}:
        return pa.array([None if v is None else float(v) for v in values], type=pa.float64())
    return pa.array([None if v is None else v if isinstance(v, str) else json.dumps(v) for v in values],
                    type=pa.string())


def shard_table(payload: dict, data):
    """The shard's rows as a ``pyarrow.Table`` with the provenance as schema metadata ``b"aan"``."""
    import pyarrow as pa

    from ..provenance import PARQUET_KEY
    from .targets import SETTING_PREFIX, setting_column

    if isinstance(data, list):   # rows (dicts) → columns, keys in first-seen order
        keys: dict[str, None] = {}
        for r in data:
            keys.update(dict.fromkeys(r))
        data = {k: [r.get(k) for r in data] for k in keys}
    n = len(data["trial"])
    cols = {"point": np.full(n, payload["point"], dtype=np.int64)}
    for k, v in payload["values"].items():
        cols[SETTING_PREFIX + k] = [setting_column(v)] * n
    cols["seed"] = [payload["seed"]] * n
    cols.update(data)
    arrays = {k: _column(k, v) for k, v in cols.items()}
    table = pa.table(arrays)
    meta = json.dumps(payload["provenance"], allow_nan=False, sort_keys=True).encode()
    return table.replace_schema_metadata({PARQUET_KEY: meta})


def run_shard(payload: dict, attempt: int = 1) -> bytes:
    """Run one shard (``payload``: target, settings, seed, start, stop, point, values, provenance) and return
    its Parquet file's bytes."""
    global _WORKSPACE
    import pyarrow.parquet as pq

    from .targets import get_target

    _one_thread()
    _test_hook(payload["index"], attempt)
    target = get_target(payload["target"])
    if _WORKSPACE is None:
        from ..sim import Workspace

        _WORKSPACE = Workspace()
    data = target.run_shard(payload["settings"], payload["start"], payload["stop"], workspace=_WORKSPACE)
    table = shard_table(payload, data)
    buf = io.BytesIO()
    pq.write_table(table, buf)
    return buf.getvalue()


def warm(target_name: str, settings_list: list[dict]) -> int:
    """Load (or compile, once) the compiled loops of every grid point on this host; returns the pid."""
    from .targets import get_target

    _one_thread()
    target = get_target(target_name)
    for s in settings_list:
        target.warm(s)
    return os.getpid()
