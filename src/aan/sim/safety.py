"""The safety stage every torque command passes through.

Order of operations, for each command evaluation:

1. **Sensor guard.** If any sensed value (joint positions, velocities, measured
   interaction torque) is non-finite or beyond its limit, the controller is not
   trusted: the command becomes a *hold* and ``sensor_holds`` is counted.
2. **Non-finite guard.** If the controller returned a non-finite value in any
   joint, the whole command becomes a hold and ``command_holds`` is counted.
3. **Rate limit** (optional): ``|u - u_ref| <= rate * budget`` per joint, where
   ``u_ref`` is the last accepted command and ``budget`` the time since it [s].
4. **Saturation**: ``|u_j| <= u_max_j``.

A hold is the last accepted command (``hold="last"``) or zero torque
(``hold="zero"``); either way it is finite and within the limits, so no NaN or
out-of-range value can reach the plant or a device.

**Latched stop** (``on_fault="stop"``): a bad sensor reading or a non-finite command
does not hold; it latches a *protective stop* for the rest of the run (the latch is
carried into later trials; nothing in the loop clears it). From that evaluation on the
controller is not called and the command is the stop reaction: zero torque
(``stop_reaction="zero"``) or bounded damping τ = −B q̇ within the saturation
(``"damping"``; zero if q̇ is not finite). It never holds the last command. The
trial's status is ``protective_stop`` (not a result). The default, ``on_fault="hold"``,
is the stage the papers' reproductions ran with (it never triggers in them).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba as nb
import numpy as np

from .._validate import ConfigError, choice, positive

# counter indices
C_SENSOR_HOLD = 0
C_COMMAND_HOLD = 1
C_SATURATED = 2
C_RATE_LIMITED = 3
#: 1 once a protective stop latched (``on_fault="stop"``); carried from trial to trial by the engine
C_STOPPED = 4
N_COUNTERS = 5
COUNTER_NAMES = ("sensor_holds", "command_holds", "saturations", "rate_limited", "protective_stop")


@dataclass(frozen=True)
class WorkspaceLimits:
    """The region of joint space a robot may occupy in a valid run (a robot declares its own).

    A trial whose (finite) state leaves it is stopped and flagged ``out_of_workspace``: such a run's
    numbers are not results. The bounds are generous on purpose (far past any joint stop a device of
    the kind has), so that they flag runaway runs, not hard ones.

    Attributes
    ----------
    position_lo, position_hi : tuple of float
        Per-joint bounds on q_j [rad].
    velocity : tuple of float
        Per-joint bound on |q̇_j| [rad/s].
    source : str
        Where the numbers come from.
    """

    position_lo: tuple[float, ...]
    position_hi: tuple[float, ...]
    velocity: tuple[float, ...]
    source: str = ""

    def __post_init__(self):
        lo = tuple(float(v) for v in self.position_lo)
        hi = tuple(float(v) for v in self.position_hi)
        vel = tuple(float(v) for v in self.velocity)
        if not len(lo) == len(hi) == len(vel):
            raise ConfigError(f"workspace bounds need one entry per joint, got {len(lo)}, {len(hi)}, {len(vel)}")
        for j, (a, b, v) in enumerate(zip(lo, hi, vel)):
            if not (math.isfinite(a) and math.isfinite(b) and a < b):
                raise ConfigError(f"workspace position bounds of joint {j + 1} must be finite with lo < hi, "
                                  f"got [{a}, {b}]")
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"workspace velocity bound of joint {j + 1} must be finite and > 0, got {v}")
        object.__setattr__(self, "position_lo", lo)
        object.__setattr__(self, "position_hi", hi)
        object.__setattr__(self, "velocity", vel)

    @property
    def n_dof(self) -> int:
        return len(self.position_lo)

    def packed(self) -> np.ndarray:
        """[q_lo (n), q_hi (n), |q̇|_max (n)]."""
        return np.array(self.position_lo + self.position_hi + self.velocity)

    @staticmethod
    def unbounded(n_dof: int) -> np.ndarray:
        """The packed form of no workspace check (infinite bounds)."""
        return np.array([-math.inf] * n_dof + [math.inf] * n_dof + [math.inf] * n_dof)


@dataclass(frozen=True)
class SafetyConfig:
    """Limits enforced on every command.

    Attributes
    ----------
    torque_limit : tuple of float
        Per-joint saturation |u_j| <= limit [N m].
    rate_limit : float
        Per-joint |du/dt| bound [N m / s]; ``inf`` disables it.
    position_limit, velocity_limit : float
        Sensor plausibility bounds on |q_j| [rad] and |q̇_j| [rad/s]. A reading
        beyond them (or non-finite) triggers a hold.
    torque_sensor_limit : float
        Bound on |measured interaction torque| [N m].
    hold : {"last", "zero"}
        What a hold commands: the last accepted command, or zero torque.
    workspace : "robot", "off" or WorkspaceLimits
        Where a trial is stopped and flagged ``out_of_workspace``: the robot's declared
        ``workspace_limits`` (default), none, or these bounds.
    on_fault : {"hold", "stop"}
        What a bad sensor reading or a non-finite command does: ``hold`` (``hold`` above; the papers'
        stage) or a latched protective stop (see the module docstring).
    stop_reaction : {"zero", "damping"}
        The protective stop's command: zero torque, or τ = −B q̇ within ``torque_limit``.
    damping : float or tuple of float
        B per joint [N m s/rad] of the damping reaction.
    """

    torque_limit: tuple[float, ...] = field(default=(200.0, 200.0), metadata={"unit": "N m"})
    rate_limit: float = field(default=math.inf, metadata={"unit": "N m/s"})
    position_limit: float = field(default=100.0, metadata={"unit": "rad"})
    velocity_limit: float = field(default=1000.0, metadata={"unit": "rad/s"})
    torque_sensor_limit: float = field(default=1e4, metadata={"unit": "N m"})
    hold: str = "last"
    workspace: object = "robot"
    on_fault: str = "hold"
    stop_reaction: str = "zero"
    damping: object = field(default=(0.0,), metadata={"unit": "N m s/rad"})

    def __post_init__(self):
        lim = tuple(float(v) for v in np.atleast_1d(self.torque_limit))
        object.__setattr__(self, "torque_limit", lim)
        for i, v in enumerate(lim):
            if not v > 0:
                raise ConfigError(f"torque_limit[{i}] must be > 0, got {v}")
            if not math.isfinite(v):
                raise ConfigError(f"torque_limit[{i}] must be finite (the stage must bound commands), got {v}")
        if not (self.rate_limit > 0):
            raise ConfigError(f"rate_limit must be > 0 (inf disables it), got {self.rate_limit}")
        positive("position_limit", self.position_limit)
        positive("velocity_limit", self.velocity_limit)
        positive("torque_sensor_limit", self.torque_sensor_limit)
        choice("hold", self.hold, ("last", "zero"))
        choice("on_fault", self.on_fault, ("hold", "stop"))
        choice("stop_reaction", self.stop_reaction, ("zero", "damping"))
        damp = tuple(float(v) for v in np.atleast_1d(self.damping))
        if not all(math.isfinite(v) and v >= 0 for v in damp):
            raise ConfigError(f"damping must be finite and >= 0 per joint, got {damp}")
        if self.stop_reaction == "damping" and not any(v > 0 for v in damp):
            raise ConfigError("stop_reaction='damping' needs damping > 0 (N m s/rad) for at least one joint")
        object.__setattr__(self, "damping", damp)
        if not isinstance(self.workspace, WorkspaceLimits):
            choice("workspace", self.workspace, ("robot", "off"))

    def workspace_packed(self, robot) -> np.ndarray:
        """The packed workspace bounds this config enforces on ``robot`` (see :class:`WorkspaceLimits`)."""
        n = robot.n_dof
        if self.workspace == "off":
            return WorkspaceLimits.unbounded(n)
        ws = self.workspace if isinstance(self.workspace, WorkspaceLimits) else getattr(robot, "workspace_limits",
                                                                                        None)
        if ws is None:
            return WorkspaceLimits.unbounded(n)
        if ws.n_dof != n:
            raise ConfigError(f"workspace bounds have {ws.n_dof} joints, the robot {n}")
        return ws.packed()

    def packed(self, nu: int) -> np.ndarray:
        """[u_max (nu), rate, q_lim, qd_lim, tau_lim, hold_zero, stop_on_fault, B (nu)] (B = 0: a zero-torque stop)."""
        if len(self.torque_limit) == 1:
            lim = self.torque_limit * nu
        elif len(self.torque_limit) == nu:
            lim = self.torque_limit
        else:
            raise ConfigError(f"torque_limit must have 1 or {nu} entries, got {len(self.torque_limit)}")
        if len(self.damping) == 1:
            damp = self.damping * nu
        elif len(self.damping) == nu:
            damp = self.damping
        else:
            raise ConfigError(f"damping must have 1 or {nu} entries, got {len(self.damping)}")
        if self.stop_reaction == "zero":
            damp = (0.0,) * nu
        return np.array(
            list(lim)
            + [self.rate_limit, self.position_limit, self.velocity_limit, self.torque_sensor_limit,
               1.0 if self.hold == "zero" else 0.0, 1.0 if self.on_fault == "stop" else 0.0]
            + list(damp)
        )


@nb.njit(cache=True, inline="always")
def sensors_ok(ps, nu, x, n_dof, tau_meas):
    """True when q, q̇ (first 2*n_dof entries of ``x``) and the torque reading are finite and in range."""
    qlim = ps[nu + 1]
    vlim = ps[nu + 2]
    tlim = ps[nu + 3]
    for j in range(n_dof):
        q = x[j]
        v = x[n_dof + j]
        t = tau_meas[j]
        # written so that NaN fails every comparison
        if not (abs(q) <= qlim and abs(v) <= vlim and abs(t) <= tlim):
            return False
    return True


@nb.njit(cache=True, inline="always")
def inside_workspace(pw, x, n_dof):
    """True when q, q̇ (first 2*n_dof entries of ``x``) lie within the packed bounds ``pw``."""
    for j in range(n_dof):
        q = x[j]
        if not (pw[j] <= q <= pw[n_dof + j] and abs(x[n_dof + j]) <= pw[2 * n_dof + j]):
            return False
    return True


@nb.njit(cache=True, inline="always")
def hold_command(ps, nu, u_last, u):
    zero = ps[nu + 4] > 0.5
    for j in range(nu):
        u[j] = 0.0 if zero else u_last[j]


@nb.njit(cache=True, inline="always")
def stop_on_fault(ps, nu):
    """True when a fault latches a protective stop (``on_fault="stop"``) instead of a hold."""
    return ps[nu + 5] > 0.5


@nb.njit(cache=True, inline="always")
def stop_command(ps, nu, x, n_dof, u):
    """The protective stop's command: −B q̇ within ±u_max (B = 0: zero torque; zero if q̇ is not finite)."""
    ok = True
    for j in range(nu):
        if not math.isfinite(x[n_dof + j]):
            ok = False
    for j in range(nu):
        v = -ps[nu + 6 + j] * x[n_dof + j] if ok else 0.0
        m = ps[j]
        u[j] = m if v > m else (-m if v < -m else v)
        if u[j] == 0.0:
            u[j] = 0.0  # no -0.0


@nb.njit(cache=True, inline="always")
def limit_command(ps, nu, u, u_last, budget, counters):
    """Non-finite guard, rate limit and saturation, in place on ``u``. ``budget`` in s.

    A non-finite command holds (``on_fault="hold"``) or latches the protective stop (``counters[C_STOPPED]``;
    the caller then replaces ``u`` by :func:`stop_command`)."""
    for j in range(nu):
        if not math.isfinite(u[j]):
            counters[C_COMMAND_HOLD] += 1
            if stop_on_fault(ps, nu):
                counters[C_STOPPED] = 1
            hold_command(ps, nu, u_last, u)
            break
    rate = ps[nu]
    if math.isfinite(rate):
        dmax = rate * budget
        limited = False
        for j in range(nu):
            d = u[j] - u_last[j]
            if d > dmax:
                u[j] = u_last[j] + dmax
                limited = True
            elif d < -dmax:
                u[j] = u_last[j] - dmax
                limited = True
        if limited:
            counters[C_RATE_LIMITED] += 1
    sat = False
    for j in range(nu):
        m = ps[j]
        if u[j] > m:
            u[j] = m
            sat = True
        elif u[j] < -m:
            u[j] = -m
            sat = True
    if sat:
        counters[C_SATURATED] += 1


class SafetyStage:
    """A stateful, Python-callable wrapper of the compiled stage (for devices and tests).

    >>> stage = SafetyStage(SafetyConfig(torque_limit=(10.0, 10.0)), nu=2)
    >>> stage.filter([float("nan"), 0.0], [1.0, 0.0, 0.0, 0.0], [0.0, 0.0], dt=1e-3)
    array([0., 0.])
    """

    def __init__(self, config: SafetyConfig, nu: int = 2, n_dof: int = 2):
        self.config = config
        self.nu = nu
        self.n_dof = n_dof
        self._ps = config.packed(nu)
        self.u_last = np.zeros(nu)
        self.counters = np.zeros(N_COUNTERS, dtype=np.int64)

    @property
    def counts(self) -> dict[str, int]:
        return dict(zip(COUNTER_NAMES, (int(c) for c in self.counters)))

    def sensors_ok(self, x, tau_meas) -> bool:
        return bool(sensors_ok(self._ps, self.nu, np.asarray(x, float), self.n_dof, np.asarray(tau_meas, float)))

    def filter(self, u_raw, x, tau_meas, dt: float) -> np.ndarray:
        """Return the command that may reach the plant, given the raw one and the sensor readings."""
        u = np.array(u_raw, dtype=float, copy=True)
        if u.shape != (self.nu,):
            raise ValueError(f"u_raw must have shape ({self.nu},), got {u.shape}")
        x = np.asarray(x, float)
        if self.counters[C_STOPPED] == 0:
            if self.sensors_ok(x, tau_meas):
                limit_command(self._ps, self.nu, u, self.u_last, dt, self.counters)
            else:
                self.counters[C_SENSOR_HOLD] += 1
                if stop_on_fault(self._ps, self.nu):
                    self.counters[C_STOPPED] = 1
                else:
                    hold_command(self._ps, self.nu, self.u_last, u)
                    limit_command(self._ps, self.nu, u, self.u_last, dt, self.counters)
        if self.counters[C_STOPPED] > 0:
            stop_command(self._ps, self.nu, x, self.n_dof, u)
        self.u_last[:] = u
        return u

    @property
    def stopped(self) -> bool:
        """A protective stop has latched (``on_fault="stop"``); only a new stage clears it."""
        return bool(self.counters[C_STOPPED])
