r"""Muscle parameters of the Hill-type model (Xu et al. 2023, eqs. (2)-(4)).

Sources, per number (table :data:`MUSCLE_TABLE` below):

* **F0** [N], maximum isometric force: MyoLeg (``myo_sim.load("myolegs")``,
  myo-sim 0.2.3 / mujoco 4.0.1), ``actuator_gainprm[2]`` of each muscle actuator
  (MuJoCo's ``force`` parameter; it is given explicitly, so MuJoCo's
  ``scale``/``acc0`` rule that derives F0 when ``force < 0`` is not used). The
  test suite checks these against the loaded model. MyoLeg's forces differ from
  the ``max_isometric_force`` of the OpenSim file (e.g. glmax1 1293.79 vs 983.78 N).
* **l0** [m] (``optimal_fiber_length``), **l_ts** [m] (``tendon_slack_length``),
  **φ0** [rad] (``pennation_angle_at_optimal``): Rajagopal et al. 2016 (Rajagopal A,
  Dembia CL, DeMers MS, Delp DD, Hicks JL, Delp SL, "Full-body musculoskeletal model
  for muscle-driven simulation of human gait", IEEE Trans Biomed Eng 63(10):2068-2079),
  file ``Rajagopal2015.osim`` as distributed in github.com/stanfordnmbl/coupled-exo-sim
  (commit 1e6a6ba), ``Millard2012EquilibriumMuscle`` entries of the right leg.
  MyoLeg carries no tendon slack length or pennation. Consistency check: MuJoCo maps
  the MTU ``lengthrange`` linearly onto the normalised fibre ``range`` (gainprm[0:2]),
  which implies a rigid-tendon L0 = Δlengthrange/Δrange and l_ts = lengthrange₀ −
  range₀·L0; for the eight muscles whose range is not clipped to MyoLeg's
  [0.1, 1.8] (glmax1, glmax2, bfsh, iliacus, psoas, sart, vasmed, semiten) these equal
  Rajagopal's l0 and l_ts to < 0.1 mm (tested), so the OpenSim numbers belong to this
  geometry. At the neutral posture (q = 0) the normalised fibre length of every
  muscle is 0.79-1.23 with the rigid tendon (tested to lie in [0.5, 1.5]).
* **Curve constants** (:class:`HillConstants`): Thelen DG, "Adjustment of muscle
  mechanics model parameters to simulate dynamic contractions in older adults",
  J Biomech Eng 125:70-77, 2003 (young-adult values): γ = 0.45, k_PE = 5, ε0 = 0.6,
  A_f = 0.25, f_len = 1.4, v_max = 10 l0/s.

Xu et al. take lengths and moment arms from AnyBody and do not list muscle
parameters; these are therefore the library's choice, not the paper's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._validate import ConfigError, positive
from .geometry import MUSCLES

__all__ = ["HillConstants", "MuscleParameters", "MUSCLE_TABLE", "RAJAGOPAL_SOURCE", "MYOLEG_SOURCE"]

RAJAGOPAL_SOURCE = ("Rajagopal et al. 2016, Rajagopal2015.osim (github.com/stanfordnmbl/coupled-exo-sim "
                    "@1e6a6ba), optimal_fiber_length / tendon_slack_length / pennation_angle_at_optimal")
MYOLEG_SOURCE = "MyoLeg myolegs (myo-sim 0.2.3, mujoco 4.0.1) actuator_gainprm[2]"

#: name: (F0 [N] MyoLeg, l0 [m] Rajagopal, l_ts [m] Rajagopal, φ0 [rad] Rajagopal)
MUSCLE_TABLE: dict[str, tuple[float, float, float, float]] = {
    "glmax1_r": (1293.79, 0.147, 0.0488408889462853, 0.35401178),
    "glmax2_r": (1308.46, 0.157, 0.0678871511792641, 0.36738206),
    "glmax3_r": (928.184, 0.167, 0.0697166058843707, 0.38241613),
    "semimem_r": (2249.55, 0.069, 0.347585979533214, 0.25456146),
    "bflh_r": (1328.94, 0.0976, 0.325226647516457, 0.17591823),
    "bfsh_r": (586.382, 0.1103, 0.105817218589115, 0.26422317),
    "iliacus_r": (977.408, 0.1066, 0.0961207083983258, 0.27991397),
    "psoas_r": (1385.41, 0.1169, 0.0995431658555083, 0.21552513),
    "sart_r": (245.514, 0.403, 0.123999830194402, 0.02613542),
    "recfem_r": (2211.57, 0.0759, 0.448493537399412, 0.2170149),
    "vasmed_r": (2423.69, 0.0968, 0.199904270842317, 0.42222253),
    "vaslat_r": (5318.07, 0.0994, 0.220601284834603, 0.25286729),
    "semiten_r": (583.121, 0.193, 0.24719894503751, 0.241295),
    "vasint_r": (1759.46, 0.0993, 0.202210670345763, 0.06309973),
}


@dataclass(frozen=True)
class HillConstants:
    """Shape constants of Thelen 2003's curves (dimensionless; ``vmax_per_l0`` in [1/s]).

    Parameters
    ----------
    gamma : float
        Width of the gaussian active force-length curve, f_L = exp(−(l̃−1)²/γ).
    k_pe : float
        Exponential shape factor of the passive curve.
    eps0 : float
        Passive fibre strain at F0.
    A_f : float
        Force-velocity shape factor.
    f_len : float
        Maximum normalised eccentric force.
    vmax_per_l0 : float
        Maximum contraction velocity in optimal fibre lengths per second.
    """

    gamma: float = 0.45
    k_pe: float = 5.0
    eps0: float = 0.6
    A_f: float = 0.25
    f_len: float = 1.4
    vmax_per_l0: float = 10.0

    def __post_init__(self):
        for name in ("gamma", "k_pe", "eps0", "A_f", "vmax_per_l0"):
            object.__setattr__(self, name, positive(name, getattr(self, name)))
        f_len = positive("f_len", self.f_len)
        if not f_len > 1.0:
            raise ConfigError(f"f_len must be > 1, got {self.f_len!r}")
        object.__setattr__(self, "f_len", f_len)


def _column(name, values, M):
    a = np.asarray(values, float)
    if a.shape != (M,):
        raise ConfigError(f"{name} must have shape ({M},), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ConfigError(f"{name} must be finite, got {a.tolist()}")
    a = a.copy()
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class MuscleParameters:
    """Per-muscle Hill parameters, arrays of shape (M,) in the order of ``names``.

    Parameters
    ----------
    names : tuple of str
    F0 : (M,) [N]
        Maximum isometric force.
    l0 : (M,) [m]
        Optimal fibre length.
    l_ts : (M,) [m]
        Tendon slack length (the tendon is rigid, so this is its length).
    phi0 : (M,) [rad]
        Pennation angle at optimal fibre length, in [0, π/2).
    constants : HillConstants
    """

    names: tuple
    F0: np.ndarray
    l0: np.ndarray
    l_ts: np.ndarray
    phi0: np.ndarray
    constants: HillConstants = HillConstants()

    def __post_init__(self):
        names = tuple(self.names)
        M = len(names)
        if M == 0 or len(set(names)) != M:
            raise ConfigError(f"names must be distinct and non-empty, got {names}")
        object.__setattr__(self, "names", names)
        for f in ("F0", "l0", "l_ts", "phi0"):
            object.__setattr__(self, f, _column(f, getattr(self, f), M))
        for f in ("F0", "l0", "l_ts"):
            bad = np.flatnonzero(getattr(self, f) <= 0)
            if bad.size:
                raise ConfigError(f"{f} must be > 0, got {getattr(self, f)[bad].tolist()} for "
                                  f"{[names[i] for i in bad]}")
        bad = np.flatnonzero((self.phi0 < 0) | (self.phi0 >= np.pi / 2))
        if bad.size:
            raise ConfigError(f"phi0 must lie in [0, pi/2), got {self.phi0[bad].tolist()}")
        if not isinstance(self.constants, HillConstants):
            raise ConfigError(f"constants must be HillConstants, got {type(self.constants).__name__}")

    @classmethod
    def default(cls, names=MUSCLES, constants: HillConstants | None = None) -> "MuscleParameters":
        """Parameters of :data:`MUSCLE_TABLE` for ``names`` (default :data:`MUSCLES`)."""
        names = tuple(names)
        missing = [n for n in names if n not in MUSCLE_TABLE]
        if missing:
            raise ConfigError(f"no parameters for {missing}; known: {sorted(MUSCLE_TABLE)}")
        rows = np.array([MUSCLE_TABLE[n] for n in names])
        return cls(names, rows[:, 0], rows[:, 1], rows[:, 2], rows[:, 3],
                   constants if constants is not None else HillConstants())

    @property
    def n_muscles(self) -> int:
        return len(self.names)

    @property
    def thickness(self) -> np.ndarray:
        """Constant fibre-projection height h = l0 sin φ0 [m] (eq. (4), corrected)."""
        return self.l0 * np.sin(self.phi0)

    @property
    def vmax(self) -> np.ndarray:
        """Maximum contraction velocity v_max = vmax_per_l0 · l0 [m/s]."""
        return self.constants.vmax_per_l0 * self.l0

    def scaled(self, *, F0=1.0) -> "MuscleParameters":
        """A copy with F0 multiplied by ``F0`` (scalar or (M,)), e.g. a weaker subject."""
        s = np.broadcast_to(np.asarray(F0, float), (self.n_muscles,))
        return MuscleParameters(self.names, self.F0 * s, self.l0, self.l_ts, self.phi0, self.constants)
