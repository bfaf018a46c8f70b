r"""Muscle-driven interaction torque: a virtual subject's muscles, and the EMG-driven estimate of it.

Both evaluate the musculoskeletal model of :mod:`aan.musculo` in the compiled loop
at the *actual* joint state (muscle lengths, moment arms and fibre velocities follow
the robot), with activations tabulated over each task:

* :class:`MusclePatient` — the subject: its true muscle parameters and true
  activations a(t) give τ_h = Σ F_m(a_m, l_m, l̇_m)(−∂l_m/∂q), plus the passive
  joint moment when the model has ``passive="joint"`` (the mode travels in the
  packed muscle block's header, see :func:`aan.musculo.muscle_torque`);
* :class:`MuscleEstimate` — the controller's τ̂_h of Xu 2023 eq. (5): the model's
  (calibrated) parameters and the activations recovered from the processed EMG.

The activations do not depend on the state: the subject's neural drive is planned
per task (see :mod:`aan.patients.xu_subjects`), so they are tabulated before the task.
Tables are one block per task, (n_tasks, n, M), at a fixed sampling step; a task
beyond the table uses the last block.

Packed layout (patient row, and the estimator's block in the controller's static block; :data:`BLOCK`)::

    [dt, n, M, n_tasks, alpha, off_geometry, off_muscles, off_table, | geometry | muscles | table]

with offsets relative to the block start. The muscles are packed as columns (:meth:`MuscleModel.packed_muscles`)
and the geometry with a padded stride (:func:`aan.musculo.geometry.packed_stride`).
"""

from __future__ import annotations

import numba as nb
import numpy as np

from .._validate import ConfigError, positive
from ..musculo.model import muscle_torque
from ..sim._stack import stack_array
from ..sim.components import Patient
from ..sim.layout import Layout
from ..sim.tables import table_cell

#: header of a packed muscle block (offsets relative to the block's start)
BLOCK = Layout("patients.muscle_block")
B_DT = BLOCK.field("dt", unit="s", doc="activation table step")
B_N = BLOCK.field("n", doc="samples per task")
B_M = BLOCK.field("n_muscles")
B_TASKS = BLOCK.field("n_tasks")
B_ALPHA = BLOCK.field("alpha", doc="force scale α of eq. (2)")
B_GEOM = BLOCK.field("off_geometry", doc="offset of the packed geometry")
B_MUSCLES = BLOCK.field("off_muscles", doc="offset of the packed muscles")
B_TABLE = BLOCK.field("off_table", doc="offset of the activation tables (n_tasks, n, M)")
HEADER = BLOCK.freeze().size
MAX_MUSCLES = 24
MOMENT_ARMS = 2 * MAX_MUSCLES  # two moment arms per muscle (hip, knee)


@nb.njit(cache=True, inline="always")
def _muscle_block_torque(pb, off, t, trial, x, out):
    """τ of the muscle block at pb[off:] for task ``trial`` at time t (activations interpolated linearly)."""
    dt = pb[off + B_DT]
    n = int(pb[off + B_N])
    M = int(pb[off + B_M])
    nt = int(pb[off + B_TASKS])
    alpha = pb[off + B_ALPHA]
    og = off + int(pb[off + B_GEOM])
    om = off + int(pb[off + B_MUSCLES])
    ot = off + int(pb[off + B_TABLE])
    k = int(min(max(trial, 0), nt - 1))  # the engine passes the trial index as a float
    i, a = table_cell(t, dt, n)
    act = stack_array(MAX_MUSCLES)  # module constants: numba sees compile-time sizes
    l_scr = stack_array(MAX_MUSCLES)
    r_scr = stack_array(MOMENT_ARMS)
    base = ot + (k * n + i) * M
    for m in range(M):
        act[m] = (1.0 - a) * pb[base + m] + a * pb[base + M + m]
    muscle_torque(pb[og:om], pb[om:ot], x[0], x[1], x[2], x[3], act, alpha, out, l_scr, r_scr)


@nb.njit(cache=True, inline="always")
def _patient_kernel(ph, t, trial, x, r, out):
    _muscle_block_torque(ph, 0, t, trial, x, out)


@nb.njit(cache=True, inline="always")
def _estimate_kernel(pst, off, t, trial, x, oz, out):
    """The estimate-kernel form (:mod:`aan.controllers.xu2023`): the block in the static block at ``off``."""
    _muscle_block_torque(pst, off, t, trial, x, out)


def pack_block(model, alpha: float, tables, dt: float) -> np.ndarray:
    """The packed muscle block for ``model`` (a :class:`aan.musculo.MuscleModel`) and activation tables."""
    tab = np.asarray(tables, float)
    if tab.ndim == 2:
        tab = tab[None]
    if tab.ndim != 3 or tab.shape[2] != model.n_muscles or tab.shape[1] < 2:
        raise ConfigError(f"activation tables must have shape (n_tasks, n >= 2, {model.n_muscles}), got {tab.shape}")
    if not np.all(np.isfinite(tab)):
        raise ConfigError("activation tables must be finite")
    if model.n_muscles > MAX_MUSCLES:
        raise ConfigError(f"at most {MAX_MUSCLES} muscles are supported, the model has {model.n_muscles}")
    positive("activation table dt", dt)
    positive("alpha", alpha)
    pg = model.packed_geometry()
    pm = model.packed_muscles()
    og = HEADER
    om = og + pg.shape[0]
    ot = om + pm.shape[0]
    head = np.zeros(HEADER)
    for o, v in ((B_DT, dt), (B_N, tab.shape[1]), (B_M, model.n_muscles), (B_TASKS, tab.shape[0]),
                 (B_ALPHA, alpha), (B_GEOM, og), (B_MUSCLES, om), (B_TABLE, ot)):
        head[o] = v
    return np.concatenate([head, pg, pm, tab.ravel()])


class MusclePatient(Patient):
    """A virtual subject whose muscles produce τ_h (its true parameters and activations).

    Parameters
    ----------
    model : aan.musculo.MuscleModel
        The subject's true musculoskeletal model.
    activations : array (n_tasks, n, M)
        Muscle activations per task on a grid of step ``dt`` from the task start.
    dt : float
        Table step [s].
    alpha : float
        The subject's force scale α of eq. (2).
    """

    def __init__(self, model, activations, dt: float, alpha: float = 1.0):
        self.model = model
        self.dt = float(dt)
        self.alpha = float(alpha)
        self._packed = pack_block(model, alpha, activations, dt)

    def __repr__(self):
        return f"MusclePatient({self.model!r}, alpha={self.alpha})"

    @property
    def kernel(self):
        return _patient_kernel

    def packed(self):
        return self._packed


class MuscleEstimate:
    """τ̂_h for :class:`aan.controllers.xu2023.XuController`: the EMG-driven model (eq. (5)).

    ``activations`` are the ones recovered from the processed EMG through eq. (1) with
    the calibrated shape factor; ``alpha`` the calibrated scale factor.
    """

    kernel = staticmethod(_estimate_kernel)

    def __init__(self, model, activations, dt: float, alpha: float = 1.0):
        self.model = model
        self._packed = pack_block(model, alpha, activations, dt)

    def packed(self) -> np.ndarray:
        return self._packed
