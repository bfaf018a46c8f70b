"""The controller side of the runtime: one law, called once per control period, adapted between trials.

:class:`RtController` holds what the engine holds for one robot of a batch (the model's parameter row, the
controller's row of the trial, its static block, its states, its scratch row, its learned-profile buffers)
and calls the compiled :func:`aan.rt.kernels.controller_steps`. Per control instant:

1. :meth:`compute` — the law's raw command from a sample (before the supervisor);
2. :meth:`commit` — the command that left the supervisor: recorded in the trial's summary, and the controller's
   own states (an observer) advanced by forward Euler over the period with it, as the simulator does under
   ``control="zoh"``.

Between trials (:meth:`begin_trial`, :meth:`end_trial`) the controller's :class:`~aan.sim.components.Adapter`
runs in plain Python, off the critical path, on summaries built from the samples as the engine builds them
(mean, RMS and final of the state, τ_meas, u and the law's signals over the trial's control instants). With a
control period of one step dt these are the engine's summaries; with a longer period they are taken at the
control instants only.

Parameters change only at trial boundaries (the adapter's row is fixed within a trial), so the law's torque
never jumps because of a parameter change; the supervisor's rate limiter bounds every other change.
"""

from __future__ import annotations

import numpy as np

from .._validate import ConfigError, multiple
from ..sim.components import TrialSummary, check_compatible, static_block
from ..sim.layout import D_F1, D_F2, N_DYN
from .kernels import controller_steps


def _row(name: str, a, width: int | None = None) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    if a.ndim == 2:
        if a.shape[0] != 1:
            raise ConfigError(f"{name} has {a.shape[0]} rows; the runtime drives one robot (one row)")
        a = a[0]
    if a.ndim != 1 or (width is not None and a.shape[0] != width):
        raise ConfigError(f"{name} must be one row of {width} values, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ConfigError(f"{name} contains non-finite values")
    return np.ascontiguousarray(a.copy())


class RtController:
    """One controller driving one robot at a fixed control period.

    Parameters
    ----------
    robot : aan robot
        The robot the controller was designed for; its dynamics (and kinematics) kernels are the model the
        law reads, with the controller's own model parameters (``controller.model_packed()``) or, for an exact
        model, ``robot.packed()``.
    reference : aan reference
        The task (q_d, q̇_d, q̈_d), evaluated at the device's time of each sample.
    controller : aan controller
    period : float
        Control period [s].
    trial_period : float
        T [s], an integer multiple of ``period``.
    """

    def __init__(self, robot, reference, controller, *, period: float, trial_period: float):
        check_compatible(robot, controller)
        self.robot, self.reference, self.controller = robot, reference, controller
        self.period = float(period)
        #: control instants per trial after the first (M; samples 0..M)
        self.n_cycles = multiple("trial_period", trial_period, "the control period", period)
        self.steps = controller_steps(robot, reference, controller)
        self.n_dof, self.nxp, self.nz, self.nu = robot.n_dof, robot.nx, controller.nz, controller.nu
        n_model = robot.n_model_params
        pm = controller.model_packed()
        self.pm = _row("controller model", robot.packed()[:n_model] if pm is None else pm, n_model)
        self.pref = _row("reference params", reference.packed())
        self.pst = static_block(controller)
        self.npf = controller.n_profile
        self.ncs = len(controller.signal_names)
        self.adapter = controller.adapter(1)
        self.history: list[TrialSummary] = []
        self.records: list[dict] = []
        self.names = (tuple(robot.state_names) + tuple(f"tau_h{j + 1}" for j in range(self.n_dof))
                      + tuple(f"u{j + 1}" for j in range(self.nu)) + tuple(controller.signal_names))
        self.n_sig = len(self.names)
        # per-instant scratch, allocated once (the kernels allocate nothing)
        self.xc = np.zeros(self.nxp + self.nz)
        self.dm = np.zeros(N_DYN)
        self.r = np.zeros(3 * self.n_dof)
        self.u = np.zeros(self.nu)
        self.cs = np.zeros(max(self.ncs, 1))
        self.pout = np.zeros(max(self.npf, 1))
        self.pprev = np.zeros(max(self.npf, 1))
        self.zd = np.zeros(self.nxp + self.nz)
        self.w = np.zeros(max(controller.scratch.size, 1))
        self.tau = np.zeros(self.n_dof)
        self.sig = np.zeros(self.n_sig)
        self._prev = None
        self._cur = None
        self._z_prev = None
        self.trial = -1
        self.pc = None
        self._compile()

    def _compile(self) -> None:
        """Compile (or load from the cache) the steps now, not in the first control period."""
        import numba as nb

        pc = np.zeros(1)
        ty = lambda *a: tuple(nb.typeof(v) for v in a)  # noqa: E731
        self.steps.control_law.compile(ty(self.xc, 0.0, 0.0, self.pm, self.pref, pc, self.pst, self.tau, self.pprev,
                                          self.dm, self.r, self.u, self.cs, self.pout, self.w))
        self.steps.observer_update.compile(ty(self.xc, pc, self.pst, self.u, self.dm, self.zd, self.w, 0.0))

    # -- between trials (plain Python) ---------------------------------------------------------------
    def params_for(self, i: int) -> np.ndarray:
        """The controller's row for trial ``i`` from its adapter (call before the trial, off the critical path)."""
        pc, rec = self.adapter.before_trial(i, self.history)
        self.pc = _row("controller params", pc)
        self.records.append({k: float(np.ravel(np.asarray(v, float))[0]) for k, v in rec.items()})
        return self.pc

    def begin_trial(self, i: int, first) -> None:
        """Set the states for trial ``i`` from its first sample (``Sample``): the controller's states from
        ``controller.initial_z`` (with the previous trial's end), the scratch row zeroed, the profile buffers."""
        if self.pc is None or len(self.records) != i + 1:
            raise ConfigError(f"params_for({i}) must be called before begin_trial({i})")
        self.trial = i
        x0 = np.asarray(first.x, float)[None, : self.nxp]
        d0 = self.robot.model_dynamics(self.pm, x0) if self.nz else None
        z = np.asarray(self.controller.initial_z(x0, self._z_prev, d0), float).reshape(-1)
        self.xc[:] = 0.0
        self.xc[: self.nxp] = x0[0]
        self.xc[self.nxp:] = z
        self.w[:] = 0.0
        self.dm[:] = 0.0
        self.dm[D_F1] = self.dm[D_F2] = 0.0
        if self.npf:
            if self._prev is None:
                self._prev = _row("initial profile", self.controller.initial_profile(1), self.npf)[None, :]
            if self._cur is None or self._cur.shape[0] != self.n_cycles + 1:
                self._cur = np.zeros((self.n_cycles + 1, self.npf))
        self._sum = np.zeros(self.n_sig)
        self._sumsq = np.zeros(self.n_sig)
        self._n = 0
        self._m_last = -1

    def end_trial(self, complete: bool = True) -> TrialSummary:
        """Close the trial: its summary joins the adapter's history (only a complete trial's; a stopped trial
        raises nothing but is not adapted on)."""
        n = max(self._n, 1)
        mean = (self._sum / n)[None, :]
        rms = np.sqrt(np.maximum(self._sumsq / n, 0.0))[None, :]
        x_end = self.xc.copy()[None, :]
        s = TrialSummary(self.trial, self.names, mean, rms, self.sig.copy()[None, :], x_end)
        if complete:
            self.history.append(s)
            self._z_prev = x_end[:, self.nxp:]
            if self.npf:
                self._prev, self._cur = self._cur, (self._prev if self._prev.shape[0] == self.n_cycles + 1
                                                    else np.zeros((self.n_cycles + 1, self.npf)))
        return s

    # -- per control instant (compiled) ---------------------------------------------------------------
    def compute(self, sample, m: int) -> np.ndarray:
        """The law's raw command at control instant m (0..M) of the trial from ``sample``; a view, copy to keep."""
        self.xc[: self.nxp] = sample.x
        self.tau[:] = sample.tau_meas
        if self.npf:
            self.pprev[:] = self._prev[m if self._prev.shape[0] > 1 else 0]
        self.steps.control_law(self.xc, float(sample.t), float(self.trial), self.pm, self.pref, self.pc, self.pst,
                               self.tau, self.pprev, self.dm, self.r, self.u, self.cs, self.pout, self.w)
        return self.u

    def commit(self, u_sent: np.ndarray, m: int, *, advance: bool = True) -> None:
        """Record instant m with the command that left the supervisor; advance the controller's states over
        one period with it (``advance=False`` at a trial's last instant, where the engine stops too)."""
        s = self.sig
        nxp, n, nu = self.nxp, self.n_dof, self.nu
        s[:nxp] = self.xc[:nxp]
        s[nxp:nxp + n] = self.tau
        s[nxp + n:nxp + n + nu] = u_sent
        s[nxp + n + nu:] = self.cs[: self.ncs]
        self._sum += s
        self._sumsq += s * s
        self._n += 1
        if self.npf:
            # instants without a sample (real time: two samples in one cycle) take this sample's value, so the
            # next trial never reads an older trial's entries from the reused buffer
            self._cur[self._m_last + 1:m + 1] = self.pout[: self.npf]
        self._m_last = max(self._m_last, m)
        if advance and self.nz:
            self.steps.observer_update(self.xc, self.pc, self.pst, np.ascontiguousarray(u_sent, float), self.dm,
                                       self.zd, self.w, self.period)
