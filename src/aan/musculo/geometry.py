r"""Muscle-tendon lengths and moment arms of the right leg of MyoLeg, tabulated once.

Xu et al. 2023 (Section 2) take the muscle-tendon length :math:`l_{mt}` and the
moment arm :math:`r^m = \partial l_{mt}/\partial q` "from AMS" (the AnyBody
Modeling System). This module takes them from MuJoCo's MyoLeg model
(``myo_sim.load("myolegs")``), which is a conversion of Rajagopal et al. 2016.
Joints: hip flexion ``hip_flexion_r`` and knee ``knee_angle_r``, both positive in
flexion [rad]. All other joints stay at ``qpos0`` (hip adduction/rotation 0, ankle 0).

Moment arm sign
---------------
MuJoCo's ``actuator_moment`` is ∂(actuator length)/∂q (checked against central
finite differences of ``actuator_length``), so this module's moment arm
:math:`r_j = \partial l_{mt}/\partial q_j` has the same sign and a muscle that
shortens when the joint flexes has r < 0 and a *flexion* torque
:math:`\tau_j = -F\, r_j > 0`.

Knee coupling
-------------
MyoLeg's knee drives seven other joints of the tibia and patella
(``knee_angle_translation1/2_r``, ``knee_angle_rotation2/3_r``,
``knee_angle_beta_translation1/2_r``, ``knee_angle_beta_rotation1_r``) through
joint-equality constraints, :math:`y - y_0 = \sum_k c_k (x - x_0)^k` with the
coefficients in ``eq_data[:5]``. The tabulation sets those joints from the
polynomials, and the knee moment arm is the total derivative

.. math:: r_\text{knee} = \frac{dl}{dq_k} = \frac{\partial l}{\partial q_k}
          + \sum_c \frac{\partial l}{\partial q_c}\, p_c'(q_k).

The knee column of ``actuator_moment`` alone is off by up to 26 mm for the vasti and
rectus femoris (as large as the moment arm itself at some poses; median ~30 % for
the vasti) and by up to 6 mm for the hamstrings and sartorius. The chain-rule sum
matches central finite differences of the MuJoCo lengths to < 1 nm.

Interpolation
-------------
Lengths and both moment arms are tabulated at the nodes of a regular grid (default
step 0.02 rad, hip [−0.6, 1.2], knee [0, 1.6] rad, plus one ghost node on each side)
and each table is interpolated separately by 2-D cubic convolution (Catmull-Rom,
Keys a = −1/2): C¹, exact for quadratics, error O(h³). Measured against MuJoCo at
300 random poses: length error ≤ 0.4 µm, moment-arm error ≤ 0.03 mm (tested with
bounds 1 µm and 0.1 mm). The moment arms are *not* obtained by differentiating an
interpolated length: the slope of a bilinear length grid jumps by up to 3.4 mm (hip)
and 1.0 mm (knee) at the nodes. Queries outside the grid are clamped to it: both the
length and the moment arms are those of the nearest grid point (documented
behaviour; the length is then not the integral of the moment arm). The grid extends
below MyoLeg's hip range (−0.52 rad); kinematics there is a plain extrapolation of
the joint. The tabulation (7719 poses) takes ~1 s after the ~1.3-2 s model load.

Cache
-----
The table is built with MuJoCo once and saved as ``.npz`` in ``$AAN_CACHE_DIR``
(default ``~/.cache/aan``) under a name keyed by the mujoco and myo-sim versions,
the muscle list and the grid, so later processes do not import MuJoCo at all. A
corrupt or mismatching file is rebuilt. Without mujoco/myo-sim and without a cache
:class:`~aan._validate.MissingExtra` (an ImportError and a ConfigError) gives the pip
command for ``aan[musculo]``; a cache directory that cannot be written is
:class:`~aan._validate.UnwritableDirectory` naming it and ``AAN_CACHE_DIR``. Both are
raised before the (~3 s) tabulation starts, and the CLI reports them in one line.
"""

from __future__ import annotations

import glob
import hashlib
import json
import math
import os
import tempfile
import time
import warnings
from dataclasses import dataclass, field

import numba as nb
import numpy as np

from .._cache import cache_root
from .._validate import ConfigError, MissingExtra, UnwritableDirectory, cut, finite, positive
from ..sim._stack import stack_array
from ..sim.layout import Layout

#: most muscles a packed geometry may hold (the compiled evaluation's stack accumulators)
MAX_GEOMETRY_MUSCLES = 64
_SPLIT_ENTRIES = 2 * MAX_GEOMETRY_MUSCLES  # a compile-time constant for stack_array

__all__ = [
    "MUSCLES",
    "KNEE_COUPLED_JOINTS",
    "GridSpec",
    "MuscleGeometry",
    "MyoLegKinematics",
    "load_geometry",
    "geometry_eval",
    "cache_dir",
    "writable_cache_dir",
    "GEOM_HEADER",
]

#: Right-leg MyoLeg muscles of the model (order of every (M,) array in this package).
#: The paper's electrodes name glmax, semimem, bflh, iliopsoas, sart, recfem, vasmed,
#: vaslat, semiten; MyoLeg splits glmax into glmax1-3 and iliopsoas into iliacus and
#: psoas; bfsh (knee only) and vasint (no electrode) complete the knee.
MUSCLES: tuple[str, ...] = (
    "glmax1_r", "glmax2_r", "glmax3_r", "semimem_r", "bflh_r", "bfsh_r", "iliacus_r",
    "psoas_r", "sart_r", "recfem_r", "vasmed_r", "vaslat_r", "semiten_r", "vasint_r",
)

HIP_JOINT = "hip_flexion_r"
KNEE_JOINT = "knee_angle_r"
#: Joints that MyoLeg drives from the knee angle through joint-equality polynomials.
KNEE_COUPLED_JOINTS: tuple[str, ...] = (
    "knee_angle_translation2_r", "knee_angle_translation1_r", "knee_angle_rotation2_r",
    "knee_angle_rotation3_r", "knee_angle_beta_translation2_r",
    "knee_angle_beta_translation1_r", "knee_angle_beta_rotation1_r",
)

MODEL_NAME = "myolegs"
_FORMAT = 1
#: Header of the packed geometry array (see :meth:`MuscleGeometry.packed`); the table follows it.
GEOM = Layout("musculo.geometry_header")
G_M = GEOM.field("n_muscles")
G_NH = GEOM.field("n_hip", doc="hip nodes")
G_NK = GEOM.field("n_knee", doc="knee nodes")
G_HIP0 = GEOM.field("hip_0", unit="rad", doc="first (ghost) hip node")
G_KNEE0 = GEOM.field("knee_0", unit="rad", doc="first (ghost) knee node")
G_STEP = GEOM.field("step", unit="rad", doc="grid step h")
G_HIP_LO = GEOM.field("hip_lo", unit="rad")
G_HIP_HI = GEOM.field("hip_hi", unit="rad")
G_KNEE_LO = GEOM.field("knee_lo", unit="rad")
G_KNEE_HI = GEOM.field("knee_hi", unit="rad")
G_STRIDE = GEOM.field("stride", doc="entries per field and node: PAD_STRIDE for up to PAD_STRIDE muscles "
                                     "(zero-padded), else n_muscles")
GEOM.field("reserved", 5, doc="zeros (keeps the table 16-aligned)")
GEOM_HEADER = GEOM.freeze().size
#: a geometry of up to this many muscles is packed with this stride (zeros after the last muscle), so the
#: compiled evaluation runs a loop of a compile-time length, which LLVM unrolls into vector registers
PAD_STRIDE = 16


def packed_stride(n_muscles: int) -> int:
    """Entries per field and node in the packed table of ``n_muscles`` muscles (see :data:`PAD_STRIDE`)."""
    return PAD_STRIDE if n_muscles <= PAD_STRIDE else int(n_muscles)


_INSTALL_HINT = ("the Xu 2023 scenarios need the musculo extra to build the MyoLeg muscle geometry table: "
                 "pip install 'aan[musculo]' (from a checkout: .venv/bin/pip install -e '.[musculo]')")


# ---------------------------------------------------------------------------
# Grid specification
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class GridSpec:
    """Tabulation grid of (q_hip, q_knee) [rad].

    Parameters
    ----------
    hip, knee : (float, float)
        Range [lo, hi] of hip flexion and knee flexion [rad] where the table is
        accurate; queries outside are clamped to it. ``hi - lo`` must be a multiple
        of ``step``. The defaults cover gait with margin.
    step : float
        Node spacing [rad] of both axes. One ghost node is added on each side.
    """

    hip: tuple[float, float] = (-0.6, 1.2)
    knee: tuple[float, float] = (0.0, 1.6)
    step: float = 0.02

    def __post_init__(self):
        positive("step", self.step)
        for name in ("hip", "knee"):
            rng = tuple(float(v) for v in np.asarray(getattr(self, name), float).ravel())
            if len(rng) != 2:
                raise ConfigError(f"{name} must be (lo, hi), got {getattr(self, name)!r}")
            lo, hi = finite(f"{name}[0]", rng[0]), finite(f"{name}[1]", rng[1])
            if not hi > lo:
                raise ConfigError(f"{name} must have hi > lo, got {rng}")
            n = (hi - lo) / self.step
            if abs(n - round(n)) > 1e-9 * max(1.0, n):
                raise ConfigError(f"{name} range {rng} is not a multiple of step {self.step}")
            if round(n) < 1:
                raise ConfigError(f"{name} range {rng} holds less than one step")
            object.__setattr__(self, name, (lo, hi))
        object.__setattr__(self, "step", float(self.step))

    @property
    def n_hip(self) -> int:
        """Number of hip nodes including the two ghost nodes."""
        return int(round((self.hip[1] - self.hip[0]) / self.step)) + 3

    @property
    def n_knee(self) -> int:
        """Number of knee nodes including the two ghost nodes."""
        return int(round((self.knee[1] - self.knee[0]) / self.step)) + 3

    def hip_nodes(self) -> np.ndarray:
        return self.hip[0] + self.step * (np.arange(self.n_hip) - 1.0)

    def knee_nodes(self) -> np.ndarray:
        return self.knee[0] + self.step * (np.arange(self.n_knee) - 1.0)

    def key(self) -> dict:
        return {"hip": list(self.hip), "knee": list(self.knee), "step": self.step}


# ---------------------------------------------------------------------------
# MuJoCo access (import only when needed)
# ---------------------------------------------------------------------------
def _import_mujoco():
    """``(mujoco, myo_sim)`` or an ImportError telling how to install them."""
    try:
        import mujoco  # noqa: PLC0415
        import myo_sim  # noqa: PLC0415
    except ImportError as exc:  # pragma: no cover - exercised through monkeypatch and a subprocess
        raise MissingExtra(f"mujoco and myo-sim are not importable ({cut(exc, 60)}); {_INSTALL_HINT}") from None
    return mujoco, myo_sim


def _versions() -> tuple[str, str] | None:
    """(mujoco, myo-sim) versions from the installed metadata, without importing them."""
    from importlib import metadata  # noqa: PLC0415

    try:
        return metadata.version("mujoco"), metadata.version("myo-sim")
    except metadata.PackageNotFoundError:
        return None


class MyoLegKinematics:
    """Direct MuJoCo evaluation of the MyoLeg right-leg muscle paths (slow; for tabulation and tests).

    Loads ``myo_sim.load("myolegs")`` (~1.3 s). :meth:`evaluate` sets hip flexion and
    knee angle, sets the knee-coupled joints from their equality polynomials, runs
    MuJoCo's position stage and returns the actuator lengths and moment arms.

    Parameters
    ----------
    muscles : sequence of str
        MyoLeg actuator names.
    """

    def __init__(self, muscles=MUSCLES):
        mujoco, myo_sim = _import_mujoco()
        self._mj = mujoco
        prev = mujoco.get_mju_user_warning()
        # MyoLeg's composition warns about an empty attach prefix; keep it out of
        # MUJOCO_LOG.TXT and stderr.
        mujoco.set_mju_user_warning(lambda msg: None)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                loaded = myo_sim.load(MODEL_NAME)
        finally:
            mujoco.set_mju_user_warning(prev)
        self.model, self.data = loaded[0], loaded[1]
        m = self.model
        obj = mujoco.mjtObj
        self.muscles = tuple(muscles)
        self.actuator_ids = np.array([self._id(obj.mjOBJ_ACTUATOR, n) for n in self.muscles])
        hip = self._id(obj.mjOBJ_JOINT, HIP_JOINT)
        knee = self._id(obj.mjOBJ_JOINT, KNEE_JOINT)
        self._hip_qpos, self._hip_dof = int(m.jnt_qposadr[hip]), int(m.jnt_dofadr[hip])
        self._knee_qpos, self._knee_dof = int(m.jnt_qposadr[knee]), int(m.jnt_dofadr[knee])
        self.coupled = []  # (name, qposadr, dofadr, coef (5,), qpos0 of the joint)
        for e in range(m.neq):
            if m.eq_type[e] != mujoco.mjtEq.mjEQ_JOINT or int(m.eq_obj2id[e]) != knee:
                continue
            j = int(m.eq_obj1id[e])
            self.coupled.append((mujoco.mj_id2name(m, obj.mjOBJ_JOINT, j), int(m.jnt_qposadr[j]),
                                 int(m.jnt_dofadr[j]), np.array(m.eq_data[e][:5], float),
                                 float(m.qpos0[m.jnt_qposadr[j]])))
        names = sorted(c[0] for c in self.coupled)
        if names != sorted(KNEE_COUPLED_JOINTS):
            raise RuntimeError(f"unexpected knee coupling in {MODEL_NAME}: {names}")
        self._knee_ref = float(m.qpos0[self._knee_qpos])
        self._dense = np.zeros((m.nu, m.nv))

    def _id(self, kind, name):
        i = self._mj.mj_name2id(self.model, kind, name)
        if i < 0:
            raise ConfigError(f"{MODEL_NAME} has no {kind.name[6:].lower()} named {name!r}")
        return int(i)

    def set_pose(self, q_hip: float, q_knee: float) -> None:
        """Set hip, knee and the seven knee-coupled joints; run the position stage."""
        m, d = self.model, self.data
        d.qpos[:] = m.qpos0
        d.qpos[self._hip_qpos] = q_hip
        d.qpos[self._knee_qpos] = q_knee
        x = q_knee - self._knee_ref
        for _, adr, _, c, ref in self.coupled:
            d.qpos[adr] = ref + c[0] + x * (c[1] + x * (c[2] + x * (c[3] + x * c[4])))
        self._mj.mj_fwdPosition(m, d)

    def lengths(self, q_hip: float, q_knee: float) -> np.ndarray:
        """Muscle-tendon lengths l_mt (M,) [m]."""
        self.set_pose(q_hip, q_knee)
        return self.data.actuator_length[self.actuator_ids].copy()

    def evaluate(self, q_hip: float, q_knee: float):
        """Lengths and moment arms at one pose.

        Returns
        -------
        l : (M,) [m]
        r : (M, 2) [m]
            Total derivatives dl/dq_hip, dl/dq_knee (knee through the coupling chain rule).
        columns : (M, 2) [m]
            The raw hip and knee columns of ``actuator_moment`` (the knee column alone
            ignores the coupled joints).
        """
        self.set_pose(q_hip, q_knee)
        d = self.data
        self._mj.mju_sparse2dense(self._dense, d.actuator_moment, d.moment_rownnz,
                                  d.moment_rowadr, d.moment_colind)
        mom = self._dense[self.actuator_ids]
        x = q_knee - self._knee_ref
        r = np.empty((len(self.muscles), 2))
        r[:, 0] = mom[:, self._hip_dof]
        r[:, 1] = mom[:, self._knee_dof]
        for _, _, dof, c, _ in self.coupled:
            dp = c[1] + x * (2.0 * c[2] + x * (3.0 * c[3] + x * 4.0 * c[4]))
            r[:, 1] += mom[:, dof] * dp
        cols = np.stack([mom[:, self._hip_dof], mom[:, self._knee_dof]], axis=1)
        return d.actuator_length[self.actuator_ids].copy(), r, cols

    def muscle_info(self) -> dict:
        """MuJoCo muscle parameters of the selected actuators (copies).

        ``gainprm`` columns: [range0, range1, force F0 [N], scale, lmin, lmax, vmax,
        fpmax, fvmax]; ``lengthrange`` (M, 2) [m] is the MTU length range that MuJoCo
        maps linearly onto normalised fibre lengths [range0, range1], so it implies a
        rigid-tendon optimal length L0 = Δlengthrange / Δrange and slack length
        l_ts = lengthrange0 − range0 · L0 (meaningful where range is not clipped to
        MyoLeg's [0.1, 1.8]).
        """
        m, a = self.model, self.actuator_ids
        return {"gainprm": np.array(m.actuator_gainprm[a, :9], float),
                "lengthrange": np.array(m.actuator_lengthrange[a], float),
                "acc0": np.array(m.actuator_acc0[a], float)}


# ---------------------------------------------------------------------------
# Tabulation and cache
# ---------------------------------------------------------------------------
def cache_dir() -> str:
    """``$AAN_CACHE_DIR`` or ``~/.cache/aan`` (:func:`aan._cache.cache_root`)."""
    return cache_root()


def writable_cache_dir() -> str:
    """:func:`cache_dir`, created if needed and checked by writing a probe file; else
    :class:`~aan._validate.UnwritableDirectory` naming the directory and how to choose another."""
    d = cache_dir()
    try:
        os.makedirs(d, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=d, suffix=".probe")
        os.close(fd)
        os.remove(probe)
    except OSError as exc:
        where = "AAN_CACHE_DIR" if os.environ.get("AAN_CACHE_DIR") else "the default, ~/.cache/aan"
        raise UnwritableDirectory(
            f"cannot write the muscle-geometry cache directory {d} ({where}): {exc.strerror or exc}; set "
            "AAN_CACHE_DIR to a writable directory, e.g. AAN_CACHE_DIR=/tmp/aan-cache") from None
    return d


def _spec_hash(grid: GridSpec, muscles) -> str:
    key = {"format": _FORMAT, "model": MODEL_NAME, "muscles": list(muscles), "grid": grid.key()}
    return hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:16]


def _cache_path(grid, muscles, versions) -> str:
    mj, ms = versions
    return os.path.join(cache_dir(), f"musculo_{MODEL_NAME}_{_spec_hash(grid, muscles)}_mujoco{mj}_myosim{ms}.npz")


def _tabulate(grid: GridSpec, muscles):
    t0 = time.perf_counter()
    kin = MyoLegKinematics(muscles)
    t_load = time.perf_counter() - t0
    qh, qk = grid.hip_nodes(), grid.knee_nodes()
    tab = np.empty((qh.size, qk.size, 3, len(muscles)))
    for i, a in enumerate(qh):
        for j, b in enumerate(qk):
            l, r, _ = kin.evaluate(a, b)
            tab[i, j, 0] = l
            tab[i, j, 1] = r[:, 0]
            tab[i, j, 2] = r[:, 1]
    info = kin.muscle_info()
    timing = {"load_s": t_load, "tabulate_s": time.perf_counter() - t0 - t_load}
    return tab, info, timing


def _save(path, tab, info, grid, muscles, versions, timing):
    """Write the cache file atomically (a temporary file renamed into place)."""
    os.makedirs(os.path.dirname(path), exist_ok=True)
    meta = {"format": _FORMAT, "model": MODEL_NAME, "muscles": list(muscles), "grid": grid.key(),
            "versions": list(versions), "timing": timing}
    fd, tmp = tempfile.mkstemp(dir=os.path.dirname(path), suffix=".tmp.npz")
    os.close(fd)
    try:
        np.savez(tmp, table=tab, meta=np.array(json.dumps(meta)), **info)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def _load(path, grid, muscles):
    """(table, info, meta) from a cache file, or None if missing/corrupt/mismatching."""
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            tab = np.array(z["table"], float)
            info = {k: np.array(z[k], float) for k in ("gainprm", "lengthrange", "acc0")}
    except Exception:  # noqa: BLE001 - any unreadable file is rebuilt
        return None
    M = len(muscles)
    if (meta.get("format") != _FORMAT or meta.get("muscles") != list(muscles)
            or meta.get("grid") != grid.key() or tab.shape != (grid.n_hip, grid.n_knee, 3, M)
            or not np.all(np.isfinite(tab)) or info["gainprm"].shape != (M, 9)
            or info["lengthrange"].shape != (M, 2) or info["acc0"].shape != (M,)):
        return None
    return tab, info, meta


# ---------------------------------------------------------------------------
# Interpolation kernel
# ---------------------------------------------------------------------------
@nb.njit(cache=True, inline="always")
def _cr_weight(t, k):
    """Catmull-Rom (Keys a = -1/2) weight of node k in {0, 1, 2, 3} (offsets -1..2) at t in [0, 1]."""
    t2 = t * t
    t3 = t2 * t
    if k == 0:
        return 0.5 * (-t3 + 2.0 * t2 - t)
    if k == 1:
        return 0.5 * (3.0 * t3 - 5.0 * t2 + 2.0)
    if k == 2:
        return 0.5 * (-3.0 * t3 + 4.0 * t2 + t)
    return 0.5 * (t3 - t2)


@nb.njit(cache=True, inline="always")
def _cell(x, x0, h, lo, hi, n):
    """Clamp x to [lo, hi] (NaN → lo); return (cell index i in [1, n-3], local t in [0, 1])."""
    if not x >= lo:
        x = lo
    elif x > hi:
        x = hi
    u = (x - x0) / h
    i = int(math.floor(u))
    if i < 1:
        i = 1
    elif i > n - 3:
        i = n - 3
    return i, u - i


@nb.njit(cache=True, inline="always")
def geometry_eval(packed, q_hip, q_knee, l_out, r_out):
    """Muscle-tendon lengths and moment arms at (q_hip, q_knee) [rad] from a packed table.

    Compiled kernel for use inside other ``@nb.njit`` code; allocates nothing.

    Parameters
    ----------
    packed : (P,) float64
        :meth:`MuscleGeometry.packed`: header ``[M, n_hip, n_knee, hip_0, knee_0, h,
        hip_lo, hip_hi, knee_lo, knee_hi, S, 0...]`` (``GEOM_HEADER`` = 16 entries; hip_0,
        knee_0 are the first (ghost) nodes, h the step [rad], S the stride
        :func:`packed_stride` (M) ≥ M), then the table at offset
        16, node-major: entry ``16 + ((i * n_knee + j) * 3 + f) * S + m`` holds field
        f ∈ {l_mt [m], ∂l/∂q_hip [m], ∂l/∂q_knee [m]} of muscle m < M at node (i, j); entries m ≥ M are zeros.
    q_hip, q_knee : float
        Joint angles [rad]; clamped to the grid range (a NaN angle is read as the
        lower bound, so the kernel never returns NaN).
    l_out : (M,) float64
        Written: l_mt [m].
    r_out : (2 M,) float64
        Written: ``r_out[2 m] = ∂l_m/∂q_hip``, ``r_out[2 m + 1] = ∂l_m/∂q_knee`` [m].
    """
    M = int(packed[G_M])
    split = stack_array(_SPLIT_ENTRIES)
    geometry_eval_split(packed, q_hip, q_knee, l_out, split)
    for m in range(M):  # [hip (M) | knee (M)] → (hip, knee) pairs
        r_out[2 * m] = split[m]
        r_out[2 * m + 1] = split[M + m]


@nb.njit(cache=True, inline="always")
def _bicubic_sums(packed, i, tx, j, ty, nk, M, S, l_out, r_out):
    """The bicubic sums at cell (i, j) of a table of stride S (S entries per field and node, zeros after muscle M),
    written for the M muscles. Called with the literal PAD_STRIDE, every loop has a compile-time length and the
    accumulators stay in vector registers (1.85× the runtime-length loop for 14 muscles). The sums and their order
    do not depend on S, so both calls give the same bits."""
    # accumulate on the stack, indexed by unsigned integers: numba then emits no negative-index wraparound
    # and LLVM vectorises the loops over muscles (1.75x; the same sums in the same order, bit for bit)
    al = stack_array(MAX_GEOMETRY_MUSCLES)
    ah = stack_array(MAX_GEOMETRY_MUSCLES)
    ak = stack_array(MAX_GEOMETRY_MUSCLES)
    wy = stack_array(4)
    Su = np.uint64(S)
    for m in range(Su):
        al[m] = 0.0
        ah[m] = 0.0
        ak[m] = 0.0
    for b in range(4):
        wy[b] = _cr_weight(ty, b)
    for a in range(4):
        wa = _cr_weight(tx, a)
        for b in range(4):
            w = wa * wy[b]
            base = np.uint64(GEOM_HEADER + ((i - 1 + a) * nk + (j - 1 + b)) * 3 * S)
            for m in range(Su):
                al[m] += w * packed[base + m]
                ah[m] += w * packed[base + Su + m]
                ak[m] += w * packed[base + np.uint64(2) * Su + m]
    Mu = np.uint64(M)
    for m in range(Mu):
        l_out[m] = al[m]
        r_out[m] = ah[m]
        r_out[Mu + m] = ak[m]


@nb.njit(cache=True, inline="always")
def geometry_eval_split(packed, q_hip, q_knee, l_out, r_out):
    """:func:`geometry_eval` with the moment arms split by joint: ``r_out[m] = ∂l_m/∂q_hip``,
    ``r_out[M + m] = ∂l_m/∂q_knee`` [m] (the same numbers; contiguous per joint, so the loop over muscles
    vectorises: the muscle model's kernel uses this form). Writes M entries of ``l_out`` and 2 M of ``r_out``."""
    M = int(packed[G_M])
    S = int(packed[G_STRIDE])
    nh = int(packed[G_NH])
    nk = int(packed[G_NK])
    h = packed[G_STEP]
    i, tx = _cell(q_hip, packed[G_HIP0], h, packed[G_HIP_LO], packed[G_HIP_HI], nh)
    j, ty = _cell(q_knee, packed[G_KNEE0], h, packed[G_KNEE_LO], packed[G_KNEE_HI], nk)
    if S == PAD_STRIDE:
        _bicubic_sums(packed, i, tx, j, ty, nk, M, PAD_STRIDE, l_out, r_out)  # the literal: compile-time loops
    else:
        _bicubic_sums(packed, i, tx, j, ty, nk, M, S, l_out, r_out)


def _cr_weights_np(t):
    t2 = t * t
    t3 = t2 * t
    return np.stack([0.5 * (-t3 + 2 * t2 - t), 0.5 * (3 * t3 - 5 * t2 + 2),
                     0.5 * (-3 * t3 + 4 * t2 + t), 0.5 * (t3 - t2)], axis=-1)


# ---------------------------------------------------------------------------
# Public container
# ---------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class MuscleGeometry:
    """Tabulated l_mt(q_hip, q_knee) and moment arms of the MyoLeg right-leg muscles.

    Build with :func:`load_geometry`. ``table`` has shape (n_hip, n_knee, 3, M): fields
    l_mt [m], ∂l/∂q_hip [m], ∂l/∂q_knee [m] at the nodes ``grid.hip_nodes()`` ×
    ``grid.knee_nodes()``. ``mujoco_info`` holds MuJoCo's muscle parameters
    (:meth:`MyoLegKinematics.muscle_info`), ``meta`` the cache metadata (versions, timing).
    """

    grid: GridSpec
    muscles: tuple
    table: np.ndarray
    mujoco_info: dict = field(default_factory=dict)
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        tab = np.asarray(self.table, float)
        M = len(self.muscles)
        shape = (self.grid.n_hip, self.grid.n_knee, 3, M)
        if M > MAX_GEOMETRY_MUSCLES:
            raise ConfigError(f"a geometry holds at most {MAX_GEOMETRY_MUSCLES} muscles, got {M}")
        if tab.shape != shape:
            raise ConfigError(f"table must have shape {shape}, got {tab.shape}")
        if not np.all(np.isfinite(tab)):
            raise ConfigError("table must be finite")
        tab = tab.copy()
        tab.setflags(write=False)
        object.__setattr__(self, "table", tab)
        object.__setattr__(self, "muscles", tuple(self.muscles))
        S = packed_stride(M)
        padded = np.zeros(shape[:3] + (S,))  # zeros after the last muscle (PAD_STRIDE)
        padded[..., :M] = tab
        packed = np.zeros(GEOM_HEADER + padded.size)
        g = self.grid
        for k, v in ((G_M, M), (G_NH, g.n_hip), (G_NK, g.n_knee), (G_HIP0, g.hip[0] - g.step),
                     (G_KNEE0, g.knee[0] - g.step), (G_STEP, g.step), (G_HIP_LO, g.hip[0]), (G_HIP_HI, g.hip[1]),
                     (G_KNEE_LO, g.knee[0]), (G_KNEE_HI, g.knee[1]), (G_STRIDE, S)):
            packed[k] = v
        packed[GEOM_HEADER:] = padded.ravel()
        packed.setflags(write=False)
        object.__setattr__(self, "_packed", packed)

    @property
    def n_muscles(self) -> int:
        return len(self.muscles)

    def packed(self) -> np.ndarray:
        """Flat float64 array for :func:`geometry_eval` (a copy; layout in its docstring)."""
        return self._packed.copy()

    def evaluate(self, q_hip, q_knee):
        """Lengths and moment arms by cubic convolution, vectorised over points.

        Parameters
        ----------
        q_hip, q_knee : float or array_like
            Joint angles [rad], broadcast together; clamped to the grid range.

        Returns
        -------
        l : (..., M) [m]
            Muscle-tendon lengths; shape (M,) for scalar input.
        r : (..., M, 2) [m]
            Moment arms ∂l/∂[q_hip, q_knee].
        """
        qh, qk = np.broadcast_arrays(np.asarray(q_hip, float), np.asarray(q_knee, float))
        if not (np.all(np.isfinite(qh)) and np.all(np.isfinite(qk))):
            raise ConfigError("q_hip and q_knee must be finite")
        shape = qh.shape
        qh, qk = qh.ravel(), qk.ravel()
        g = self.grid
        i, tx = self._cells(qh, g.hip, g.n_hip)
        j, ty = self._cells(qk, g.knee, g.n_knee)
        wx, wy = _cr_weights_np(tx), _cr_weights_np(ty)
        out = np.zeros((qh.size, 3, self.n_muscles))
        for a in range(4):
            for b in range(4):
                out += (wx[:, a] * wy[:, b])[:, None, None] * self.table[i - 1 + a, j - 1 + b]
        l = out[:, 0].reshape(shape + (self.n_muscles,))
        r = np.moveaxis(out[:, 1:], 1, 2).reshape(shape + (self.n_muscles, 2))
        return l, r

    def _cells(self, x, rng, n):
        h = self.grid.step
        x = np.clip(x, rng[0], rng[1])
        u = (x - (rng[0] - h)) / h
        i = np.clip(np.floor(u).astype(np.int64), 1, n - 3)
        return i, u - i


def load_geometry(grid: GridSpec | None = None, *, muscles=MUSCLES, rebuild: bool = False) -> MuscleGeometry:
    """The tabulated MyoLeg geometry: from the disk cache, or built with MuJoCo and cached.

    Parameters
    ----------
    grid : GridSpec, optional
        Tabulation grid (default :class:`GridSpec()`).
    muscles : sequence of str
        MyoLeg actuator names (default :data:`MUSCLES`).
    rebuild : bool
        Ignore an existing cache file and rebuild it.

    Raises
    ------
    MissingExtra
        (an ImportError) mujoco/myo-sim are not installed and no cache file exists.
    UnwritableDirectory
        (an OSError) no cache file exists and the cache directory cannot be written.
    """
    grid = GridSpec() if grid is None else grid
    if not isinstance(grid, GridSpec):
        raise ConfigError(f"grid must be a GridSpec, got {type(grid).__name__}")
    muscles = tuple(muscles)
    if len(muscles) == 0 or len(set(muscles)) != len(muscles):
        raise ConfigError(f"muscles must be distinct names, got {muscles}")
    versions = _versions()
    if versions is not None:
        path = _cache_path(grid, muscles, versions)
        hit = None if rebuild else _load(path, grid, muscles)
        if hit is None:
            # fail before the ~3 s tabulation: MuJoCo must import and the table must be savable
            _import_mujoco()
            writable_cache_dir()
            tab, info, timing = _tabulate(grid, muscles)
            try:
                _save(path, tab, info, grid, muscles, versions, timing)
            except OSError as exc:  # e.g. the disk filled up meanwhile: the table is still good for this process
                warnings.warn(f"could not save the muscle-geometry cache {path} ({exc}); it is rebuilt in the "
                              "next process (set AAN_CACHE_DIR to a writable directory)", stacklevel=2)
            meta = {"versions": list(versions), "timing": timing, "cache": path, "built": True}
        else:
            tab, info, meta = hit
            meta = dict(meta, cache=path, built=False)
        return MuscleGeometry(grid, muscles, tab, info, meta)
    # mujoco/myo-sim not installed: any cache of the same spec will do (newest first)
    pattern = os.path.join(cache_dir(), f"musculo_{MODEL_NAME}_{_spec_hash(grid, muscles)}_*.npz")
    for path in sorted(glob.glob(pattern), key=os.path.getmtime, reverse=True):
        hit = None if rebuild else _load(path, grid, muscles)
        if hit is not None:
            tab, info, meta = hit
            return MuscleGeometry(grid, muscles, tab, info, dict(meta, cache=path, built=False))
    _import_mujoco()  # raises MissingExtra (an ImportError) with the install hint
    raise MissingExtra(f"mujoco/myo-sim metadata not found: {_INSTALL_HINT}")  # pragma: no cover
