"""A simulated device: any robot and patient of the project, integrated with the simulator's kernels.

:class:`SimulatedDevice` is a :class:`~aan.rt.types.Device` in the same process (lockstep: each
:meth:`~SimulatedDevice.write` advances the plant one control period with the command held, RK4 at the
device's step dt, exactly as ``simulate(control="zoh")`` does); :func:`serve` puts it behind the UDP wire
protocol (``docs/rt.md``), in lockstep or on its own real-time clock, with a heartbeat watchdog: when no
command arrives within ``heartbeat_timeout`` the device applies its safe reaction (zero torque, or bounded
damping τ = −B q̇) by itself and reports ``FLAG_SAFE`` until the next reset. It never holds the last command.
"""

from __future__ import annotations

import math
import time

import numpy as np

from .._validate import ConfigError, choice, multiple, positive
from .kernels import device_steps
from .types import FLAG_FAULT, FLAG_RESET, FLAG_SAFE, Device, DeviceInfo, Sample


def _one_row(name: str, a) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    if a.ndim == 2:
        if a.shape[0] != 1:
            raise ConfigError(f"{name} has {a.shape[0]} rows; a simulated device is one robot")
        a = a[0]
    if not np.all(np.isfinite(a)):
        raise ConfigError(f"{name} contains non-finite values")
    return np.ascontiguousarray(a.copy())


class SimulatedDevice(Device):
    """One robot with a patient strapped in, integrated at step ``dt`` and commanded every ``period``.

    Parameters
    ----------
    robot, patient, reference : aan parts
        The plant, the person (their kernel sees the task's reference, as in the simulator) and the task.
    dt : float
        Integration step [s] (the simulator's ``SimOptions.dt``).
    period : float
        Control period [s], an integer multiple of dt.
    robot_params : array, optional
        The plant's packed row (default ``robot.packed()``).
    safe_reaction : {"zero", "damping"}
        What the device applies when its watchdog trips or it is paused.
    damping : float or tuple
        B [N m s/rad] per joint of the damping reaction.
    torque_limit : float or tuple
        |u_j| the device's own reaction never exceeds [N m] (default: the robot's ``torque_limits``, else 50).
    heartbeat_timeout : float
        X [s]: the watchdog trips when no command arrived for longer (real-time mode).
    sensor_faults : sequence
        Objects with ``apply(sample, t) -> Sample`` (``aan.rt.faults.SensorFault``), applied to every sample.
    """

    def __init__(self, robot, patient, reference, *, dt: float, period: float, robot_params=None,
                 safe_reaction: str = "zero", damping=2.0, torque_limit=None, heartbeat_timeout: float = 0.02,
                 sensor_faults=()):
        n_sub = multiple("period", period, "dt", dt)
        choice("safe_reaction", safe_reaction, ("zero", "damping"))
        positive("heartbeat_timeout", heartbeat_timeout)
        if patient.adapter(1) is not None:
            raise ConfigError(f"{type(patient).__name__} changes across trials (it has an adapter); the simulated "
                              "device runs patients whose rows are fixed")
        if getattr(patient, "n_dof", robot.n_dof) != robot.n_dof:
            raise ConfigError(f"{type(patient).__name__} acts on {patient.n_dof} joints; "
                              f"{type(robot).__name__} has {robot.n_dof}")
        self.robot, self.patient, self.reference = robot, patient, reference
        self.dt, self.period, self.n_sub = float(dt), float(period), n_sub
        self.steps = device_steps(robot, patient, reference)
        self.pp = _one_row("robot params", robot.packed() if robot_params is None else robot_params)
        self.ph = _one_row("patient params", patient.packed())
        self.pref = _one_row("reference params", reference.packed())
        from ..sim.safety import SafetyConfig

        self.pw = np.ascontiguousarray(SafetyConfig().workspace_packed(robot), dtype=float)
        n = robot.n_dof
        self.n_dof, self.nxp = n, robot.nx
        self.n_th = n + len(getattr(patient, "signal_names", ()))
        lim = torque_limit if torque_limit is not None else tuple(
            v if math.isfinite(v) else 50.0 for v in robot.torque_limits)
        self.torque_limit = np.broadcast_to(np.asarray(lim, float), (n,)).copy()
        self.damping = np.broadcast_to(np.asarray(damping, float), (n,)).copy()
        if np.any(self.damping < 0) or np.any(self.torque_limit <= 0):
            raise ConfigError("damping must be >= 0 and torque_limit > 0 per joint")
        self.safe_reaction = safe_reaction
        self.heartbeat_timeout = float(heartbeat_timeout)
        self.sensor_faults = tuple(sensor_faults)
        self.x = np.zeros(self.nxp)
        self.th = np.zeros(self.n_th)
        self.k = 0
        self.trial = 0
        self.seq = 0
        self.flags = 0
        self.safe = False  #: the device's own safe reaction is active (latched until the next reset)
        self.failed = False
        self.started = False
        self._fresh = False
        self.u_applied = np.zeros(n)
        self.safe_log: list[tuple[float, str]] = []  #: (device time, cause) whenever the device went safe
        self._sample = None
        self._last_sent = None
        # compile (or load from the cache) now, not in the first period
        import numba as nb

        th = np.zeros(self.n_th)
        x = np.zeros(self.nxp)
        self.steps.device_advance.compile(tuple(nb.typeof(a) for a in (
            x, np.zeros(n), 0, 1, self.dt, 0.0, self.pp, self.ph, self.pref, self.pw, th)))
        self.steps.patient_at.compile(tuple(nb.typeof(a) for a in (x, 0, self.dt, 0.0, self.ph, self.pref, th)))

    # -- Device ---------------------------------------------------------------------------------------
    def info(self) -> DeviceInfo:
        return DeviceInfo(robot=type(self.robot).__name__, n_dof=self.n_dof, nxp=self.nxp, dt=self.dt,
                          period=self.period, state_names=tuple(self.robot.state_names),
                          extra={"patient": type(self.patient).__name__, "reference": type(self.reference).__name__})

    def reset(self, trial: int, x0) -> None:
        """Start trial ``trial``: from [q0, q̇0] (the device completes its own state, e.g. an SEA's motor
        angles, with ``robot.initial_state``), or, with an empty x0, from where the last trial ended."""
        x0 = np.asarray(x0, float).reshape(-1)
        n = self.n_dof
        if x0.size:
            if x0.size < 2 * n or not np.all(np.isfinite(x0[:2 * n])):
                raise ConfigError(f"reset needs finite [q0, qd0] ({2 * n} values), got {x0.tolist()}")
            full = self.robot.initial_state(x0[None, :n], x0[None, n:2 * n], self.pp[None, :])
            self.x[:] = np.asarray(full, float)[0]
        self.trial, self.k = int(trial), 0
        self.safe = self.failed = False
        self.started = True
        self.u_applied[:] = 0.0
        self.steps.patient_at(self.x, 0, self.dt, float(self.trial), self.ph, self.pref, self.th)
        self._emit(FLAG_RESET)

    def read(self, timeout: float | None = None) -> Sample | None:
        if not self._fresh:
            return None
        self._fresh = False
        return self._sample

    def write(self, u, *, safe: bool = False) -> None:
        """Lockstep: apply u for one period (unless the device's own safe reaction is active) and advance."""
        self.advance(np.asarray(u, float))

    def pause(self) -> None:
        self.started = False

    # -- the device's own behaviour -------------------------------------------------------------------
    def reaction(self) -> np.ndarray:
        """The device's safe reaction at its state: zero torque, or −B q̇ within ±torque_limit."""
        if self.safe_reaction == "zero":
            return np.zeros(self.n_dof)
        qd = self.x[self.n_dof:2 * self.n_dof]
        if not np.all(np.isfinite(qd)):
            return np.zeros(self.n_dof)
        return np.clip(-self.damping * qd, -self.torque_limit, self.torque_limit)

    def go_safe(self, cause: str) -> None:
        if not self.safe:
            self.safe = True
            self.safe_log.append((self.k * self.dt, cause))

    def advance(self, u: np.ndarray | None) -> None:
        """Integrate one period with u (None or a non-finite u, or the safe state: the safe reaction)."""
        if not self.started or self.failed:
            return
        if u is None or self.safe or u.shape != (self.n_dof,) or not np.all(np.isfinite(u)):
            if u is not None and not self.safe and not (u.shape == (self.n_dof,) and np.all(np.isfinite(u))):
                self.go_safe("a command that is not finite or has the wrong size")
            u = self.reaction()
        self.u_applied[:] = u
        status = self.steps.device_advance(self.x, np.ascontiguousarray(u, float), self.k, self.n_sub, self.dt,
                                           float(self.trial), self.pp, self.ph, self.pref, self.pw, self.th)
        self.k += self.n_sub
        if status:
            self.failed = True
            self.go_safe("the plant state became non-finite" if status == 1 else "the plant left its workspace")
        self._emit(0)

    def _emit(self, extra: int) -> None:
        self.seq += 1
        flags = extra | (FLAG_SAFE if self.safe else 0) | (FLAG_FAULT if self.failed else 0)
        t = self.k * self.dt
        s = Sample(self.seq, t, self.trial, self.x.copy(), self.th[: self.n_dof].copy(), flags)
        for f in self.sensor_faults:
            s = f.apply(s, t)
        self._sample = s
        self._fresh = True


#: the device's wait for its next period ends this early [s] (select wakes ~50 µs late on a general-purpose kernel)
WAKE_EARLY = 5e-5


def serve(device: SimulatedDevice, link, *, mode: str = "lockstep", stop=None, idle_timeout: float = 30.0,
          clock=time.monotonic) -> dict:
    """Run ``device`` behind ``link`` (an ``aan.rt.udp.DeviceLink``) until SHUTDOWN, ``stop()`` or
    ``idle_timeout`` [s] without any packet.

    ``mode="lockstep"``: the device advances one period per COMMAND that acknowledges its newest sample (a
    repeated command gets the same sample again, so a lost packet costs a retry, never a step).

    ``mode="realtime"``: it advances every period on its own clock (absolute deadlines, waiting in
    ``link.poll``; ``clock`` injectable for tests) with the newest command. **Heartbeat watchdog**: a command counts only if it was
    computed from a sample at most ``heartbeat_timeout`` old (``(seq − ack_seq) · period``: a delayed link
    cannot keep the device running on stale commands); when no such command arrived for longer than
    ``heartbeat_timeout``, the device applies its safe reaction (zero torque or −B q̇) at the next period and
    reports ``FLAG_SAFE`` until the next RESET. Returns counters.
    """
    choice("mode", mode, ("lockstep", "realtime"))
    stats = {"commands": 0, "stale_commands": 0, "resets": 0, "periods": 0, "watchdog_trips": 0}
    import gc

    gc_was = gc.isenabled()
    if mode == "realtime":
        gc.disable()  # a collection in a period would delay the samples (a few ms in a large process)
    try:
        return _serve_loop(device, link, mode, stop, idle_timeout, clock, stats)
    finally:
        if gc_was:
            gc.enable()


def _serve_loop(device, link, mode, stop, idle_timeout, clock, stats):
    from . import protocol as P

    u_cmd = None
    last_cmd = last_packet = next_t = clock()
    running = False
    period = device.period
    max_lag = device.heartbeat_timeout / period

    def send():
        s = device.read()
        if s is not None:
            link.send_sample(s)
            device._last_sent = s

    while True:
        if stop is not None and stop():
            break
        # wait in the kernel (select) for a packet or the next deadline, not in a spin
        wait = 0.05 if mode == "lockstep" or not running else max(0.0, next_t - clock() - WAKE_EARLY)
        packets = link.poll(wait)
        now = clock()
        if packets:
            last_packet = now
        for pk in packets:
            kind = P.packet_kind(pk)
            if kind == "hello":
                link.send_info(device.info())
            elif kind == "reset":
                device.reset(pk.trial, pk.x0)
                stats["resets"] += 1
                u_cmd, running, last_cmd = None, True, clock()
                next_t = last_cmd + period
                send()
            elif kind == "pause":
                device.pause()
                running = False
            elif kind == "shutdown":
                return stats
            elif kind == "command" and running:
                stats["commands"] += 1
                u = np.asarray(pk.u, float)
                if mode == "lockstep":
                    last_cmd = now
                    if pk.ack_seq == device.seq:
                        device.advance(u)
                        stats["periods"] += 1
                        send()
                    elif device._last_sent is not None:
                        link.send_sample(device._last_sent)  # a repeat: the same sample again
                elif device.seq - pk.ack_seq > max_lag:
                    stats["stale_commands"] += 1  # computed from a sample older than the heartbeat timeout
                else:
                    last_cmd = now
                    u_cmd = u
        if mode == "realtime" and running:
            now = clock()
            if now >= next_t:
                if now - last_cmd > device.heartbeat_timeout and not device.safe:
                    device.go_safe(f"no valid command for {1e3 * (now - last_cmd):.1f} ms (heartbeat timeout "
                                   f"{1e3 * device.heartbeat_timeout:.0f} ms)")
                    stats["watchdog_trips"] += 1
                device.advance(u_cmd)
                stats["periods"] += 1
                send()
                next_t += period
                if now > next_t + period:  # overran: skip the missed deadlines
                    next_t = now + period
        elif clock() - last_packet > idle_timeout:
            return stats
    return stats
