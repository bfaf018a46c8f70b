"""A simulated device in a process of its own, for ``aan rt device``, ``aan rt demo`` and the tests.

:class:`DeviceProcess` starts :func:`device_main` in a fresh interpreter (multiprocessing ``spawn``: no state
shared with the controller's process, as with a real device), waits until it listens, and can kill it
(``SIGKILL``, the "kill the device process" fault).
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal

from .._validate import ConfigError


def device_main(spec: dict, conn=None) -> dict:
    """Build the scenario's simulated device and serve it on UDP until SHUTDOWN or idle.

    ``spec``: ``scenario`` (id), ``sets`` (dict), ``run`` (name or None), ``period`` (s or None), ``mode``
    ("lockstep" | "realtime"), ``host``, ``port`` (0: any free port), ``safe_reaction``, ``damping``,
    ``heartbeat_timeout`` (s), ``sensor_faults`` (fault spec strings), ``idle_timeout`` (s).
    """
    from .device import serve
    from .faults import split_faults
    from .setup import device_for_run, scenario_run
    from .udp import DeviceLink

    try:
        run = (scenario_run(spec["scenario"], spec.get("sets"), spec.get("run")) if spec.get("robot") is None
               else plain_run(spec["robot"], spec.get("patient", "none"), spec.get("dt", 1e-3)))
        plan = split_faults(list(spec.get("sensor_faults", ())))
        if plan.process or plan.needs_proxy:
            raise ConfigError(f"only sensor faults act in the device; got {spec.get('sensor_faults')}")
        sensor = list(plan.sensor)
        dev = device_for_run(run, spec.get("period"), safe_reaction=spec.get("safe_reaction", "zero"),
                             damping=spec.get("damping", 2.0), heartbeat_timeout=spec.get("heartbeat_timeout", 0.02),
                             sensor_faults=sensor)
        link = DeviceLink((spec.get("host", "127.0.0.1"), int(spec.get("port", 0))))
    except Exception as exc:  # noqa: BLE001 - reported to the parent, which raises it
        if conn is not None:
            conn.send({"error": f"{type(exc).__name__}: {exc}"})
            conn.close()
            return {}
        raise
    if conn is not None:
        conn.send({"port": link.port, "info": dev.info().__dict__})
        conn.close()
    if spec.get("realtime_setup", True) and spec.get("mode") == "realtime":
        from .runner import realtime_setup

        realtime_setup(spec.get("priority", 80), True)
    try:
        stats = serve(dev, link, mode=spec.get("mode", "lockstep"), idle_timeout=spec.get("idle_timeout", 30.0))
    finally:
        link.close()
    return stats


def plain_run(robot: str, patient: str = "none", dt: float = 1e-3):
    """A device without a scenario: ``robot`` (arm2 | sea | hipknee) at rest at q = 0 with ``patient`` ("none",
    or "constant:T1,T2" [N m]) and a set-point task at q = 0 (what the patient is shown)."""
    from ..compare.methods import ROBOTS, make_robot
    from ..patients import ConstantTorque
    from ..scenarios import Run
    from ..sim import SafetyConfig, SimOptions
    from ..trajectories import Setpoint

    if robot not in ROBOTS:
        raise ConfigError(f"unknown robot {robot!r}; choose from {', '.join(ROBOTS)}")
    r = make_robot(robot)
    kind, _, args = patient.partition(":")
    if kind == "none" and not args:
        tau = [0.0] * r.n_dof
    elif kind == "constant":
        try:
            tau = [float(v) for v in args.split(",")]
        except ValueError:
            tau = []
        if len(tau) != r.n_dof:
            raise ConfigError(f"--patient constant:T1,T2 needs {r.n_dof} torques [N m], got {args!r}")
    else:
        raise ConfigError(f"--patient must be 'none' or 'constant:T1,T2' [N m], got {patient!r}")
    zero = [0.0] * r.n_dof
    return Run(robot, f"{robot} device", r, ConstantTorque(tau), Setpoint(zero), None, zero, zero,
               SimOptions(dt=dt, trial_period=max(dt, 1.0)), SafetyConfig())


class DeviceProcess:
    """A simulated device process; ``with DeviceProcess(spec) as d: UdpDevice(d.url)``."""

    def __init__(self, spec: dict, *, start_timeout: float = 120.0):
        self.spec = dict(spec)
        self.start_timeout = start_timeout
        self.proc = None
        self.port = None

    def start(self) -> "DeviceProcess":
        ctx = mp.get_context("spawn")
        parent, child = ctx.Pipe(duplex=False)
        self.proc = ctx.Process(target=device_main, args=(self.spec, child), daemon=True, name="aan-rt-device")
        self.proc.start()
        child.close()
        if not parent.poll(self.start_timeout):
            self.kill()
            raise ConfigError(f"the device process did not start within {self.start_timeout:g} s")
        msg = parent.recv()
        if "error" in msg:
            self.proc.join(5)
            raise ConfigError(f"the device process failed to start: {msg['error']}")
        self.port = int(msg["port"])
        self.info = msg["info"]
        return self

    @property
    def url(self) -> str:
        return f"udp://{self.spec.get('host', '127.0.0.1')}:{self.port}"

    @property
    def alive(self) -> bool:
        return self.proc is not None and self.proc.is_alive()

    def kill(self) -> None:
        """SIGKILL the device process (the fault "kill-device")."""
        if self.proc is not None and self.proc.is_alive():
            os.kill(self.proc.pid, signal.SIGKILL)
            self.proc.join(5)

    def stop(self, timeout: float = 5.0) -> None:
        if self.proc is not None:
            self.proc.join(timeout)
            if self.proc.is_alive():
                self.kill()

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop(timeout=0.5 if exc[0] else 5.0)
