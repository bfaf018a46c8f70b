"""Small validation helpers shared by the parameter dataclasses.

Every error names the offending field so that a bad config never fails
far from its cause.
"""

from __future__ import annotations

import math
import reprlib
from typing import Iterable

import numpy as np


class ConfigError(ValueError):
    """A configuration value is out of range, of the wrong shape or non-finite."""


class SetupError(ConfigError):
    """The environment, not a setting, stops a run before it starts: a missing optional dependency or an
    unwritable cache directory. A :class:`ConfigError`, so the CLI reports it in one line (exit 2) before
    any work; the message says what to install or which variable to set."""


class MissingExtra(SetupError, ImportError):
    """An optional dependency (an ``aan[...]`` extra) is not installed or not importable."""


class UnwritableDirectory(SetupError, OSError):
    """A directory that aan must write (e.g. the muscle-geometry cache) cannot be created or written."""


#: a raw value quoted in an error message is cut to this many characters (a 100 KB ``--set`` is not echoed)
QUOTE_MAX = 40

_repr = reprlib.Repr()
_repr.maxlevel, _repr.maxtuple, _repr.maxlist, _repr.maxdict, _repr.maxset = 3, 4, 4, 4, 4
_repr.maxstring, _repr.maxother, _repr.maxlong = QUOTE_MAX + 2, QUOTE_MAX, QUOTE_MAX


def excerpt(value, limit: int = QUOTE_MAX) -> str:
    """``repr(value)`` cut to ``limit`` characters plus '…' (safe for huge or deeply nested values)."""
    if isinstance(value, str):
        text = repr(value[:limit])
        return text[:-1] + "…" + text[-1] if len(value) > limit else text
    try:
        text = _repr.repr(value)
    except Exception:  # noqa: BLE001 - a value whose repr fails is still reported
        text = f"<{type(value).__name__}>"
    return text if len(text) <= limit else text[:limit] + "…"


def cut(text: str, limit: int = 2 * QUOTE_MAX) -> str:
    """``text`` (e.g. an exception's message, which may hold the value) cut to ``limit`` characters plus '…'."""
    text = str(text)
    return text if len(text) <= limit else text[:limit] + "…"


def finite(name: str, value: float) -> float:
    v = float(value)
    if not math.isfinite(v):
        raise ConfigError(f"{name} must be finite, got {value!r}")
    return v


def positive(name: str, value: float) -> float:
    v = finite(name, value)
    if v <= 0.0:
        raise ConfigError(f"{name} must be > 0, got {value!r}")
    return v


def nonnegative(name: str, value: float) -> float:
    v = finite(name, value)
    if v < 0.0:
        raise ConfigError(f"{name} must be >= 0, got {value!r}")
    return v


def multiple(name: str, value: float, step_name: str, step: float) -> int:
    """``value / step`` as an integer >= 1 (within 1e-9 relative), else a :class:`ConfigError` naming both."""
    v, h = positive(name, value), positive(step_name, step)
    n = v / h
    if not (n >= 1 - 1e-9 and abs(n - round(n)) <= 1e-9 * max(1.0, n)):
        raise ConfigError(f"{name} ({value} s) must be an integer multiple (>= 1) of {step_name} ({step} s)")
    return int(round(n))


def in_open_interval(name: str, value: float, lo: float, hi: float) -> float:
    v = finite(name, value)
    if not lo < v < hi:
        raise ConfigError(f"{name} must lie in ({lo}, {hi}), got {value!r}")
    return v


def vector(name: str, value, size: int) -> np.ndarray:
    """A finite float vector of exactly ``size`` entries (returned read-only)."""
    a = np.asarray(value, dtype=float)
    if a.ndim == 0:
        raise ConfigError(f"{name} must be a list of {size} numbers, got a scalar {value!r}")
    if a.shape != (size,):
        raise ConfigError(f"{name} must have shape ({size},), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ConfigError(f"{name} must be finite, got {a.tolist()}")
    a = a.copy()
    a.setflags(write=False)
    return a


def matrix(name: str, value, size: int) -> np.ndarray:
    """A finite ``size x size`` matrix; a scalar c means c * I."""
    a = np.asarray(value, dtype=float)
    if a.ndim == 0:
        a = float(a) * np.eye(size)
    if a.shape != (size, size):
        raise ConfigError(f"{name} must be a scalar or have shape ({size}, {size}), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ConfigError(f"{name} must be finite, got {a.tolist()}")
    a = a.copy()
    a.setflags(write=False)
    return a


def spd(name: str, value, size: int) -> np.ndarray:
    a = matrix(name, value, size)
    if not np.allclose(a, a.T, rtol=0, atol=1e-12 * max(1.0, np.abs(a).max())):
        raise ConfigError(f"{name} must be symmetric, got {a.tolist()}")
    if np.linalg.eigvalsh(a).min() <= 0.0:
        raise ConfigError(f"{name} must be positive definite, got {a.tolist()}")
    return a


def choice(name: str, value: str, options: Iterable[str]) -> str:
    opts = tuple(options)
    if value not in opts:
        raise ConfigError(f"{name} must be one of {opts}, got {value!r}")
    return value


def pair(name: str, value, check=positive) -> tuple:
    """A tuple of exactly 2 floats, each passing ``check`` (e.g. :func:`positive`, :func:`nonnegative`)."""
    try:
        v = tuple(float(x) for x in value)
    except TypeError:
        raise ConfigError(f"{name} must be a list of 2 numbers, got {value!r}") from None
    if len(v) != 2:
        raise ConfigError(f"{name} must have 2 entries, got {v}")
    for i, x in enumerate(v):
        check(f"{name}[{i}]", x)
    return v


def count(name: str, value, lo: int = 1, hi: int | None = None) -> int:
    """An integer (not a bool) in [lo, hi]."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ConfigError(f"{name} must be an integer, got {excerpt(value)}")
    v = int(value)
    if v < lo or (hi is not None and v > hi):
        raise ConfigError(f"{name} must lie in [{lo}, {hi}], got {v}" if hi is not None
                          else f"{name} must be >= {lo}, got {v}")
    return v
