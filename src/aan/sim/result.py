"""Result of a run: named, decimated time series plus one row per (trial, robot)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .components import TrialSummary
from .kernel import STATUS_DIVERGED, STATUS_OK, STATUS_OUT_OF_WORKSPACE
from .safety import C_COMMAND_HOLD, C_SENSOR_HOLD, C_STOPPED

#: What a (trial, robot) of a run is, worst first. Only ``ok`` rows carry numbers.
#:
#: * ``diverged``: the state became non-finite; the trial stopped at the last finite state;
#: * ``out_of_workspace``: the state left the robot's declared workspace (finite, but no real device
#:   gets there); the trial stopped there;
#: * ``held``: the safety stage replaced the controller's command (a sensor reading out of range or
#:   non-finite, or a non-finite command): the controller was not in charge;
#: * ``after_fault``: the robot failed in an earlier trial; this trial's adaptation started from it;
#: * ``protective_stop``: a latched protective stop (``SafetyConfig(on_fault="stop")``) took the command
#:   from the controller in this trial (it stays latched: later trials are ``protective_stop`` too);
#: * ``ok``: none of these.
STATUSES = ("ok", "diverged", "out_of_workspace", "held", "after_fault", "protective_stop")
ST_OK, ST_DIVERGED, ST_OUT, ST_HELD, ST_AFTER, ST_STOP = range(6)


@dataclass
class SimulationResult:
    """Named signals and per-trial summaries of a run.

    Attributes
    ----------
    names : tuple of str
        Signal names, e.g. ``("q1", "q2", "qd1", "qd2", "tau_h1", "tau_h2", "u1", "u2", "s1", ...)``.
    time : ndarray (n_rec,)
        Time within a trial of each recorded sample [s].
    traces : ndarray (n_kept_trials, B, n_rec, n_signals)
        Recorded samples for the trials in ``trace_trials``.
    summaries : list of TrialSummary
        Per-trial mean / RMS / final value of every signal, (B, n_signals) each.
    records : list of dict
        Per-trial values the controller's adaptation chose (e.g. ``w``), each (B,).
    counters : ndarray (trials, B, 5) of int
        Safety-stage events: sensor holds, command holds, saturations, rate limits, and 1 when a protective
        stop has latched.
    kernel_status : ndarray (trials, B) of int
        What the compiled loop reported: 0 ok, 1 diverged, 2 out of workspace.
    samples : ndarray (trials, B) of int
        Grid samples each robot's trial ran (``steps_per_trial + 1`` when it ran to the end).
    meta : dict
        ``provenance`` (what made it: versions, options, safety; a scenario adds its id, settings
        and seeds), and what the scenario copied in.

    A robot whose status (:attr:`status`) is not ``ok`` in a trial has no result there:
    :meth:`trial_rows` gives ``None`` for its numbers, and :attr:`valid` is false.
    """

    names: tuple[str, ...]
    time: np.ndarray
    traces: np.ndarray
    trace_trials: tuple[int, ...]
    summaries: list[TrialSummary]
    records: list[dict[str, np.ndarray]]
    counters: np.ndarray
    counter_names: tuple[str, ...]
    kernel_status: np.ndarray
    samples: np.ndarray
    options: object
    meta: dict = field(default_factory=dict)

    @property
    def diverged(self) -> np.ndarray:
        """(trials, B) bool: the state became non-finite in that trial."""
        return self.kernel_status == STATUS_DIVERGED

    @property
    def status(self) -> np.ndarray:
        """(trials, B) index into :data:`STATUSES` of every (trial, robot)."""
        ks = self.kernel_status
        held = (self.counters[:, :, C_SENSOR_HOLD] + self.counters[:, :, C_COMMAND_HOLD]) > 0
        st = np.full(ks.shape, ST_OK, dtype=np.int64)
        st[held] = ST_HELD
        if self.counters.shape[2] > C_STOPPED:
            st[self.counters[:, :, C_STOPPED] > 0] = ST_STOP
        st[ks == STATUS_OUT_OF_WORKSPACE] = ST_OUT
        st[ks == STATUS_DIVERGED] = ST_DIVERGED
        bad = st != ST_OK
        earlier = np.zeros_like(bad)
        earlier[1:] = np.logical_or.accumulate(bad, axis=0)[:-1]
        st[earlier & (st != ST_STOP)] = ST_AFTER
        return st

    @property
    def valid(self) -> np.ndarray:
        """(trials, B) bool: the (trial, robot) is a result (status ``ok``)."""
        return self.status == ST_OK

    @property
    def robot_valid(self) -> np.ndarray:
        """(B,) bool: the robot is ``ok`` in every trial (cohort statistics keep only these)."""
        return self.valid.all(axis=0)

    def status_name(self, trial: int, robot: int = 0) -> str:
        return STATUSES[int(self.status[trial, robot])]

    def fault(self, robot: int = 0) -> dict | None:
        """Where a robot first failed: ``{"status", "trial" (1-based), "time" [s]}``, or ``None`` if it never did."""
        st = self.status[:, robot]
        bad = np.flatnonzero(st != ST_OK)
        if not bad.size:
            return None
        i = int(bad[0])
        dt = self.options.dt
        n = int(self.samples[i, robot])
        ran_to_end = n == self.options.steps_per_trial + 1
        return {"status": STATUSES[int(st[i])], "trial": i + 1,
                "time": None if (ran_to_end and self.kernel_status[i, robot] == STATUS_OK) else n * dt}

    def summary_counts(self) -> dict[str, int]:
        """Robots by the status of their first failure (``ok`` if none): ``{"robots", "ok", "diverged", ...}``."""
        st = self.status
        first = np.array([st[:, b][st[:, b] != ST_OK][0] if (st[:, b] != ST_OK).any() else ST_OK
                          for b in range(self.batch_size)], dtype=np.int64)
        return {"robots": self.batch_size} | {name: int((first == k).sum()) for k, name in enumerate(STATUSES)
                                              if name != "after_fault"}

    @property
    def batch_size(self) -> int:
        return self.counters.shape[1]

    @property
    def n_trials(self) -> int:
        return len(self.summaries)

    def _col(self, name: str) -> int:
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"no signal {name!r}; signals are {self.names}") from None

    def signal(self, name: str, trial: int, robot: int = 0) -> np.ndarray:
        """Recorded samples of one signal in one trial, shape (n_rec,)."""
        if trial not in self.trace_trials:
            raise KeyError(f"trial {trial} was not recorded (recorded: {self.trace_trials}); "
                           "see SimOptions.record_trials")
        return self.traces[self.trace_trials.index(trial), robot, :, self._col(name)]

    def stat(self, stat: str, *names: str) -> np.ndarray:
        """Per-trial statistic of signals: array (trials, B, len(names)); stat in mean|rms|final."""
        return np.stack([s.get(stat, *names) for s in self.summaries])

    def record(self, key: str) -> np.ndarray:
        """A per-trial adaptation value, (trials, B)."""
        return np.stack([r[key] for r in self.records])

    def trial_rows(self) -> list[dict]:
        """One dict per (trial, robot): ``status``, every signal's mean/rms/final, records, counters.

        A row whose status is not ``ok`` has ``None`` for every signal statistic and record (its
        numbers are not results); ``stopped_time`` [s] is where its trial stopped (``None`` if it ran
        to the end). Counters are kept: they say what happened.
        """
        rows = []
        status = self.status
        full = self.options.steps_per_trial + 1
        for i, s in enumerate(self.summaries):
            for b in range(self.batch_size):
                ok = status[i, b] == ST_OK
                row = {"trial": i + 1, "robot": b, "status": STATUSES[int(status[i, b])]}
                for j, n in enumerate(self.names):
                    row[f"mean_{n}"] = float(s.mean[b, j]) if ok else None
                    row[f"rms_{n}"] = float(s.rms[b, j]) if ok else None
                    row[f"final_{n}"] = float(s.final[b, j]) if ok else None
                for k, v in self.records[i].items():
                    row[k] = float(v[b]) if ok else None
                for k, n in enumerate(self.counter_names):
                    row[n] = int(self.counters[i, b, k])
                row["diverged"] = bool(self.diverged[i, b])
                n_run = int(self.samples[i, b])
                row["stopped_time"] = None if n_run == full else n_run * self.options.dt
                rows.append(row)
        return rows

    def trial_table(self, metadata: dict | None = None):
        """The per-trial table as a ``pyarrow.Table``; its schema metadata ``b"aan"`` holds the
        provenance (``meta["provenance"]`` updated with ``metadata``) as JSON."""
        import json

        import pyarrow as pa

        from ..provenance import PARQUET_KEY

        table = pa.Table.from_pylist(self.trial_rows())
        prov = dict(self.meta.get("provenance", {}))
        prov.update({k: v for k, v in self.meta.items() if k in ("run", "label")})
        prov.update(metadata or {})
        return table.replace_schema_metadata({PARQUET_KEY: json.dumps(prov, allow_nan=False).encode()})

    def to_parquet(self, path, metadata: dict | None = None) -> None:
        """Write :meth:`trial_table` (with its provenance metadata) to ``path``.

        Read it back with pyarrow alone::

            t = pyarrow.parquet.read_table(path)
            prov = json.loads(t.schema.metadata[b"aan"])
        """
        import pyarrow.parquet as pq

        pq.write_table(self.trial_table(metadata), str(path))
