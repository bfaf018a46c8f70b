"""Real-time runtime: a controller of the project on a wall-clock loop against a device, behind a latched
safety supervisor (``docs/rt.md``). Names load on first use (:mod:`aan._lazy`).

* :mod:`.types` — :class:`Sample`, :class:`Device`, :class:`DeviceInfo`, supervisor :class:`State` and :class:`Event`;
* :mod:`.kernels` — the simulator's ``zoh`` step split at the controller/device boundary (same kernels);
* :mod:`.controller` — :class:`RtController`: one law per control period, adaptation between trials;
* :mod:`.device` — :class:`SimulatedDevice` and :func:`serve` (lockstep or real time, heartbeat watchdog);
* :mod:`.protocol`, :mod:`.udp` — the wire protocol and :class:`UdpDevice`;
* :mod:`.limits`, :mod:`.supervisor` — :class:`RtLimits` and the :class:`Supervisor` state machine;
* :mod:`.faults` — fault injection on the link and the sensors;
* :mod:`.runner` — :class:`Runner`: absolute-deadline timing, cycle log, timing statistics.
"""

from .._lazy import lazy

__getattr__, __dir__, __all__ = lazy(__name__, {
    "Sample": "types",
    "Device": "types",
    "DeviceInfo": "types",
    "State": "types",
    "Event": "types",
    "RtController": "controller",
    "SimulatedDevice": "device",
    "serve": "device",
    "UdpDevice": "udp",
    "RtLimits": "limits",
    "Supervisor": "supervisor",
    "Runner": "runner",
})
