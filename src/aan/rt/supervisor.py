"""The real-time safety supervisor: a latched state machine every command of :mod:`aan.rt` passes through.

It follows CORC (a ``safetyCheck()`` every cycle that disables the robot on a violation) and ros2_control
(saturation, soft limits, limiters that never exceed a limit). Unlike the simulation's safety stage
(:mod:`aan.sim.safety`), it never holds the last command on a bad reading: a violation is a latched
protective stop whose reaction is zero torque or pure damping.

States (:class:`aan.rt.types.State`)::

    IDLE --arm--> READY --start--> RUNNING --violation/trip/overruns--> PROTECTIVE_STOP
                    ^                                                          |
                    +------------------- reset(now, reason) -------------------+
    any state --device FLAG_FAULT / fault() / mismatch--> FAULT --reset(now, reason)--> IDLE

Per cycle the runner calls, in this order::

    ok = sup.check_inputs(now, sample)    # False: do not call the control law
    u = sup.command(now, u_raw, sample)   # u_raw None when the law was not called; ALWAYS send u
    sup.end_cycle(now, overrun)

What "never exceeds a limit" means exactly (IEEE double arithmetic, as a test evaluates it):

* every command that leaves (:meth:`Supervisor.command`) has shape (n_dof,), is finite and has
  ``abs(u[j]) <= torque_max[j]``;
* two consecutive commands that leave while the state is RUNNING at both calls satisfy
  ``abs(u_k[j] - u_{k-1}[j]) <= torque_rate_max[j] * period`` (the first RUNNING command after ``start`` is
  measured from the stop reaction sent in READY, so the torque ramps up);
* outside RUNNING (and in the cycle a stop happens) the command is the stop reaction: zero, or
  ``-B[j] * qd[j]`` clipped to ``±torque_max[j]`` (zero in every joint when the sample is None or a q̇ is
  non-finite). A stop may drop the torque to zero at once: the rate limit bounds the controller, not the
  stop.
"""

from __future__ import annotations

import math

import numpy as np

from .._validate import ConfigError
from .limits import RtLimits
from .types import FLAG_FAULT, FLAG_RESET, FLAG_SAFE, Event, Sample, State

_RUNNING = State.RUNNING
_READY = State.READY
_IDLE = State.IDLE
_STOP = State.PROTECTIVE_STOP
_FAULT = State.FAULT
_isfinite = math.isfinite
_nextafter = math.nextafter

#: at most this many notes are kept (the rest are only counted in ``counters["notes_dropped"]``)
MAX_NOTES = 10_000
#: a new sample whose q moved more than sensor_jump_factor * velocity_max * Δt + JUMP_SLACK [rad] is implausible
JUMP_SLACK = 1e-6
#: a repeated reading counts as stuck when the reported q̇ would have moved q by more than this [rad]
STUCK_EPS = 1e-9


class TransitionError(RuntimeError):
    """A state change was refused (wrong state for ``arm``/``start``/``reset``, or a reset without a reason)."""


def _joint(j: int) -> str:
    return f"joint {j + 1}"


class Supervisor:
    """The latched safety state machine between a control law and a device.

    Parameters
    ----------
    limits : RtLimits
        The limits to enforce (from the manufacturer's risk file).
    n_dof : int
        The number of joints; must equal ``limits.n_dof`` (else :class:`ConfigError`).
    period : float
        The control period [s] (rate limits and staleness are measured in it); must be below
        ``limits.heartbeat_timeout``.

    Notes
    -----
    Triggers, while RUNNING (each one a transition to PROTECTIVE_STOP, logged as an
    :class:`aan.rt.types.Event` whose cause names the check, the joint and the value); k = stale_periods:

    * in ``check_inputs``, reaction in the same cycle: a non-finite q, q̇, other x entry or τ_meas; more
      than k consecutive cycles without a new sample (None, or ``seq`` not above the last one); a sample
      received more than k periods ago (``now - t_host > k * period``, when ``t_host > 0``); q_j outside
      [hard_lo_j, hard_hi_j]; |q̇_j| > velocity_max_j; |τ_meas_j| > interaction_max_j; FLAG_SAFE for more
      than k consecutive RUNNING cycles; an implausible jump of q between two samples (a spike), or more
      than k samples with bit-identical readings while q̇ says the joints move (a stuck sensor; see
      :meth:`_plausible`);
    * in ``command``, reaction in the same cycle: a non-finite raw command; |u_raw_j| > torque_trip_j;
      |u_raw_j(k) - u_raw_j(k-1)| > torque_rate_trip_j * period (consecutive RUNNING cycles);
    * in ``end_cycle``, reaction in the next cycle: more than overrun_budget overruns within the last
      overrun_window RUNNING cycles;
    * ``trip(now, cause)`` at any time (also from READY), reaction at the next ``command``.

    A value exactly on a limit is not a violation.

    FAULT (from any state): the sample has ``FLAG_FAULT`` or the wrong size, the controller's command has
    the wrong shape, or :meth:`fault` is called (e.g. the controller raised).

    A RUNNING cycle whose inputs were not accepted (``check_inputs`` returned False without a stop: a
    missing sample within the staleness tolerance) or whose ``u_raw`` is None sends the stop reaction
    *through* the rate limiter (a ramp towards it, never a hold), counted in ``counters["skipped"]``.
    """

    def __init__(self, limits: RtLimits, n_dof: int, period: float):
        if not isinstance(limits, RtLimits):
            raise ConfigError(f"limits must be an RtLimits, got {type(limits).__name__}")
        if isinstance(n_dof, bool) or not isinstance(n_dof, (int, np.integer)) or n_dof < 1:
            raise ConfigError(f"n_dof must be an integer >= 1, got {n_dof!r}")
        n = int(n_dof)
        if limits.n_dof != n:
            raise ConfigError(f"config mismatch: the limits have {limits.n_dof} joints, the robot {n}")
        p = float(period)
        if not (math.isfinite(p) and p > 0.0):
            raise ConfigError(f"period must be a finite number > 0 [s], got {period!r}")
        if not limits.heartbeat_timeout > p:
            raise ConfigError(f"heartbeat_timeout ({limits.heartbeat_timeout} s) must exceed the control period "
                              f"({p} s)")
        self._limits = limits
        self._n = n
        self._period = p
        self._tmax = list(limits.torque_max)
        self._dmax = [r * p for r in limits.torque_rate_max]
        self._trip = list(limits.torque_trip)
        self._rtrip = [r * p for r in limits.torque_rate_trip]
        self._hlo = list(limits.position_hard_lo)
        self._hhi = list(limits.position_hard_hi)
        self._slo = list(limits.position_soft_lo)
        self._shi = list(limits.position_soft_hi)
        self._vmax = list(limits.velocity_max)
        self._imax = list(limits.interaction_max)
        self._damping = list(limits.damping)
        self._zero_reaction = limits.stop_reaction == "zero"
        self._k = limits.stale_periods
        self._max_age = limits.stale_periods * p
        self._budget = limits.overrun_budget
        self._window = limits.overrun_window

        self._state = _IDLE
        self._events: list[Event] = []
        self._notes: list[Event] = []
        self._last = [0.0] * n
        self._prev_raw = None
        self._inputs_ok = False
        self._checked = None  # the sample check_inputs saw this cycle
        self._checked_x = None  # its x as a list of floats
        self._last_seq = None
        self._miss = 0
        self._safe_cycles = 0
        self._prev_sample = None  # (x, tau, t, trial) of the last new sample, for the plausibility checks
        self._jump = limits.sensor_jump_factor
        self._stuck = 0
        self._soft_out = [0] * n
        self._ring = bytearray(self._window)
        self._ring_i = 0
        self._ring_sum = 0
        self._c_sat = self._c_rate = self._c_soft = self._c_stops = self._c_faults = 0
        self._c_overruns = self._c_skipped = self._c_missed = self._c_dropped = 0

    # ------------------------------------------------------------------ properties
    @property
    def state(self) -> State:
        """The current state."""
        return self._state

    @property
    def events(self) -> list[Event]:
        """Every transition so far, oldest first (a copy)."""
        return list(self._events)

    @property
    def notes(self) -> list[Event]:
        """Non-transition notes (soft-limit excursions, refused or redundant requests), ``from == to``."""
        return list(self._notes)

    @property
    def counters(self) -> dict[str, int]:
        """Plain-int counters.

        ``saturations``, ``rate_limited``, ``soft_limited``: RUNNING cycles in which saturation, the rate
        limiter or a soft limit changed a joint's command; ``stops``: transitions to PROTECTIVE_STOP;
        ``faults``: transitions to FAULT; ``overruns``: overruns reported to ``end_cycle``; ``skipped``:
        RUNNING cycles without an accepted controller command; ``missed_samples``: cycles without a new
        sample; ``notes_dropped``: notes beyond :data:`MAX_NOTES`.
        """
        return {"saturations": self._c_sat, "rate_limited": self._c_rate, "soft_limited": self._c_soft,
                "stops": self._c_stops, "faults": self._c_faults, "overruns": self._c_overruns,
                "skipped": self._c_skipped, "missed_samples": self._c_missed, "notes_dropped": self._c_dropped}

    @property
    def last_command(self) -> np.ndarray:
        """The last command that left :meth:`command` (n_dof,) [N m] (zeros before the first)."""
        return np.array(self._last)

    @property
    def limits(self) -> RtLimits:
        return self._limits

    @property
    def n_dof(self) -> int:
        return self._n

    @property
    def period(self) -> float:
        """The control period [s]."""
        return self._period

    @property
    def heartbeat_timeout(self) -> float:
        """The device-side watchdog time to configure on the device [s] (carried, not enforced here)."""
        return self._limits.heartbeat_timeout

    def summary(self) -> dict:
        """State, counters, events and notes as JSON-safe values (for a run's log)."""
        return {"state": self._state.value, "counters": self.counters,
                "events": [e.as_dict() for e in self._events], "notes": [e.as_dict() for e in self._notes]}

    # ------------------------------------------------------------------ transitions
    def _go(self, now: float, to: State, cause: str) -> None:
        self._events.append(Event(float(now), self._state.value, to.value, cause))
        self._state = to
        if to is _STOP:
            self._c_stops += 1
        elif to is _FAULT:
            self._c_faults += 1
        self._inputs_ok = False
        self._prev_raw = None

    def _note(self, now: float, cause: str) -> None:
        if len(self._notes) < MAX_NOTES:
            self._notes.append(Event(float(now), self._state.value, self._state.value, cause))
        else:
            self._c_dropped += 1

    def arm(self, now: float, cause: str = "armed") -> None:
        """IDLE → READY (the device and the limits were checked). Refused (TransitionError) elsewhere."""
        if self._state is not _IDLE:
            self._note(now, f"arm refused in {self._state.value}")
            raise TransitionError(f"arm refused: the supervisor is {self._state.value}, arm needs IDLE")
        self._go(now, _READY, cause)

    def start(self, now: float, cause: str = "started") -> None:
        """READY → RUNNING. Clears the overrun window, the raw-command history and the FLAG_SAFE count.

        The first RUNNING command is rate-limited from the last command sent (the READY stop reaction).
        Refused (TransitionError) outside READY.
        """
        if self._state is not _READY:
            self._note(now, f"start refused in {self._state.value}")
            raise TransitionError(f"start refused: the supervisor is {self._state.value}, start needs READY"
                                  + (" (reset it first)" if self._state in (_STOP, _FAULT) else ""))
        self._ring = bytearray(self._window)
        self._ring_i = 0
        self._ring_sum = 0
        self._safe_cycles = 0
        self._soft_out = [0] * self._n
        self._go(now, _RUNNING, cause)

    def reset(self, now: float, reason: str) -> None:
        """Leave a latched state: PROTECTIVE_STOP → READY, FAULT → IDLE (then arm again).

        Parameters
        ----------
        now : float
            Host time [s].
        reason : str
            Why the stop may be cleared and by whom (non-empty; logged in the event's cause).

        Raises
        ------
        TransitionError
            Without a non-empty reason, or in any state other than PROTECTIVE_STOP and FAULT.
        """
        if not isinstance(reason, str) or not reason.strip():
            self._note(now, "reset refused: no reason given")
            raise TransitionError("reset refused: a non-empty reason is required (who cleared the stop, and why)")
        if self._state is _STOP:
            self._go(now, _READY, f"reset: {reason.strip()}")
        elif self._state is _FAULT:
            self._go(now, _IDLE, f"reset: {reason.strip()}")
        else:
            self._note(now, f"reset refused in {self._state.value}")
            raise TransitionError(f"reset refused: the supervisor is {self._state.value}; only PROTECTIVE_STOP "
                                  "or FAULT can be reset")

    def trip(self, now: float, cause: str) -> None:
        """External protective-stop request (operator e-stop, killed device, ...).

        RUNNING or READY → PROTECTIVE_STOP (latched); in IDLE, PROTECTIVE_STOP or FAULT it only adds a note.
        The next command that leaves is the stop reaction.
        """
        cause = f"trip: {cause}" if isinstance(cause, str) and cause.strip() else "trip: (no cause given)"
        if self._state is _RUNNING or self._state is _READY:
            self._go(now, _STOP, cause)
        else:
            self._note(now, f"{cause} (ignored in {self._state.value})")

    def fault(self, now: float, cause: str) -> None:
        """An internal error (the controller raised, a config mismatch, ...): any state → FAULT (latched)."""
        cause = cause if isinstance(cause, str) and cause.strip() else "fault: (no cause given)"
        if self._state is not _FAULT:
            self._go(now, _FAULT, cause)
        else:
            self._note(now, f"{cause} (already FAULT)")

    # ------------------------------------------------------------------ per cycle
    def check_inputs(self, now: float, sample: Sample | None) -> bool:
        """Check this cycle's sample; stop on a violation while RUNNING.

        Parameters
        ----------
        now : float
            Host monotonic time [s].
        sample : Sample or None
            The newest sample, or None when nothing arrived.

        Returns
        -------
        bool
            True only when the state is RUNNING and a new sample passed every check: only then may the
            runner call the control law. A violation while RUNNING is a PROTECTIVE_STOP in this cycle
            (FLAG_FAULT or a wrong-sized sample a FAULT, in any state); outside RUNNING nothing else changes.
        """
        self._inputs_ok = False
        self._checked = sample
        self._checked_x = None
        state = self._state
        n = self._n
        k = self._k
        if sample is None:
            self._miss += 1
            self._c_missed += 1
            if self._miss > k and state is _RUNNING:
                self._go(now, _STOP, f"stale input: no new sample for {self._miss} cycles (stale_periods = {k})")
            return False
        x = sample.x
        tau = sample.tau_meas
        try:
            if type(x) is np.ndarray and x.ndim == 1:
                xl = x.tolist()
            else:
                xl = [float(v) for v in x]
            if type(tau) is np.ndarray and tau.ndim == 1:
                tl = tau.tolist()
            else:
                tl = [float(v) for v in tau]
        except (TypeError, ValueError) as exc:
            if state is not _FAULT:
                self.fault(now, f"config mismatch: unreadable sample ({type(exc).__name__})")
            return False
        if len(tl) != n or len(xl) < 2 * n:
            if state is not _FAULT:
                self.fault(now, f"config mismatch: sample has {len(tl)} torques and {len(xl)} states, "
                                f"the supervisor expects {n} and at least {2 * n}")
            return False
        self._checked_x = xl
        flags = sample.flags
        if flags & FLAG_FAULT:
            if state is not _FAULT:
                self.fault(now, "device fault: the device reports FLAG_FAULT")
            return False
        seq = sample.seq
        last = self._last_seq
        if last is None or seq > last or (flags & FLAG_RESET and seq != last):
            self._last_seq = seq
            self._miss = 0
            fresh = True
        else:
            self._miss += 1
            self._c_missed += 1
            fresh = False

        cause = None
        s = sum(xl) + sum(tl)
        if not s - s == 0.0:  # NaN or inf somewhere (or a finite overflow: looked at one by one)
            for j in range(n):
                if not _isfinite(xl[j]):
                    cause = f"non-finite sensor: q of {_joint(j)} is {xl[j]}"
                    break
                if not _isfinite(xl[n + j]):
                    cause = f"non-finite sensor: qd of {_joint(j)} is {xl[n + j]}"
                    break
                if not _isfinite(tl[j]):
                    cause = f"non-finite sensor: tau_meas of {_joint(j)} is {tl[j]}"
                    break
            else:
                for i in range(2 * n, len(xl)):
                    if not _isfinite(xl[i]):
                        cause = f"non-finite sensor: x[{i}] is {xl[i]}"
                        break
        if cause is None:
            if self._miss > k:
                cause = f"stale input: no new sample for {self._miss} cycles (stale_periods = {k})"
            else:
                th = sample.t_host
                if th > 0.0 and now - th > self._max_age:
                    cause = (f"stale input: sample received {1e3 * (now - th):.3g} ms ago, more than "
                             f"{k} periods")
        if cause is None:
            hlo, hhi, vmax, imax = self._hlo, self._hhi, self._vmax, self._imax
            for j in range(n):
                q = xl[j]
                if q < hlo[j] or q > hhi[j]:
                    cause = (f"hard position limit: {_joint(j)} q = {q:.6g} rad outside "
                             f"[{hlo[j]:.6g}, {hhi[j]:.6g}]")
                    break
                v = xl[n + j]
                if v > vmax[j] or v < -vmax[j]:
                    cause = f"velocity limit: {_joint(j)} |qd| = {abs(v):.6g} rad/s > {vmax[j]:.6g}"
                    break
                t = tl[j]
                if t > imax[j] or t < -imax[j]:
                    cause = f"interaction torque limit: {_joint(j)} |tau_meas| = {abs(t):.6g} N m > {imax[j]:.6g}"
                    break
        if fresh:
            # after the limits, so that a reading beyond a limit is reported as such
            why = self._plausible(sample, xl, tl, flags)
            cause = cause if cause is not None else why
        if state is _RUNNING:
            if flags & FLAG_SAFE:
                self._safe_cycles += 1
                if cause is None and self._safe_cycles > k:
                    cause = (f"device safe reaction: FLAG_SAFE for {self._safe_cycles} cycles "
                             f"(stale_periods = {k})")
            else:
                self._safe_cycles = 0
            if cause is not None:
                self._go(now, _STOP, cause)
                return False
            if fresh:
                self._inputs_ok = True
                return True
        return False

    def _plausible(self, sample, xl, tl, flags):
        """Consistency of a new sample with the last one (None, or the cause of a stop).

        * **jump**: |q_j − q_j,prev| > sensor_jump_factor · velocity_max_j · Δt + JUMP_SLACK, with Δt the device time
          between the two samples: no joint within its velocity limit moves that far (a spiking sensor);
        * **stuck**: x and τ_meas bit-identical to the previous sample while the reported q̇ says q should
          have moved by more than STUCK_EPS, for more than k consecutive samples (a frozen sensor).

        The baseline restarts at a reset sample or a new trial.
        """
        n = self._n
        prev = self._prev_sample
        t, trial = sample.t, sample.trial
        self._prev_sample = (xl, tl, t, trial)
        if prev is None or flags & FLAG_RESET or prev[3] != trial:
            self._stuck = 0
            return None
        pxl, ptl, pt, _ = prev
        dt = t - pt
        if not dt > 0.0:
            return None
        vmax, jf = self._vmax, self._jump
        for j in range(n):
            dq = xl[j] - pxl[j]
            lim = jf * vmax[j] * dt + JUMP_SLACK
            if dq > lim or dq < -lim:
                return (f"implausible sensor jump: {_joint(j)} q moved {abs(dq):.6g} rad in {1e3 * dt:.3g} ms "
                        f"(more than {jf:g} x velocity_max x dt)")
        if xl == pxl and tl == ptl:
            moving = False
            for j in range(n):
                if abs(xl[n + j]) * dt > STUCK_EPS:
                    moving = True
                    break
            if moving:
                self._stuck += 1
                if self._stuck > self._k:
                    return (f"stuck sensor: {self._stuck} samples with identical readings while qd says the "
                            f"joints move (stale_periods = {self._k})")
                return None
        self._stuck = 0
        return None

    def _reaction(self, xl) -> list:
        """The stop reaction: zero, or −B q̇ clipped to ±torque_max (zero without a finite q̇)."""
        n = self._n
        if self._zero_reaction or xl is None:
            return [0.0] * n
        qd = xl[n: 2 * n]
        for v in qd:
            if not _isfinite(v):
                return [0.0] * n
        out = []
        for j in range(n):
            u = -self._damping[j] * qd[j]
            m = self._tmax[j]
            out.append(m if u > m else (-m if u < -m else u + 0.0))
        return out

    def _sample_x(self, sample):
        """``sample.x`` as a list of floats; None without a sample or when it is unreadable or mis-sized."""
        if sample is None:
            return None
        if sample is self._checked:
            return self._checked_x  # None when check_inputs rejected its size
        try:
            x = sample.x
            xl = x.tolist() if type(x) is np.ndarray and x.ndim == 1 else [float(v) for v in x]
            ok = len(sample.tau_meas) == self._n and len(xl) >= 2 * self._n
        except (TypeError, ValueError, AttributeError):
            return None
        return xl if ok else None

    def command(self, now: float, u_raw, sample: Sample | None) -> np.ndarray:
        """The command that leaves the supervisor this cycle (always send it).

        Parameters
        ----------
        now : float
            Host time [s].
        u_raw : array_like (n_dof,) or None
            The control law's command [N m]; None when the law was not called. Used only when this cycle's
            ``check_inputs`` returned True.
        sample : Sample or None
            This cycle's sample (its q for the soft limits, its q̇ for the damping reaction).

        Returns
        -------
        ndarray (n_dof,)
            A finite command with ``|u_j| <= torque_max_j`` [N m]. While RUNNING: the raw command after
            the trip checks (a violation is a stop in this cycle), the soft position limits (the outward
            component removed beyond a soft limit), the rate limiter (relative to the last command that
            left) and saturation. Otherwise the stop reaction. Never a hold of the last command.
        """
        n = self._n
        out = None
        if self._state is _RUNNING:
            xl = self._sample_x(sample)
            if self._inputs_ok and u_raw is not None:
                ul = self._raw(now, u_raw)
                if ul is not None:
                    out = self._limit(now, ul, xl)
            else:
                self._c_skipped += 1
                self._prev_raw = None
                out = self._limit(now, self._reaction(xl), xl)
        if out is None:  # not RUNNING, or stopped in this cycle
            out = self._reaction(self._sample_x(sample))
            self._prev_raw = None
        self._last = out
        return np.array(out)

    def _raw(self, now, u_raw):
        """The raw command as a list of floats, or None after a stop/fault it caused."""
        n = self._n
        try:
            if type(u_raw) is np.ndarray:
                if u_raw.shape != (n,):
                    self.fault(now, f"config mismatch: the controller returned shape {u_raw.shape}, expected ({n},)")
                    return None
                ul = u_raw.tolist()
            else:
                ul = [float(v) for v in u_raw]
                if len(ul) != n:
                    self.fault(now, f"config mismatch: the controller returned {len(ul)} values, expected {n}")
                    return None
        except (TypeError, ValueError) as exc:
            self.fault(now, f"config mismatch: unreadable controller command ({type(exc).__name__})")
            return None
        s = sum(ul)
        if not s - s == 0.0:
            for j in range(n):
                if not _isfinite(ul[j]):
                    self._go(now, _STOP, f"non-finite command: the controller's u of {_joint(j)} is {ul[j]}")
                    return None
        trip = self._trip
        for j in range(n):
            u = ul[j]
            if u > trip[j] or u < -trip[j]:
                self._go(now, _STOP, f"torque trip: the controller's |u| of {_joint(j)} = {abs(u):.6g} N m "
                                     f"> torque_trip {trip[j]:.6g}")
                return None
        prev = self._prev_raw
        if prev is not None:
            rtrip = self._rtrip
            for j in range(n):
                d = ul[j] - prev[j]
                if d > rtrip[j] or d < -rtrip[j]:
                    self._go(now, _STOP, f"torque rate trip: the controller's u of {_joint(j)} changed by "
                                         f"{abs(d):.6g} N m in one period > {rtrip[j]:.6g}")
                    return None
        self._prev_raw = ul
        return ul

    def _limit(self, now, ul, xl) -> list:
        """Soft position limits, rate limiter, saturation (the RUNNING path); a new list."""
        n = self._n
        ul = list(ul)
        if xl is not None:
            slo, shi, out = self._slo, self._shi, self._soft_out
            soft = False
            for j in range(n):
                q = xl[j]
                if q > shi[j]:
                    if out[j] != 1:
                        out[j] = 1
                        self._note(now, f"soft position limit: {_joint(j)} q = {q:.6g} rad above {shi[j]:.6g}; "
                                        "outward torque removed")
                    if ul[j] > 0.0:
                        ul[j] = 0.0
                        soft = True
                elif q < slo[j]:
                    if out[j] != -1:
                        out[j] = -1
                        self._note(now, f"soft position limit: {_joint(j)} q = {q:.6g} rad below {slo[j]:.6g}; "
                                        "outward torque removed")
                    if ul[j] < 0.0:
                        ul[j] = 0.0
                        soft = True
                else:
                    out[j] = 0
            if soft:
                self._c_soft += 1
        last, dmax, tmax = self._last, self._dmax, self._tmax
        rated = sat = False
        for j in range(n):
            u = ul[j]
            lj = last[j]
            dj = dmax[j]
            d = u - lj
            if d > dj:
                u = lj + dj
                while u - lj > dj:
                    u = _nextafter(u, lj)
                rated = True
            elif d < -dj:
                u = lj - dj
                while lj - u > dj:
                    u = _nextafter(u, lj)
                rated = True
            m = tmax[j]
            if u > m:
                u = m
                sat = True
            elif u < -m:
                u = -m
                sat = True
            ul[j] = u
        if rated:
            self._c_rate += 1
        if sat:
            self._c_sat += 1
        return ul

    def end_cycle(self, now: float, overrun: bool) -> None:
        """Close the cycle: count a deadline overrun; more than ``overrun_budget`` within the last
        ``overrun_window`` RUNNING cycles (since ``start``) is a PROTECTIVE_STOP (its reaction leaves in the
        next cycle, this cycle's command has already been sent)."""
        self._inputs_ok = False
        self._checked = None
        self._checked_x = None
        o = 1 if overrun else 0
        self._c_overruns += o
        if self._state is _RUNNING:
            i = self._ring_i
            self._ring_sum += o - self._ring[i]
            self._ring[i] = o
            self._ring_i = i + 1 if i + 1 < self._window else 0
            if self._ring_sum > self._budget:
                self._go(now, _STOP, f"overrun budget: {self._ring_sum} deadline overruns in the last "
                                     f"{self._window} cycles > {self._budget}")
