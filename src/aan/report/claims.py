"""The report's summary: per scenario, the paper's claims against ours, and whether each holds.

Each scenario id has a function here that, given the scenario and its variants' metrics (the JSON that
``metrics.json`` holds: ``{variant: {"runs": {run: [per-trial rows]}, "summary": ..., "settings": ...}}``),
returns rows ``{"claim", "paper", "ours", "holds"}``. ``holds`` is computed from the numbers the report
shows, never written in:

* ``yes``: every compared number agrees within the tolerance the claim states, or the stated ordering
  or trend holds in every compared case;
* ``partly``: some of them do;
* ``no``: none do, or a run needed for the comparison failed (its cell gives the status, e.g. DIVERGED).
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

YES, PARTLY, NO = "yes", "partly", "no"


class Failed(Exception):
    """A number needed for a claim is missing: the trial failed (``status``)."""

    def __init__(self, status: str):
        super().__init__(status)
        self.status = status


def _rows(data, variant, run):
    return data[variant]["runs"][run]


def _check(rows):
    """Raise :class:`Failed` for the first failed row."""
    for r in rows:
        st = r.get("status", "ok")
        if st != "ok":
            raise Failed(f"{st.upper().replace('_', ' ')} (trial {r['trial']})")
    return rows


def _get(rows, key, *index):
    """``[row[key][index...] for row in rows]``; :class:`Failed` if a row failed or lacks the value."""
    out = []
    for r in _check(rows):
        v = r.get(key)
        for i in index:
            v = None if v is None else v[i]
        if v is None or (isinstance(v, float) and not math.isfinite(v)):
            raise Failed(f"no {key} (trial {r['trial']})")
        out.append(v)
    return out


def _seq(xs, nd=3):
    return " ".join(f"{x:.{nd}f}" for x in xs)


def _share(flags) -> str:
    flags = list(flags)
    return YES if flags and all(flags) else (PARTLY if any(flags) else NO)


def _row(claim, paper, ours, holds):
    return {"claim": claim, "paper": paper, "ours": ours, "holds": holds}


def _guard(claim: str, paper: str, fn: Callable[[], tuple[str, str]]) -> dict:
    """A row whose ``ours`` and ``holds`` come from ``fn``; a failed run gives its status and ``no``."""
    try:
        ours, holds = fn()
    except Failed as f:
        ours, holds = f.status, NO
    return _row(claim, paper, ours, holds)


def _within(ours, paper, tol):
    return [abs(a - b) <= tol + 1e-12 for a, b in zip(ours, paper)]


def _rel_within(ours, paper, rtol):
    return [abs(a - b) <= rtol * abs(b) for a, b in zip(ours, paper)]


def _vary(sc, data):
    return [v for v in sc.expected.get("variants", {"default": {}}) if v in data]


# ---------------------------------------------------------------------------------------------------- Cao 2021
def _paper(sc, variant, run, key="error_end"):
    return sc.expected["values"][variant][run][key]


def _seq_claim(sc, data, variant, run, label, tol=1e-3, trials=None):
    paper = [p[0] for p in _paper(sc, variant, run)]
    sl = slice(None) if trials is None else trials

    def fn():
        ours = _get(_rows(data, variant, run), "error_end", 0)
        return _seq(ours[sl]), _share(_within(ours[sl], paper[sl], tol))
    return _guard(f"{label} (±{tol:g})", _seq(paper[sl]), fn)


def _k_claim(sc, data, variant, run, label, rtol=0.05):
    pk = _paper(sc, variant, run, "stiffness_mean_last")

    def fn():
        K = _get(_rows(data, variant, run), "stiffness_mean")[-1]
        diag = all(_rel_within([K[0][0], K[1][1]], [pk[0][0], pk[1][1]], rtol))
        off = all(_rel_within([K[0][1]], [pk[0][1]], rtol))
        return f"{K[0][0]:.3f}, {K[1][1]:.3f} / {K[0][1]:.3f}", _share([diag, off])
    return _guard(f"{label}: K₁₁, K₂₂ / K₁₂ (±{rtol:.0%})",
                  f"{pk[0][0]:.3f}, {pk[1][1]:.3f} / {pk[0][1]:.3f}", fn)


def _cao31(sc, data):
    rows = [_seq_claim(sc, data, v, "cao", f"s₁(T) per trial, {v}") for v in _vary(sc, data)]
    rows.append(_k_claim(sc, data, "w=0.4", "cao", "trial-4 mean K, w=0.4"))
    p4, p6 = ([p[0] for p in _paper(sc, v, "cao")] for v in ("w=0.4", "w=0.6"))

    def larger_w():
        a, b = (_get(_rows(data, v, "cao"), "error_end", 0) for v in ("w=0.4", "w=0.6"))
        flags = [y > x for x, y in zip(a, b)]
        return f"in {sum(flags)} of {len(flags)} trials", _share(flags)
    rows.append(_guard("larger w, larger error: s₁(T) at w=0.6 above w=0.4",
                       f"in {sum(y > x for x, y in zip(p4, p6))} of {len(p4)} trials", larger_w))
    return rows


def _dip_then_rise(s):
    return s[1] < s[0] and all(b > a for a, b in zip(s[1:], s[2:]))


def _cao32(sc, data):
    vs = _vary(sc, data)
    rows = [_seq_claim(sc, data, v, "cao", f"s₁(T) per trial, {v}") for v in vs]
    paper = [p[0] for p in _paper(sc, vs[0], "cao")]

    def trend():
        flags = [_dip_then_rise(_get(_rows(data, v, "cao"), "error_end", 0)) for v in vs]
        return f"in {sum(flags)} of {len(flags)} variants", _share(flags)
    rows.append(_guard("trend: s₁(T) falls in trial 2, then rises (τ_i passes τ*)",
                       "holds in the paper's values" if _dip_then_rise(paper) else "not in the paper's values", trend))

    def k_trend():
        flags = []
        for v in vs:
            k = [K[0][0] for K in _get(_rows(data, v, "cao"), "stiffness_mean")]
            flags.append(k[1] > k[0] and all(b < a for a, b in zip(k[1:], k[2:])))
        return f"in {sum(flags)} of {len(flags)} variants", _share(flags)
    rows.append(_guard("trend: mean K₁₁ rises in trial 2, then falls", "stated (§3.2, Fig. 5)", k_trend))
    off2 = "paper's means (offset 2)"
    if off2 in data:
        pt = [p[0] for p in _paper(sc, off2, "cao", "interaction_mean")]

        def means():
            ours = _get(_rows(data, off2, "cao"), "interaction_mean", 0)
            return _seq(ours), _share(_rel_within(ours, pt, 0.01))
        rows.append(_guard(f"trial-mean τ_i, {off2} (±1 %)", _seq(pt), means))
    return rows


def _cao33(sc, data):
    v = _vary(sc, data)[0]
    rows = [_seq_claim(sc, data, v, "observer", "s₁(T) per trial with force estimation")]
    po = [p[0] for p in _paper(sc, v, "observer")]
    pn = [p[0] for p in _paper(sc, v, "no_observer")]

    def lower():
        o = _get(_rows(data, v, "observer"), "error_end", 0)
        n = _get(_rows(data, v, "no_observer"), "error_end", 0)
        flags = [abs(a) < abs(b) for a, b in zip(o, n)]
        return f"in {sum(flags)} of {len(flags)} trials", _share(flags)
    rows.append(_guard("force estimation lowers s₁(T)",
                       f"in {sum(abs(a) < abs(b) for a, b in zip(po, pn))} of {len(po)} trials", lower))
    ko = _paper(sc, v, "observer", "stiffness_mean_last")[0][0]
    kn = _paper(sc, v, "no_observer", "stiffness_mean_last")[0][0]

    def k_lower():
        a = _get(_rows(data, v, "observer"), "stiffness_mean")[-1][0][0]
        b = _get(_rows(data, v, "no_observer"), "stiffness_mean")[-1][0][0]
        return f"{a:.3f} < {b:.3f}" if a < b else f"{a:.3f} ≥ {b:.3f}", YES if a < b else NO
    rows.append(_guard("force estimation lowers trial-4 mean K₁₁", f"{ko:.3f} < {kn:.3f}", k_lower))
    return rows


def _cao34(sc, data):
    vs = _vary(sc, data)
    rows = [_seq_claim(sc, data, v, "cao", f"proposed s₁(T) per trial, {v}") for v in vs]
    rows.append(_seq_claim(sc, data, vs[0], "mann", "mAAN s₁(T), trials 2–4", trials=slice(1, None)))
    pk = _paper(sc, vs[0], "mann", "stiffness_mean_last")[0][0]

    def k_mann():
        k = _get(_rows(data, vs[0], "mann"), "stiffness_mean")[-1][0][0]
        return f"{k:.3f}", YES if abs(k - pk) <= 0.01 * pk else NO
    rows.append(_guard("mAAN trial-4 mean K₁₁ (±1 %)", f"{pk:.3f}", k_mann))
    pc = _paper(sc, vs[0], "cao", "stiffness_mean_last")

    def compliant():
        flags, txt = [], []
        for v in vs:
            kc = _get(_rows(data, v, "cao"), "stiffness_mean")[-1]
            km = _get(_rows(data, v, "mann"), "stiffness_mean")[-1]
            flags.append(kc[0][0] < km[0][0] and kc[1][1] < km[1][1])
            txt.append(f"{v}: {kc[0][0]:.2f}, {kc[1][1]:.2f} vs {km[0][0]:.2f}, {km[1][1]:.2f}")
        return "; ".join(txt), _share(flags)
    rows.append(_guard("proposed ends more compliant: trial-4 mean K₁₁, K₂₂ below mAAN's",
                       f"{pc[0][0]:.2f}, {pc[1][1]:.2f} vs {pk:.2f}, {pk:.2f}", compliant))
    return rows


# ---------------------------------------------------------------------------------------------------- Han 2023
def _mean_mm(rows, sl):
    return float(np.mean(_get(rows[sl], "cartesian_error_mean"))) * 1e3


def _han_paper(sc, key):
    return sc.expected.get("values", {}).get("default", {}).get("han", {}).get(key)


def _han_falls(data, v="default"):
    def fn():
        rows = _rows(data, v, "han")
        a, b = _mean_mm(rows, slice(0, 4)), _mean_mm(rows, slice(-4, None))
        return f"{a:.2f} → {b:.2f} mm ({(b - a) / a:+.0%})", YES if b < a else NO
    return fn


def _han_case1(sc, data):
    p1, p2 = _han_paper(sc, "first4"), _han_paper(sc, "last4")
    rows = [_guard("Cartesian error falls, first 4 → last 4 operations",
                   f"{p1:.2f} → {p2:.2f} mm ({(p2 - p1) / p1:+.0%})", _han_falls(data))]

    def level():
        r = _rows(data, "default", "han")
        a, b = _mean_mm(r, slice(0, 4)), _mean_mm(r, slice(-4, None))
        return f"{a:.2f} / {b:.2f} mm", _share(_rel_within([a, b], [p1, p2], 0.10))
    rows.append(_guard("error level, first 4 / last 4 operations (±10 %)", f"{p1:.2f} / {p2:.2f} mm", level))

    def L_rises():
        L = _get(_rows(data, "default", "han"), "L", 0)
        return f"{L[0]:.2f} → {L[-1]:.2f}", YES if L[-1] > L[0] else NO

    def g_falls():
        g = _get(_rows(data, "default", "han"), "gamma")
        return f"{g[0]:.2f} → {g[-1]:.2f}", YES if g[-1] < g[0] else NO
    rows.append(_guard("robust gain L₁ rises (first → last operation)", "rises (Fig. 6)", L_rises))
    rows.append(_guard("forgetting factor γ falls (first → last operation)", "falls (Fig. 6)", g_falls))
    return rows


def _han_case2(sc, data):
    rows = [_guard("Cartesian error falls, first 4 → last 4 operations", "falls", _han_falls(data))]

    def drop():
        r = _rows(data, "default", "han")
        d = _mean_mm(r, slice(0, 4)) - _mean_mm(r, slice(-4, None))
        return f"{d:.2f} mm", YES if abs(d - 7.33) <= 0.1 * 7.33 else NO
    rows.append(_guard("error drop, first 4 − last 4 operations (±10 %)", "7.33 mm", drop))

    def eta_rare():
        eta = _get(_rows(data, "default", "han"), "eta")
        n = sum(abs(b - a) > 1e-9 * max(1.0, abs(a)) for a, b in zip(eta, eta[1:]))
        return (f"changes in {n} of {len(eta) - 1} operations",
                YES if n <= (len(eta) - 1) / 4 else NO)
    rows.append(_guard("η changes rarely (in at most a quarter of the operations)", _han_paper(sc, "L"), eta_rare))
    return rows


def _phases(schedule: str):
    """'passive:6,positive:6' -> ['passive'] * 6 + ['positive'] * 6."""
    out = []
    for part in (schedule or "").split(","):
        if ":" in part:
            level, n = part.split(":")
            out += [level.strip()] * int(n)
    return out


def _han_case3(sc, data):
    levels = _phases(data["default"].get("settings", {}).get("schedule", ""))

    def L_active():
        L = _get(_rows(data, "default", "han"), "L", 0)
        act = [i for i, lev in enumerate(levels) if lev == "active" and i < len(L)]
        if not act:
            raise Failed("no active phase")
        before = L[act[0] - 1] if act[0] > 0 else L[0]
        return f"{before:.2f} → {L[act[-1]]:.2f}", YES if L[act[-1]] < before else NO

    def energy():
        E = _get(_rows(data, "default", "han"), "energy")
        by = {}
        for lev, e in zip(levels, E):
            by.setdefault(lev, []).append(e)
        mean = {lev: float(np.mean(v)) for lev, v in by.items()}
        if "passive" not in mean or len(mean) < 2:
            raise Failed("no phases to compare")
        others = max(v for k, v in mean.items() if k != "passive")
        txt = ", ".join(f"{k} {v:.2f}" for k, v in mean.items())
        return txt, YES if mean["passive"] > others else NO
    return [_guard("L₁ falls during the active phase", _han_paper(sc, "L"), L_active),
            _guard("mean energy per operation highest in the passive phases", _han_paper(sc, "energy"), energy)]


def _subjects(data):
    s = data["default"].get("summary") or {}
    rows = s.get("subjects")
    if not rows:
        raise Failed("no subject statistics")
    for r in rows:
        if r.get("status", "ok") != "ok" or r.get("error_first4") is None:
            raise Failed(f"subject {r.get('subject')}: {str(r.get('status') or 'failed').upper().replace('_', ' ')}")
    return {r["subject"]: r for r in rows}


def _han_subjects(sc, data):
    def group(ids, what):
        def fn():
            s = _subjects(data)
            flags = [what(s[i]) for i in ids if i in s]
            return f"{sum(flags)} of {len(flags)} subjects", _share(flags)
        return fn

    def less_error_more_effort(r):
        return r["error_last4"] < r["error_first4"] and r["effort_last4"] > r["effort_first4"]

    def error_falls_sig(r):
        return r["error_last4"] < r["error_first4"] and r["error_p_anova"] < 0.05

    def effort_falls_sig(r):
        return r["effort_last4"] < r["effort_first4"] and r["effort_p_anova"] < 0.05

    def effort_rises(r):
        return r["effort_last4"] > r["effort_first4"]
    return [
        _guard("subjects 1–4: error falls and effort rises (first 4 → last 4)", "4 of 4 subjects",
               group((1, 2, 3, 4), less_error_more_effort)),
        _guard("subjects 6–8: error falls (ANOVA p < 0.05)", "3 of 3 subjects", group((6, 7, 8), error_falls_sig)),
        _guard("subjects 6–8: effort falls (ANOVA p < 0.05)", "3 of 3 subjects", group((6, 7, 8), effort_falls_sig)),
        _guard("subject 5: effort rises", "rises", group((5,), effort_rises)),
    ]


# ---------------------------------------------------------------------------------------------------- Xu 2023
def _e_star(data, v):
    return float(data[v].get("settings", {}).get("e_star", 0.1))


def _within_e_star(data, v, run):
    def fn():
        e = _get(_rows(data, v, run), "error_mean")
        es = _e_star(data, v)
        flags = [max(x) <= es for x in e]
        return f"{sum(flags)} of {len(flags)} tasks", _share(flags)
    return fn


def _xu_subject(sc, data):
    rows = []
    for v in _vary(sc, data):
        run = next(iter(data[v]["runs"]))
        rows.append(_guard(f"mean |q − q_d| ≤ e* = {_e_star(data, v):g} rad at both joints, {v}",
                           "every task (e* not given)", _within_e_star(data, v, run)))
    return rows


def _xu_gain(sc, data):
    v = _vary(sc, data)[0]
    run = next(iter(data[v]["runs"]))

    def against():
        r = _rows(data, v, run)
        E = _get(r, "interaction_mean")
        K = list(zip(_get(r, "KD1"), _get(r, "KD2")))
        flags = []
        for k in range(1, len(r) - 1):  # effort change k-1 → k drives the gain change k → k+1
            for j in range(2):
                dE, dK = E[k][j] - E[k - 1][j], K[k + 1][j] - K[k][j]
                flags.append(dE * dK < 0)
        return f"{sum(flags)} of {len(flags)} changes (hip and knee)", _share(flags)
    return [_guard("K_D moves against the change of voluntary effort (mean |τ_h|), one task later",
                   "K_D falls as effort rises, rises as it falls (Fig. 7)", against),
            _guard(f"mean |q − q_d| ≤ e* = {_e_star(data, v):g} rad at both joints", "every task (e* not given)",
                   _within_e_star(data, v, run))]


def _methods(data, v):
    m = (data[v].get("summary") or {}).get("methods") or {}
    if "proposed" not in m or "admittance" not in m:
        raise Failed("no Table 1 summary")
    return m


def _xu_table1(sc, data):
    from ..scenarios.xu2023 import PAPER_TABLE1 as P

    vs = _vary(sc, data)
    v0 = vs[0]
    rows = []
    for key, name in (("dsj", "DSJ"), ("epud", "EPUD"), ("rmse", "RMSE")):
        def fn(key=key):
            m = _methods(data, v0)
            p, a = m["proposed"].get(key), m["admittance"].get(key)
            if p is None or a is None:
                raise Failed(f"no {key}")
            flags = [x < y for x, y in zip(p, a)]
            return f"hip {'yes' if flags[0] else 'no'}, knee {'yes' if flags[1] else 'no'}", _share(flags)
        pf = [x < y for x, y in zip(P["proposed"][key], P["admittance"][key])]
        rows.append(_guard(f"{name} lower with the proposed controller, {v0}",
                           f"hip {'yes' if pf[0] else 'no'}, knee {'yes' if pf[1] else 'no'}", fn))
    if len(vs) > 1:
        def across():
            flags, txt = [], []
            for v in vs:
                m = _methods(data, v)
                ok = all(x < y for x, y in zip(m["proposed"]["rmse"], m["admittance"]["rmse"]))
                flags.append(ok)
                txt.append(f"{v} {'yes' if ok else 'no'}")
            return ", ".join(txt), _share(flags)
        rows.append(_guard("RMSE lower with the proposed controller at both joints, per model error",
                           "yes (model error not given)", across))

    def emg():
        m = _methods(data, v0)
        p, a = m["proposed"].get("normalized_emg"), m["admittance"].get("normalized_emg")
        if p is None or a is None:
            raise Failed("no EMG")
        flags = [x > y for x, y in zip(p, a)]
        return f"hip {_g(p[0])} vs {_g(a[0])}, knee {_g(p[1])} vs {_g(a[1])}", _share(flags)
    pe = P["proposed"]["normalized_emg"]
    ae = P["admittance"]["normalized_emg"]
    rows.append(_guard(f"normalised EMG higher with the proposed controller, {v0}",
                       f"hip {_g(pe[0])} vs {_g(ae[0])}, knee {_g(pe[1])} vs {_g(ae[1])}", emg))
    return rows


def _g(x):
    return f"{x:.3g}"


CLAIMS: dict[str, Callable] = {
    "cao2021/3.1": _cao31, "cao2021/3.2": _cao32, "cao2021/3.3": _cao33, "cao2021/3.4": _cao34,
    "han2023/case1": _han_case1, "han2023/case2": _han_case2, "han2023/case3": _han_case3,
    "han2023/subjects": _han_subjects,
    "xu2023/subject1": _xu_subject, "xu2023/subject2": _xu_subject, "xu2023/subject3": _xu_subject,
    "xu2023/gain-adaptation": _xu_gain, "xu2023/table1": _xu_table1,
}


def claims_for(sc, data: dict) -> list[dict]:
    """The summary rows of one scenario (``[]`` for a scenario without registered claims)."""
    fn = CLAIMS.get(sc.id)
    return [] if fn is None else fn(sc, data)


def _cell(text) -> str:
    return str(text).replace("|", "\\|")


def claims_table(claims: dict[str, list[dict]], anchor: Callable[[str], str]) -> str:
    """The markdown summary table: one row per claim, the scenario id linking to its section."""
    lines = ["| scenario | claim | paper | ours | holds |", "|---|---|---|---|---|"]
    for sid, rows in claims.items():
        if not rows:
            lines.append(f"| [`{sid}`](#{anchor(sid)}) | (no claims registered) | – | – | – |")
        for k, r in enumerate(rows):
            first = f"[`{sid}`](#{anchor(sid)})" if k == 0 else ""
            holds = r["holds"] if r["holds"] == YES else f"**{r['holds']}**"
            lines.append(f"| {first} | {_cell(r['claim'])} | {_cell(r['paper'])} | {_cell(r['ours'])} | {holds} |")
    counts = {h: sum(r["holds"] == h for rows in claims.values() for r in rows) for h in (YES, PARTLY, NO)}
    lines += ["", f"{counts[YES]} claims hold, {counts[PARTLY]} partly, {counts[NO]} do not. *holds*: yes when every "
              "compared number agrees within the stated tolerance (or the stated ordering or trend holds in every "
              "compared case), partly when some do, no when none do or a run needed for the comparison failed."]
    return "\n".join(lines)
