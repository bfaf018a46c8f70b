"""Cao et al. 2021 §3 reproductions: ``cao2021/3.1`` … ``cao2021/3.4``.

Settings, builders, published values and registration; the builders import the engine and the parts
when called (the registry is lazy), the report section is :mod:`aan.report.cao2021`.
"""

from __future__ import annotations

from .registry import Run, Scenario, Setting, register

PAPER = "Cao, Cheng, Yang & Dong 2021, Sci. China Tech. Sci. 64:836-846"
#: every Cao scenario's report section: the Figs. 4–7-style figure and per-trial tables
REPORT = "aan.report.cao2021:section"

S = Setting


def _common(runs: str = "single", **overrides) -> dict[str, Setting]:
    """The Cao 2021 settings with other ``overrides`` defaults.

    ``runs`` is what the scenario builds, for the settings' ``applies``: ``single`` (one eq. (3) run, the
    observer per ``observer``), ``observer_pair`` (§3.3: with and without the observer, so the observer_*
    settings always apply) or ``mann`` (§3.4: with the mAAN run, which uses ``r_star`` whatever ``factor``).
    """
    observer_applies = {} if runs == "observer_pair" else {"observer": (True,)}
    base = {
        "factor": S("fixed", "-", "Cao 2021 §3.1 (fixed) / §3.2 (torque) / §3.4 (error)",
                    "interaction factor law: fixed w, sigmoid of mean torque, or sigmoid of motion error",
                    kind="str", choices=("fixed", "torque", "error")),
        "interaction_factor": S(0.4, "-", "Cao 2021 §3.1", "fixed interaction factor w (factor=fixed)",
                                lo=0.0, hi=1.0, open_interval=True, applies={"factor": ("fixed",)}),
        "w_first": S(0.5, "-", "not given in the paper", "w of the first trial for factor=torque|error",
                     lo=0.0, hi=1.0, open_interval=True, applies={"factor": ("torque", "error")}),
        "tau_star": S(4.0, "N m", "not given in the paper (§3.2)", "desired interaction torque τ* (factor=torque)",
                     applies={"factor": ("torque",)}),
        "r_star": S(0.8, "rad", "Cao 2021 §3.4", "allowable motion error r* (factor=error, and mAAN)", lo=0.0,
                    open_interval=True, applies={} if runs == "mann" else {"factor": ("error",)}),
        "error_signal": S("s_norm_mean", "-", "Cao 2021 §3.4; q1_end reproduces the published numbers",
                          "signal r̄ of the error-driven factor (factor=error)", kind="str",
                          choices=("s_norm_mean", "e_norm_mean", "q1_end"), applies={"factor": ("error",)}),
        "gamma": S(0.01, "-", "Cao 2021 §3", "forgetting factor γ of eq. (5)", lo=0.0, open_interval=True),
        "stiffness_initial": S([[1.0, 0.0], [0.0, 1.0]], "N m/rad", "Cao 2021 §3.4 / Lemma 1 (text: 0)",
                               "K₀, the profile used as K(t−T) in trial 1 (scalar c means c·I)", kind="mat2"),
        "s_source": S("current", "-", "Cao 2021 eq. (7)", "s in eq. (7): current state, or previous trial (ILC)",
                      kind="str", choices=("current", "previous")),
        "torque_profile": S("constant", "-", "Cao 2021 §3.1/§3.2", "constant τ_i or the §3.2 piecewise profile",
                            kind="str", choices=("constant", "piecewise")),
        "interaction_torque": S([10.0, 0.0], "N m", "Cao 2021 §3.1",
                                "constant interaction torque τ_i (torque_profile=constant)", kind="vec2",
                                applies={"torque_profile": ("constant",)}),
        "torque_factor_offset": S(1.0, "-", "Cao 2021 §3.2 (printed: ⌊t/T⌋+1)",
                                  "offset in the §3.2 profile's factor ⌊t/T⌋ + offset (torque_profile=piecewise)",
                                  applies={"torque_profile": ("piecewise",)}),
        "observer": S(False, "-", "Cao 2021 §2.3, eq. (25)", "compensate with the momentum observer",
                      kind="bool"),
        "observer_A": S(0.0, "1/s", "not given; random-walk torque model", "A of eq. (19), times I",
                        applies=observer_applies),
        "observer_Q": S(100.0, "(N m)^2/s", "not given; ω = 10 rad/s", "Q_τ of eq. (19), times I", lo=0.0,
                        open_interval=True, applies=observer_applies),
        "observer_R": S(0.01, "(N m s)^2 s", "not given; ω = 10 rad/s", "R_e of eq. (20), times I", lo=0.0,
                        open_interval=True, applies=observer_applies),
        "trials": S(4, "-", "Cao 2021 §3", "number of trials (iterations)", kind="int", lo=1, hi=100000),
        "trial_period": S(10.0, "s", "Cao 2021 §3.2", "trial period T (1 to 1e8 steps dt)", lo=0.0,
                          open_interval=True, steps_of="dt"),
        "dt": S(1e-3, "s", "ode4 step (not stated; 1 ms)", "RK4 integration step, 1 µs to 1 s", lo=1e-6, hi=1.0),
        "control": S("continuous", "-", "Simulink ode4 reproduces the paper", "control evaluation: every RK4 "
                     "stage (continuous) or held per step (zoh)", kind="str", choices=("continuous", "zoh")),
        "q0": S([3.0, 2.0], "rad", "Cao 2021 §3", "initial joint positions q(0)", kind="vec2"),
        "qd0": S([1.0, 0.0], "rad/s", "Cao 2021 §3", "initial joint velocities q̇(0)", kind="vec2"),
        "q_desired": S([1.0, 0.0], "rad", "Cao 2021 §3", "set-point q_d", kind="vec2"),
        "torque_limit": S(1000.0, "N m", "not in the paper; does not bind in the paper's 4 trials (§3.1 peak "
                          "|τ_c| ≈ 380 N m in trial 4); binds from trial 12 with more trials (§3.1, w = 0.4)",
                          "safety-stage saturation per joint", lo=0.0, open_interval=True),
        "record_every": S(10, "steps", "-", "keep every n-th sample of the time series", kind="int", lo=0),
        "mann_error_signal": S("e_norm_mean", "-", "Cao 2021 §3.4: 'mean value of the motion errors'",
                               "r̄ of the mAAN gain update", kind="str",
                               choices=("e_norm_mean", "e_norm_end", "s_norm_mean", "s_norm_end", "s_norm_rms")),
        "mann_exponent": S("converging", "-", "eq. (31) prints sign(r* − r̄)",
                           "exponent of the ratio term of eq. (31)", kind="str",
                           choices=("converging", "printed")),
        "mann_law": S("passivity", "-", "Pehlivan 2016; eq. (31) as printed is unstable for K ⪯ M",
                      "mAAN torque law", kind="str", choices=("passivity", "printed")),
    }
    for k, v in overrides.items():
        base[k] = Setting(**{**base[k].__dict__, "default": v})
    return base


def _factor(v):
    from ..controllers import ErrorFactor, FixedFactor, TorqueFactor

    if v["factor"] == "fixed":
        return FixedFactor(v["interaction_factor"])
    if v["factor"] == "torque":
        return TorqueFactor(v["tau_star"], w_first=v["w_first"])
    return ErrorFactor(v["r_star"], signal=v["error_signal"], w_first=v["w_first"])


def _run(v, name, label, controller) -> Run:
    """One run of ``controller`` on the planar arm, with the settings' patient, set-point, options and safety."""
    from ..patients import CaoPiecewiseTorque, ConstantTorque
    from ..robots import Arm2
    from ..sim import SafetyConfig, SimOptions
    from ..trajectories import Setpoint

    if v["torque_profile"] == "constant":
        patient = ConstantTorque(v["interaction_torque"])
    else:
        patient = CaoPiecewiseTorque(offset=v["torque_factor_offset"], trial_period=v["trial_period"])
    options = SimOptions(dt=v["dt"], trial_period=v["trial_period"], trials=v["trials"], reset=True,
                         control=v["control"], record_every=v["record_every"])
    safety = SafetyConfig(torque_limit=(v["torque_limit"],) * 2)
    return Run(name, label, Arm2(), patient, Setpoint(v["q_desired"]), controller, v["q0"], v["qd0"], options,
               safety)


def _cao_run(v, name, label, observer: bool) -> Run:
    from ..controllers import CaoController
    from ..observers import MomentumObserver

    obs = None
    if observer:
        obs = MomentumObserver(A=v["observer_A"], Q_tau=v["observer_Q"], R_e=v["observer_R"])
    ctrl = CaoController(factor=_factor(v), gamma=v["gamma"], stiffness_initial=v["stiffness_initial"],
                         s_source=v["s_source"], observer=obs)
    return _run(v, name, label, ctrl)


def _build_single(v):
    return [_cao_run(v, "cao", "eq. (3) + eq. (7)" + (" + observer, eq. (25)" if v["observer"] else ""),
                     v["observer"])]


def _build_33(v):
    return [_cao_run(v, "observer", "eq. (25): with force estimation", True),
            _cao_run(v, "no_observer", "eq. (3): without force estimation", False)]


def _build_34(v):
    from ..controllers import MinimalAANController

    mann = MinimalAANController(r_star=v["r_star"], gain_initial=v["stiffness_initial"],
                                error_signal=v["mann_error_signal"], exponent=v["mann_exponent"],
                                law=v["mann_law"])
    return [_cao_run(v, "cao", "eq. (3) + eq. (7), error-driven w", False),
            _run(v, "mann", "eq. (31): minimal AAN", mann)]


# ---- published values (Cao 2021 §3) --------------------------------------------------------------
E31 = {
    "w=0.4": {"cao": {"error_end": [[1.513, 0], [1.072, 0], [0.896, 0], [0.798, 0]],
                      "stiffness_mean_last": [[13.048, 0.155], [0.155, 0.956]]}},
    "w=0.6": {"cao": {"error_end": [[1.723, 0], [1.231, 0], [1.034, 0], [0.924, 0]],
                      "stiffness_mean_last": [[11.237, 0.137], [0.137, 0.922]]}},
}
E32 = {"cao": {"error_end": [[0.759, 0.111], [0.460, 0.048], [0.865, 0.151], [1.167, 0.247]],
               "stiffness_mean_last": [[4.333, 0.096], [0.096, 0.226]],
               "interaction_mean": [[2.988, 0], [4.231, 0], [5.475, 0], [6.719, 0]]}}
E33 = {"observer": {"error_end": [[0.094, 0], [0.032, 0], [0.013, 0], [0.002, 0]],
                    "stiffness_mean_last": [[2.923, 0.3034], [0.304, 1.076]]},
       "no_observer": E31["w=0.4"]["cao"]}
E34 = {"cao": {"error_end": [[1.513, 0], [1.666, 0], [1.348, 0], [1.131, 0]],
               "stiffness_mean_last": [[9.141, 0.117], [0.117, 0.406]]},
       "mann": {"error_end": [[6.832, -0.640], [0.966, 0], [0.966, 0], [0.800, 0]],
                "stiffness_mean_last": [[12.501, 0], [0, 12.501]]}}

register(Scenario(
    id="cao2021/3.1", version=1, title="Effectiveness of the interaction factor (fixed w)", paper=PAPER,
    settings=_common(), build=_build_single, primary="cao", figure="Fig. 4", report=REPORT,
    expected={"variants": {"w=0.4": {"interaction_factor": 0.4}, "w=0.6": {"interaction_factor": 0.6}},
              "values": E31},
))
register(Scenario(
    id="cao2021/3.2", version=1, title="Time-varying interaction torque, torque-driven w", paper=PAPER,
    settings=_common(factor="torque", torque_profile="piecewise"), build=_build_single, primary="cao",
    figure="Fig. 5", report=REPORT,
    expected={"variants": {"printed profile (offset 1)": {},
                           "paper's means (offset 2)": {"torque_factor_offset": 2.0}},
              "values": {"printed profile (offset 1)": E32, "paper's means (offset 2)": E32}},
))
register(Scenario(
    id="cao2021/3.3", version=1, title="Effectiveness of the force estimation", paper=PAPER,
    settings=_common("observer_pair", observer=True), build=_build_33, primary="observer", figure="Fig. 6",
    report=REPORT,
    expected={"variants": {"default": {}}, "values": {"default": E33}},
))
register(Scenario(
    id="cao2021/3.4", version=1, title="Comparison with the minimal AAN controller", paper=PAPER,
    settings=_common("mann", factor="error", w_first=0.4), build=_build_34, primary="cao", figure="Fig. 7",
    report=REPORT,
    expected={"variants": {"law as written": {},
                           "published computation (q1 at trial end)": {"error_signal": "q1_end"}},
              "values": {"law as written": E34, "published computation (q1 at trial end)": E34}},
))
