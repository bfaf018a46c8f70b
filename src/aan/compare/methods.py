"""The methods ``aan compare`` runs, the robots and the tasks: what each is, what it may tune, what was published.

A :class:`Method` declares its free parameters (a :class:`~aan.compare.tuning.ParamSpace` with ranges and
units), the values its paper used ("as published"; where the paper gives none, the project's documented
default, said so in ``published_source``), the tasks it fits and a builder ``build(values, ctx)`` that
returns the controller for one setting. Every method is tuned by the same procedure with the same budget
(:mod:`aan.compare.harness`); the ranges are declared here, before any run, and are the same for every
robot and task.

Tasks (:func:`make_task`): ``setpoint`` (Cao 2021 §3: a joint set-point from rest), ``reaching`` (Han 2023:
an A → B → A reach, scaled to the robot's links) and ``gait`` (Xu 2023: a normative hip–knee cycle), each on
the robots it fits (upper limb: ``arm2``, ``sea``; lower limb: ``hipknee``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .._validate import ConfigError
from .tuning import Param, ParamSpace

ROBOTS = ("arm2", "sea", "hipknee")
TASKS = ("setpoint", "reaching", "gait")
#: the limb each robot straps (the cohort's population must match)
LIMB = {"arm2": "upper", "sea": "upper", "hipknee": "lower"}
#: the tasks each robot fits
ROBOT_TASKS = {"arm2": ("setpoint", "reaching"), "sea": ("setpoint", "reaching"), "hipknee": ("setpoint", "gait")}


def make_robot(name: str):
    """The robot object of a robot name (``arm2``: Cao's arm; ``sea``: Han's SEA arm; ``hipknee``: Xu's)."""
    from ..robots import Arm2, HipKneeRobot, SEAArm2

    if name not in ROBOTS:
        raise ConfigError(f"unknown robot {name!r}; choose from {', '.join(ROBOTS)}")
    return {"arm2": Arm2, "sea": SEAArm2, "hipknee": HipKneeRobot}[name]()


@dataclass
class Task:
    """A task on a robot: reference, start state, trial period and how success is judged.

    ``error_stat``: the error a trial is judged by, ``"final"`` (a set-point: ‖q − q_d‖ at the trial's
    end) or ``"rms"`` (a tracking task: the trial's RMS of ‖q − q_d‖); success = that error ≤ ``tolerance``.
    """

    name: str
    robot: str
    reference: object
    q0: np.ndarray
    qd0: np.ndarray
    trial_period: float
    tolerance: float
    error_stat: str
    description: str
    period: float | None = None

    def to_json(self) -> dict:
        return {"name": self.name, "robot": self.robot, "reference": repr(self.reference),
                "q0": self.q0.tolist(), "qd0": self.qd0.tolist(), "trial_period": self.trial_period,
                "tolerance": self.tolerance, "error_stat": self.error_stat, "description": self.description}


def make_task(name: str, robot_name: str, robot, *, tolerance: float | None = None) -> Task:
    """The task ``name`` scaled to ``robot`` (tolerance default: 0.05 rad set-point, 0.1 rad tracking)."""
    from ..trajectories import GaitReference, RoundTripReaching, Setpoint

    if name not in TASKS:
        raise ConfigError(f"unknown task {name!r}; choose from {', '.join(TASKS)}")
    if name not in ROBOT_TASKS[robot_name]:
        raise ConfigError(f"task {name!r} does not fit robot {robot_name!r} (it fits {', '.join(ROBOT_TASKS[robot_name])})")
    if name == "setpoint":
        goal = (1.0, 0.5) if robot_name != "hipknee" else (0.5, 0.8)
        tol = 0.05 if tolerance is None else tolerance
        return Task(name, robot_name, Setpoint(goal), np.zeros(2), np.zeros(2), 4.0, tol, "final",
                    f"from rest at q = 0 to the set-point q_d = {list(goal)} rad (Cao 2021 §3 style)")
    tol = 0.1 if tolerance is None else tolerance
    if name == "reaching":
        links = getattr(robot, "links", None) or robot.params
        l1, l2 = links.l1, links.l2
        s = (l1 + l2) / (0.37 + 0.285)   # Han 2023's arm: start/target scaled to these links
        ref = RoundTripReaching((-0.10 * s, 0.42 * s), (0.10 * s, 0.42 * s), period=4.0, blend=0.3, l1=l1, l2=l2)
        q0, qd0, _ = ref.joint([0.0])
        return Task(name, robot_name, ref, q0[0], qd0[0], ref.period, tol, "rms",
                    f"round-trip reach A → B → A over {ref.period} s (Han 2023 §IV, scaled to the links)",
                    period=ref.period)
    ref = GaitReference()
    q0, qd0, _ = ref.joint([0.0])
    return Task(name, robot_name, ref, q0[0], qd0[0], ref.period, tol, "rms",
                f"one normative gait cycle of {ref.period} s (Xu 2023 §5, Schwartz 2008)", period=ref.period)


class DeviceModel:
    """The controllers' model of the robot: the device alone, without the patient's limb (packed rows of the
    robot's first ``n_model_params`` entries). The limb's weight is the patient's to carry, assisted as needed;
    no method is told it (each sees the same model)."""

    def __init__(self, robot):
        from ..robots import HipKneeRobot

        dev = HipKneeRobot(leg=None, friction=robot.friction, g=robot.g) if isinstance(robot, HipKneeRobot) else robot
        self.robot = dev
        self.row = np.atleast_2d(dev.packed())[0][:robot.n_model_params].copy()

    def packed(self) -> np.ndarray:
        return self.row

    def __repr__(self):
        return f"DeviceModel({type(self.robot).__name__}, no limb)"


@dataclass
class Context:
    """What a method's builder may know: the robot, the task, the integration step and the device model."""

    robot_name: str
    robot: object
    task: Task
    dt: float
    model: object = None
    #: the EMG of this setting's robots when the patients have muscles
    #: (:meth:`aan.patients.muscle_cohort.EMGOutput.robots`), else None
    emg: object = None

    def __post_init__(self):
        if self.model is None:
            self.model = DeviceModel(self.robot)


@dataclass(frozen=True)
class Method:
    """An AAN method (or a baseline) as ``aan compare`` runs it."""

    name: str
    label: str
    build: Callable[[dict, Context], object]
    space: ParamSpace
    published: dict
    published_source: str
    tasks: tuple = TASKS
    kind: str = "aan"          # "aan", "baseline" or "bound" (zero / full assistance)
    notes: str = ""

    def fits(self, task: str) -> bool:
        return task in self.tasks

    def to_json(self) -> dict:
        return {"name": self.name, "label": self.label, "kind": self.kind, "space": self.space.to_json(),
                "published": self.published, "published_source": self.published_source,
                "tasks": list(self.tasks), "notes": self.notes}


#: body mass of the nominal patient whose limb Xu's required torque is computed for (the population's mean)
NOMINAL_BODY_MASS = 78.0


def _required_torque(ctx: Context):
    """Xu's τ_req(t): the inverse dynamics M q̈_d + C q̇_d + G(q_d) of a nominal patient's limb along the task
    (Xu 2023 §4: the torque the leg needs to follow the gait; here the limb of the population's mean body
    mass: the robot with that limb minus the device alone; the hip–knee robot's leg alone)."""
    import copy

    from ..patients.cohort import WINTER_FOREARM, WINTER_HAND
    from ..patients.human import limb_loaded_links
    from ..robots import Arm2, HipKneeRobot, LegParams

    robot, ref = ctx.robot, ctx.task.reference
    nm = robot.n_model_params
    hand = (WINTER_FOREARM + WINTER_HAND) * NOMINAL_BODY_MASS
    if isinstance(robot, HipKneeRobot):
        with_limb, alone = HipKneeRobot.leg_alone(LegParams(NOMINAL_BODY_MASS), g=robot.g).packed()[:nm], None
    else:
        r = copy.copy(robot)
        if isinstance(robot, Arm2):
            r.params = limb_loaded_links(robot.params, hand)
        else:
            r.links = limb_loaded_links(robot.links, hand)
        with_limb, alone = r.packed()[:nm], ctx.model.packed()

    def tau(t):
        q, qd, qdd = ref.joint(np.atleast_1d(t))
        out = robot.model_inverse_dynamics(with_limb, q, qd, qdd)
        return out if alone is None else out - robot.model_inverse_dynamics(alone, q, qd, qdd)

    return tau


def _cao(v, ctx, observer=False):
    from ..controllers import CaoController, TorqueFactor
    from ..observers import MomentumObserver

    return CaoController(factor=TorqueFactor(float(v["tau_star"]), w_first=0.5), gamma=float(v["gamma"]),
                         stiffness_initial=1.0, observer=MomentumObserver() if observer else None, model=ctx.model)


def _mann(v, ctx):
    from ..controllers import MinimalAANController

    return MinimalAANController(r_star=float(v["r_star"]), gain_initial=float(v["gain_initial"]),
                                error_signal="e_norm_mean", exponent="converging", model=ctx.model)


def _han(v, ctx):
    from ..controllers import HanController, HanGains

    return HanController(gains=HanGains(lam=float(v["lam"]), L0=(float(v["L0"]),) * 2), model=ctx.model)


def _xu(v, ctx):
    """Xu's law with τ̂_h from the patients' EMG when they have muscles (``ctx.emg``), else from the GM observer."""
    from ..controllers import ObserverEstimate, XuController, XuGains

    estimate = ctx.emg.estimate() if ctx.emg is not None else ObserverEstimate()
    return XuController(model=ctx.model, reference=ctx.task.reference, required_torque=_required_torque(ctx),
                        estimate=estimate,
                        gains=XuGains(lam=(float(v["lam"]),) * 2, KD0=(float(v["KD0"]),) * 2,
                                      e_star=float(v["e_star"])))


def _admittance(v, ctx):
    from ..controllers import AdmittanceController, AdmittanceGains

    return AdmittanceController(gains=AdmittanceGains(lam=(float(v["lam"]),) * 2, KD=(float(v["KD"]),) * 2),
                                model=ctx.model)


def _impedance(v, ctx):
    from ..controllers import ImpedanceController

    return ImpedanceController(K=float(v["K"]), D=float(v["D"]), model=ctx.model)


def _zero(v, ctx):
    from ..controllers import ZeroAssistance

    return ZeroAssistance(gravity=True, model=ctx.model)


#: stiff position control: the upper end of the assistance scale (no tuning)
FULL_K = 400.0
FULL_D = 40.0


def _full(v, ctx):
    from ..controllers import ImpedanceController

    return ImpedanceController(K=FULL_K, D=FULL_D, model=ctx.model)


P = Param
METHODS: dict[str, Method] = {m.name: m for m in (
    Method("cao", "Cao 2021 (interaction factor from τ_h)", _cao,
           ParamSpace([P("tau_star", 0.5, 20.0, log=True, unit="N m", doc="desired interaction torque τ* of w_i = σ(τ̄ − τ*)"),
                       P("gamma", 1e-3, 0.5, log=True, doc="forgetting factor γ of eq. (5)")]),
           {"tau_star": 4.0, "gamma": 0.01}, "γ: Cao 2021 §3; τ*: not given (§3.2), the project's default"),
    Method("cao-gm", "Cao 2021 with the GM observer", lambda v, c: _cao(v, c, observer=True),
           ParamSpace([P("tau_star", 0.5, 20.0, log=True, unit="N m", doc="τ* as for cao"),
                       P("gamma", 1e-3, 0.5, log=True, doc="γ as for cao")]),
           {"tau_star": 4.0, "gamma": 0.01}, "as cao; observer gains: the project's documented defaults",
           notes="the momentum observer's τ̂ replaces the torque sensor (Cao 2021 §3.3)"),
    Method("mAAN", "Pehlivan 2016 minimal AAN", _mann,
           ParamSpace([P("r_star", 0.02, 1.0, log=True, unit="rad", doc="allowable error r* of eq. (31)"),
                       P("gain_initial", 0.5, 100.0, log=True, unit="N m/rad", doc="initial gain K₀")]),
           {"r_star": 0.8, "gain_initial": 1.0}, "Cao 2021 §3.4 (r* = 0.8 rad, K₀ = I)"),
    Method("han", "Han 2023 (learned K, D, τ; force-evaluation adaptation)", _han,
           ParamSpace([P("lam", 2.0, 30.0, log=True, unit="1/s", doc="λ of the sliding variable"),
                       P("L0", 0.5, 3.0, unit="N m s/rad", doc="initial robust gain L (within Han's bounds)")]),
           {"lam": 10.0, "L0": 2.0}, "Han 2023 §IV", tasks=("reaching",),
           notes="needs a path (the reach's straight line): reaching only"),
    Method("xu", "Xu 2023 (deformation + K_D modification), τ̂_h from EMG (muscle patients) or the GM observer", _xu,
           ParamSpace([P("lam", 1.0, 20.0, log=True, unit="1/s", doc="Λ"),
                       P("KD0", 1.0, 40.0, log=True, unit="N m s/rad", doc="initial K_D"),
                       P("e_star", 0.02, 0.3, log=True, unit="rad", doc="maximum allowable error e*")]),
           {"lam": 5.0, "KD0": 20.0, "e_star": 0.1}, "Xu 2023 §4–5 where given; Λ, e* the project's choices",
           tasks=("reaching", "gait"), notes="periodic tasks only (the deformation windows come from the cycle); "
                                               "τ̂_h from each patient's EMG on a muscle cohort (--patients muscle), "
                                               "from the momentum observer otherwise"),
    Method("admittance", "admittance baseline (Li 2017 after Xu 2023 §5)", _admittance,
           ParamSpace([P("lam", 1.0, 20.0, log=True, unit="1/s", doc="Λ"),
                       P("KD", 1.0, 40.0, log=True, unit="N m s/rad", doc="K_D")]),
           {"lam": 5.0, "KD": 20.0}, "Xu 2023 §5 / the project's defaults", tasks=("reaching", "gait"),
           kind="baseline"),
    Method("impedance", "fixed joint impedance (PD + gravity)", _impedance,
           ParamSpace([P("K", 1.0, 400.0, log=True, unit="N m/rad", doc="stiffness"),
                       P("D", 0.1, 40.0, log=True, unit="N m s/rad", doc="damping")]),
           {"K": 50.0, "D": 10.0}, "no paper: the project's default", kind="baseline"),
    Method("zero", "zero assistance (transparent: u = the device's own gravity)", _zero, ParamSpace([]), {}, "-",
           kind="bound"),
    Method("full", f"full assistance (stiff PD, K = {FULL_K:g}, D = {FULL_D:g})", _full, ParamSpace([]), {}, "-",
           kind="bound"),
)}
DEFAULT_METHODS = ("cao", "mAAN", "han", "xu", "admittance", "impedance", "zero", "full")


def get_method(name: str) -> Method:
    if name not in METHODS:
        raise ConfigError(f"unknown method {name!r}; choose from {', '.join(METHODS)}")
    return METHODS[name]
