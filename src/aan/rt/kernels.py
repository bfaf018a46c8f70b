"""The compiled steps of the real-time runtime: the simulator's ``zoh`` step, split between controller and device.

:func:`controller_steps` composes a controller's law and its robot model's kernels, :func:`device_steps` a
plant and a patient; both generate their module from :mod:`aan.rt._steps` and cache it on disk exactly as the
trial loop is cached (:func:`aan.sim.kernel._cached_loop_module`: keyed by the package's sources, numba's cache
beside it). Same kernels, same arithmetic as :mod:`aan.sim._loop`: a lockstep run reproduces
``simulate(control="zoh")`` (``tests/rt/test_equivalence.py``).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

from ..sim.engine import kinematics_kernels
from ..sim.kernel import _cached_loop_module, dynamics_kin_none, kin_none

_STEPS_FILE = str(Path(__file__).with_name("_steps.py"))


@functools.lru_cache(maxsize=None)
def _source() -> str:
    return Path(_STEPS_FILE).read_text(encoding="utf-8")


def _compose(kernels: dict, config: dict, prefix: str) -> dict:
    module = _cached_loop_module(kernels, config, False, source=_source(), prefix=prefix)
    if module is not None:
        return vars(module)
    g = {"__name__": f"aan.rt._steps_exec_{prefix}", **kernels, **config, "CACHE": False}
    exec(compile(_source(), _STEPS_FILE, "exec"), g)
    return g


@dataclass(frozen=True)
class ControllerSteps:
    """``control_law(xc, t, trial, pm, pref, pc, pst, tau_meas, pprev, dm, r, u, cs, pout, w)`` and
    ``observer_update(xc, pc, pst, u, dm, zd, w, hc)`` (see :mod:`aan.rt._steps`)."""

    control_law: object
    observer_update: object


@dataclass(frozen=True)
class DeviceSteps:
    """``device_advance(x, u, k0, n_sub, dt, trial, pp, ph, pref, pw, th) -> status`` and
    ``patient_at(x, k, dt, trial, ph, pref, th)``."""

    device_advance: object
    patient_at: object


@functools.lru_cache(maxsize=None)
def _controller_steps(dynamics, reference, law, zdot, kinematics, nxp, n_dof, nz, nu,
                      dynamics_kin=dynamics_kin_none):
    has_kin = kinematics is not kin_none
    kernels = dict(dynamics=dynamics, reference=reference, ctrl_law=law, ctrl_zdot=zdot, kinematics=kinematics,
                   dynamics_kin=dynamics_kin)
    config = dict(nxp=nxp, n_dof=n_dof, nz=nz, nu=nu, has_kin=has_kin,
                  has_dk=has_kin and dynamics_kin is not dynamics_kin_none, has_z=nz > 0, n_ref=3 * n_dof)
    g = _compose(kernels, config, "aan_rtctl")
    return ControllerSteps(g["control_law"], g["observer_update"])


@functools.lru_cache(maxsize=None)
def _device_steps(dynamics, plant_deriv, patient_torque, reference, nxp, n_dof, n_th):
    kernels = dict(dynamics=dynamics, plant_deriv=plant_deriv, patient_torque=patient_torque, reference=reference)
    config = dict(nxp=nxp, n_dof=n_dof, n_ref=3 * n_dof, n_th=n_th, n_kk=4 * nxp)
    g = _compose(kernels, config, "aan_rtdev")
    return DeviceSteps(g["device_advance"], g["patient_at"])


def controller_steps(robot, reference, controller) -> ControllerSteps:
    """The controller side's compiled steps for ``controller`` with a model of ``robot`` following ``reference``."""
    law, zdot = controller.kernels
    kin, dk = kinematics_kernels(robot, controller)
    return _controller_steps(robot.dynamics_kernel, reference.kernel, law, zdot, kin, robot.nx, robot.n_dof,
                             controller.nz, controller.nu, dk)


def device_steps(robot, patient, reference) -> DeviceSteps:
    """The device side's compiled steps: ``robot`` with ``patient`` strapped in, shown ``reference``."""
    n_th = robot.n_dof + len(getattr(patient, "signal_names", ()))
    return _device_steps(robot.dynamics_kernel, robot.kernel, patient.kernel, reference.kernel, robot.nx,
                         robot.n_dof, n_th)
