"""A versioned registry of paper reproductions.

A :class:`Scenario` is a named recipe: typed settings (each with a unit, a
source and a default), a builder that turns settings into one or more
:class:`Run` objects, and the paper's published values kept beside it for the
report. Any change of behaviour bumps ``version``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from .._validate import ConfigError
from ..sim import SafetyConfig, SimOptions, SimulationResult, simulate


@dataclass(frozen=True)
class Setting:
    """One configurable value of a scenario.

    ``kind`` is one of ``float``, ``int``, ``bool``, ``str``, ``vec2`` (list of 2),
    ``mat2`` (2x2 list, or a scalar c meaning c·I), ``opt_float`` (float or null).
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

    def parse(self, key: str, raw: Any) -> Any:
        """Validate ``raw`` (a Python value or a string from the CLI) for this setting."""
        v = raw
        if isinstance(raw, str) and self.kind not in ("str",):
            try:
                v = json.loads(raw)
            except json.JSONDecodeError:
                if self.kind == "bool" and raw.lower() in ("true", "false"):
                    v = raw.lower() == "true"
                else:
                    raise ConfigError(f"{key}: cannot parse {raw!r} as {self.kind}") from None
        try:
            if self.kind == "float" or (self.kind == "opt_float" and v is not None):
                if isinstance(v, bool) or not isinstance(v, (int, float)):
                    raise ConfigError(f"{key} must be a number, got {raw!r}")
                v = float(v)
                if not math.isfinite(v):
                    raise ConfigError(f"{key} must be finite, got {raw!r}")
                self._range(key, v)
            elif self.kind == "int":
                if isinstance(v, bool) or not isinstance(v, (int, float)) or int(v) != v:
                    raise ConfigError(f"{key} must be an integer, got {raw!r}")
                v = int(v)
                self._range(key, v)
            elif self.kind == "bool":
                if not isinstance(v, bool):
                    raise ConfigError(f"{key} must be true or false, got {raw!r}")
            elif self.kind == "str":
                v = str(v)
                if self.choices and v not in self.choices:
                    raise ConfigError(f"{key} must be one of {self.choices}, got {raw!r}")
            elif self.kind == "vec2":
                a = np.asarray(v, dtype=float)
                if a.shape != (2,) or not np.all(np.isfinite(a)):
                    raise ConfigError(f"{key} must be a finite list of 2 numbers, got {raw!r}")
                v = a.tolist()
            elif self.kind == "mat2":
                a = np.asarray(v, dtype=float)
                if a.ndim == 0:
                    a = float(a) * np.eye(2)
                if a.shape != (2, 2) or not np.all(np.isfinite(a)):
                    raise ConfigError(f"{key} must be a 2x2 list or a scalar, got {raw!r}")
                v = a.tolist()
        except (TypeError, ValueError) as exc:
            if isinstance(exc, ConfigError):
                raise
            raise ConfigError(f"{key}: invalid value {raw!r} ({exc})") from None
        return v

    def _range(self, key, v):
        if self.lo is not None and (v <= self.lo if self.open_interval else v < self.lo):
            raise ConfigError(f"{key} must be {'>' if self.open_interval else '>='} {self.lo}, got {v}")
        if self.hi is not None and (v >= self.hi if self.open_interval else v > self.hi):
            raise ConfigError(f"{key} must be {'<' if self.open_interval else '<='} {self.hi}, got {v}")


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

    def execute(self, progress: Callable | None = None) -> SimulationResult:
        res = simulate(self.robot, self.patient, self.reference, self.controller,
                       q0=self.q0, qd0=self.qd0, options=self.options, safety=self.safety,
                       robot_params=self.robot_params, progress=progress)
        res.meta.update(self.meta, run=self.name, label=self.label)
        return res


@dataclass(frozen=True)
class Scenario:
    """A registered, versioned reproduction."""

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
    #: per-trial metrics of a result (default: Cao's, :func:`aan.metrics.trial_metrics`)
    metrics: Callable | None = None
    #: report hook (variant label, [(run, result, metrics)], expected, folder) -> markdown lines;
    #: default: Cao-style table and Figs. 4–7-style figure
    report: Callable | None = None
    #: extra top-level keys of ``aan run --json`` (and tables in text mode): {name: (run, result, metrics)} -> dict,
    #: e.g. per-subject statistics; may not replace the standard keys (scenario, version, settings, trials, runs)
    run_summary: Callable | None = None

    def trial_metrics(self, result) -> list[dict]:
        from ..metrics import trial_metrics

        return (self.metrics or trial_metrics)(result)

    def resolve(self, overrides: dict[str, Any] | None = None) -> dict[str, Any]:
        """Defaults merged with ``overrides``; an unknown key or bad value raises ConfigError."""
        values = {k: s.default for k, s in self.settings.items()}
        for key, raw in (overrides or {}).items():
            if key not in self.settings:
                raise ConfigError(
                    f"unknown setting {key!r} for {self.id}; valid settings: {', '.join(sorted(self.settings))}")
            values[key] = self.settings[key].parse(key, raw)
        return values

    def runs(self, overrides: dict[str, Any] | None = None) -> list[Run]:
        return self.build(self.resolve(overrides))


_REGISTRY: dict[str, Scenario] = {}


def register(scenario: Scenario) -> Scenario:
    if scenario.id in _REGISTRY:
        raise ValueError(f"scenario {scenario.id!r} is already registered")
    _REGISTRY[scenario.id] = scenario
    return scenario


def get(scenario_id: str) -> Scenario:
    try:
        return _REGISTRY[scenario_id]
    except KeyError:
        raise KeyError(f"unknown scenario {scenario_id!r}; known: {', '.join(sorted(_REGISTRY))}") from None


def all_scenarios() -> list[Scenario]:
    return [_REGISTRY[k] for k in sorted(_REGISTRY)]
