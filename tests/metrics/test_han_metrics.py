"""Han 2023 per-operation metrics (eqs. (26), (27), (52), (53)) against independent computations.

A short simulated run (a 2 kg limb on the SEA arm, a constant joint torque, 4 operations of a 4 s round
trip, every step recorded) is re-evaluated here from the recorded *states and torques* only:

* the Cartesian error ‖p(q) − p(q_d)‖ by planar forward kinematics typed here, q_d from the reference;
* the handle force F = J(q)^{-T} τ_h, projected on the direction of the reference's Cartesian velocity
  (the last direction kept where it vanishes, none before the first motion), eqs. (24)–(25);
* eq. (53)'s ∫(u₁² + u₂²) dt by the trapezoidal rule on the recorded commands.

Then each reported metric must equal the time mean (or RMS, or integral) of its oracle, and the evaluation
factors reported for operation i must be the ones the adapter used for operation i + 1 (eqs. (28)–(33)).
"""

from __future__ import annotations

import numpy as np
import pytest

from aan.controllers.han2023 import HanController, HanGains
from aan.metrics import han_trial_metrics
from aan.patients import ConstantTorque, limb_loaded_links
from aan.robots import HAN_LINKS, SEAArm2, SEAParams
from aan.sim import SafetyConfig, SimOptions, simulate
from aan.trajectories import RoundTripReaching, planar_jacobian
from support import held_direction

REF = RoundTripReaching()
T = REF.period


@pytest.fixture(scope="module", params=["abs", "signed"])
def han_run(request):
    vertical = request.param
    q0, qd0, _ = REF.joint([0.0])
    # L ∈ [0.5, 1], γ ≥ −0.2: effective gain L + τ-gain ≤ 2.2 keeps this loop (no limb damping) stable
    gains = HanGains(vertical=vertical, L0=(0.8, 0.8), L_bounds=(0.5, 1.0), gamma_bounds=(-0.2, 0.99))
    res = simulate(SEAArm2(limb_loaded_links(HAN_LINKS, 2.0), SEAParams(k_fast=3.0)), ConstantTorque([0.6, -0.4]),
                   REF, HanController(gains=gains, model=HAN_LINKS), q0=q0[0], qd0=qd0[0],
                   options=SimOptions(trial_period=T, trials=4, record_every=1),
                   safety=SafetyConfig(torque_limit=(1e3, 1e3)))
    assert (res.status == 0).all()
    return vertical, res, han_trial_metrics(res)


def _fk(q):
    l1, l2 = HAN_LINKS.l1, HAN_LINKS.l2
    a, b = q[..., 0], q[..., 0] + q[..., 1]
    return np.stack([l1 * np.cos(a) + l2 * np.cos(b), l1 * np.sin(a) + l2 * np.sin(b)], axis=-1)


def _oracle(res, i):
    """(cart_err, F_par, F_perp, ∫u²) of operation i from the recorded q, τ_h, u and the reference."""
    t = res.time
    q = np.c_[res.signal("q1", i), res.signal("q2", i)]
    tau = np.c_[res.signal("tau_h1", i), res.signal("tau_h2", i)]
    q_d = REF.joint(t)[0]
    err = np.linalg.norm(_fk(q) - _fk(q_d), axis=1)
    J = planar_jacobian(q, HAN_LINKS.l1, HAN_LINKS.l2)
    F = np.linalg.solve(np.swapaxes(J, -1, -2), tau[..., None])[..., 0]
    v = REF.cartesian(t)[1]
    direction = held_direction(v)
    F_par = np.sum(F * direction, axis=1)
    F_perp = -F[:, 0] * direction[:, 1] + F[:, 1] * direction[:, 0]
    u = np.c_[res.signal("u1", i), res.signal("u2", i)]
    energy = np.trapezoid(np.sum(u * u, axis=1), t)
    return err, F_par, F_perp, energy


def test_metrics_are_the_definitions_from_independent_signals(han_run):
    vertical, res, m = han_run
    assert res.time[-1] == pytest.approx(T) and len(res.time) == res.options.steps_per_trial + 1
    for i, row in enumerate(m):
        err, F_par, F_perp, energy = _oracle(res, i)
        # the recorded signals are the definitions (eqs. (24), (25), (52)'s integrand)
        np.testing.assert_allclose(res.signal("cart_err", i), err, rtol=1e-6, atol=1e-9)
        np.testing.assert_allclose(res.signal("F_par", i), F_par, rtol=1e-6, atol=1e-9)
        np.testing.assert_allclose(res.signal("F_perp", i), F_perp, rtol=1e-6, atol=1e-9)
        # eq. (52) as printed: the time mean of the distance; and the true RMS of the distance
        assert row["cartesian_error_mean"] == pytest.approx(err.mean(), rel=1e-6)
        assert row["cartesian_rms"] == pytest.approx(np.sqrt(np.mean(err ** 2)), rel=1e-6)
        # eq. (53): ∫(u₁² + u₂²) dt over the operation (grid mean × T vs trapezoid: O(dt/T))
        assert row["energy"] == pytest.approx(energy, rel=2e-3)
        # eqs. (26), (27): time means of F_∥ and of |F_⊥| (or F_⊥)
        assert row["r_tangential"] == pytest.approx(F_par.mean(), rel=1e-6, abs=1e-9)
        r_v = np.abs(F_perp).mean() if vertical == "abs" else F_perp.mean()
        assert row["r_vertical"] == pytest.approx(r_v, rel=1e-6, abs=1e-9)
    # the test can tell the readings apart: a constant pull flips sign with the leg direction
    err, F_par, F_perp, _ = _oracle(res, 0)
    assert np.abs(F_perp).mean() > 10 * abs(F_perp.mean()) and np.abs(F_perp).mean() > 1.0


def test_reported_factors_are_the_ones_the_adapter_used(han_run):
    """Operation i's r_i and r_i^vertical are what chose L_{i+1} and γ_{i+1}: the adapter records them as
    ``r_*_prev`` of operation i + 1; L, γ, η reported for an operation are the ones used in it."""
    vertical, res, m = han_run
    for i in range(len(m) - 1):
        nxt = res.records[i + 1]
        assert m[i]["r_tangential"] == nxt["r_tangential_prev"][0]
        assert m[i]["r_vertical"] == nxt["r_vertical_prev"][0]
    for i, row in enumerate(m):
        rec = res.records[i]
        assert row["L"] == [rec["L1"][0], rec["L2"][0]] and row["gamma"] == rec["gamma"][0]
        assert row["eta"] == rec["eta"][0]
    # γ really moved, so the vertical factor was used (ζ = ±0.2 each operation)
    assert len({round(r["gamma"], 12) for r in m}) > 1
