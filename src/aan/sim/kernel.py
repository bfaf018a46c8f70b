"""The compiled trial loop: fixed-step RK4 over one trial for a batch of robots.

:func:`build_trial_kernel` composes the component kernels (plant, patient,
reference, controller) into one ``@njit(parallel=True)`` function with
``prange`` over the batch (the loop's source is :mod:`aan.sim._loop`). The
composition is done once per combination of kernels and cached for the process
and on disk (a generated module per combination, keyed by the package's sources:
:func:`package_source_hash`), so a cohort, a parameter sweep or the next process
pays the compile cost once.

Kernel ABI (all arrays float64, 1-D rows of the batch; kernels allocate nothing):

* robot   ``dynamics(p, x, d)``              writes the rigid-body terms (M, C, G) at x
* plant   ``deriv(pp, x, u, tau_h, d, dx)``   writes dx[:nxp], given d = dynamics(pp, x)
* plant   ``signals(pp, x, u, d, out)``        what a robot reports beyond its state (``Robot.signal_names``,
  e.g. the SEA's motor input), recorded after the controller's signals
* patient ``torque(ph, t, trial, x, r, out)``  t is the phase in the trial [s], r the task's reference
  (below) at t; writes τ_h into out[:n_dof] and the patient's own signals (``Patient.signal_names``,
  e.g. its active torque) into out[n_dof:], recorded after the robot's signals
* reference ``ref(pref, t, r)``               r = [q_d(n), q̇_d(n), q̈_d(n)]
* kinematics ``kin(p, q1, q2, d, o)``      planar end point and Jacobian into d[o:] (only for a
  controller that needs ``"kinematics"``: at the state into ``D_KIN``, at the reference into ``D_KIN_REF``)
* controller ``law(pc, pst, t, trial, x, oz, r, tau_meas, prof_prev, d, u, sig, prof_out, w)``
  and ``zdot(pc, pst, x, oz, u, d, dx, w)`` for its internal states x[oz:oz+nz]
  (``oz = nxp``; zdot writes dx[oz:oz+nz]),
  given d = dynamics(pm, x) with the controller's model parameters pm, ``pst`` the controller's
  static block (one for the batch) and ``trial`` the trial index

``d`` follows :data:`aan.sim.layout.DYN`; its friction fields are zeroed once per robot, so on a
robot that does not fill them they read 0. The dynamics are evaluated once per RK4 stage; when the
controller's model equals the plant (``shared``), one evaluation serves both (trig dominates
the cost of a step). ``w`` is the controller's scratch row, sized from its declared layout
(``n_scratch``) and zeroed at every trial start.

With ``task=True`` the loop also records the **task signals** (:func:`task_signal_names`), the same for every
controller and robot, after the patient's signals: the tracking error q − q_d, the power u·q̇ of the
command and τ_h·q̇ of the patient, their positive parts, and the running peak of ‖τ_h‖ (its ``final``
is the trial's peak interaction torque).
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import importlib.util
import os
import sys
import warnings
from pathlib import Path

import numba as nb

from .. import _numba_load
from .._cache import cache_root

# aan's cached loops and kernels load without numba's registry refresh (0.5 s a process; see the module)
_numba_load.install()

#: Result of a robot's trial in ``status``: 0 ok, 1 diverged (state became non-finite),
#: 2 out of workspace (finite state beyond the robot's declared workspace, see ``WorkspaceLimits``).
#: Either stops that robot's trial at the step it happened.
STATUS_OK = 0
STATUS_DIVERGED = 1
STATUS_OUT_OF_WORKSPACE = 2
#: internal (never in a result): the batch-vectorised loop (``SimOptions(simd=True)``) hands this robot's trial
#: to the reference loop (it met a fault, a stop, divergence or the workspace bound)
STATUS_RERUN = 3

#: robots per chunk of the batch-vectorised loop (8 doubles: one AVX-512 register, two AVX2 ones)
SIMD_LANES = 8
#: a parameter row longer than this is read in place by the batch-vectorised loop, not copied per lane
SIMD_ROW_MAX = 64


#: the floating-point relaxations of ``SimOptions(fastmath=True)``: fused multiply-add, no signed zeros, x/y as
#: x·(1/y). Not ``nnan``/``ninf`` (they would let LLVM drop the loop's finiteness checks) nor ``reassoc``.
FASTMATH_FLAGS = ("arcp", "contract", "nsz")


def task_signal_names(n_dof: int) -> tuple[str, ...]:
    """Names of the task signals of an ``n_dof`` loop: ``task_e{j}`` = q_j − q_d,j [rad], ``task_p_robot`` =
    u·q̇ [W], ``task_p_human`` = τ_h·q̇ [W], ``task_p_robot_pos``/``task_p_human_pos`` their positive parts [W]
    (means × T = positive work), ``task_tau_h_peak`` = max so far of ‖τ_h‖ [N m], ``task_p_assist`` =
    (u − Ĝ(q))·q̇ [W] and its positive part: the power of the command beyond the gravity of the controller's
    own model (a device that carries itself does no assistance work; ``aan compare``'s robot work).
    Only for a 2-DOF loop (``n_dof == 2``)."""
    return tuple(f"task_e{j + 1}" for j in range(n_dof)) + (
        "task_p_robot", "task_p_human", "task_p_robot_pos", "task_p_human_pos", "task_tau_h_peak",
        "task_p_assist", "task_p_assist_pos")


@nb.njit(cache=True, inline="always")
def fill(a, v):
    for j in range(a.shape[0]):
        a[j] = v


@nb.njit(cache=True, inline="always")
def kin_none(p, q1, q2, d, o):
    """The kinematics kernel of a loop whose controller needs none (never called)."""


@nb.njit(cache=True, inline="always")
def dynamics_kin_none(p, x, d):
    """The fused dynamics + state-kinematics kernel of a robot that has none (never called)."""


@nb.njit(cache=True, inline="always")
def plant_signals_none(p, x, u, d, out):
    """The signal kernel of a robot that records nothing beyond its state (never called)."""


#: the loop's source (:mod:`aan.sim._loop`), compiled per combination of kernels
_LOOP_FILE = str(Path(__file__).with_name("_loop.py"))
#: the batch-vectorised loop's source (:mod:`aan.sim._loop_lanes`)
_LANES_FILE = str(Path(__file__).with_name("_loop_lanes.py"))
#: the reference table's source (:mod:`aan.sim._tabulate`)
_TABLE_FILE = str(Path(__file__).with_name("_tabulate.py"))


@functools.lru_cache(maxsize=None)
def _loop_source(path: str = _LOOP_FILE) -> str:
    return Path(path).read_text(encoding="utf-8")


@functools.lru_cache(maxsize=None)
def package_source_hash() -> str:
    """sha256 of every source file of the ``aan`` package (relative path and content): the key of the on-disk
    loop cache. Numba invalidates a cached function only when its own file changes, not when a kernel it
    inlines from another module does; keying the generated loop by the whole package's sources makes any
    edit recompile it."""
    root = Path(__file__).resolve().parent.parent
    h = hashlib.sha256()
    for f in sorted(root.rglob("*.py")):
        if "__pycache__" in f.parts:
            continue
        h.update(f.relative_to(root).as_posix().encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def loop_cache_dir() -> Path:
    """Where generated loops (and numba's cache of them) live: ``$AAN_CACHE_DIR/loops`` or ``~/.cache/aan/loops``."""
    return Path(cache_root()) / "loops"


def _importable(f) -> str | None:
    """``module:name`` of a kernel that a generated module can import (a module-level function of aan), else None."""
    mod, name = getattr(f, "__module__", None), getattr(f, "__name__", None)
    if not mod or not name or not mod.startswith("aan.") or "<" in name:
        return None
    try:
        return f"{mod}:{name}" if getattr(importlib.import_module(mod), name, None) is f else None
    except ImportError:
        return None


#: attribute of a kernel made by a factory: ``("module:factory", (args...))``, each argument an importable
#: kernel or a literal (bool, int, float, str); the generated module rebuilds the kernel by that call
FACTORY_ATTR = "__aan_factory__"


def _kernel_lines(alias: str, f) -> list[str] | None:
    """Source lines that bind ``alias`` to kernel ``f`` in a generated module (an import, or a factory call
    :data:`FACTORY_ATTR` on importable arguments), else None (then the loop compiles in the process)."""
    ref = _importable(f)
    if ref is not None:
        mod, name = ref.split(":")
        return [f"from {mod} import {name} as {alias}"]
    made = getattr(f, FACTORY_ATTR, None)
    if not (isinstance(made, tuple) and len(made) == 2):
        return None
    factory, args = made
    mod, _, name = str(factory).partition(":")
    try:
        if getattr(importlib.import_module(mod), name, None) is None or not mod.startswith("aan."):
            return None
    except ImportError:
        return None
    lines, call = [f"from {mod} import {name} as _factory_{alias}"], []
    for i, a in enumerate(args):
        if isinstance(a, (bool, int, float, str)):
            call.append(repr(a))
            continue
        r = _importable(a)
        if r is None:
            return None
        lines.append(f"from {r.split(':')[0]} import {r.split(':')[1]} as _arg_{alias}_{i}")
        call.append(f"_arg_{alias}_{i}")
    lines.append(f"{alias} = _factory_{alias}({', '.join(call)})")
    # the factory must hand back this very kernel for these arguments (a cached factory), else the
    # module would compile a different function than the one the caller holds
    try:
        ns: dict = {}
        exec("\n".join(lines), ns)
    except Exception:  # noqa: BLE001 - any failure means: not rebuildable, compile in the process
        return None
    return lines if ns.get(alias) is f else None


_WARNED: list[str] = []


def _cached_loop_module(kernels: dict, config: dict, parallel: bool, source: str | None = None,
                        prefix: str = "aan_loop", wrap: str | None = None):
    """The generated module of this kernel combination, compiled with numba's on-disk cache; None when a kernel
    is neither importable by name nor rebuildable by an importable factory (:data:`FACTORY_ATTR`; e.g. defined
    in a test, or made by a factory from arrays), when the JIT is disabled, when
    ``AAN_LOOP_CACHE=0``, or when the cache folder cannot be written (then the loop compiles in this process,
    as before). ``source`` is the module body (default the trial loop, :mod:`aan.sim._loop`; the real-time
    steps of :mod:`aan.rt.kernels` use their own) and ``prefix`` the generated module's name prefix. ``wrap``
    (``module:function``) binds every kernel to ``function(kernel)`` (the lanes build's copies)."""
    if os.environ.get("NUMBA_DISABLE_JIT", "0") not in ("", "0") or os.environ.get("AAN_LOOP_CACHE", "1") == "0":
        return None
    binds = {k: _kernel_lines(f"_k_{k}" if wrap else k, f) for k, f in kernels.items()}
    if any(v is None for v in binds.values()):
        return None
    if wrap is not None:
        wmod, _, wname = wrap.partition(":")
        binds = {k: [*v, f"from {wmod} import {wname} as _wrap", f"{k} = _wrap(_k_{k})"] for k, v in binds.items()}
    body = _loop_source() if source is None else source
    head = [f"# generated by aan.sim.kernel ({prefix}): one kernel combination", ""]
    head += [line for k in sorted(binds) for line in binds[k]]
    head += [f"{k} = {config[k]!r}" for k in sorted(config)]
    head += ["CACHE = True", f"PARALLEL = {parallel!r}", ""]
    key = hashlib.sha256("\n".join([nb.__version__, sys.version, package_source_hash(), *head]).encode()).hexdigest()[:24]
    name = f"{prefix}_{key}"
    if name in sys.modules:
        return sys.modules[name]
    folder = loop_cache_dir()
    path = folder / f"{name}.py"
    try:
        if not path.exists():
            folder.mkdir(parents=True, exist_ok=True)
            tmp = folder / f".{name}.{os.getpid()}.tmp"
            tmp.write_text("\n".join(head) + "\n" + body, encoding="utf-8")
            os.replace(tmp, path)
        spec = importlib.util.spec_from_file_location(name, path)
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
        return module
    except OSError as exc:
        sys.modules.pop(name, None)
        if not _WARNED:
            _WARNED.append(str(folder))
            warnings.warn(f"cannot write the loop cache in {folder} ({exc.strerror}); compiling in this process "
                          "(set AAN_CACHE_DIR to a writable directory to keep compiled loops)", stacklevel=3)
        return None


@functools.lru_cache(maxsize=None)
def build_trial_kernel(dynamics, plant_deriv, patient_torque, reference, ctrl_law, ctrl_zdot,
                       nxp: int, n_dof: int, nz: int, nu: int, ncs: int, nprof: int, zoh: bool,
                       parallel: bool = True, kinematics=kin_none, n_scratch: int = 1,
                       plant_signals=plant_signals_none, nps: int = 0, nhs: int = 0, task: bool = False,
                       dynamics_kin=dynamics_kin_none, fastmath: bool = False, simd: tuple | None = None):
    """Compose and compile the trial loop for one combination of component kernels.

    Parameters are compile-time constants of the loop; the numeric parameters of
    every component are runtime arrays, so changing a value never recompiles.
    ``dynamics_kin`` (a robot's :attr:`~aan.sim.components.Robot.dynamics_kinematics_kernel`) replaces the
    dynamics and the kinematics at the state where the law runs, when the loop has kinematics.
    ``fastmath``: compile with :data:`FASTMATH_FLAGS` (a separate generated module; the default is strict).
    ``simd``: None for the reference loop, else ``(shared_all, (n_pp, n_pm, n_ph, n_pref, n_pc, n_ps),
    (single_pp, single_pm, single_ph, single_pref))`` (every robot's model is its plant; the parameter rows'
    lengths; which are one row for the batch) for the batch-vectorised loop
    (:mod:`aan.sim._loop_lanes`), which needs continuous control (``zoh`` False).
    """
    nx = nxp + nz
    has_kin = kinematics is not kin_none
    has_dk = has_kin and dynamics_kin is not dynamics_kin_none
    n_w = max(int(n_scratch), 1)
    # signal layout: [x_plant (nxp) | tau_h (n_dof) | u (nu) | controller signals (ncs) | plant signals (nps)
    #                 | patient signals (nhs) | task signals (n_dof + 7, if task)]
    o_th = nxp
    o_u = nxp + n_dof
    o_cs = nxp + n_dof + nu
    o_ps = o_cs + ncs
    o_hs = o_ps + nps
    o_ts = o_hs + nhs
    if task and n_dof != 2:
        raise ValueError("the task signals are defined for 2-DOF loops")
    ns = o_ts + (len(task_signal_names(n_dof)) if task else 0)
    has_ps = nps > 0
    n_th = n_dof + nhs
    n_psig = max(nps, 1)
    has_prof = nprof > 0
    has_z = nz > 0
    n_ref = 3 * n_dof
    n_cs = max(ncs, 1)
    n_pf = max(nprof, 1)
    n_kk = 4 * nx
    n_acc = 2 * ns

    config = dict(nx=nx, nxp=nxp, n_dof=n_dof, nz=nz, nu=nu, ncs=ncs, nprof=nprof, nps=nps, nhs=nhs,
                  zoh=bool(zoh), task=bool(task), has_kin=has_kin, has_dk=has_dk,
                  n_w=n_w, o_th=o_th, o_u=o_u, o_cs=o_cs,
                  o_ps=o_ps, o_hs=o_hs, o_ts=o_ts, ns=ns, has_ps=has_ps, n_th=n_th, n_psig=n_psig,
                  has_prof=has_prof, has_z=has_z, n_ref=n_ref, n_cs=n_cs, n_pf=n_pf, n_kk=n_kk, n_acc=n_acc,
                  FASTMATH=FASTMATH_FLAGS if fastmath else ())
    kernels = dict(dynamics=dynamics, plant_deriv=plant_deriv, patient_torque=patient_torque, reference=reference,
                   ctrl_law=ctrl_law, ctrl_zdot=ctrl_zdot, kinematics=kinematics, plant_signals=plant_signals,
                   dynamics_kin=dynamics_kin)
    path, wrap, prefix = _LOOP_FILE, None, "aan_loop"
    if simd is not None:
        if zoh:
            raise ValueError("the batch-vectorised loop runs continuous control only")
        shared_all, lengths, singles = simd
        W = SIMD_LANES
        config |= dict(W=W, shared_all=bool(shared_all))
        for name, n in zip(("pp", "pm", "ph", "pref", "pc", "ps"), lengths):
            config[f"n_{name}"] = max(int(n), 1)
            config[f"cp_{name}"] = int(n) <= SIMD_ROW_MAX
        for name, one in zip(("pp", "pm", "ph", "pref"), singles):
            config[f"sh_{name}"] = bool(one)
        # the sizes of the chunk's [field][lane] blocks (stack arrays need literal sizes)
        sizes = dict(nx=nx, nu=nu, cs=n_cs, pf=n_pf, w=n_w, th=n_th, ref=n_ref, psig=n_psig, acc=n_acc, ns=ns)
        sizes |= {k: config[f"n_{k}"] for k in ("pp", "pm", "ph", "pref", "pc", "ps")}
        config |= {f"W_{k}": W * v for k, v in sizes.items()} | {"W_2": 2 * W, "W3_pf": 3 * W * n_pf}
        path, wrap, prefix = _LANES_FILE, "aan.sim._lanes:lane_kernel", "aan_lanes"
    module = _cached_loop_module(kernels, config, bool(parallel), source=_loop_source(path), prefix=prefix,
                                 wrap=wrap)
    if module is not None:
        return module.run_trial, ns
    if wrap is not None:
        from ._lanes import lane_kernel

        kernels = {k: lane_kernel(f) for k, f in kernels.items()}
    g = {"__name__": "aan.sim._loop_exec", **kernels, **config, "CACHE": False, "PARALLEL": bool(parallel)}
    exec(compile(_loop_source(path), path, "exec"), g)
    return g["run_trial"], ns


@functools.lru_cache(maxsize=None)
def build_tabulator(reference, kinematics, n_dof: int, fastmath: bool = False):
    """The compiled ``tabulate(pp, pm, shared, pref, dt, n_steps, rtab, ktab)`` of :mod:`aan.sim._tabulate` for
    this reference kernel and kinematics kernel (``kin_none``: r only), cached like the trial loop (a generated
    module, prefix ``aan_reftab``). ``fastmath`` as the loop's, so that its table is what that loop's stages
    would evaluate."""
    config = dict(n_ref=3 * int(n_dof), has_kin=kinematics is not kin_none,
                  FASTMATH=FASTMATH_FLAGS if fastmath else ())
    kernels = dict(reference=reference, kinematics=kinematics)
    module = _cached_loop_module(kernels, config, False, source=_loop_source(_TABLE_FILE), prefix="aan_reftab")
    if module is not None:
        return module.tabulate
    g = {"__name__": "aan.sim._tabulate_exec", **kernels, **config, "CACHE": False}
    exec(compile(_loop_source(_TABLE_FILE), _TABLE_FILE, "exec"), g)
    return g["tabulate"]
