"""Portable parts (issue 10): every controller on every robot that offers what it needs.

* the (controller, robot) matrix through the frozen-time closed loop (the same kernels, composed in
  Python: no loop compile per pair), and through the compiled engine (slow: one compile per pair);
* a closed-form oracle on every robot: a PD with gravity compensation at a set-point under a
  constant patient torque τ settles at q − q_d = K⁻¹τ;
* a controller defined here, outside the package, runs on all three robots: the interface is
  pluggable, and the law receives the trial index;
* a controller that needs a capability the robot lacks is refused before anything compiles.
"""

from __future__ import annotations

import numba as nb
import numpy as np
import pytest
from scipy.optimize import fsolve

from aan._validate import ConfigError
from aan.controllers import (AdmittanceController, AdmittanceGains, CaoController, FixedFactor, HanController, ImpedanceController,
                             MinimalAANController, NoEstimate, ObserverEstimate, XuController, XuGains)
from aan.observers import MomentumObserver
from aan.patients import ConstantTorque
from aan.robots import Arm2, HipKneeRobot, SEAArm2
from aan.sim import Adapter, Controller, SimOptions, simulate
from aan.sim.components import Robot
from aan.sim.layout import D_G1, D_G2, D_KIN, K_PX, K_PY, Layout
from aan.sim.linearize import closed_loop_rhs
from aan.trajectories import Setpoint
from support import Sinusoid

Q0 = np.array([0.5, 0.6])
ROBOTS = {"Arm2": Arm2, "SEAArm2": SEAArm2, "HipKneeRobot": HipKneeRobot}


#: K_D of the Slotine–Li loops in the matrix: Xu's 20 N m s/rad is linearly unstable on the SEA arm (below)
KD_PORTABLE = 2.0


def _xu(estimate, KD=KD_PORTABLE):
    return XuController(reference=Sinusoid(period=2.0, offset=Q0, amp=(0.1, 0.1)),
                        required_torque=lambda t: np.tile([5.0, 5.0], (np.size(t), 1)), estimate=estimate,
                        gains=XuGains(KD0=(KD, KD)))


CONTROLLERS = {
    "cao": lambda: CaoController(factor=FixedFactor(0.4)),
    "cao+observer": lambda: CaoController(factor=FixedFactor(0.4), observer=MomentumObserver()),
    "mAAN": lambda: MinimalAANController(),
    "han": lambda: HanController(),
    "xu (no estimate)": lambda: _xu(NoEstimate()),
    "xu (momentum observer)": lambda: _xu(ObserverEstimate()),
    "admittance": lambda: AdmittanceController(gains=AdmittanceGains(KD=(KD_PORTABLE, KD_PORTABLE))),
    "impedance": lambda: ImpedanceController(K=5.0, D=1.0),
}
PAIRS = [(c, r) for c in CONTROLLERS for r in ROBOTS]


def _initial(robot, ctrl):
    """x at rest at Q0 with the controller's states, as the engine starts a trial."""
    x = robot.initial_state(Q0[None], np.zeros((1, 2)), robot.packed()[None])
    model = robot.model_dynamics(robot.packed()[:robot.n_model_params], x)
    z = ctrl.initial_z(x, None, model if ctrl.nz else None)
    return np.concatenate([x[0], z[0]])


def _rk4(f, x, steps, each=None, h=1e-3):
    """``steps`` classical RK4 steps of ẋ = f(t, x) from t = 0 (``each(t, x)`` before every step)."""
    for k in range(steps):
        t = k * h
        if each is not None:
            each(t, x)
        k1 = f(t, x)
        k2 = f(t + h / 2, x + h / 2 * k1)
        k3 = f(t + h / 2, x + h / 2 * k2)
        k4 = f(t + h, x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


@pytest.mark.parametrize("cname,rname", PAIRS)
def test_every_controller_runs_on_every_robot_through_the_same_kernels(cname, rname):
    """One short trial (0.2 s, RK4 at 1 ms) of the Python-composed closed loop: finite and bounded; the
    controller's layout fits the robot's dynamics cache (a slot past the end would raise uncompiled)."""
    robot, ctrl = ROBOTS[rname](), CONTROLLERS[cname]()
    reference = Sinusoid(period=2.0, offset=Q0, amp=(0.1, 0.1))
    pc = ctrl.adapter(1).before_trial(0, [])[0][0]
    f = closed_loop_rhs(robot, ConstantTorque([0.5, -0.3]), reference, ctrl, pc)
    x = _initial(robot, ctrl)
    x = _rk4(f, x, 200)
    assert np.all(np.isfinite(x))
    assert np.abs(x[:2] - Q0).max() < 0.5   # near the reference after 0.2 s
    assert np.abs(x[2:4]).max() < 10.0


def test_xu_default_damping_is_unstable_on_the_sea_arm():
    """A portability finding: Xu's K_D = 20 N m s/rad (its hip–knee value) acts through the SEA arm's springs and
    its inner loop; the linearized loop at rest has an eigenvalue with real part ≈ +7 1/s. K_D = 2 is stable.
    (A comparison on the SEA arm must tune K_D for it.)"""
    from aan.sim.linearize import max_real_eigenvalue

    robot = SEAArm2()
    x = robot.initial_state(Q0[None], np.zeros((1, 2)), robot.packed()[None])[0]
    re = {}
    for kd in (20.0, KD_PORTABLE):
        ctrl = _xu(NoEstimate(), KD=kd)
        f = closed_loop_rhs(robot, ConstantTorque([0.5, -0.3]), Sinusoid(period=2.0, offset=Q0, amp=(0.1, 0.1)),
                            ctrl, ctrl.adapter(1).before_trial(0, [])[0][0])
        re[kd] = max_real_eigenvalue(f, 0.0, x)
    assert re[20.0] > 1.0 and re[KD_PORTABLE] < -1.0, re


@pytest.mark.slow
@pytest.mark.parametrize("cname,rname", PAIRS)
def test_every_controller_runs_on_every_robot_in_the_engine(cname, rname):
    """The compiled loop, one short trial (0.5 s): ok, summaries finite, torques bounded. (Across trials the
    learning laws need each paper's conditions: Han's and Cao's on the SEA arm leave the workspace in a
    second 0.5 s trial of this untuned setup, as they did before the parts were portable; the run then
    says so, it does not return numbers.)"""
    robot, ctrl = ROBOTS[rname](), CONTROLLERS[cname]()
    res = simulate(robot, ConstantTorque([0.5, -0.3]), Sinusoid(period=2.0, offset=Q0, amp=(0.1, 0.1)), ctrl,
                   q0=Q0, qd0=[0.0, 0.0], options=SimOptions(trial_period=0.5, trials=1, record_every=0))
    assert res.valid.all()
    for s in res.summaries:
        assert np.all(np.isfinite(s.mean)) and np.all(np.isfinite(s.final))
        assert np.abs(s.get("rms", "u1", "u2")).max() < 100.0


# ---------------------------------------------------------------------------------------------
# closed-form oracle: PD + gravity compensation settles at K⁻¹τ on every robot
# ---------------------------------------------------------------------------------------------
K_PD = np.diag([5.0, 6.0])
TAU = np.array([1.0, -0.6])


@pytest.mark.parametrize("rname", ROBOTS)
def test_impedance_equilibrium_is_tau_over_K_on_every_robot(rname):
    """ẋ = 0 of the closed loop (solved by fsolve from the rest state): q − q_d = K⁻¹τ (friction vanishes at
    rest, the SEA's inner loop has static gain 1, gravity is cancelled by the model's G)."""
    robot = ROBOTS[rname]()
    ctrl = ImpedanceController(K=K_PD, D=1.0)
    f = closed_loop_rhs(robot, ConstantTorque(TAU), Setpoint(Q0), ctrl, ctrl.params())
    x0 = _initial(robot, ctrl)
    x_eq = fsolve(lambda x: f(0.0, x), x0, xtol=1e-13)
    np.testing.assert_allclose(f(0.0, x_eq), 0.0, atol=1e-9)
    np.testing.assert_allclose(x_eq[:2] - Q0, np.linalg.solve(K_PD, TAU), rtol=0, atol=1e-10)


@pytest.mark.slow
@pytest.mark.parametrize("rname", ROBOTS)
def test_impedance_settles_at_tau_over_K_in_the_engine(rname):
    """The same oracle by simulation: 40 s from rest. The hip–knee's Coulomb friction acts near rest as a damping
    of ~100 N m s/rad, so it gets an 8 times stiffer K to settle (time constant ~2.5 s instead of ~20 s)."""
    K = K_PD * (8.0 if rname == "HipKneeRobot" else 1.0)
    res = simulate(ROBOTS[rname](), ConstantTorque(TAU), Setpoint(Q0), ImpedanceController(K=K, D=1.0),
                   q0=Q0, qd0=[0.0, 0.0], options=SimOptions(trial_period=40.0, trials=1, record_every=0))
    assert res.valid.all()
    np.testing.assert_allclose(res.summaries[0].get("final", "e1", "e2")[0], np.linalg.solve(K, TAU), atol=2e-4)


# ---------------------------------------------------------------------------------------------
# a controller defined outside the package
# ---------------------------------------------------------------------------------------------
PARAMS = Layout("test.growing_pd")
O_K = PARAMS.field("K", unit="N m/rad", doc="stiffness in trial 0")
O_D = PARAMS.field("D", unit="N m s/rad")
N_PC = PARAMS.freeze().size
SCRATCH = Layout("test.growing_pd.scratch")
W_PEAK = SCRATCH.field("peak_x", doc="largest end-point x so far in the trial")
SCRATCH.freeze()


@nb.njit(cache=False, inline="always")
def growing_pd_law(pc, pst, t, trial, x, oz, r, tau_meas, prof_prev, d, u, sig, prof_out, w):
    """u = −(1 + trial) K q̃ − D q̃̇ + G: a PD whose stiffness grows with the trial index, reading the
    robot's kinematics (end point) and keeping a running maximum in its declared scratch."""
    k = (1.0 + trial) * pc[O_K]
    for j in range(2):
        u[j] = -k * (x[j] - r[j]) - pc[O_D] * (x[2 + j] - r[2 + j])
    u[0] += d[D_G1]
    u[1] += d[D_G2]
    px = d[D_KIN + K_PX]
    if t == 0.0 or px > w[W_PEAK]:
        w[W_PEAK] = px
    sig[0] = trial
    sig[1] = x[0] - r[0]
    sig[2] = x[1] - r[1]
    sig[3] = w[W_PEAK]
    sig[4] = d[D_KIN + K_PY]


@nb.njit(cache=False, inline="always")
def no_states(pc, pst, x, oz, u, d, dx, w):
    pass


class _Fixed(Adapter):
    def __init__(self, row, batch):
        self.pc = np.tile(row, (batch, 1))

    def before_trial(self, i, history):
        return self.pc, {}


class GrowingPD(Controller):
    needs = frozenset({"kinematics"})
    scratch = SCRATCH
    signal_names = ("trial", "e1", "e2", "peak_x", "py")

    def __init__(self, K: float = 5.0):
        self.K = K

    @property
    def kernels(self):
        return growing_pd_law, no_states

    def adapter(self, batch):
        row = np.zeros(N_PC)
        row[O_K], row[O_D] = self.K, 1.0
        return _Fixed(row, batch)


def _end_point(robot, q):
    from aan.sim.layout import N_KIN

    out = np.zeros(N_KIN)
    robot.kinematics_kernel(robot.packed(), q[0], q[1], out, 0)
    return out[K_PX], out[K_PY]


@pytest.mark.parametrize("rname", [r if r == "Arm2" else pytest.param(r, marks=pytest.mark.slow) for r in ROBOTS])
def test_a_controller_defined_outside_the_package_runs_on_every_robot(rname):
    """Three trials of 20 s at a set-point under τ: the law sees trial = 0, 1, 2 (its recorded signal), its
    error is K⁻¹τ/(1 + trial), and the kinematics it reads is the robot's end point at its state. (The
    hip–knee's Coulomb friction acts near rest as a damping of ~100 N m s/rad, so it gets a stiffer K to
    settle within the trial.) CI runs Arm2's (each robot compiles its own loop, ~11 s; the suite is at its
    time budget); the others are slow-marked."""
    robot = ROBOTS[rname]()
    k = 40.0 if rname == "HipKneeRobot" else 5.0
    res = simulate(robot, ConstantTorque(TAU), Setpoint(Q0), GrowingPD(k), q0=Q0, qd0=[0.0, 0.0],
                   options=SimOptions(dt=2e-3, trial_period=20.0, trials=3, record_every=0))
    assert res.valid.all()
    K = np.diag([k, k])
    for i, s in enumerate(res.summaries):
        assert s.get("final", "trial")[0, 0] == i and s.get("mean", "trial")[0, 0] == i
        e = s.get("final", "e1", "e2")[0]
        np.testing.assert_allclose(e, np.linalg.solve(K, TAU) / (1 + i), atol=2e-3)  # lightly damped: settling
        px, py = _end_point(robot, Q0 + e)
        assert s.get("final", "py")[0, 0] == pytest.approx(py, abs=1e-3)
        assert s.get("final", "peak_x")[0, 0] >= px - 1e-3


# ---------------------------------------------------------------------------------------------
# compatibility is checked before compiling
# ---------------------------------------------------------------------------------------------
class _Plain(Robot):
    """A robot without kinematics (Arm2's dynamics only)."""

    nx = 4
    n_model_params = Arm2.n_model_params
    offers = frozenset({"dynamics"})
    workspace_limits = Arm2.workspace_limits

    def __init__(self):
        self._arm = Arm2()

    @property
    def kernel(self):
        return self._arm.kernel

    @property
    def dynamics_kernel(self):
        return self._arm.dynamics_kernel

    def packed(self):
        return self._arm.packed()


def test_a_missing_capability_is_named_before_anything_compiles():
    from aan.sim.kernel import build_trial_kernel

    before = build_trial_kernel.cache_info().currsize
    with pytest.raises(ConfigError, match=r"HanController needs 'kinematics', which _Plain does not offer"):
        simulate(_Plain(), ConstantTorque([0.0, 0.0]), Setpoint(Q0), HanController(), q0=Q0, qd0=[0, 0],
                 options=SimOptions(trial_period=0.01, trials=1))
    assert build_trial_kernel.cache_info().currsize == before


def test_a_model_of_another_robot_is_refused():
    """Cao with an Arm2 model (7 parameters) on the hip–knee robot (12): named, not read past the end."""
    from aan.robots import Arm2Params

    with pytest.raises(ConfigError, match=r"CaoController's model has 7 parameters; HipKneeRobot's dynamics read 12"):
        simulate(HipKneeRobot(), ConstantTorque([0.0, 0.0]), Setpoint(Q0), CaoController(model=Arm2Params()),
                 q0=Q0, qd0=[0, 0], options=SimOptions(trial_period=0.01, trials=1))


def test_layouts_assign_disjoint_offsets_and_refuse_late_fields():
    lay = Layout("t")
    a = lay.field("a", 2)
    b = lay.field("b")
    inner = Layout("inner")
    inner.field("x", 3)
    inner.freeze()
    c = lay.include("inner", inner)
    assert (a, b, c, lay.size) == (0, 2, 3, 6)
    assert lay.names() == ("a1", "a2", "b", "inner1", "inner2", "inner3")
    lay.freeze()
    with pytest.raises(RuntimeError, match="frozen"):
        lay.field("late")
    other = Layout("u")
    other.field("a")
    with pytest.raises(ValueError, match="already has a field 'a'"):
        other.field("a")


@pytest.mark.parametrize("rname", ["Arm2", "HipKneeRobot"])
def test_xu_with_the_momentum_observer_estimates_the_patients_torque(rname):
    """Xu's law with τ̂_h from the momentum observer (no EMG) under a constant patient torque τ: after 2 s
    (observer poles at 10 rad/s) τ̂_h = τ, on the hip–knee robot too, whose friction the observer
    subtracts (without that, τ̂_h would absorb the friction torque while the leg moves).

    Not on the SEA arm: the observer takes the *command* as the joint torque, while the links feel the
    springs' torque, which follows the command through the inner loop's dynamics; there τ̂_h absorbs
    that difference (a known limitation, docs/architecture.md)."""
    robot = ROBOTS[rname]()
    ctrl = _xu(ObserverEstimate())
    reference = Sinusoid(period=2.0, offset=Q0, amp=(0.1, 0.1))
    pc = ctrl.adapter(1).before_trial(0, [])[0][0]
    f = closed_loop_rhs(robot, ConstantTorque(TAU), reference, ctrl, pc)
    x = _initial(robot, ctrl)
    x = _rk4(f, x, 2000)
    oz = robot.nx
    np.testing.assert_allclose(x[oz + 2:oz + 4], TAU, atol=5e-3)
    assert np.abs(x[2:4]).max() > 0.05   # the leg moved (friction was not zero)


def _muscle_patient():
    pytest.importorskip("mujoco")
    from aan.musculo import MuscleModel, load_geometry
    from aan.patients import MusclePatient

    model = MuscleModel(load_geometry())
    return MusclePatient(model, np.full((1, 2, model.n_muscles), 0.05), dt=1.0)


def _patients():
    from aan.patients import CaoPiecewiseTorque, ImpedanceHuman
    from aan.trajectories import RoundTripReaching

    return {"constant": lambda: ConstantTorque([0.5, -0.3]),
            "cao piecewise": lambda: CaoPiecewiseTorque(),
            "impedance human (passive)": lambda: ImpedanceHuman(RoundTripReaching(), level="passive"),
            "impedance human (active, pulses)": lambda: ImpedanceHuman(
                RoundTripReaching(), level="active", pulses=dict(amplitude=2.0, width=0.05, first=0.05,
                                                                 spacing=0.1, count=2)),
            "muscles": _muscle_patient}


@pytest.mark.parametrize("pname", list(_patients()))
@pytest.mark.parametrize("rname", ROBOTS)
def test_every_patient_runs_on_every_robot(pname, rname):
    """0.2 s of the closed loop with the PD baseline: the patient's torque and the state stay finite."""
    robot, patient = ROBOTS[rname](), _patients()[pname]()
    ctrl = ImpedanceController(K=5.0, D=1.0)
    f = closed_loop_rhs(robot, patient, Setpoint(Q0), ctrl, ctrl.params())
    x = _initial(robot, ctrl)
    th = np.empty(2)

    def check(t, x):
        patient.kernel(np.atleast_2d(patient.packed())[0], t, 0.0, x, np.zeros(6), th)
        assert np.all(np.isfinite(th))

    x = _rk4(f, x, 200, check)
    assert np.all(np.isfinite(x)) and np.abs(x[:2] - Q0).max() < 1.0


@pytest.mark.parametrize("rname", ["Arm2", "HipKneeRobot"])
def test_model_inverse_dynamics_is_each_robots_own(rname, rng):
    """Robot.model_inverse_dynamics (from the dynamics cache) against the robots' own numpy paths:
    Arm2.dynamics' M, C, G and HipKneeRobot.inverse_dynamics without friction."""
    robot = ROBOTS[rname]()
    q, qd, qdd = rng.uniform(-1, 1, (3, 7, 2))
    got = robot.model_inverse_dynamics(robot.packed()[:robot.n_model_params], q, qd, qdd)
    if rname == "Arm2":
        want = np.array([M @ a + C @ v + G for M, C, G, v, a in
                         ((*robot.dynamics(qk, vk), vk, ak) for qk, vk, ak in zip(q, qd, qdd))])
    else:
        want = robot.inverse_dynamics(q, qd, qdd, friction=False)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
