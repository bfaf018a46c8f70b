"""Abstract interfaces of the parts the engine composes.

Every part is a small object that owns frozen parameters and hands the engine
(a) ``@njit`` kernels and (b) a packed parameter array, shape ``(P,)`` for one
value shared by the batch or ``(B, P)`` for one row per robot. The engine never
looks inside a part; parts never look at each other.

A :class:`Robot` states what it *offers* and a :class:`Controller` what it *needs*
(:data:`aan.sim.layout.CAPABILITIES`); :func:`check_compatible` compares the two before
anything compiles. Memory is declared, not numbered: the dynamics cache ``d`` follows
:data:`aan.sim.layout.DYN`, a controller's scratch row its :attr:`Controller.scratch`
layout, and batch-wide tables go in its static block (:meth:`Controller.static_packed`).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import math

import numba as nb
import numpy as np

from .._validate import ConfigError
from .layout import (CAPABILITIES, D_C11, D_C12, D_C21, D_C22, D_G1, D_G2, D_M11, D_M12, D_M22, N_DYN, NONE,
                     Layout)


@nb.njit(cache=True, inline="always")
def zdot_none(pc, pst, x, oz, u, d, dx, w):
    """The ``zdot`` kernel of a controller without internal states (nz = 0)."""


class Robot(ABC):
    """A planar 2-DOF serial chain driven by joint torques (an SEA arm through its inner loop).

    A robot declares:

    * its state layout: ``nx`` entries named ``state_names``, with [q, q̇] first (an SEA adds θ, θ̇);
    * the dynamics it fills into the per-stage cache ``d`` (:data:`aan.sim.layout.DYN`) with
      :attr:`dynamics_kernel`: M, C, G always, and the friction torque when ``"friction"`` is in
      :attr:`offers`;
    * planar kinematics when ``"kinematics"`` is in :attr:`offers`: :attr:`kinematics_kernel`
      ``kin(p, q1, q2, out, o)`` writes the end point and Jacobian (:data:`aan.sim.layout.KIN`) at
      ``out[o:]``, consistent with :meth:`forward_kinematics` and :meth:`jacobian`;
    * limits: :attr:`workspace_limits` (position, velocity; a run stops beyond them) and
      :attr:`torque_limits` (what the actuators can deliver per joint [N m]; ∞ when the paper
      states none).

    ``packed()`` is the kernels' parameter row; its first :attr:`n_model_params` entries are what
    the dynamics and kinematics kernels read, and a controller's model of the robot has exactly those.
    """

    n_dof: int = 2
    nx: int = 4
    state_names: tuple[str, ...] = ("q1", "q2", "qd1", "qd2")
    offers: frozenset = frozenset({"dynamics"})
    #: what the robot reports beyond its state, per grid point (recorded after the controller's signals)
    signal_names: tuple[str, ...] = ()
    n_model_params: int = 0
    torque_limits: tuple[float, float] = (math.inf, math.inf)
    workspace_limits = None

    @property
    @abstractmethod
    def kernel(self):
        """``deriv(p, x, u, tau_h, d, dx)``: ẋ of the plant given d = dynamics(p, x)."""

    @property
    @abstractmethod
    def dynamics_kernel(self):
        """``dynamics(p, x, d)``: M, C, G (and friction) at x into d (:data:`aan.sim.layout.DYN`)."""

    @property
    def kinematics_kernel(self):
        """``kin(p, q1, q2, out, o)`` (robots offering ``"kinematics"``)."""
        raise ConfigError(f"{type(self).__name__} offers no planar kinematics")

    @property
    def dynamics_kinematics_kernel(self):
        """Optional ``dk(p, x, d)``: :attr:`dynamics_kernel` and :attr:`kinematics_kernel` at the state (into
        ``d[D_KIN:]``) in one kernel that shares their trigonometry; None (the default) when the robot has none.
        The engine uses it at the stages where a controller needing ``"kinematics"`` runs; it must equal the
        two kernels to rounding (tests/robots: a few ulp)."""
        return None

    @property
    def signals_kernel(self):
        """``signals(p, x, u, d, out)`` writing :attr:`signal_names` (robots that report any)."""
        raise ConfigError(f"{type(self).__name__} reports no signals")

    @abstractmethod
    def packed(self) -> np.ndarray:
        """Parameter row, (P,)."""

    def initial_state(self, q0: np.ndarray, qd0: np.ndarray, packed: np.ndarray) -> np.ndarray:
        """The plant state at a trial start, (B, nx), from q0, q̇0 (B, n_dof) and packed rows (B, P)."""
        return np.concatenate([q0, qd0], axis=1)

    def model_dynamics(self, model_packed: np.ndarray, x: np.ndarray) -> np.ndarray:
        """d (:data:`aan.sim.layout.DYN`, without kinematics) at each state x (B, nx) with a model's
        parameters (P,) or (B, P), in numpy (for trial-start computations, not the loop)."""
        x = np.atleast_2d(np.asarray(x, float))
        pm = np.broadcast_to(np.atleast_2d(np.asarray(model_packed, float)), (x.shape[0], self.n_model_params))
        out = np.zeros((x.shape[0], N_DYN))
        for b in range(x.shape[0]):
            self.dynamics_kernel(np.ascontiguousarray(pm[b]), np.ascontiguousarray(x[b]), out[b])
        return out

    def model_inverse_dynamics(self, model_packed: np.ndarray, q, qd, qdd) -> np.ndarray:
        """τ = M(q) q̈ + C(q, q̇) q̇ + G(q) with a model's parameters along a trajectory, (T, 2) arrays → (T, 2)
        [N m] (no friction; numpy, for per-trial or set-up computations)."""
        q, qd, qdd = (np.atleast_2d(np.asarray(a, float)) for a in (q, qd, qdd))
        x = np.zeros((q.shape[0], self.nx))
        x[:, :2] = q
        x[:, 2:4] = qd
        d = self.model_dynamics(model_packed, x)
        M = np.stack([d[:, [D_M11, D_M12]], d[:, [D_M12, D_M22]]], axis=1)
        C = np.stack([d[:, [D_C11, D_C12]], d[:, [D_C21, D_C22]]], axis=1)
        return (np.einsum("tij,tj->ti", M, qdd) + np.einsum("tij,tj->ti", C, qd)
                + d[:, [D_G1, D_G2]])


def static_block(controller) -> np.ndarray:
    """The controller's static block as the kernels get it: 1-D, finite, contiguous, at least one entry."""
    pst = np.ascontiguousarray(np.atleast_1d(np.asarray(controller.static_packed(), dtype=float)))
    if pst.ndim != 1:
        raise ConfigError(f"{type(controller).__name__}.static_packed() must be 1-D, got shape {pst.shape}")
    if not np.all(np.isfinite(pst)):
        raise ConfigError(f"{type(controller).__name__}'s static block contains non-finite values")
    return pst if pst.size else np.zeros(1)


def check_compatible(robot, controller, patient=None) -> None:
    """Raise a one-line :class:`ConfigError` naming what ``controller`` needs and ``robot`` lacks."""
    offers = frozenset(getattr(robot, "offers", ("dynamics",)))
    needs = frozenset(getattr(controller, "needs", ()))
    unknown = sorted(needs - set(CAPABILITIES))
    if unknown:
        raise ConfigError(f"{type(controller).__name__} needs {unknown}, not a capability "
                          f"(known: {', '.join(CAPABILITIES)})")
    missing = sorted(needs - offers)
    if missing:
        raise ConfigError(f"{type(controller).__name__} needs {' and '.join(repr(m) for m in missing)}, which "
                          f"{type(robot).__name__} does not offer (it offers {', '.join(sorted(offers))})")
    if controller.nu != robot.n_dof:
        raise ConfigError(f"{type(controller).__name__} commands {controller.nu} joint torques; "
                          f"{type(robot).__name__} has {robot.n_dof} joints")
    if patient is not None and getattr(patient, "n_dof", robot.n_dof) != robot.n_dof:
        raise ConfigError(f"{type(patient).__name__} acts on {patient.n_dof} joints; "
                          f"{type(robot).__name__} has {robot.n_dof}")


class Patient(ABC):
    """Source of the interaction torque τ_h applied at the joints.

    A patient sees the state, the phase in the trial, the trial index and the task's reference (what the
    person is shown), never the controller. One whose behaviour changes across trials (slacking, fatigue,
    recovery) returns a :class:`PatientAdapter` from :meth:`adapter`: its rows for each trial, computed
    from the finished trials' summaries, as a controller's adapter does.
    """

    #: what the patient reports beyond τ_h (its kernel writes them after τ_h), recorded after the robot's
    signal_names: tuple[str, ...] = ()
    #: True: the engine records the task signals (``aan.sim.kernel.task_signal_names``) for the adapter
    needs_task_signals: bool = False

    @property
    @abstractmethod
    def kernel(self):
        """``torque(ph, t, trial, x, r, out)``: τ_h into out[:n], then :attr:`signal_names`; t is the time
        within the trial [s], r = [q_d, q̇_d, q̈_d] the task's reference at t."""

    @abstractmethod
    def packed(self) -> np.ndarray:
        """Parameter array, (P,) or (B, P)."""

    def adapter(self, batch: int) -> "PatientAdapter | None":
        """The per-trial state of a patient that changes across trials; None (default): it does not."""
        return None


class PatientAdapter(ABC):
    """Per-trial (plain Python) state of a patient over one run of ``batch`` robots."""

    def __init__(self, patient, batch: int):
        self.patient = patient
        self.batch = int(batch)

    @abstractmethod
    def before_trial(self, i: int, history: list["TrialSummary"]) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """The patient rows for trial ``i`` (B, P) and the values to record, each (B,) (names must not
        collide with the controller's records)."""


class Reference(ABC):
    """Desired joint trajectory q_d(t) with its first two derivatives.

    The kernel must depend on its row and t only (no state, no trial index): where the row is one for the batch,
    the engine evaluates it once per run on the RK4 stages' times and every robot and trial reads that table
    (bit for bit the same values). A reference that is cheaper to evaluate than to read (a constant) sets
    :attr:`tabulate` False.
    """

    #: whether the engine may tabulate r on the stages' times (``aan.sim.engine._reference_tables``)
    tabulate: bool = True

    @property
    @abstractmethod
    def kernel(self):
        """``ref(pref, t, r)`` writing r = [q_d, q̇_d, q̈_d]."""

    @abstractmethod
    def packed(self) -> np.ndarray:
        """Parameter array, (P,) or (B, P)."""


@dataclass
class TrialSummary:
    """What per-trial adaptation sees about a finished trial (all arrays batch-first).

    ``mean``, ``rms`` and ``final`` have shape (B, n_signals), sampled on the
    step grid including both endpoints; ``names`` labels the columns.
    """

    index: int
    names: tuple[str, ...]
    mean: np.ndarray
    rms: np.ndarray
    final: np.ndarray
    x_end: np.ndarray

    def column(self, name: str) -> int:
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"no signal {name!r}; signals are {self.names}") from None

    def get(self, stat: str, *names: str) -> np.ndarray:
        """``get("mean", "s1", "s2")`` -> array (B, len(names))."""
        table = {"mean": self.mean, "rms": self.rms, "final": self.final}[stat]
        return table[:, [self.column(n) for n in names]]


class Adapter(ABC):
    """Per-trial (plain Python) adaptation state of one controller over one run of ``batch`` robots."""

    def __init__(self, ctrl, batch: int):
        self.ctrl = ctrl
        self.batch = int(batch)

    @abstractmethod
    def before_trial(self, i: int, history: list[TrialSummary]) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Return the controller parameters for trial ``i`` (B, Pc) and the values to record, each (B,)."""


class Controller(ABC):
    """A control law: compiled per-step kernels plus a per-trial adapter.

    It declares what it needs of the robot (:attr:`needs`, checked by :func:`check_compatible`),
    its scratch row (:attr:`scratch`, a :class:`~aan.sim.layout.Layout`; the engine sizes the row
    from it and zeroes it at every trial start) and, beside its per-robot parameter row, a static
    block shared by the whole batch (:meth:`static_packed`), passed to the kernels once.
    """

    #: capabilities of the robot the law reads (``"kinematics"``; ``"dynamics"`` is always there)
    needs: frozenset = frozenset()
    #: the scratch row's layout (persistent within a trial, zeroed at its start)
    scratch: Layout = NONE
    #: number of internal (integrated) states, e.g. an observer
    nz: int = 0
    #: size of the learned profile stored per trial on the step grid (0 = none)
    n_profile: int = 0
    #: names of the signals the law writes into ``sig``
    signal_names: tuple[str, ...] = ()
    nu: int = 2

    @property
    @abstractmethod
    def kernels(self):
        """(law, zdot) kernels:

        ``law(pc, pst, t, trial, x, oz, r, tau_meas, prof_prev, d, u, sig, prof_out, w)`` and
        ``zdot(pc, pst, x, oz, u, d, dx, w)``: ``pc`` the robot's parameter row, ``pst`` the static
        block, ``trial`` the trial index (float), ``d`` the model dynamics at x
        (:data:`aan.sim.layout.DYN`), ``w`` the scratch row (:attr:`scratch`); the controller's own
        states are x[oz:oz+nz] (zdot writes dx[oz:oz+nz]).
        """

    def model_packed(self) -> np.ndarray | None:
        """Packed parameters of the controller's own robot model, (P,) or (B, P); ``None`` (default)
        means an exact model: the robot's own parameters.

        The engine evaluates the robot's dynamics kernel with them once per RK4
        stage and hands the result to the law; when they equal the plant's, the
        plant reuses the same evaluation.
        """
        model = getattr(self, "model", None)
        return None if model is None else model.packed()

    def static_packed(self) -> np.ndarray:
        """The static block shared by the whole batch (tables), (S,); default empty."""
        return np.zeros(0)

    #: the :class:`Adapter` subclass :meth:`adapter` makes, ``adapter_type(controller, batch)``
    adapter_type: type | None = None

    def adapter(self, batch: int) -> Adapter:
        """A fresh adaptation state for a run of ``batch`` robots."""
        if self.adapter_type is None:
            raise NotImplementedError(f"{type(self).__name__} declares no adapter_type and no adapter()")
        return self.adapter_type(self, batch)

    def initial_profile(self, batch: int) -> np.ndarray:
        """Profile used as 'the previous trial' in trial 1, shape (B, n_profile)."""
        return np.zeros((batch, self.n_profile))

    def initial_z(self, x_plant: np.ndarray, z_prev: np.ndarray | None, model_d: np.ndarray) -> np.ndarray:
        """Internal states at a trial start, (B, nz), given the plant state (B, nxp), the states at the
        previous trial's end (or None) and the model dynamics at x_plant (B, N_DYN)."""
        return np.zeros((x_plant.shape[0], self.nz))

    def result_meta(self) -> dict:
        """JSON-able facts about this controller that its metrics need (copied into the result's ``meta``)."""
        return {}
