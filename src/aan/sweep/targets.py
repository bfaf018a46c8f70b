"""What a sweep runs: a *target* turns (settings, seed, robot range) into rows of per-trial metrics.

Two kinds, named on the command line:

* ``cao2021/3.1`` (any registered scenario, :class:`ScenarioTarget`): the grid is over the scenario's own
  settings (parsed and checked by :meth:`aan.scenarios.Scenario.resolve`); ``--seeds`` sets the scenario's seed
  setting (a setting whose name contains ``seed``; a scenario without one refuses ``--seeds``). A scenario
  run of one robot has no per-patient variation, so ``--cohort N`` is N *replicas* of its robot in one batch
  (identical numbers: a throughput and determinism check, not a population study). A scenario whose run
  already is a batch (``han2023/subjects``: 8 subjects) keeps its own batch: ``--cohort`` must be 1.
* ``compare:METHOD`` (:class:`CompareTarget`, e.g. ``compare:cao``): a cohort study from ``aan compare``'s
  parts: the method's controller on a robot and task, against N seeded virtual patients
  (:class:`aan.patients.cohort.Cohort`, patient i from ``SeedSequence(seed, spawn_key=(0, i))``, so a
  patient is the same whatever the shard or the cohort size). The grid is over the method's free
  parameters and the study's settings (``robot``, ``task``, ``trials``, ``trial_period``, ``dt``,
  ``schedule``); ``--seeds`` sets the cohort's seed.

A target is rebuilt from its name on every worker (:func:`get_target`): nothing but plain values crosses
the network.
"""

from __future__ import annotations

import dataclasses
import inspect
import json
from typing import Any

import numpy as np

from .._validate import ConfigError, excerpt

#: columns every row has besides the metrics
KEY_COLUMNS = ("point", "seed", "run", "patient", "patient_id", "trial", "status")
#: prefix of the swept settings' columns
SETTING_PREFIX = "setting."
#: the kind of a value column that is not a result (never summarised)
BOOKKEEPING = frozenset(KEY_COLUMNS) | {"robot", "stopped_status", "stopped_trial", "stopped_time", "diverged"}


def get_target(name: str):
    """The target a command-line name stands for: ``compare:METHOD`` or a registered scenario id."""
    if not isinstance(name, str) or not name:
        raise ConfigError(f"a sweep needs a target: a scenario id (aan list) or compare:METHOD, got {excerpt(name)}")
    if name.startswith("compare:"):
        return CompareTarget(name.partition(":")[2])
    from ..scenarios import get

    try:
        return ScenarioTarget(get(name))
    except KeyError as exc:
        raise ConfigError(f"{exc.args[0]}; or compare:METHOD (methods: {_method_names()})") from None


def _method_names() -> str:
    from ..compare.methods import METHODS

    return ", ".join(METHODS)


def setting_column(value) -> Any:
    """A setting's value as a column cell: numbers, bools and strings as they are, lists as JSON."""
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    return json.dumps(value)


class _Target:
    """Common parts: ``scenario`` (a :class:`~aan.scenarios.Scenario`, registered or not) gives the id, the
    version, the settings and their parsing."""

    scenario = None
    seed_key: str | None = None

    @property
    def id(self) -> str:
        return self.scenario.id

    @property
    def version(self) -> int:
        return self.scenario.version

    @property
    def settings(self):
        return self.scenario.settings

    def resolve(self, overrides: dict) -> dict:
        values = self.scenario.resolve(overrides)
        self.check(values)
        return values

    def check(self, values: dict) -> None:
        """Checks across settings that :meth:`Scenario.resolve` does not make (ConfigError)."""

    def provenance(self, settings: dict, **extra) -> dict:
        from ..provenance import provenance

        return provenance(self.scenario, settings, **extra)


# ------------------------------------------------------------------------------------------- scenarios
def _flatten(row: dict) -> dict:
    """A metrics row with lists spread into scalar columns (``error_end`` → ``error_end_1``, ``error_end_2``;
    a 2x2 → ``_11``, ``_12``, ``_21``, ``_22``) and ``stopped`` into ``stopped_status/trial/time``."""
    out = {}
    for k, v in row.items():
        if k == "stopped":
            continue
        if isinstance(v, (list, tuple)):
            a = np.asarray(v, dtype=float)
            for idx in np.ndindex(a.shape):
                out[k + "_" + "".join(str(i + 1) for i in idx)] = float(a[idx])
        elif isinstance(v, dict):
            out[k] = json.dumps(v)
        else:
            out[k] = v
    stopped = row.get("stopped") or {}
    out["stopped_status"] = stopped.get("status")
    out["stopped_trial"] = stopped.get("trial")
    out["stopped_time"] = stopped.get("time")
    return out


def _batch_of(run) -> int:
    sizes = [np.atleast_2d(np.asarray(a, dtype=float)).shape[0] for a in (run.q0, run.qd0)]
    if run.robot_params is not None:
        sizes.append(np.atleast_2d(run.robot_params).shape[0])
    sizes.append(np.atleast_2d(run.patient.packed()).shape[0])
    return max(sizes)


class ScenarioTarget(_Target):
    """A registered scenario (see the module docstring)."""

    kind = "scenario"

    def __init__(self, scenario):
        self.scenario = scenario
        seeds = [k for k in scenario.settings if "seed" in k]
        self.seed_key = seeds[0] if len(seeds) == 1 else None
        self._seed_keys = seeds

    def seed_setting(self) -> str:
        if not self._seed_keys:
            raise ConfigError(f"{self.id} has no seed setting, so --seeds has nothing to set (its runs are "
                              "deterministic); leave --seeds out")
        if len(self._seed_keys) > 1:
            raise ConfigError(f"{self.id} has several seed settings ({', '.join(self._seed_keys)}); sweep them "
                              "with --grid instead of --seeds")
        return self.seed_key

    def robots_per_run(self, settings: dict) -> int:
        """Robots in the scenario's own run (1 for every Cao scenario)."""
        return max(_batch_of(r) for r in self.scenario.build(settings))

    def runs_for(self, settings: dict, n: int, *, warm: bool = False):
        """The scenario's runs with ``n`` replicas of their robot (``n`` = 1 keeps a batched run as it is)."""
        runs = self.scenario.build_runs(settings)
        for r in runs:
            b0 = _batch_of(r)
            if b0 > 1 and n > 1:
                raise ConfigError(f"{self.id}'s run {r.name!r} already is a batch of {b0} robots; its cohort is "
                                  "its own: use --cohort 1 (and --seeds for other subjects)")
            if b0 == 1 and n > 1:
                r.q0 = np.tile(np.atleast_2d(np.asarray(r.q0, dtype=float)), (n, 1))
                r.qd0 = np.tile(np.atleast_2d(np.asarray(r.qd0, dtype=float)), (n, 1))
                if r.robot_params is not None:
                    r.robot_params = np.tile(np.atleast_2d(r.robot_params), (n, 1))
            changes = {"parallel": True}
            if self.scenario.metrics is None:      # Cao's metrics read the trial summaries only
                changes.update(record_every=0, record_trials="none")
            if warm:
                changes.update(trials=1, trial_period=2 * r.options.dt, record_trials="none", record_every=0)
            r.options = dataclasses.replace(r.options, **changes)
        return runs

    def run_shard(self, settings: dict, start: int, stop: int, workspace=None) -> list[dict]:
        """Rows of replicas ``start`` … ``stop − 1``: one per (run, robot, trial); each run is one batched
        ``simulate``."""
        from ..metrics import trial_metrics
        from ..metrics.trial import mark_status
        from ..scenarios.registry import entry_point

        fn = entry_point(self.scenario.metrics) if self.scenario.metrics else trial_metrics
        per_robot = "robot" in inspect.signature(fn).parameters
        rows = []
        template = None
        for r in self.runs_for(settings, stop - start):
            res = r.execute()
            B = res.batch_size
            for b in range(B):
                if per_robot:
                    metric_rows = mark_status(fn(res, robot=b), res, b)
                elif B == 1:
                    metric_rows = mark_status(fn(res), res, 0)
                else:   # no per-robot metrics: the engine's generic per-(trial, robot) rows
                    metric_rows = [x for x in res.trial_rows() if x["robot"] == b]
                patient = start + b if B == stop - start else b
                for m in metric_rows:
                    m = _flatten(m)
                    if m["status"] != "ok":   # a failed row's lists are None: spread them into the ok columns
                        template = template or self._template(res, fn, per_robot)
                        m = {**{k: None for k in template},
                             **{k: v for k, v in m.items() if k in template or k in ("trial", "status")}}
                    m.pop("robot", None)
                    rows.append({"run": r.name, "patient": patient, "patient_id": None, "trial": m.pop("trial"),
                                 "status": m.pop("status"), **m})
        return rows

    @staticmethod
    def _template(res, fn, per_robot) -> dict:
        """The flattened columns of an ``ok`` row of this result (from a view with every status ok; used for
        the column names only, never for numbers)."""
        from ..metrics.trial import mark_status

        view = dataclasses.replace(res, kernel_status=np.zeros_like(res.kernel_status),
                                   counters=np.zeros_like(res.counters))
        rows = fn(view, robot=0) if per_robot else fn(view)
        return dict.fromkeys(_flatten(mark_status(rows, view, 0)[0]))

    def warm(self, settings: dict) -> None:
        """Load (or compile) the loops of these settings: one step of one robot."""
        for r in self.runs_for(settings, 1, warm=True):
            r.execute()


# ------------------------------------------------------------------------------------- cohort studies
def _study_settings(method) -> dict:
    from ..compare.methods import ROBOTS, TASKS
    from ..patients.cohort import INTENTION
    from ..scenarios.registry import Setting as S

    def levels(key, v):
        bad = [x for x in v.split(",") if x.strip() not in INTENTION]
        if bad or not v.strip():
            raise ConfigError(f"{key} takes levels {', '.join(INTENTION)} (comma-separated), got {excerpt(v)}")
        return ",".join(x.strip() for x in v.split(","))

    out = {}
    for p in method.space.params:
        out[p.name] = S(float(method.published.get(p.name, p.lo)), p.unit or "-", method.published_source,
                        f"{p.doc} (aan compare's search range {p.lo:g} … {p.hi:g})", lo=p.lo, hi=p.hi)
    out.update({
        "robot": S("arm2", "-", "aan compare", "robot (arm2, sea: upper limb; hipknee: lower limb)", kind="str",
                   choices=ROBOTS),
        "task": S("setpoint", "-", "aan compare", "task (setpoint, reaching, gait), scaled to the robot",
                  kind="str", choices=TASKS),
        "trials": S(4, "-", "Cao 2021 §3", "number of trials", kind="int", lo=1, hi=100000),
        "trial_period": S(None, "s", "the task's own when null", "trial period T", kind="opt_float", lo=0.0,
                          open_interval=True),
        "dt": S(1e-3, "s", "aan compare", "RK4 integration step", lo=1e-6, hi=0.01),
        "schedule": S("positive", "-", "aan compare", "the patients' intention levels by trial, comma-separated "
                      "(the last holds)", kind="str", check=levels),
        "seed": S(0, "-", "aan compare", "the cohort's seed (patient i: SeedSequence(seed, spawn_key=(0, i)))",
                  kind="int", lo=0),
    })
    return out


def draw_patients(population, seed: int, start: int, stop: int, stream: int = 0):
    """Patients ``start`` … ``stop − 1`` of :meth:`Cohort.draw(population, n, seed=seed, stream=stream)
    <aan.patients.cohort.Cohort.draw>` for any n ≥ stop, drawn without the others."""
    from ..patients.cohort import Cohort

    draws = [population.sample(np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(stream, i))))
             for i in range(start, stop)]
    values = {}
    for name in draws[0]:
        col = np.stack([d[name] for d in draws])
        values[name] = col[:, 0] if col.shape[1] == 1 else col
    return Cohort(population, values, [f"s{stream}-p{i:04d}" for i in range(start, stop)],
                  [{"entropy": seed, "spawn_key": [stream, i]} for i in range(start, stop)])


class CompareTarget(_Target):
    """``compare:METHOD``: a method of :mod:`aan.compare.methods` against a seeded cohort (module docstring)."""

    kind = "compare"
    seed_key = "seed"

    def __init__(self, method: str):
        from ..compare.methods import get_method
        from ..scenarios.registry import Scenario

        self.method = get_method(method)
        self.scenario = Scenario(
            id=f"compare:{self.method.name}", version=1, title=f"{self.method.label} against a virtual cohort",
            paper="aan compare (docs/compare.md)", settings=_study_settings(self.method), build=lambda v: [],
            primary=self.method.name)

    def seed_setting(self) -> str:
        return "seed"

    def check(self, v: dict) -> None:
        from ..compare.methods import ROBOT_TASKS

        if v["task"] not in ROBOT_TASKS[v["robot"]]:
            raise ConfigError(f"task {v['task']!r} does not fit robot {v['robot']!r} (it fits "
                              f"{', '.join(ROBOT_TASKS[v['robot']])})")
        if not self.method.fits(v["task"]):
            raise ConfigError(f"method {self.method.name!r} does not fit task {v['task']!r} (it fits "
                              f"{', '.join(self.method.tasks)})")

    def robots_per_run(self, settings: dict) -> int:
        return 1

    def parts(self, v: dict, start: int, stop: int, *, warm: bool = False):
        """(robot, patient, task, controller, q0, qd0, options, safety, robot_params) of patients start … stop − 1."""
        from ..compare.harness import REST_SPAN
        from ..compare.methods import LIMB, Context, make_robot, make_task
        from ..patients.cohort import CohortPatient, Population
        from ..sim import SafetyConfig, SimOptions

        robot = make_robot(v["robot"])
        task = make_task(v["task"], v["robot"], robot)
        if v["trial_period"] is not None:
            task = dataclasses.replace(task, trial_period=float(v["trial_period"]))
        over = {} if task.name == "setpoint" else {
            "q_rest": {"lo": tuple(task.q0 - REST_SPAN), "hi": tuple(task.q0 + REST_SPAN)}}
        pop = Population.upper_limb(**over) if LIMB[v["robot"]] == "upper" else Population.lower_limb(**over)
        cohort = draw_patients(pop, v["seed"], start, stop)
        T = task.trial_period if not warm else 2 * v["dt"]
        patient = CohortPatient(cohort, limb_gravity=cohort.limb_gravity(robot), trial_period=T,
                                schedule=tuple(v["schedule"].split(",")))
        ctx = Context(v["robot"], robot, task, v["dt"])
        params = {p.name: v[p.name] for p in self.method.space.params}
        ctrl = self.method.build(params, ctx)
        options = SimOptions(dt=v["dt"], trial_period=T, trials=1 if warm else v["trials"], record_every=0,
                             task_signals=True, parallel=True)
        tl = tuple(getattr(robot, "torque_limits", (np.inf, np.inf)))
        safety = SafetyConfig(torque_limit=tl) if np.all(np.isfinite(tl)) else SafetyConfig()
        return robot, patient, task, ctrl, options, safety, cohort

    def simulate(self, v: dict, start: int, stop: int, *, warm: bool = False, workspace=None):
        from ..sim import simulate

        robot, patient, task, ctrl, options, safety, cohort = self.parts(v, start, stop, warm=warm)
        res = simulate(robot, patient, task.reference, ctrl, q0=task.q0, qd0=task.qd0, options=options,
                       safety=safety, robot_params=cohort.robot_params(robot), workspace=workspace)
        return res, task, cohort

    def run_shard(self, settings: dict, start: int, stop: int, workspace=None) -> dict:
        """Columns (name -> list) of patients ``start`` … ``stop − 1``: one row per (patient, trial)."""
        from ..compare.harness import trial_metrics
        from ..sim.result import STATUSES

        res, task, cohort = self.simulate(settings, start, stop, workspace=workspace)
        m = trial_metrics(res, task)
        m.pop("dsj", None)                       # needs traces, which a sweep does not keep
        n_tr, B = res.status.shape
        cols = {"run": [self.method.name] * (n_tr * B),
                "patient": [start + b for b in range(B) for _ in range(n_tr)],
                "patient_id": [cohort.ids[b] for b in range(B) for _ in range(n_tr)],
                "trial": [i + 1 for _ in range(B) for i in range(n_tr)],
                "status": [STATUSES[int(res.status[i, b])] for b in range(B) for i in range(n_tr)]}
        for k, a in m.items():
            cols[k] = a.T.reshape(-1)            # (B, trials) robot-major, as the keys above
        for j, name in enumerate(res.counter_names):
            cols[name] = res.counters[:, :, j].T.reshape(-1).astype(np.int64)
        return cols

    def warm(self, settings: dict) -> None:
        self.simulate(settings, 0, 1, warm=True)

