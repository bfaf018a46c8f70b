"""The values that cross the boundary between a controller and a device (shared by every part of :mod:`aan.rt`).

Units are SI throughout: rad, rad/s, N m, s. A device's clock and the host's clock are different clocks:
``Sample.t`` is the device's time within the current trial, ``Sample.t_host`` the host's monotonic time
(``time.monotonic()``) when the sample arrived.
"""

from __future__ import annotations

import enum
from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np

#: device status bits carried by every sample (``Sample.flags``)
FLAG_SAFE = 1  #: the device is applying its own safe reaction (watchdog tripped, paused or stopped)
FLAG_FAULT = 2  #: the device itself failed (its state became non-finite, it left its workspace)
FLAG_RESET = 4  #: the first sample after a reset (a new trial)


@dataclass
class Sample:
    """One time-stamped sensor reading of a device.

    Attributes
    ----------
    seq : int
        The device's sequence number, +1 per sample sent (a gap is a lost packet).
    t : float
        Device time within the current trial [s].
    trial : int
        The trial the device is in (set by the last reset).
    x : ndarray (nxp,)
        The plant's sensed state, q [rad] and q̇ [rad/s] first (an SEA adds the motor angles θ and rates θ̇).
    tau_meas : ndarray (n_dof,)
        Measured interaction torque at the joints [N m].
    flags : int
        ``FLAG_SAFE | FLAG_FAULT | FLAG_RESET`` bits.
    t_host : float
        Host monotonic time when the sample was received [s] (0 until received).
    """

    seq: int
    t: float
    trial: int
    x: np.ndarray
    tau_meas: np.ndarray
    flags: int = 0
    t_host: float = 0.0

    @property
    def n_dof(self) -> int:
        return int(self.tau_meas.shape[0])

    @property
    def q(self) -> np.ndarray:
        return self.x[: self.n_dof]

    @property
    def qd(self) -> np.ndarray:
        return self.x[self.n_dof: 2 * self.n_dof]


@dataclass(frozen=True)
class DeviceInfo:
    """What a device says about itself when asked (``Device.info``)."""

    robot: str
    n_dof: int
    nxp: int
    dt: float  #: the device's integration step [s] (a real device: its servo period)
    period: float  #: the control period it expects [s]
    state_names: tuple[str, ...] = ()
    extra: dict = field(default_factory=dict)


class Device(ABC):
    """A robot the runtime can drive: read a sample, write a command.

    Implement it for real hardware; :class:`aan.rt.udp.UdpDevice` speaks the wire protocol of ``docs/rt.md``
    to :class:`aan.rt.device.SimulatedDevice` or to any server that implements it.
    """

    @abstractmethod
    def info(self) -> DeviceInfo:
        """The device's description (robot, sizes, periods)."""

    @abstractmethod
    def read(self, timeout: float | None = None) -> Sample | None:
        """The newest sample not read before, or None if none arrived within ``timeout`` [s] (None: do not wait)."""

    @abstractmethod
    def write(self, u: np.ndarray, *, safe: bool = False) -> None:
        """Send a joint-torque command u (nu,) [N m]; ``safe=True`` marks it as the supervisor's stop reaction."""

    @abstractmethod
    def reset(self, trial: int, x0: np.ndarray) -> None:
        """Start trial ``trial`` from the plant state x0 (nxp,) (a simulated device jumps there)."""

    def pause(self) -> None:
        """Between trials: the device applies its safe reaction and stops its heartbeat watchdog."""

    def close(self) -> None:
        """Release the link (idempotent)."""


class State(str, enum.Enum):
    """The supervisor's states (see :class:`aan.rt.supervisor.Supervisor`)."""

    IDLE = "IDLE"
    READY = "READY"
    RUNNING = "RUNNING"
    PROTECTIVE_STOP = "PROTECTIVE_STOP"
    FAULT = "FAULT"


@dataclass(frozen=True)
class Event:
    """One supervisor transition: host time [s], from-state, to-state and its cause (a sentence)."""

    t: float
    from_state: str
    to_state: str
    cause: str

    def as_dict(self) -> dict:
        return {"t": self.t, "from": self.from_state, "to": self.to_state, "cause": self.cause}
