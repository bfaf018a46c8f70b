"""A versioned registry of paper reproductions.

A :class:`Scenario` is a named recipe: typed settings (each with a unit, a
source and a default), a builder that turns settings into one or more
:class:`Run` objects, and the paper's published values kept beside it for the
report. Any change of behaviour bumps ``version``.

The registry is lazy: a scenario is declared with plain values, and everything heavy is loaded on use.
Its builder imports the engine, robots and controllers inside the call, and its hooks (metrics, run
summary, report section) are named as entry points ``"package.module:function"``, imported by
:func:`entry_point` when called. Listing or showing scenarios imports no numba, scipy or MuJoCo.
"""

from __future__ import annotations

import importlib
import json
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Callable

import numpy as np

from .._validate import ConfigError, cut, excerpt

if TYPE_CHECKING:
    from ..sim import SafetyConfig, SimOptions, SimulationResult


#: the kinds of :class:`Setting` value
KINDS = ("float", "int", "bool", "str", "vec2", "mat2", "opt_float")


def _show(value) -> str:
    """A setting value as written on the command line: true/false, bare strings, JSON otherwise."""
    if isinstance(value, bool) or value is None:
        return json.dumps(value)
    if isinstance(value, str):
        return cut(value, 40) if value else "''"
    return excerpt(value)


def _has_bool(v, depth: int = 0) -> bool:
    """A JSON true/false inside a list (np.asarray would read it as 1/0)."""
    if isinstance(v, bool):
        return True
    return depth < 2 and isinstance(v, (list, tuple)) and any(_has_bool(x, depth + 1) for x in v)


@dataclass(frozen=True)
class Setting:
    """One configurable value of a scenario.

    ``kind`` is one of ``float``, ``int``, ``bool``, ``str``, ``vec2`` (list of 2),
    ``mat2`` (2x2 list, or a scalar c meaning c·I), ``opt_float`` (float or null).
    ``lo``/``hi`` bound numbers (exclusive with ``open_interval``), in the setting's ``unit``.

    ``applies`` says when the scenario uses the setting: ``{"factor": ("torque",)}`` means only with
    ``factor=torque`` (every entry must hold; the keys name ``str``/``bool`` settings of the same scenario).
    :meth:`Scenario.resolve` rejects an override that changes a setting whose condition is false (an
    override equal to the default changes nothing and passes, so resolved settings re-resolve).

    ``steps_of`` on a duration [s] names the integration-step setting [s] that divides it (``trial_period``
    with ``"dt"``): :meth:`Scenario.resolve` checks that the duration holds 1 to
    :data:`~aan.sim.engine.MAX_STEPS_PER_TRIAL` steps.

    ``check(key, value) -> value`` validates the parsed value further (raising :class:`ConfigError`
    naming ``key``), e.g. a JSON list kept as a string.
    """

    default: Any
    unit: str
    source: str
    doc: str
    kind: str = "float"
    choices: tuple[str, ...] = ()
    lo: float | None = None
    hi: float | None = None
    open_interval: bool = False
    applies: dict[str, tuple] = field(default_factory=dict)
    steps_of: str = ""
    check: Callable[[str, Any], Any] | None = None

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"Setting kind must be one of {KINDS}, got {self.kind!r}")
        norm = {}
        for mode, allowed in dict(self.applies).items():
            norm[mode] = tuple(allowed) if isinstance(allowed, (tuple, list, set, frozenset)) else (allowed,)
        object.__setattr__(self, "applies", norm)

    def parse(self, key: str, raw: Any) -> Any:
        """Validate ``raw`` (a Python value or a string from the CLI, read as JSON) for this setting.

        Every error is a one-line :class:`ConfigError` that starts with ``key`` and quotes at most
        :data:`~aan._validate.QUOTE_MAX` characters of ``raw``.
        """
        try:
            v = self._convert(key, raw, self._decode(key, raw))
            if self.check is not None:
                v = self.check(key, v)
        except ConfigError:
            raise
        except RecursionError:
            raise ConfigError(f"{key}: {excerpt(raw)} is nested too deeply to be a {self.kind}") from None
        except (TypeError, ValueError, OverflowError) as exc:
            raise ConfigError(f"{key}: invalid value {excerpt(raw)} ({cut(exc)})") from None
        return v

    def _decode(self, key: str, raw: Any) -> Any:
        """A CLI string as JSON (``true``/``false`` in any case for a bool); other values as they are."""
        if not isinstance(raw, str) or self.kind == "str":
            return raw
        try:
            return json.loads(raw)
        except ValueError:  # JSONDecodeError, or an integer of more than 4300 digits
            if self.kind == "bool" and raw.strip().lower() in ("true", "false"):
                return raw.strip().lower() == "true"
            raise ConfigError(f"{key}: cannot parse {excerpt(raw)} as {self.kind}") from None

    def _convert(self, key: str, raw: Any, v: Any) -> Any:
        if self.kind == "float" or (self.kind == "opt_float" and v is not None):
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ConfigError(f"{key} must be a number, got {excerpt(raw)}")
            v = float(v)
            if not math.isfinite(v):
                raise ConfigError(f"{key} must be finite, got {excerpt(raw)}")
            self._range(key, v)
        elif self.kind == "int":
            if (isinstance(v, bool) or not isinstance(v, (int, float))
                    or (isinstance(v, float) and not v.is_integer())):
                raise ConfigError(f"{key} must be an integer, got {excerpt(raw)}")
            v = int(v)
            self._range(key, v)
        elif self.kind == "bool":
            if not isinstance(v, bool):
                raise ConfigError(f"{key} must be true or false, got {excerpt(raw)}")
        elif self.kind == "str":
            v = str(v)
            if self.choices and v not in self.choices:
                raise ConfigError(f"{key} must be one of {self.choices}, got {excerpt(raw)}")
        elif self.kind == "vec2":
            a = np.asarray(v, dtype=float)
            if _has_bool(v) or a.shape != (2,) or not np.all(np.isfinite(a)):
                raise ConfigError(f"{key} must be a finite list of 2 numbers, got {excerpt(raw)}")
            v = a.tolist()
        elif self.kind == "mat2":
            a = np.asarray(v, dtype=float)
            if a.ndim == 0:
                a = float(a) * np.eye(2)
            if _has_bool(v) or a.shape != (2, 2) or not np.all(np.isfinite(a)):
                raise ConfigError(f"{key} must be a 2x2 list or a scalar, got {excerpt(raw)}")
            v = a.tolist()
        return v

    def _range(self, key, v):
        if self.lo is not None and (v <= self.lo if self.open_interval else v < self.lo):
            raise ConfigError(f"{key} must be {'>' if self.open_interval else '>='} {self.lo}, got {excerpt(v)}")
        if self.hi is not None and (v >= self.hi if self.open_interval else v > self.hi):
            raise ConfigError(f"{key} must be {'<' if self.open_interval else '<='} {self.hi}, got {excerpt(v)}")

    def unused_by(self, values: dict[str, Any]) -> tuple[str, Any, tuple] | None:
        """None if the scenario uses the setting with the resolved ``values``; else the first failing
        condition of ``applies``: (mode setting, its value, the values that would use this setting)."""
        for mode, allowed in self.applies.items():
            if values[mode] not in allowed:
                return mode, values[mode], allowed
        return None


@dataclass
class Run:
    """One closed-loop simulation of a scenario (a scenario may compare several)."""

    name: str
    label: str
    robot: Any
    patient: Any
    reference: Any
    controller: Any
    q0: Any
    qd0: Any
    options: SimOptions
    safety: SafetyConfig
    robot_params: Any = None  # per-robot plant parameters (a cohort), default robot.packed()
    info: dict = field(default_factory=dict)  # what the builder derived (e.g. stability bounds), for reports
    meta: dict = field(default_factory=dict)  # JSON-able values copied into the result's ``meta`` (for metrics)
    #: scenario id and version, settings, seeds (set by :meth:`Scenario.build_runs`); merged into the
    #: result's ``meta["provenance"]``
    provenance: dict = field(default_factory=dict)

    def execute(self, progress: Callable | None = None) -> SimulationResult:
        from ..sim import simulate

        res = simulate(self.robot, self.patient, self.reference, self.controller,
                       q0=self.q0, qd0=self.qd0, options=self.options, safety=self.safety,
                       robot_params=self.robot_params, progress=progress)
        res.meta.update(self.meta, run=self.name, label=self.label)
        res.meta["provenance"] = {**res.meta.get("provenance", {}), **self.provenance, "run": self.name}
        return res


@dataclass(frozen=True)
class Scenario:
    """A registered, versioned reproduction: plain declared values, a builder that imports what it wires when
    called, and hooks named as entry points (see the module docstring)."""

    id: str
    version: int
    title: str
    paper: str
    settings: dict[str, Setting]
    build: Callable[[dict], list[Run]]
    primary: str
    expected: dict = field(default_factory=dict)
    notes: str = ""
    figure: str = ""
    #: entry point of the per-trial metrics of a result, ``(result) -> [row per trial]`` (default: Cao's,
    #: :func:`aan.metrics.trial_metrics`)
    metrics: str | None = None
    #: entry point of the report section of a variant, ``(scenario, variant label, [(run, result, metrics)],
    #: expected values, folder, root folder) -> markdown lines`` (figures saved into folder, linked relative to
    #: root); :mod:`aan.report.render` draws it for ``aan reproduce`` and ``aan run --out``; none: no section
    report: str | None = None
    #: entry point of the extra top-level keys of ``aan run --json`` (and tables in text mode), and of the
    #: variant's ``summary`` in ``metrics.json``: ``({name: (run, result, metrics)}) -> dict``, e.g. per-subject
    #: statistics; may not replace the standard keys (scenario, version, settings, trials, runs)
    run_summary: str | None = None

    def trial_metrics(self, result) -> list[dict]:
        """Per-trial metrics of robot 0; a failed trial's numbers are ``None`` (see
        :func:`aan.metrics.trial.mark_status`), with ``status`` on every row."""
        from ..metrics import trial_metrics
        from ..metrics.trial import mark_status

        return mark_status((entry_point(self.metrics) if self.metrics else trial_metrics)(result), result)

    def summary(self, results: dict) -> dict | None:
        """The :attr:`run_summary` of ``{run name: (run, result, metrics)}``, or ``None`` without one."""
        return entry_point(self.run_summary)(results) if self.run_summary else None

    def resolve(self, overrides: dict[str, Any] | None = None) -> dict[str, Any]:
        """Defaults merged with ``overrides`` (values, or CLI strings read as JSON); builds nothing.

        Raises a one-line :class:`ConfigError` naming the setting for an unknown key, a bad value
        (:meth:`Setting.parse`), an override that changes a setting the chosen mode does not use
        (:attr:`Setting.applies`: names the setting, the mode setting and its value), and a duration that
        holds fewer than 1 or more than ``MAX_STEPS_PER_TRIAL`` integration steps (:attr:`Setting.steps_of`).
        """
        from ..sim.engine import MAX_STEPS_PER_TRIAL

        values = {k: s.default for k, s in self.settings.items()}
        given = set()
        for key, raw in (overrides or {}).items():
            if key not in self.settings:
                raise ConfigError(f"unknown setting {excerpt(key)} for {self.id}; valid settings: "
                                  f"{', '.join(sorted(self.settings))}")
            values[key] = self.settings[key].parse(key, raw)
            given.add(key)
        for key, s in self.settings.items():
            why = s.unused_by(values) if key in given and values[key] != s.default else None
            if why is not None:
                mode, value, allowed = why
                need = f"{mode}={'|'.join(_show(a) for a in allowed)}"
                raise ConfigError(f"{key} is used only with {need}, but {mode} is {_show(value)} in {self.id}: "
                                  f"set {need} too, or leave {key} out")
        for key, s in self.settings.items():
            if s.steps_of:
                T, h = values[key], values[s.steps_of]
                n = T / h
                if not n >= 1.0 - 1e-9:
                    raise ConfigError(f"{key} ({T:g} s) must hold at least one step {s.steps_of} ({h:g} s); "
                                      f"{key} / {s.steps_of} = {n:.3g}")
                if n > MAX_STEPS_PER_TRIAL:
                    raise ConfigError(f"{key} / {s.steps_of} = {n:.3g} steps per trial; at most "
                                      f"{MAX_STEPS_PER_TRIAL:.0e} ({s.steps_of} = {h:g} s is too small or {key} "
                                      f"= {T:g} s too long)")
        return values

    def build_runs(self, settings: dict[str, Any]) -> list[Run]:
        """The runs for resolved ``settings`` (:meth:`resolve`), each carrying its provenance."""
        from ..provenance import provenance

        runs = self.build(settings)
        for r in runs:
            r.provenance = provenance(self, settings, run=r.name)
        return runs

    def runs(self, overrides: dict[str, Any] | None = None) -> list[Run]:
        return self.build_runs(self.resolve(overrides))


_REGISTRY: dict[str, Scenario] = {}
#: the hooks of a :class:`Scenario` that name an entry point
HOOKS = ("metrics", "report", "run_summary")


def entry_point(ref: str) -> Callable:
    """The function an entry point ``"package.module:function"`` names, importing its module."""
    module, _, name = ref.partition(":")
    return getattr(importlib.import_module(module), name)


def register(scenario: Scenario) -> Scenario:
    """Add ``scenario`` to the registry (builds and imports nothing); a duplicate id, a hook that is not an entry
    point ``"module:function"``, or a setting whose ``applies`` or ``steps_of`` names no suitable setting of the
    scenario is a ValueError (a scenario bug)."""
    if scenario.id in _REGISTRY:
        raise ValueError(f"scenario {scenario.id!r} is already registered")
    for hook in HOOKS:
        ref = getattr(scenario, hook)
        if ref is not None and (not isinstance(ref, str) or not all(ref.partition(":")[::2])):
            raise ValueError(f"{scenario.id}: {hook} must be an entry point 'package.module:function', got {ref!r}")
    settings = scenario.settings
    for key, s in settings.items():
        for mode, allowed in s.applies.items():
            m = settings.get(mode)
            if m is None or m.kind not in ("str", "bool") or mode == key:
                raise ValueError(f"{scenario.id}: {key}.applies names {mode!r}, not a str/bool setting of it")
            bad = [a for a in allowed if not (isinstance(a, bool) if m.kind == "bool" else
                                              isinstance(a, str) and (not m.choices or a in m.choices))]
            if bad:
                raise ValueError(f"{scenario.id}: {key}.applies has values {bad} that {mode} cannot take")
        if s.steps_of and (s.steps_of not in settings or settings[s.steps_of].kind != "float"
                           or s.kind != "float"):
            raise ValueError(f"{scenario.id}: {key}.steps_of names {s.steps_of!r}, not a float setting of it")
    _REGISTRY[scenario.id] = scenario
    return scenario


def get(scenario_id: str) -> Scenario:
    try:
        return _REGISTRY[scenario_id]
    except KeyError:
        raise KeyError(f"unknown scenario {excerpt(scenario_id)}; known: {', '.join(sorted(_REGISTRY))}") from None


def all_scenarios() -> list[Scenario]:
    return [_REGISTRY[k] for k in sorted(_REGISTRY)]
