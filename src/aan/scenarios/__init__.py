"""Registered, versioned paper reproductions (a lazy registry: importing it imports no engine, part or report;
see :mod:`aan.scenarios.registry`)."""

from . import cao2021, han2023, xu2023  # noqa: F401  (register the cao2021/*, han2023/*, xu2023/* scenarios)
from .registry import Run, Scenario, Setting, all_scenarios, get, register

__all__ = ["Run", "Scenario", "Setting", "all_scenarios", "get", "register"]
