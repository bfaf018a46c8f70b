"""The runner: a controller at a fixed period against a device, behind the supervisor, with timing statistics.

Timing follows CORC and ros2_control: absolute deadlines t₀ + c·period (never "sleep one period", which
drifts), a sleep to shortly before each deadline and a spin for the last part (``spin``), the controller's
compiled law once per period, and the supervisor's checks every cycle. Where the OS permits, the loop runs
under ``SCHED_FIFO`` with its memory locked (``mlockall``) and the garbage collector paused; otherwise it
warns once and runs.

Per cycle (:meth:`Runner.run`):

1. wait for the deadline (``mode="realtime"``) or for the device's next sample (``"lockstep"``: the device
   advances one period per command, deterministic, for tests);
2. ``supervisor.check_inputs`` on the newest sample (a non-finite, stale or out-of-limit reading stops in this
   cycle, and the law is not called);
3. the law's raw command (:meth:`aan.rt.controller.RtController.compute`);
4. ``supervisor.command``: the command that leaves (limited while running; the stop reaction otherwise);
5. the device write, the controller's commit (summary, observer), ``supervisor.end_cycle`` with the overrun.

A cycle without a new sample (real time: none arrived since the last cycle) does not call the law; the supervisor
then moves the command toward its stop reaction within the rate limit, and more than ``stale_periods`` such
cycles in a row stop the run. Adaptation runs between trials with the device paused (its safe reaction on), off
the critical path.
"""

from __future__ import annotations

import ctypes
import gc
import math
import os
import sys
import time
import warnings
from dataclasses import dataclass, field

import numpy as np

from .._validate import ConfigError, choice, positive
from .types import State

_WARNED: set[str] = set()

#: the interpreter's thread switch interval during a real-time trial [s] (default 5 ms: a thread in the same
#: process, e.g. the fault proxy, could wait that long for the GIL)
SWITCH_INTERVAL = 2e-4


def _warn_once(key: str, msg: str) -> None:
    if key not in _WARNED:
        _WARNED.add(key)
        warnings.warn(msg, RuntimeWarning, stacklevel=3)


def realtime_setup(priority: int | None = 80, lock_memory: bool = True) -> dict:
    """Ask for ``SCHED_FIFO`` at ``priority`` and lock the process's memory; report what was granted.

    Without the privilege (``CAP_SYS_NICE``, ``RLIMIT_MEMLOCK``) each request warns once and the loop runs anyway.
    """
    got = {"sched_fifo": False, "mlockall": False}
    if priority is not None:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(int(priority)))
            got["sched_fifo"] = True
        except (AttributeError, PermissionError, OSError) as exc:
            _warn_once("fifo", f"SCHED_FIFO not granted ({exc}); running with the default scheduler "
                               "(timing will show more jitter)")
    if lock_memory:
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            if libc.mlockall(3) == 0:  # MCL_CURRENT | MCL_FUTURE
                got["mlockall"] = True
            else:
                _warn_once("mlock", f"mlockall refused ({os.strerror(ctypes.get_errno())}); memory may page")
        except (OSError, AttributeError) as exc:
            _warn_once("mlock", f"mlockall unavailable ({exc}); memory may page")
    return got


def _percentiles(a_us: np.ndarray) -> dict:
    if a_us.size == 0:
        return {"p50_us": None, "p99_us": None, "p999_us": None, "max_us": None}
    p = np.percentile(a_us, [50, 99, 99.9])
    return {"p50_us": float(p[0]), "p99_us": float(p[1]), "p999_us": float(p[2]), "max_us": float(a_us.max())}


@dataclass(frozen=True)
class RunnerOptions:
    """How the runner drives the device.

    Attributes
    ----------
    period : float
        Control period [s] (default 1 ms).
    mode : {"lockstep", "realtime"}
        ``lockstep``: the device advances one period per command (deterministic; a lost packet costs a retry).
        ``realtime``: the loop runs on the wall clock with absolute deadlines.
    spin : float
        The last part of each period is spent spinning rather than sleeping [s] (sleep wakes late by ~50–100 µs).
    priority : int or None
        ``SCHED_FIFO`` priority to ask for (None: do not ask).
    lock_memory : bool
        Ask for ``mlockall``.
    read_timeout : float
        Lockstep: how long to wait for the device's next sample before re-sending the command [s].
    retries : int
        Lockstep: re-sends before the runner stops the run (the device does not answer).
    linger : float
        After a protective stop, keep commanding the stop reaction this long before pausing the device [s].
    """

    period: float = field(default=1e-3, metadata={"unit": "s"})
    mode: str = "realtime"
    spin: float = field(default=2e-4, metadata={"unit": "s"})
    priority: int | None = 80
    lock_memory: bool = True
    read_timeout: float = field(default=0.2, metadata={"unit": "s"})
    retries: int = 5
    linger: float = field(default=0.2, metadata={"unit": "s"})

    def __post_init__(self):
        positive("period", self.period)
        choice("mode", self.mode, ("lockstep", "realtime"))
        if not 0 <= self.spin < self.period:
            raise ConfigError(f"spin must lie in [0, period), got {self.spin}")
        positive("read_timeout", self.read_timeout)
        positive("linger", self.linger)


@dataclass(frozen=True)
class ProcessFault:
    """A fault the runner injects in itself: ``kind`` in {"kill-device", "stall-controller", "heartbeat-loss"},
    at run time ``at`` [s] (from the start of the run); ``duration`` [s]: how long the controller stalls (one
    sleep in one cycle), or how long no command is sent (heartbeat loss; inf: to the end)."""

    kind: str
    at: float
    duration: float = math.inf

    @classmethod
    def from_spec(cls, f) -> "ProcessFault":
        """From a parsed ``aan.rt.faults.FaultSpec`` of the process group."""
        if f.kind == "stall-controller":
            return cls(f.kind, f.start, f.params["duration"])
        return cls(f.kind, f.start, f.end - f.start)


_COLS_FIXED = ("cycle", "trial", "m", "t_host", "t_dev", "seq", "sample_age_us", "state", "wake_late_us",
               "compute_us", "overrun", "law_called", "flags", "written")
_STATE_CODE = {s: i for i, s in enumerate(State)}


class CycleLog:
    """Every cycle's sensors, commands, supervisor state and timing, preallocated (no allocation in the loop)."""

    def __init__(self, capacity: int, nxp: int, n_dof: int, nu: int, state_names):
        self.names = (_COLS_FIXED + tuple(f"x_{s}" for s in state_names) + tuple(f"tau_meas{j + 1}" for j in range(n_dof))
                      + tuple(f"u_raw{j + 1}" for j in range(nu)) + tuple(f"u{j + 1}" for j in range(nu)))
        self.data = np.full((max(int(capacity), 1), len(self.names)), np.nan)
        self.n = 0
        self.nxp, self.n_dof, self.nu = nxp, n_dof, nu
        self._o = len(_COLS_FIXED)

    def add(self, cycle, trial, m, t_host, sample, state, late, compute, overrun, law_called, u_raw, u, written,
            now=None):
        """One cycle; ``t_host`` is the run's time [s], ``now`` the absolute host time of the cycle (for the age of
        the sample, whose ``t_host`` is absolute)."""
        if self.n >= self.data.shape[0]:
            self.data = np.concatenate([self.data, np.full_like(self.data, np.nan)])
        row = self.data[self.n]
        row[0], row[1], row[2], row[3] = cycle, trial, m, t_host
        if sample is not None:
            age = 1e6 * (now - sample.t_host) if (sample.t_host and now is not None) else np.nan
            row[4], row[5], row[6] = sample.t, sample.seq, age
            o = self._o
            row[o:o + self.nxp] = sample.x
            row[o + self.nxp:o + self.nxp + self.n_dof] = sample.tau_meas
            row[12] = sample.flags
        row[7], row[8], row[9], row[10], row[11] = _STATE_CODE[state], late, compute, overrun, law_called
        row[13] = written
        o = self._o + self.nxp + self.n_dof
        row[o:o + self.nu] = u_raw
        row[o + self.nu:o + 2 * self.nu] = u
        self.n += 1

    def column(self, name: str) -> np.ndarray:
        return self.data[: self.n, self.names.index(name)]

    def table(self):
        import pyarrow as pa

        cols = {}
        for j, name in enumerate(self.names):
            v = self.data[: self.n, j]
            if name in ("cycle", "trial", "m", "seq", "overrun", "law_called", "flags", "written"):
                cols[name] = pa.array(np.where(np.isfinite(v), v, -1).astype(np.int64))
            elif name == "state":
                cols[name] = pa.array([list(State)[int(c)].value for c in v])
            else:
                cols[name] = pa.array(v)
        return pa.table(cols)


@dataclass
class RtResult:
    """What a runtime run produced: the cycle log, the supervisor's events, timing, per-trial status."""

    log: CycleLog
    events: list
    state: str
    trials: list  #: per trial: {"trial", "status" ("ok" | "protective_stop" | "fault" | "not_run"), "cycles"}
    timing: dict
    counters: dict
    granted: dict
    limits: dict
    summaries: list = field(default_factory=list)
    meta: dict = field(default_factory=dict)

    def commands_over_limit(self, torque_max, torque_rate_max, period) -> int:
        """Commands in the log beyond |u| ≤ torque_max, or (between consecutive running cycles) beyond the rate
        limit — recomputed from the log, independently of the supervisor (0 for a correct run)."""
        u = self.log.data[: self.log.n, -self.log.nu:]
        st = self.log.column("state")
        lim = np.broadcast_to(np.asarray(torque_max, float), (self.log.nu,))
        bad = ~np.isfinite(u).all(axis=1) | (np.abs(u) > lim).any(axis=1)
        run = st == _STATE_CODE[State.RUNNING]
        both = run[1:] & run[:-1]
        rate = np.broadcast_to(np.asarray(torque_rate_max, float), (self.log.nu,)) * period
        jump = (np.abs(np.diff(u, axis=0)) > rate * (1 + 1e-12) + 1e-12).any(axis=1) & both
        return int(bad.sum() + jump.sum())

    def deadline_json(self) -> dict:
        return {**self.timing["latency"], "overruns": self.timing["overruns"]}

    def to_parquet(self, path) -> None:
        import json

        import pyarrow.parquet as pq

        t = self.log.table()
        meta = {"events": [e.as_dict() for e in self.events], "state": self.state, "trials": self.trials,
                "timing": self.timing, "limits": self.limits, "granted": self.granted, **self.meta}
        t = t.replace_schema_metadata({b"aan": json.dumps(meta, default=str).encode()})
        pq.write_table(t, str(path))


class Runner:
    """Drive ``device`` with ``controller`` (:class:`~aan.rt.controller.RtController`) behind ``supervisor``.

    Parameters
    ----------
    device : aan.rt.types.Device
    controller : RtController
    supervisor : aan.rt.supervisor.Supervisor
    options : RunnerOptions
    trials : int
        Trials to run (each: reset, the controller's row from its adapter, M + 1 control instants).
    q0, qd0 : array (n_dof,)
        Where each trial starts (``reset=True``) or the first one (``reset=False``: later trials continue).
    faults : sequence of ProcessFault
    on_kill : callable or None
        Called for a ``kill-device`` fault (the CLI kills the device process).
    progress : callable(trial, n_trials) or None
    on_start : callable(t_start) or None
        Called once with the run's time origin (``time.monotonic()``), from which the faults' times count.
    """

    def __init__(self, device, controller, supervisor, options: RunnerOptions, *, trials: int, q0, qd0,
                 reset: bool = True, faults=(), on_kill=None, progress=None, on_start=None):
        self.device, self.ctl, self.sup, self.opt = device, controller, supervisor, options
        info = device.info()
        robot = controller.robot
        if info.n_dof != robot.n_dof or info.nxp != robot.nx:
            raise ConfigError(f"the device is a {info.robot} with {info.n_dof} joints and {info.nxp} states; the "
                              f"controller's robot {type(robot).__name__} has {robot.n_dof} and {robot.nx}")
        if abs(controller.period - options.period) > 1e-12:
            raise ConfigError(f"controller period {controller.period} s differs from the runner's {options.period} s")
        if abs(info.period - options.period) > 1e-12:
            raise ConfigError(f"the device expects a control period of {info.period} s, the runner has "
                              f"{options.period} s")
        if isinstance(trials, bool) or int(trials) != trials or trials < 1:
            raise ConfigError(f"trials must be an integer >= 1, got {trials!r}")
        self.trials = int(trials)
        n = robot.n_dof
        self.q0 = np.broadcast_to(np.asarray(q0, float), (n,)).copy()
        self.qd0 = np.broadcast_to(np.asarray(qd0, float), (n,)).copy()
        if not (np.all(np.isfinite(self.q0)) and np.all(np.isfinite(self.qd0))):
            raise ConfigError("q0 and qd0 must be finite")
        self.reset_each = bool(reset)
        for f in faults:
            choice("process fault", f.kind, ("kill-device", "stall-controller", "heartbeat-loss"))
        self.faults = tuple(faults)
        self.on_kill = on_kill
        self.progress = progress
        self.on_start = on_start

    def _fault_active(self, kind: str, t_run: float) -> ProcessFault | None:
        """The fault of ``kind`` due at run time t_run: kill and stall from their time on (the caller fires them
        once), heartbeat loss within [at, at + duration)."""
        for f in self.faults:
            if f.kind == kind and t_run >= f.at and (kind != "heartbeat-loss" or t_run < f.at + f.duration):
                return f
        return None

    def run(self) -> RtResult:
        opt, ctl, sup, dev = self.opt, self.ctl, self.sup, self.device
        realtime = opt.mode == "realtime"
        granted = realtime_setup(opt.priority, opt.lock_memory) if realtime else {"sched_fifo": False,
                                                                                   "mlockall": False}
        M = ctl.n_cycles
        log = CycleLog(self.trials * (M + 1) + int(opt.linger / opt.period) + 16, ctl.nxp, ctl.n_dof, ctl.nu,
                       ctl.robot.state_names)
        late = np.zeros(log.data.shape[0])
        comp = np.zeros(log.data.shape[0])
        n_t = 0
        overruns = 0
        trials = [{"trial": i, "status": "not_run", "cycles": 0} for i in range(self.trials)]
        killed = stalled = False
        u_nan = np.full(ctl.nu, np.nan)
        period = opt.period
        t_start = time.monotonic()
        if self.on_start is not None:
            self.on_start(t_start)
        sup.arm(time.monotonic())
        gc_was = gc.isenabled()
        switch_was = sys.getswitchinterval()
        cycle = 0
        try:
            for i in range(self.trials):
                if sup.state not in (State.READY, State.RUNNING):
                    break
                # between trials: the device is paused (its safe reaction on), adaptation off the critical path
                ctl.params_for(i)
                x0 = np.concatenate([self.q0, self.qd0]) if (self.reset_each or i == 0) else np.zeros(0)
                first = dev.reset(i, x0)
                if first is None:
                    first = dev.read(timeout=opt.read_timeout)
                if first is None:
                    sup.fault(time.monotonic(), f"the device did not start trial {i + 1} (no sample after reset)")
                    trials[i]["status"] = "fault"
                    break
                ctl.begin_trial(i, first)
                if sup.state == State.READY:
                    sup.start(time.monotonic())
                if realtime:
                    gc.disable()
                    sys.setswitchinterval(SWITCH_INTERVAL)
                sample = first
                u_last = np.zeros(ctl.nu)
                u_raw = u_nan.copy()
                t0 = time.monotonic()
                deadline = t0
                m_done = -1
                stop_at = None
                status = "ok"
                c_trial = 0
                while True:
                    now = time.monotonic()
                    if realtime:
                        rem = deadline - now
                        if rem > opt.spin:
                            time.sleep(rem - opt.spin)
                        while time.monotonic() < deadline:
                            time.sleep(0)  # spin, but let other threads (a proxy, a logger) have the GIL
                        wake = time.monotonic()
                        lateness = wake - deadline
                    else:
                        wake = now
                        lateness = 0.0
                    t_run = wake - t_start
                    # injected process faults
                    f = self._fault_active("kill-device", t_run)
                    if f is not None and not killed:
                        killed = True
                        if self.on_kill is not None:
                            self.on_kill()
                    f = self._fault_active("stall-controller", t_run)
                    if f is not None and not stalled:
                        stalled = True
                        time.sleep(f.duration)
                    # the newest sample
                    if c_trial > 0:
                        if realtime:
                            s = dev.read(None)
                        else:
                            s = dev.read(timeout=opt.read_timeout)
                            tries = 0
                            while s is None and tries < opt.retries and not killed:
                                dev.write(u_last, safe=sup.state != State.RUNNING)  # a repeat: the same period
                                s = dev.read(timeout=opt.read_timeout)
                                tries += 1
                        if s is not None:
                            sample = s
                        elif not realtime:
                            sample = None
                    now = time.monotonic()
                    # True only when running with a new sample that passed every check (else: no law call)
                    ok = sup.check_inputs(now, sample)
                    m = m_done + 1
                    if ok and realtime:
                        m = min(int(round(sample.t / period)), M)
                    law = ok and m > m_done
                    if law:
                        u_raw = ctl.compute(sample, m).copy()
                    else:
                        u_raw = u_nan
                    # always within the limits; the stop reaction when not running (never the last command)
                    u = np.asarray(sup.command(now, u_raw if law else None, sample), float)
                    last = m >= M
                    running = sup.state == State.RUNNING
                    written = (not (law and last and not realtime)
                               and self._fault_active("heartbeat-loss", t_run) is None)
                    if written:
                        dev.write(u, safe=not running)
                    if law:
                        ctl.commit(u, m, advance=not last)
                        m_done = m
                    u_last = u
                    done = time.monotonic()
                    overrun = realtime and done > deadline + period
                    if overrun:
                        overruns += 1
                    sup.end_cycle(done, bool(overrun))
                    log.add(cycle, i, m if law else np.nan, wake - t_start, sample, sup.state, 1e6 * lateness,
                            1e6 * (done - wake), overrun, law, u_raw, u, written, now=now)
                    late[n_t], comp[n_t] = 1e6 * lateness, 1e6 * (done - wake)
                    n_t += 1
                    cycle += 1
                    c_trial += 1
                    if sup.state in (State.PROTECTIVE_STOP, State.FAULT):
                        if status == "ok":
                            status = "protective_stop" if sup.state == State.PROTECTIVE_STOP else "fault"
                            stop_at = done
                        if not realtime or killed or done - stop_at >= opt.linger:
                            break
                    elif law and last:
                        break
                    if realtime:
                        deadline += period
                        if done > deadline:  # overran: skip the missed deadlines, keep the grid
                            deadline += math.ceil((done - deadline) / period) * period
                    if realtime and c_trial > 4 * (M + 1) + 1000:
                        sup.trip(time.monotonic(), "the trial did not end (the device's time stopped advancing)")
                if gc_was:
                    gc.enable()
                sys.setswitchinterval(switch_was)
                trials[i]["status"] = status
                trials[i]["cycles"] = c_trial
                if not killed:
                    dev.pause()
                ctl.end_trial(complete=status == "ok")
                if self.progress is not None:
                    self.progress(i + 1, self.trials)
                if status != "ok":
                    break
        except KeyboardInterrupt:
            sup.trip(time.monotonic(), "interrupted by the operator (Ctrl-C)")
            try:
                dev.write(np.zeros(ctl.nu), safe=True)
                dev.pause()
            except Exception:  # noqa: BLE001 - the link may be gone; the device's watchdog covers it
                pass
            raise
        finally:
            if gc_was:
                gc.enable()
            sys.setswitchinterval(switch_was)
        timing = {"mode": opt.mode, "period_us": 1e6 * period, "cycles": n_t, "overruns": overruns,
                  "jitter": _percentiles(late[:n_t]) if realtime else _percentiles(np.zeros(0)),
                  "latency": _percentiles(comp[:n_t])}
        counters = dict(getattr(sup, "counters", {}))
        limits = sup.limits.as_dict() if hasattr(sup.limits, "as_dict") else {}
        return RtResult(log, list(sup.events), sup.state.value, trials, timing, counters, granted, limits,
                        summaries=list(ctl.history))
