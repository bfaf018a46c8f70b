"""Abstract interfaces of the parts the engine composes.

Every part is a small object that owns frozen parameters and hands the engine
(a) ``@njit`` kernels and (b) a packed parameter array, shape ``(P,)`` for one
value shared by the batch or ``(B, P)`` for one row per robot. The engine never
looks inside a part; parts never look at each other.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numba as nb
import numpy as np


@nb.njit(cache=True, inline="always")
def zdot_none(pc, x, oz, u, d, dx, w):
    """The ``zdot`` kernel of a controller without internal states (nz = 0)."""


class Patient(ABC):
    """Source of the interaction torque τ_h applied at the joints."""

    @property
    @abstractmethod
    def kernel(self):
        """``torque(ph, t, trial, x, tau_h)``; t is the time within the trial [s]."""

    @abstractmethod
    def packed(self) -> np.ndarray:
        """Parameter array, (P,) or (B, P)."""


class Reference(ABC):
    """Desired joint trajectory q_d(t) with its first two derivatives."""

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
    """Per-trial (plain Python) adaptation state of one controller over one run."""

    @abstractmethod
    def before_trial(self, i: int, history: list[TrialSummary]) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Return the controller parameters for trial ``i`` (B, Pc) and the values to record, each (B,)."""


class Controller(ABC):
    """A control law: compiled per-step kernels plus a per-trial adapter."""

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

        ``law(pc, t, x, oz, r, tau_meas, prof_prev, d, u, sig, prof_out, w)`` and
        ``zdot(pc, x, oz, u, d, dx, w)``, where ``d`` is the model dynamics at x and
        the controller's own states are x[oz:oz+nz] (zdot writes dx[oz:oz+nz]).
        """

    @abstractmethod
    def model_packed(self) -> np.ndarray:
        """Packed parameters of the controller's own robot model, (P,) or (B, P).

        The engine evaluates the robot's dynamics kernel with them once per RK4
        stage and hands the result to the law; when they equal the plant's, the
        plant reuses the same evaluation.
        """

    @abstractmethod
    def adapter(self, batch: int) -> Adapter:
        """A fresh adaptation state for a run of ``batch`` robots."""

    def initial_profile(self, batch: int) -> np.ndarray:
        """Profile used as 'the previous trial' in trial 1, shape (B, n_profile)."""
        return np.zeros((batch, self.n_profile))

    def initial_z(self, x_plant: np.ndarray, z_prev: np.ndarray | None) -> np.ndarray:
        """Internal states at a trial start, (B, nz), given the plant state (B, nxp)."""
        return np.zeros((x_plant.shape[0], self.nz))

    def result_meta(self) -> dict:
        """JSON-able facts about this controller that its metrics need (copied into the result's ``meta``)."""
        return {}
