"""Han, Wang & Yu 2023 reproductions: ``han2023/case1``–``case3`` and ``han2023/subjects``."""

from __future__ import annotations

import numpy as np

from ..controllers.han2023 import LEARNING_RATES, HanController, HanGains, derive_bounds
from ..metrics.han import han_trial_metrics
from ..patients import ImpedanceHuman, limb_loaded_links
from ..robots import HAN_LINKS, SEAArm2, SEAParams
from ..robots.sea import INNER_LOOPS, K_FAST_DEFAULT, K_T_DEFAULT
from ..sim import SafetyConfig, SimOptions
from ..trajectories import RoundTripReaching
from .._validate import ConfigError
from .registry import Run, Scenario, Setting, register

PAPER = "Han, Wang & Yu 2023, SEA-driven upper-limb rehabilitation robot, interaction-evaluation AAN"
S = Setting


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
        "k_fast": S(K_FAST_DEFAULT, "N m s/rad", "eq. (9); paper 0.2 is unstable here",
                    "SEA fast-loop gain (inner_loop=velocity)", lo=0.0, applies={"inner_loop": ("velocity",)}),
        "inner_loop": S("velocity", "-", "velocity: eq. (9); torque: Albu-Schäffer et al. 2007",
                        "SEA inner loop: eq. (9) on θ̇ − q̇, or PD on the spring torque", kind="str",
                        choices=INNER_LOOPS),
        "k_t": S(K_T_DEFAULT, "-", "a documented choice (robots/sea.py)", "torque loop: gain K_t on τ_d − τ_s",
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
                            "excludes explicit Q_*)", kind="str", choices=tuple(LEARNING_RATES)),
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


def _sea(v) -> SEAParams:
    return SEAParams(k_fast=v["k_fast"], inner_loop=v["inner_loop"], k_t=v["k_t"], d_t=v["d_t"])


def _gains(v, **extra) -> HanGains:
    """HanGains of the settings: the named learning-rate set, or explicit Q_K, Q_D, Q_τ (not both)."""
    common = dict(lam=v["lam"], L0=v["L0"], vertical=v["vertical"], **extra)
    if v["learning_rates"] == "paper":
        return HanGains(Q_K=v["Q_K"], Q_D=v["Q_D"], Q_tau=v["Q_tau"], **common)
    explicit = {k: v[k] for k in ("Q_K", "Q_D", "Q_tau") if tuple(v[k]) != LEARNING_RATES["paper"][k]}
    return HanGains.with_rates(v["learning_rates"], **explicit, **common)


def _controller(v, sea: SEAParams, **extra) -> HanController:
    """The controller models the motor inertia the links feel: J, or J/(1 + K_t) with the torque loop."""
    return HanController(gains=_gains(v, **extra), J=sea.apparent_inertia)


def _build(v):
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


def _per_op(m, key, j=None, scale=1.0):
    """One value per operation (NaN for a failed operation), for plotting."""
    out = []
    for r in m:
        v = r.get(key)
        v = v if j is None or v is None else v[j]
        out.append(np.nan if v is None else float(v) * scale)
    return np.array(out)


def _cell(m, fmt, key, j=None, pick=None):
    """A table cell from per-operation rows: ``pick`` (a reducer over the rows, default the only row) of
    ``key``; a failed operation's status instead of a number."""
    bad = next((r for r in m if r.get("status", "ok") != "ok" or r.get(key) is None), None)
    if bad is not None:
        return str(bad.get("status") or "failed").upper().replace("_", " ") + f" (operation {bad['trial']})"
    vals = [r[key] if j is None else r[key][j] for r in m]
    return format((pick or (lambda v: v[0]))(vals), fmt)


def _scenario_id(res):
    """The id of the scenario that made ``res`` (from its provenance), or ``None``."""
    return res.meta.get("scenario") or (res.meta.get("provenance") or {}).get("scenario")


def case_figure(m, bounds, title):
    """Figure of one Han case: (a) Cartesian error, (b) robust gain L, (c) forgetting factor γ, (d) the
    interaction evaluation, per operation; dotted lines are the derived bounds."""
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    ops = np.arange(1, len(m) + 1)
    fig, axs = plt.subplots(2, 2, figsize=(12, 7.5), constrained_layout=True, sharex=True)
    ax = axs.ravel()
    ax[0].plot(ops, _per_op(m, "cartesian_error_mean", scale=1e3), "o-", label="mean distance, eq. (52)")
    ax[0].plot(ops, _per_op(m, "cartesian_rms", scale=1e3), "s--", label="true RMS")
    ax[0].set(title="(a) Cartesian error per operation", ylabel="Cartesian error ‖p − p_d‖ [mm]")
    ax[0].legend()
    ax[1].plot(ops, _per_op(m, "L", 0), "o-", color="C0", label="L₁ (joint 1)")
    ax[1].plot(ops, _per_op(m, "L", 1), "^:", color="C2", label="L₂ (joint 2)")
    ax[1].axhline(bounds["L_bounds"][1], color="C0", ls=":", lw=0.8, label="derived upper bound")
    ax[1].set(title="(b) robust gain L_i", ylabel="robust gain L_i [N m s/rad]")
    ax[1].legend()
    ax[2].plot(ops, _per_op(m, "gamma"), "s-", color="C1", label="γ_i")
    ax[2].axhline(bounds["gamma_bounds"][0], color="C1", ls=":", lw=0.8, label="derived lower bound")
    ax[2].set(title="(c) forgetting factor γ_i", xlabel="operation", ylabel="forgetting factor γ_i [-]")
    ax[2].legend()
    ax[3].plot(ops, _per_op(m, "r_tangential"), "o-", label="r_i (tangential)")
    ax[3].plot(ops, _per_op(m, "r_vertical"), "s-", label="r_i^vertical")
    ax[3].set(title="(d) interaction evaluation, eqs. (26)–(27)", xlabel="operation",
              ylabel="evaluation factor r_i [N]")
    ax[3].legend()
    for a in ax:
        a.grid(alpha=0.3)
        a.xaxis.set_major_locator(MaxNLocator(integer=True))
    fig.suptitle(title)
    return fig


def _report(vlabel, results, expected, vdir, out):
    import matplotlib.pyplot as plt

    (run, res, m), = results
    bounds = run.info["bounds"]
    first, last = m[:4], m[-4:]
    sid = _scenario_id(res)
    fig = case_figure(m, bounds, " — ".join(x for x in (sid, run.label, vlabel) if x))
    path = vdir / "figure.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    b = bounds  # short name for the f-strings below
    paper = expected.get("han", {})
    mean = np.mean
    lines = [f"![han2023 {vlabel}]({path.relative_to(out).as_posix()})", "",
             "| | ours | paper |", "|---|---|---|",
             f"| mean Cartesian error, first 4 operations [mm] | "
             f"{_cell(first, '.2f', 'cartesian_error_mean', pick=lambda v: mean(v) * 1e3)} | "
             f"{paper.get('first4', '–')} |",
             f"| mean Cartesian error, last 4 operations [mm] | "
             f"{_cell(last, '.2f', 'cartesian_error_mean', pick=lambda v: mean(v) * 1e3)} | "
             f"{paper.get('last4', '–')} |",
             f"| L₁: first → min → last | {_cell(m[:1], '.2f', 'L', 0)} → {_cell(m, '.2f', 'L', 0, min)} → "
             f"{_cell(m[-1:], '.2f', 'L', 0)} | {paper.get('L', '–')} |",
             f"| γ: first → last | {_cell(m[:1], '.2f', 'gamma')} → {_cell(m[-1:], '.2f', 'gamma')} | "
             f"{paper.get('gamma', '–')} |",
             f"| energy per operation, eq. (53): first 4 / last 4 [N² m² s] | "
             f"{_cell(first, '.2f', 'energy', pick=mean)} / {_cell(last, '.2f', 'energy', pick=mean)} | "
             f"{paper.get('energy', '–')} |",
             f"| clamps (L, γ) | {_cell(m[-1:], 'd', 'clamps_L')}, {_cell(m[-1:], 'd', 'clamps_gamma')} | – |",
             f"| safety events / diverged operations | {int(res.counters.sum())} / {int(res.diverged.sum())} | – |",
             "",
             f"Derived bounds (linearized loop at mid-path, margin {b['margin']} 1/s): effective gain ≤ "
             f"{b['L_eff_max']:.2f}, so L ∈ [{b['L_bounds'][0]:.2f}, {b['L_bounds'][1]:.2f}] with "
             f"γ ∈ [{b['gamma_bounds'][0]:.2f}, {b['gamma_bounds'][1]:.2f}].", ""]
    pick = [0, 1, 2, 4, 8, 16, 40, 80, 120, 160, 200, 239]
    lines += ["| L | " + " | ".join(f"{b['L_grid'][i]:.2f}" for i in pick) + " |",
              "|---|" + "---|" * len(pick),
              "| max Re λ [1/s] | " + " | ".join(f"{b['max_real'][i]:.2f}" for i in pick) + " |", ""]
    return lines


register(Scenario(
    id="han2023/case1", version=1, title="Case I: passive human, 32 operations", paper=PAPER,
    settings=_settings(), build=_build, primary="han", figure="Fig. 6",
    expected={"variants": {"default": {}}, "values": {"default": {"han": {
        "first4": 34.49, "last4": 20.06, "L": "rises (Fig. 6)", "gamma": "falls (Fig. 6)"}}}},
    metrics=han_trial_metrics, report=_report,
))

register(Scenario(
    id="han2023/case2", version=1, title="Case II: positive human with normal force pulses, 20 operations",
    paper=PAPER, settings=_settings(operations=20, level="positive", pulse_amplitude=5.0),
    build=_build, primary="han", figure="Fig. 7",
    expected={"variants": {"default": {}}, "values": {"default": {"han": {
        "last4": "7.33 below the first 4", "L": "η changes rarely", "gamma": "responds to the vertical force"}}}},
    metrics=han_trial_metrics, report=_report,
))
register(Scenario(
    id="han2023/case3", version=1, title="Case III: passive → positive → active → positive → passive",
    paper=PAPER,
    settings=_settings(operations=30, schedule="passive:6,positive:6,active:6,positive:6,passive:6"),
    build=_build, primary="han", figure="Fig. 8",
    expected={"variants": {"default": {}}, "values": {"default": {"han": {
        "L": "falls in the active phase (Fig. 8)", "energy": "highest in the passive phases (Fig. 8(b))"}}}},
    metrics=han_trial_metrics, report=_report,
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
    from ..patients import HumanCohort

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


def subject_statistics(result) -> list[dict]:
    """Per subject: first-4 / last-4 mean error and effort with one-way ANOVA and Tukey HSD p-values."""
    from scipy import stats

    rows = []
    for b in range(result.batch_size):
        fault = result.fault(b)
        if fault is not None:
            # a subject whose run failed has no statistics: it is excluded and says why
            rows.append({"subject": b + 1, **{f"{q}_{k}": None for q in ("error", "effort")
                                               for k in ("first4", "last4", "p_anova", "p_tukey")},
                         "status": fault["status"], "stopped": fault,
                         "diverged": bool(result.diverged[:, b].any()),
                         "holds": int(result.counters[:, b, :2].sum())})
            continue
        m = han_trial_metrics(result, robot=b)
        e = np.array([r["cartesian_error_mean"] for r in m])
        E = np.array([r["energy"] for r in m])
        row = {"subject": b + 1}
        for name, x in (("error", e), ("effort", E)):
            first, last = x[:4], x[-4:]
            row[f"{name}_first4"] = float(first.mean())
            row[f"{name}_last4"] = float(last.mean())
            same = np.allclose(first, last, rtol=0, atol=1e-15) or (np.ptp(first) == 0 and np.ptp(last) == 0)
            row[f"{name}_p_anova"] = 1.0 if same else float(stats.f_oneway(first, last).pvalue)
            row[f"{name}_p_tukey"] = 1.0 if same else float(stats.tukey_hsd(first, last).pvalue[0, 1])
        row["status"] = "ok"
        row["diverged"] = bool(result.diverged[:, b].any())
        row["holds"] = int(result.counters[:, b, :2].sum())
        rows.append(row)
    return rows


def _subjects_summary(results) -> dict:
    """``aan run han2023/subjects --json``: per-subject statistics beside the trials of subject 1."""
    (_, res, _), = results.values()
    rows = subject_statistics(res)
    return {"subjects": rows, "subjects_excluded": sum(r["status"] != "ok" for r in rows)}


def subjects_figure(per_subject, title):
    """(a) Cartesian error and (b) robot effort per operation, one line per subject (NaN where it failed)."""
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    fig, ax = plt.subplots(1, 2, figsize=(12, 4.4), constrained_layout=True)
    for b, m in enumerate(per_subject):
        ops = np.arange(1, len(m) + 1)
        ax[0].plot(ops, _per_op(m, "cartesian_error_mean", scale=1e3), label=f"S{b + 1}")
        ax[1].plot(ops, _per_op(m, "energy"), label=f"S{b + 1}")
    ax[0].set(title="(a) Cartesian error, eq. (52)", xlabel="operation", ylabel="Cartesian error ‖p − p_d‖ [mm]")
    ax[1].set(title="(b) robot effort, eq. (53)", xlabel="operation", ylabel="robot effort J_i [N² m² s]")
    for a in ax:
        a.grid(alpha=0.3)
        a.legend(fontsize=7, ncol=2)
        a.xaxis.set_major_locator(MaxNLocator(integer=True))
    fig.suptitle(title)
    return fig


def _report_subjects(vlabel, results, expected, vdir, out):
    import matplotlib.pyplot as plt

    (run, res, _), = results
    bounds = run.info["bounds"]
    stats_rows = subject_statistics(res)
    fig = subjects_figure([han_trial_metrics(res, robot=b) for b in range(res.batch_size)],
                          f"{_scenario_id(res) or 'han2023/subjects'}: {res.batch_size} braced subjects, "
                          "Cartesian error and robot effort per operation")
    path = vdir / "figure.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    lines = [f"![han2023 subjects]({path.relative_to(out).as_posix()})", "",
             "| subject | error first 4 → last 4 [mm] | p (ANOVA / Tukey) | effort first 4 → last 4 | p (ANOVA / Tukey) "
             "| holds | diverged |", "|---|---|---|---|---|---|---|"]
    for r in stats_rows:
        if r.get("status", "ok") != "ok" or r.get("error_first4") is None:
            st = str(r.get("status") or "failed").upper().replace("_", " ")
            lines.append(f"| {r['subject']} | {st} | – | {st} | – | {r.get('holds', '–')} | "
                         f"{r.get('diverged', '–')} |")
            continue
        lines.append(f"| {r['subject']} | {r['error_first4'] * 1e3:.2f} → {r['error_last4'] * 1e3:.2f} | "
                     f"{r['error_p_anova']:.3g} / {r['error_p_tukey']:.3g} | {r['effort_first4']:.2f} → "
                     f"{r['effort_last4']:.2f} | {r['effort_p_anova']:.3g} / {r['effort_p_tukey']:.3g} | "
                     f"{r['holds']} | {r['diverged']} |")
    lines += ["", f"Bounds (tightest over the subjects): L ∈ [{bounds['L_bounds'][0]:.2f}, "
              f"{bounds['L_bounds'][1]:.2f}], γ ∈ [{bounds['gamma_bounds'][0]:.2f}, "
              f"{bounds['gamma_bounds'][1]:.2f}].", ""]
    return lines


register(Scenario(
    id="han2023/subjects", version=1, title="8 braced subjects (Table II), 24 operations each",
    paper=PAPER, settings=_settings() | {
        "operations": S(24, "-", "Han 2023 §IV-B: 20–30", "operations per subject (the statistics compare the "
                        "first 4 with the last 4: below 8 the two groups overlap)", kind="int", lo=1, hi=10000),
        "seed": S(2023, "-", "a documented choice", "seed of the subjects' random traits", kind="int", lo=0)},
    build=_build_subjects, primary="subjects", figure="Fig. 9",
    expected={"variants": {"default": {}}, "values": {"default": {}}},
    metrics=han_trial_metrics, report=_report_subjects, run_summary=_subjects_summary,
))
