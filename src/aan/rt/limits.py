"""The limits the real-time safety supervisor enforces (:class:`RtLimits`), read from a config file.

The numbers belong to the manufacturer's risk file (IEC 80601-2-78 asks for protective stops and bounded
force and speed), so they are data, not code: :meth:`RtLimits.from_file` reads them from TOML or JSON.
:meth:`RtLimits.for_robot` gives generic *placeholders* for a simulated device; they come from no risk
file and must not drive a real robot.

Units are SI throughout: rad, rad/s, N m, N m/s, N m s/rad, s. Every per-joint field is a tuple with one
entry per joint; its length fixes the number of joints (``torque_max`` is the reference).

Example file (TOML)::

    source = "risk file RF-12 rev C, table 4"
    position_soft_lo = [-1.5, -0.2]
    position_soft_hi = [1.5, 2.4]
    position_hard_lo = [-1.7, -0.3]
    position_hard_hi = [1.7, 2.6]
    velocity_max = [3.0, 3.0]
    torque_max = [20.0, 15.0]
    torque_rate_max = [2000.0, 2000.0]
    torque_trip = [40.0, 30.0]          # optional, inf (the default) disables
    torque_rate_trip = [inf, inf]       # optional, inf (the default) disables
    interaction_max = [30.0, 30.0]
    stale_periods = 3
    heartbeat_timeout = 0.02
    overrun_budget = 10
    overrun_window = 1000
    stop_reaction = "damping"
    damping = [2.0, 1.5]

In JSON a disabled trip limit is written ``null`` (as :meth:`RtLimits.as_dict` writes it).
"""

from __future__ import annotations

import json
import math
import tomllib
from dataclasses import dataclass, fields
from pathlib import Path

from .._validate import ConfigError, choice, count, excerpt

#: per-joint fields (tuples of float, one entry per joint)
PER_JOINT = (
    "position_soft_lo", "position_soft_hi", "position_hard_lo", "position_hard_hi", "velocity_max",
    "torque_max", "torque_rate_max", "torque_trip", "torque_rate_trip", "interaction_max", "damping",
)
#: per-joint fields that may be ``inf`` (``None`` in a file or a dict means ``inf``): inf disables the trip
MAY_BE_INF = ("torque_trip", "torque_rate_trip")
#: fields a limits file must give (the others have defaults)
REQUIRED = (
    "position_soft_lo", "position_soft_hi", "position_hard_lo", "position_hard_hi", "velocity_max",
    "torque_max", "torque_rate_max", "interaction_max",
)
STOP_REACTIONS = ("zero", "damping")

#: the placeholder numbers of :meth:`RtLimits.for_robot` (per joint where a tuple is expected)
PLACEHOLDER = {
    "position_soft_lo": -math.pi,
    "position_soft_hi": math.pi,
    "position_hard_lo": -3.5,
    "position_hard_hi": 3.5,
    "velocity_max": 10.0,
    "torque_max": 50.0,
    "torque_rate_max": 5000.0,
    "torque_trip": math.inf,
    "torque_rate_trip": math.inf,
    "interaction_max": 100.0,
    "damping": 1.0,
}
PLACEHOLDER_SOURCE = ("placeholder defaults of aan.rt.limits.RtLimits.for_robot (generic, from no risk file: "
                      "not for a real robot)")


def _per_joint(name: str, value, may_be_inf: bool) -> tuple[float, ...]:
    """A tuple of floats from a list (``None`` → inf where allowed); a one-line ConfigError naming ``name``."""
    if isinstance(value, (str, bytes, dict)) or not hasattr(value, "__iter__"):
        raise ConfigError(f"{name} must be a list of numbers (one per joint), got {excerpt(value)}")
    out = []
    for j, v in enumerate(value):
        if v is None and may_be_inf:
            v = math.inf
        if isinstance(v, bool) or not isinstance(v, (int, float)) and not hasattr(v, "__float__"):
            raise ConfigError(f"{name}[{j}] must be a number, got {excerpt(v)}")
        x = float(v)
        if math.isnan(x) or (math.isinf(x) and not may_be_inf):
            raise ConfigError(f"{name}[{j}] must be finite, got {x}")
        out.append(x)
    if not out:
        raise ConfigError(f"{name} must have one entry per joint, got an empty list")
    return tuple(out)


@dataclass(frozen=True)
class RtLimits:
    """The limits of one robot, enforced by :class:`aan.rt.supervisor.Supervisor` every control cycle.

    Per-joint fields are tuples with one entry per joint (all of the same length). Construction validates
    every field and raises :class:`aan._validate.ConfigError` with a one-line message naming the bad one.

    Attributes
    ----------
    position_soft_lo, position_soft_hi : tuple of float
        Soft position limits [rad]. Beyond one, the supervisor removes the component of the command that
        pushes further out (the joint may still be pushed back in); no stop. Must lie strictly inside the
        hard limits.
    position_hard_lo, position_hard_hi : tuple of float
        Hard position limits [rad]: a measured q_j < lo_j or q_j > hi_j is a protective stop.
    velocity_max : tuple of float
        |q̇_j| > velocity_max_j is a protective stop [rad/s]. Finite, > 0.
    torque_max : tuple of float
        Saturation: every command that leaves the supervisor has |u_j| <= torque_max_j [N m]. Finite, > 0.
    torque_rate_max : tuple of float
        Rate limiter: consecutive commands that leave while RUNNING differ by at most
        torque_rate_max_j * period [N m/s]. Finite, > 0.
    torque_trip : tuple of float
        A *raw* controller command with |u_raw_j| > torque_trip_j is a controller fault → protective stop
        [N m]. ``inf`` (the default; ``None`` in a file) disables the trip: the command is only saturated.
    torque_rate_trip : tuple of float
        Consecutive raw controller commands (both while RUNNING) differing by more than
        torque_rate_trip_j * period → protective stop [N m/s]. ``inf`` (the default) disables it.
    interaction_max : tuple of float
        |measured interaction torque τ_meas_j| > interaction_max_j is a protective stop [N m]. Finite, > 0.
    stale_periods : int
        k >= 1: k consecutive cycles without a new sample (none received, or its ``seq`` did not advance)
        are tolerated, the (k+1)-th is a protective stop; so is a sample received more than k periods ago by
        host time (``now - t_host > k * period``, when the sample carries a t_host > 0) [control periods].
    heartbeat_timeout : float
        The device-side watchdog time X [s]: the device applies its own safe reaction when no command
        arrives within X. The supervisor does not act on it, it only carries the value to the device
        (default 0.02 s). Must exceed the control period.
    overrun_budget : int
        More than this many deadline overruns within the last ``overrun_window`` cycles (since ``start``)
        is a protective stop. >= 0 and < ``overrun_window``.
    overrun_window : int
        The length of the sliding overrun window [cycles], >= 1.
    stop_reaction : {"zero", "damping"}
        What leaves the supervisor outside RUNNING: zero torque, or τ_j = −B_j q̇_j clipped to
        ±torque_max_j (zero torque when a q̇ is non-finite or there is no sample).
    damping : tuple of float
        B_j of the damping reaction [N m s/rad], finite, >= 0 (default 0: the reaction is zero torque);
        at least one must be > 0 when ``stop_reaction == "damping"``.
    sensor_jump_factor : float
        A new sample whose q_j moved more than sensor_jump_factor · velocity_max_j · Δt (+1e-6 rad) since the
        previous one (Δt: device time between them) is an implausible reading (a spike) → protective stop.
        ``inf`` (``None`` in a file) disables the check (default 2).
    source : str
        Where the numbers come from (the risk file and its revision; or that they are placeholders).
    """

    position_soft_lo: tuple[float, ...]
    position_soft_hi: tuple[float, ...]
    position_hard_lo: tuple[float, ...]
    position_hard_hi: tuple[float, ...]
    velocity_max: tuple[float, ...]
    torque_max: tuple[float, ...]
    torque_rate_max: tuple[float, ...]
    interaction_max: tuple[float, ...]
    torque_trip: tuple[float, ...] | None = None
    torque_rate_trip: tuple[float, ...] | None = None
    stale_periods: int = 3
    heartbeat_timeout: float = 0.02
    overrun_budget: int = 10
    overrun_window: int = 1000
    stop_reaction: str = "zero"
    damping: tuple[float, ...] | None = None
    sensor_jump_factor: float | None = 2.0
    source: str = ""

    def __post_init__(self):
        tm = _per_joint("torque_max", self.torque_max, False)
        n = len(tm)
        for name in PER_JOINT:
            value = getattr(self, name)
            if value is None and name in ("torque_trip", "torque_rate_trip", "damping"):
                value = (0.0 if name == "damping" else math.inf,) * n
            v = _per_joint(name, value, name in MAY_BE_INF)
            if len(v) != n:
                raise ConfigError(f"{name} has {len(v)} entries but torque_max has {n}: one per joint")
            object.__setattr__(self, name, v)
        for j in range(n):
            hlo, slo = self.position_hard_lo[j], self.position_soft_lo[j]
            shi, hhi = self.position_soft_hi[j], self.position_hard_hi[j]
            if not hlo < slo:
                raise ConfigError(f"position_soft_lo[{j}] = {slo} must lie strictly above position_hard_lo[{j}] "
                                  f"= {hlo}")
            if not slo < shi:
                raise ConfigError(f"position_soft_hi[{j}] = {shi} must be > position_soft_lo[{j}] = {slo}")
            if not shi < hhi:
                raise ConfigError(f"position_soft_hi[{j}] = {shi} must lie strictly below position_hard_hi[{j}] "
                                  f"= {hhi}")
        for name in ("velocity_max", "torque_max", "torque_rate_max", "torque_trip", "torque_rate_trip",
                     "interaction_max"):
            for j, v in enumerate(getattr(self, name)):
                if not v > 0.0:
                    raise ConfigError(f"{name}[{j}] must be > 0, got {v}")
        for j, v in enumerate(self.damping):
            if v < 0.0:
                raise ConfigError(f"damping[{j}] must be >= 0, got {v}")
        count("stale_periods", self.stale_periods, lo=1)
        object.__setattr__(self, "stale_periods", int(self.stale_periods))
        hb = self.heartbeat_timeout
        if isinstance(hb, bool) or not isinstance(hb, (int, float)) or not (math.isfinite(hb) and hb > 0):
            raise ConfigError(f"heartbeat_timeout must be a finite number > 0 [s], got {excerpt(hb)}")
        object.__setattr__(self, "heartbeat_timeout", float(hb))
        count("overrun_window", self.overrun_window, lo=1)
        count("overrun_budget", self.overrun_budget, lo=0)
        object.__setattr__(self, "overrun_window", int(self.overrun_window))
        object.__setattr__(self, "overrun_budget", int(self.overrun_budget))
        if self.overrun_budget >= self.overrun_window:
            raise ConfigError(f"overrun_budget ({self.overrun_budget}) must be < overrun_window "
                              f"({self.overrun_window}), else the overrun check could never stop")
        if not isinstance(self.stop_reaction, str):
            raise ConfigError(f"stop_reaction must be one of {STOP_REACTIONS}, got {excerpt(self.stop_reaction)}")
        choice("stop_reaction", self.stop_reaction, STOP_REACTIONS)
        if self.stop_reaction == "damping" and not any(b > 0.0 for b in self.damping):
            raise ConfigError("damping must have an entry > 0 when stop_reaction is 'damping' [N m s/rad]")
        jf = math.inf if self.sensor_jump_factor is None else self.sensor_jump_factor
        if isinstance(jf, bool) or not isinstance(jf, (int, float)) or not jf > 0:
            raise ConfigError(f"sensor_jump_factor must be a number > 0 (inf disables), got {excerpt(jf)}")
        object.__setattr__(self, "sensor_jump_factor", float(jf))
        if not isinstance(self.source, str):
            raise ConfigError(f"source must be a string, got {excerpt(self.source)}")

    @property
    def n_dof(self) -> int:
        """The number of joints (the length of every per-joint field)."""
        return len(self.torque_max)

    # ------------------------------------------------------------------ construction
    @classmethod
    def for_robot(cls, n_dof: int, **overrides) -> "RtLimits":
        """Generic placeholder limits for an ``n_dof``-joint robot, with ``overrides`` applied.

        The placeholders (per joint: soft position ±π rad, hard ±3.5 rad, |q̇| <= 10 rad/s, |u| <= 50 N m,
        |du/dt| <= 5000 N m/s, |τ_meas| <= 100 N m, no trips, B = 1 N m s/rad; stale after 3 periods,
        heartbeat 0.02 s, at most 10 overruns in 1000 cycles, zero-torque stop reaction) are assumptions
        sized for the simulated 2-DOF arm, **not** numbers from a risk file. A scalar override of a
        per-joint field is broadcast to every joint.

        Parameters
        ----------
        n_dof : int
            The number of joints, >= 1.
        **overrides
            Any :class:`RtLimits` field.

        Returns
        -------
        RtLimits
        """
        n = count("n_dof", n_dof, lo=1)
        unknown = sorted(set(overrides) - {f.name for f in fields(cls)})
        if unknown:
            raise ConfigError(f"unknown RtLimits field(s): {', '.join(unknown)}")
        kw = {name: (value,) * n for name, value in PLACEHOLDER.items()}
        kw["source"] = PLACEHOLDER_SOURCE
        for name, value in overrides.items():
            if name in PER_JOINT and (value is None or isinstance(value, (int, float))) and \
                    not isinstance(value, bool):
                value = (math.inf if value is None else value,) * n
            kw[name] = value
        return cls(**kw)

    @classmethod
    def from_dict(cls, data: dict, where: str = "limits") -> "RtLimits":
        """Limits from a mapping of field names (``None`` in a trip field means inf).

        Raises :class:`ConfigError` for unknown or missing keys (naming them and ``where``).
        """
        if not isinstance(data, dict):
            raise ConfigError(f"{where} must be a table/object of limits, got {type(data).__name__}")
        known = [f.name for f in fields(cls)]
        unknown = sorted(set(data) - set(known))
        if unknown:
            raise ConfigError(f"unknown key(s) in {where}: {', '.join(map(str, unknown))} "
                              f"(known: {', '.join(known)})")
        missing = [k for k in REQUIRED if k not in data]
        if missing:
            raise ConfigError(f"missing key(s) in {where}: {', '.join(missing)}")
        return cls(**data)

    @classmethod
    def from_file(cls, path) -> "RtLimits":
        """Read limits from a ``.toml`` (stdlib ``tomllib``) or ``.json`` file (chosen by the suffix).

        The file holds the fields of :class:`RtLimits` as top-level keys (see the module docstring for an
        example). Missing file, unknown suffix, a syntax error, unknown or missing keys and wrong lengths
        all raise :class:`ConfigError` with a one-line message.
        """
        p = Path(path)
        suffix = p.suffix.lower()
        if suffix not in (".toml", ".json"):
            raise ConfigError(f"limits file must end in .toml or .json, got {str(p)!r}")
        try:
            raw = p.read_bytes()
        except FileNotFoundError:
            raise ConfigError(f"limits file not found: {str(p)!r}") from None
        except OSError as exc:
            raise ConfigError(f"cannot read limits file {str(p)!r}: {exc.strerror or exc}") from None
        try:
            if suffix == ".toml":
                data = tomllib.loads(raw.decode("utf-8"))
            else:
                data = json.loads(raw.decode("utf-8"))
        except (tomllib.TOMLDecodeError, json.JSONDecodeError, UnicodeDecodeError) as exc:
            msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise ConfigError(f"limits file {str(p)!r} is not valid {suffix[1:].upper()}: {msg}") from None
        return cls.from_dict(data, where=f"limits file {str(p)!r}")

    # ------------------------------------------------------------------ output
    def as_dict(self) -> dict:
        """A JSON-safe dict of every field (per-joint tuples as lists, inf as ``None``)."""
        out = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, tuple):
                v = [None if math.isinf(x) else x for x in v]
            elif isinstance(v, float) and math.isinf(v):
                v = None
            out[f.name] = v
        return out

    def to_toml(self) -> str:
        """The limits as TOML text that :meth:`from_file` reads back (inf written ``inf``)."""
        def fmt(x) -> str:
            if isinstance(x, float):
                return "inf" if x == math.inf else repr(x)
            return str(x)

        lines = []
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, tuple):
                lines.append(f"{f.name} = [{', '.join(fmt(x) for x in v)}]")
            elif isinstance(v, str):
                lines.append(f"{f.name} = {json.dumps(v)}")
            else:
                lines.append(f"{f.name} = {fmt(v)}")
        return "\n".join(lines) + "\n"
