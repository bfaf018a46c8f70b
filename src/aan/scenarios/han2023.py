"""Han, Wang & Yu 2023 reproductions: ``han2023/case1``–``case3`` and ``han2023/subjects``.

Settings, builders, published values and registration; the builders import the engine and the parts
when called (the registry is lazy). Metrics: :mod:`aan.metrics.han`; report: :mod:`aan.report.han2023`.
"""

from __future__ import annotations

import numpy as np

from .._validate import ConfigError
from .registry import Run, Scenario, Setting, register

PAPER = "Han, Wang & Yu 2023, SEA-driven upper-limb rehabilitation robot, interaction-evaluation AAN"
S = Setting
METRICS = "aan.metrics.han:han_trial_metrics"
CASE_REPORT = "aan.report.han2023:case_section"
#: the scenario's own defaults of the SEA inner loops (equal to :mod:`aan.robots.sea`'s ``K_FAST_DEFAULT`` and
#: ``K_T_DEFAULT``, and its ``INNER_LOOPS``), and of the named learning-rate sets
#: (:data:`aan.controllers.han2023.LEARNING_RATES`): declared here, so the registry imports no robot
K_FAST, K_T = 3.0, 3.0
INNER_LOOPS = ("velocity", "torque")
LEARNING_RATE_SETS = ("paper", "memory")


def _settings(**overrides):
    base = {
        "operations": S(32, "-", "Han 2023 Case I", "number of operations (round trips A→B→A)", kind="int",
                        lo=1, hi=10000),
        "level": S("passive", "-", "Han 2023 Case I", "participation level of the virtual human (schedule empty)",
                   kind="str", choices=("passive", "positive", "active"), applies={"schedule": ("",)}),
        "hand_mass": S(2.0, "kg", "not given; r_i < −1 (Fig. 6) needs a heavy limb", "limb mass at the handle",
                       lo=0.0),
        "K_h": S([10.0, 6.0], "N m/rad", "not given (independent simulation)", "limb joint stiffness", kind="vec2"),
        "D_h": S([3.0, 2.0], "N m s/rad", "not given (independent simulation)", "limb joint damping", kind="vec2"),
        "lead": S(0.3, "s", "not given", "how far an active human leads the reference"),
        "schedule": S("", "-", "Han 2023 Case III", "level by operation, e.g. 'passive:6,positive:6' "
                      "(empty: `level` throughout)", kind="str"),
        "pulse_amplitude": S(0.0, "N", "not given (Case II)", "normal force pulses at the handle (0: none)"),
        "pulse_width": S(0.2, "s", "not given (Case II)", "duration of each pulse", lo=0.0),
        "pulse_first": S(1.0, "s", "not given (Case II)", "time in the operation of the first pulse", lo=0.0),
        "pulse_spacing": S(2.0, "s", "not given (Case II)", "time between pulses", lo=0.0),
        "pulse_count": S(2, "-", "not given (Case II)", "pulses per operation", kind="int", lo=0),
        "k_fast": S(K_FAST, "N m s/rad", "eq. (9); paper 0.2 is unstable here",
                    "SEA fast-loop gain (inner_loop=velocity)", lo=0.0, applies={"inner_loop": ("velocity",)}),
        "inner_loop": S("velocity", "-", "velocity: eq. (9); torque: Albu-Schäffer et al. 2007",
                        "SEA inner loop: eq. (9) on θ̇ − q̇, or PD on the spring torque", kind="str",
                        choices=INNER_LOOPS),
        "k_t": S(K_T, "-", "a documented choice (robots/sea.py)", "torque loop: gain K_t on τ_d − τ_s",
                 lo=0.0, applies={"inner_loop": ("torque",)}),
        "d_t": S(None, "N m s/rad", "null: damping ratio 0.7", "torque loop: damping D_t on θ̇ − q̇",
                 kind="opt_float", lo=0.0, applies={"inner_loop": ("torque",)}),
        "lam": S(10.0, "1/s", "Han 2023 §IV", "λ of ε = ė + λe", lo=0.0, open_interval=True),
        "L0": S([2.0, 2.0], "N m s/rad", "Han 2023 §IV", "initial robust gain", kind="vec2"),
        "Q_K": S([50.0, 50.0], "-", "Han 2023 §IV", "learning rate of K", kind="vec2"),
        "Q_D": S([10.0, 10.0], "-", "Han 2023 §IV", "learning rate of D", kind="vec2"),
        "Q_tau": S([20.0, 20.0], "-", "Han 2023 §IV", "learning rate of τ", kind="vec2"),
        "learning_rates": S("paper", "-", "paper: Han 2023 §IV; memory: the paper's / 100",
                            "named Q_K, Q_D, Q_τ set (memory: the profile carries across operations; "
                            "excludes explicit Q_*)", kind="str", choices=LEARNING_RATE_SETS),
        "gamma0": S(0.0, "-", "not given; 0 worked in an independent simulation", "initial forgetting factor"),
        "gamma_floor": S(-0.5, "-", "not given; a documented choice", "lower bound of γ", lo=-1.0, hi=1.0,
                         open_interval=True),
        "margin": S(1.0, "1/s", "a documented choice", "required stability margin of the linearized loop",
                    lo=0.0),
        "vertical": S("abs", "-", "eq. (27); see controllers/han2023.py", "mean of |F⊥| or signed F⊥",
                      kind="str", choices=("abs", "signed")),
        "period": S(4.0, "s", "not given (independent simulation)", "round-trip duration (1 to 1e8 steps dt)",
                    lo=0.0, open_interval=True, steps_of="dt"),
        "blend": S(0.3, "s", "not given (independent simulation)", "cosine velocity blend", lo=0.0,
                   open_interval=True),
        "start": S([-0.10, 0.42], "m", "not given (independent simulation)", "target A", kind="vec2"),
        "target": S([0.10, 0.42], "m", "not given (independent simulation)", "target B", kind="vec2"),
        "dt": S(1e-3, "s", "Han 2023: 1 ms control", "RK4 step, in (1 µs, 10 ms)", lo=1e-6, hi=0.01,
                open_interval=True),
        "torque_limit": S(10.21, "N m", "Han 2023 §II nominal torque", "safety-stage limit on u_r", lo=0.0,
                          open_interval=True),
        "record_every": S(20, "steps", "-", "keep every n-th sample of the time series", kind="int", lo=0),
    }
    for k, v in overrides.items():
        base[k] = Setting(**{**base[k].__dict__, "default": v})
    return base


def _schedule(text: str):
    """'passive:6,positive:6' -> [(6, 'passive'), (6, 'positive')]; '' -> None."""
    if not text.strip():
        return None
    out = []
    for part in text.split(","):
        try:
            level, n = part.split(":")
            out.append((int(n), level.strip()))
        except ValueError:
            raise ConfigError(f"schedule: expected 'level:count' items separated by commas, got {part!r}") from None
    return out


def _sea(v):
    from ..robots import SEAParams

    return SEAParams(k_fast=v["k_fast"], inner_loop=v["inner_loop"], k_t=v["k_t"], d_t=v["d_t"])


def _gains(v, **extra):
    """HanGains of the settings: the named learning-rate set, or explicit Q_K, Q_D, Q_τ (not both)."""
    from ..controllers.han2023 import LEARNING_RATES, HanGains

    common = dict(lam=v["lam"], L0=v["L0"], vertical=v["vertical"], **extra)
    if v["learning_rates"] == "paper":
        return HanGains(Q_K=v["Q_K"], Q_D=v["Q_D"], Q_tau=v["Q_tau"], **common)
    explicit = {k: v[k] for k in ("Q_K", "Q_D", "Q_tau") if tuple(v[k]) != LEARNING_RATES["paper"][k]}
    return HanGains.with_rates(v["learning_rates"], **explicit, **common)


def _controller(v, sea, **extra):
    """The controller models the motor inertia the links feel: J, or J/(1 + K_t) with the torque loop, and
    Han's Table I links (it does not know the subject's hand mass)."""
    from ..controllers.han2023 import HanController
    from ..robots import HAN_LINKS

    return HanController(gains=_gains(v, **extra), model=HAN_LINKS, J=sea.apparent_inertia)


def _build(v):
    from ..controllers.han2023 import derive_bounds
    from ..patients import ImpedanceHuman, limb_loaded_links
    from ..robots import HAN_LINKS, SEAArm2
    from ..sim import SafetyConfig, SimOptions
    from ..trajectories import RoundTripReaching

    ref = RoundTripReaching(v["start"], v["target"], period=v["period"], blend=v["blend"])
    sea = _sea(v)
    arm = SEAArm2(limb_loaded_links(HAN_LINKS, v["hand_mass"]), sea)
    human = ImpedanceHuman(ref, level=v["level"], schedule=_schedule(v["schedule"]), K_h=v["K_h"], D_h=v["D_h"],
                           lead=v["lead"], pulses=dict(amplitude=v["pulse_amplitude"], width=v["pulse_width"],
                                                       first=v["pulse_first"], spacing=v["pulse_spacing"],
                                                       count=v["pulse_count"]))
    bounds = derive_bounds(arm, human, ref, _controller(v, sea, gamma0=0.0), margin=v["margin"],
                           gamma_floor=v["gamma_floor"])
    ctrl = _controller(v, sea, gamma0=v["gamma0"], L_bounds=bounds["L_bounds"], gamma_bounds=bounds["gamma_bounds"])
    q0, qd0, _ = ref.joint([0.0])
    options = SimOptions(dt=v["dt"], trial_period=v["period"], trials=v["operations"], reset=False,
                         record_every=v["record_every"], record_trials="all")
    who = v["schedule"] or v["level"]
    run = Run("han", f"Han 2023 AAN, {who} human", arm, human, ref, ctrl,
              q0[0], qd0[0], options, SafetyConfig(torque_limit=(v["torque_limit"],) * 2))
    run.info["bounds"] = bounds
    return [run]


register(Scenario(
    id="han2023/case1", version=1, title="Case I: passive human, 32 operations", paper=PAPER,
    settings=_settings(), build=_build, primary="han", figure="Fig. 6",
    expected={"variants": {"default": {}}, "values": {"default": {"han": {
        "first4": 34.49, "last4": 20.06, "L": "rises (Fig. 6)", "gamma": "falls (Fig. 6)"}}}},
    metrics=METRICS, report=CASE_REPORT,
))

register(Scenario(
    id="han2023/case2", version=1, title="Case II: positive human with normal force pulses, 20 operations",
    paper=PAPER, settings=_settings(operations=20, level="positive", pulse_amplitude=5.0),
    build=_build, primary="han", figure="Fig. 7",
    expected={"variants": {"default": {}}, "values": {"default": {"han": {
        "last4": "7.33 below the first 4", "L": "η changes rarely", "gamma": "responds to the vertical force"}}}},
    metrics=METRICS, report=CASE_REPORT,
))
register(Scenario(
    id="han2023/case3", version=1, title="Case III: passive → positive → active → positive → passive",
    paper=PAPER,
    settings=_settings(operations=30, schedule="passive:6,positive:6,active:6,positive:6,passive:6"),
    build=_build, primary="han", figure="Fig. 8",
    expected={"variants": {"default": {}}, "values": {"default": {"han": {
        "L": "falls in the active phase (Fig. 8)", "energy": "highest in the passive phases (Fig. 8(b))"}}}},
    metrics=METRICS, report=CASE_REPORT,
))


# ---------------------------------------------------------------------------
# 8 braced subjects (Table II)
# ---------------------------------------------------------------------------
#: Han 2023 Table II: sex, age [years], mass [kg], height [m]
TABLE_II = (("M", 30, 67.0, 1.83), ("F", 27, 46.5, 1.62), ("M", 28, 86.3, 1.70), ("M", 29, 62.1, 1.68),
            ("M", 26, 75.5, 1.82), ("M", 28, 64.3, 1.70), ("M", 24, 70.0, 1.73), ("M", 31, 75.5, 1.73))
#: Winter (2009), Biomechanics and Motor Control of Human Movement, Table 4.1: segment mass fractions
WINTER_FOREARM, WINTER_HAND = 0.016, 0.006


def braced_subjects(operations: int, seed: int, ref, brace=(np.deg2rad(90), np.deg2rad(120), 50.0, 2.0)):
    """The 8 virtual subjects: limb mass at the handle from Winter's forearm + hand fractions of the
    Table II body mass; passive impedance and the tendency to follow drawn from a seeded generator.

    Subjects 1–4 stay passive; subject 5 changes level erratically; subjects 6–8 follow the robot
    once they understand the task (after 6–10 operations), as the paper describes.
    """
    from ..patients import ImpedanceHuman

    rng = np.random.default_rng(seed)
    humans, masses = [], []
    for i, (_, _, mass, _) in enumerate(TABLE_II):
        K = rng.uniform(6.0, 12.0) * np.array([1.0, 0.6])
        D = rng.uniform(2.0, 4.0) * np.array([1.0, 0.66])
        if i < 4:
            schedule = [(operations, "passive")]
        elif i == 4:
            schedule = [(1, lev) for lev in rng.choice(["passive", "positive", "active"], operations)]
        else:
            k = int(rng.integers(6, 11))
            schedule = [(k, "passive"), (max(operations - k, 1), "positive")]
        humans.append(ImpedanceHuman(ref, schedule=schedule, K_h=K, D_h=D, brace=brace))
        masses.append((WINTER_FOREARM + WINTER_HAND) * mass)
    return humans, np.array(masses)


def _build_subjects(v):
    from ..controllers.han2023 import derive_bounds
    from ..patients import HumanCohort, limb_loaded_links
    from ..robots import HAN_LINKS, SEAArm2
    from ..sim import SafetyConfig, SimOptions
    from ..trajectories import RoundTripReaching

    ref = RoundTripReaching(v["start"], v["target"], period=v["period"], blend=v["blend"])
    humans, masses = braced_subjects(v["operations"], v["seed"], ref)
    sea = _sea(v)
    arms = [SEAArm2(limb_loaded_links(HAN_LINKS, m), sea) for m in masses]
    # the tightest of the subjects' derived bounds serves them all
    per = [derive_bounds(a, h, ref, _controller(v, sea, gamma0=0.0), margin=v["margin"],
                         gamma_floor=v["gamma_floor"]) for a, h in zip(arms, humans)]
    lo = max(b["L_bounds"][0] for b in per)
    hi = min(b["L_bounds"][1] for b in per)
    bounds = dict(per[int(np.argmin([b["L_bounds"][1] for b in per]))], L_bounds=(lo, hi))
    ctrl = _controller(v, sea, gamma0=v["gamma0"], L_bounds=(lo, hi), gamma_bounds=bounds["gamma_bounds"])
    q0, qd0, _ = ref.joint([0.0])
    options = SimOptions(dt=v["dt"], trial_period=v["period"], trials=v["operations"], reset=False,
                         record_every=v["record_every"], record_trials="none")
    run = Run("subjects", "Han 2023 AAN, 8 braced subjects", arms[0], HumanCohort(humans), ref,
              ctrl, np.tile(q0[0], (len(arms), 1)), qd0[0], options,
              SafetyConfig(torque_limit=(v["torque_limit"],) * 2), robot_params=np.stack([a.packed() for a in arms]))
    run.info["bounds"] = bounds
    return [run]


register(Scenario(
    id="han2023/subjects", version=1, title="8 braced subjects (Table II), 24 operations each",
    paper=PAPER, settings=_settings() | {
        "operations": S(24, "-", "Han 2023 §IV-B: 20–30", "operations per subject (the statistics compare the "
                        "first 4 with the last 4: below 8 the two groups overlap)", kind="int", lo=1, hi=10000),
        "seed": S(2023, "-", "a documented choice", "seed of the subjects' random traits", kind="int", lo=0)},
    build=_build_subjects, primary="subjects", figure="Fig. 9",
    expected={"variants": {"default": {}}, "values": {"default": {}}},
    metrics=METRICS, report="aan.report.han2023:subjects_section", run_summary="aan.metrics.han:subjects_summary",
))
