"""MyoLeg geometry table: oracles are MuJoCo itself and central finite differences."""

from __future__ import annotations

import os

import numba as nb
import numpy as np
import pytest

from aan._validate import ConfigError
from aan.musculo import MUSCLES, GridSpec, geometry_eval, load_geometry
from aan.musculo import geometry as geo

EPS = 1e-6  # FD step [rad]; truncation ~1e-12 m, rounding ~1e-10 m


def _poses(n, seed):
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(-0.6, 1.2, n), rng.uniform(0.0, 1.6, n)])


def _fd(kin, qh, qk, j):
    e = (EPS, 0.0) if j == 0 else (0.0, EPS)
    return (kin.lengths(qh + e[0], qk + e[1]) - kin.lengths(qh - e[0], qk - e[1])) / (2 * EPS)


def test_gridspec_validation():
    g = GridSpec()
    assert (g.n_hip, g.n_knee) == (93, 83)
    assert g.hip_nodes()[1] == pytest.approx(-0.6) and g.knee_nodes()[-2] == pytest.approx(1.6)
    with pytest.raises(ConfigError, match="multiple of step"):
        GridSpec(hip=(-0.6, 1.21))
    with pytest.raises(ConfigError, match="hi > lo"):
        GridSpec(knee=(1.0, 0.0))
    with pytest.raises(ConfigError, match="step"):
        GridSpec(step=0.0)


def test_muscles_have_moment_arms_where_expected(geometry):
    """Every listed muscle crosses the hip or the knee; one-joint muscles only one of them."""
    _, r = geometry.evaluate(*_poses(50, 1).T)
    peak = np.abs(r).max(axis=0)  # (M, 2)
    assert np.all(peak.max(axis=1) > 0.01), dict(zip(MUSCLES, peak.max(axis=1)))
    idx = {m: i for i, m in enumerate(MUSCLES)}
    for m in ("glmax1_r", "glmax2_r", "glmax3_r", "iliacus_r", "psoas_r"):
        assert peak[idx[m], 1] < 1e-9 and peak[idx[m], 0] > 0.01, m
    for m in ("bfsh_r", "vasmed_r", "vaslat_r", "vasint_r"):
        assert peak[idx[m], 0] < 1e-9 and peak[idx[m], 1] > 0.01, m
    for m in ("semimem_r", "bflh_r", "sart_r", "recfem_r", "semiten_r"):
        assert peak[idx[m]].min() > 0.01, m


def test_flexion_positive_signs(geometry):
    """Knee flexion shortens the hamstrings and lengthens the vasti; hip flexion lengthens glmax."""
    _, r = geometry.evaluate(0.2, 0.6)
    idx = {m: i for i, m in enumerate(MUSCLES)}
    for m in ("semimem_r", "semiten_r", "bflh_r", "bfsh_r"):
        assert r[idx[m], 1] < -0.02
    for m in ("vasmed_r", "vaslat_r", "vasint_r", "recfem_r"):
        assert r[idx[m], 1] > 0.02
    for m in ("glmax1_r", "glmax2_r", "glmax3_r", "semimem_r"):
        assert r[idx[m], 0] > 0.02
    for m in ("iliacus_r", "psoas_r", "recfem_r", "sart_r"):
        assert r[idx[m], 0] < -0.01


def test_actuator_moment_is_dlength_dq_at_the_hip(kin):
    """MuJoCo's actuator_moment = +∂length/∂q; at the hip the raw column is the moment arm."""
    for qh, qk in _poses(15, 2):
        _, r, cols = kin.evaluate(qh, qk)
        fd = _fd(kin, qh, qk, 0)
        assert np.abs(cols[:, 0] - fd).max() < 1e-8
        assert np.abs(r[:, 0] - fd).max() < 1e-8


def test_knee_coupling_chain_rule(kin):
    """Knee: the chain-rule sum over the 7 coupled joints matches FD; the raw column does not."""
    assert sorted(c[0] for c in kin.coupled) == sorted(geo.KNEE_COUPLED_JOINTS)
    worst_chain, worst_col = 0.0, np.zeros(len(MUSCLES))
    for qh, qk in _poses(25, 3):
        _, r, cols = kin.evaluate(qh, qk)
        fd = _fd(kin, qh, qk, 1)
        worst_chain = max(worst_chain, np.abs(r[:, 1] - fd).max())
        worst_col = np.maximum(worst_col, np.abs(cols[:, 1] - fd))
    print(f"\nknee: chain rule vs FD {worst_chain * 1e9:.2f} nm; raw column vs FD up to "
          f"{worst_col.max() * 1e3:.1f} mm")
    assert worst_chain < 1e-8
    idx = {m: i for i, m in enumerate(MUSCLES)}
    for m in ("vasmed_r", "vaslat_r", "vasint_r", "recfem_r"):
        assert worst_col[idx[m]] > 0.015, (m, worst_col[idx[m]])  # the trap: > 15 mm off


def test_table_nodes_are_mujoco_values(geometry, kin):
    g = geometry.grid
    for i, j in ((1, 1), (40, 17), (91, 81), (0, 0), (92, 82)):
        qh, qk = g.hip_nodes()[i], g.knee_nodes()[j]
        l, r, _ = kin.evaluate(qh, qk)
        np.testing.assert_allclose(geometry.table[i, j, 0], l, rtol=0, atol=1e-14)
        np.testing.assert_allclose(geometry.table[i, j, 1:].T, r, rtol=0, atol=1e-14)


def test_interpolation_error_off_grid(geometry, kin):
    """Catmull-Rom at 0.02 rad vs MuJoCo at 300 random poses: < 1 µm and < 0.1 mm."""
    pts = _poses(300, 4)
    l_ref, r_ref = zip(*[kin.evaluate(a, b)[:2] for a, b in pts])
    l, r = geometry.evaluate(pts[:, 0], pts[:, 1])
    el, er = np.abs(l - np.array(l_ref)).max(), np.abs(r - np.array(r_ref)).max()
    print(f"\ninterpolation error (300 poses): length {el * 1e6:.3f} µm, moment arm {er * 1e3:.4f} mm")
    assert el < 1e-6
    assert er < 1e-4


def test_interpolated_moment_arm_is_the_length_slope_and_continuous(geometry):
    pts = _poses(100, 5)
    h = 1e-5
    _, r = geometry.evaluate(pts[:, 0], pts[:, 1])
    for j, e in enumerate(((h, 0.0), (0.0, h))):
        lp, _ = geometry.evaluate(pts[:, 0] + e[0], pts[:, 1] + e[1])
        lm, _ = geometry.evaluate(pts[:, 0] - e[0], pts[:, 1] - e[1])
        assert np.abs((lp - lm) / (2 * h) - r[..., j]).max() < 1e-4
    # no jumps at the nodes (C¹ interpolation): left and right limits agree
    node = geometry.grid.hip_nodes()[30]
    _, r_lo = geometry.evaluate(node - 1e-10, 0.51)
    _, r_hi = geometry.evaluate(node + 1e-10, 0.51)
    assert np.abs(r_hi - r_lo).max() < 1e-9


@nb.njit(cache=False)
def _eval_many(packed, qs, M):
    out_l = np.empty((qs.shape[0], M))
    out_r = np.empty((qs.shape[0], 2 * M))
    l = np.empty(M)
    r = np.empty(2 * M)
    for k in range(qs.shape[0]):
        geometry_eval(packed, qs[k, 0], qs[k, 1], l, r)
        out_l[k] = l
        out_r[k] = r
    return out_l, out_r


def test_kernel_matches_numpy_and_clamps(geometry):
    pts = np.vstack([_poses(50, 6), [[-2.0, -1.0], [3.0, 5.0], [0.1, 2.5], [-0.6, 0.0], [1.2, 1.6]]])
    M = geometry.n_muscles
    lk, rk = _eval_many(geometry.packed(), pts, M)
    l, r = geometry.evaluate(pts[:, 0], pts[:, 1])
    np.testing.assert_allclose(lk, l, rtol=0, atol=1e-14)
    np.testing.assert_allclose(rk, r.reshape(len(pts), 2 * M), rtol=0, atol=1e-14)
    # outside the grid: the value at the clamped point
    lc, rc = geometry.evaluate(np.clip(pts[:, 0], -0.6, 1.2), np.clip(pts[:, 1], 0.0, 1.6))
    np.testing.assert_array_equal(l, lc)
    np.testing.assert_array_equal(r, rc)
    # the kernel never returns NaN: a NaN angle reads as the lower bound
    ln, rn = _eval_many(geometry.packed(), np.array([[np.nan, 0.3], [0.2, np.nan]]), M)
    lb, rb = geometry.evaluate([-0.6, 0.2], [0.3, 0.0])
    np.testing.assert_array_equal(ln, lb)
    np.testing.assert_array_equal(rn, rb.reshape(2, 2 * M))


def test_evaluate_rejects_nan(geometry):
    with pytest.raises(ConfigError, match="finite"):
        geometry.evaluate(np.nan, 0.2)


def test_cache_roundtrip_corruption_and_missing_mujoco(geometry, musculo_cache, monkeypatch):
    path = geometry.meta["cache"]
    assert os.path.dirname(path) == musculo_cache and os.path.exists(path)
    again = load_geometry()
    assert not again.meta["built"]
    np.testing.assert_array_equal(again.table, geometry.table)
    assert again.mujoco_info["gainprm"].shape == (len(MUSCLES), 9)

    # without mujoco/myo-sim the cache is enough ...
    def no_mujoco():
        raise ImportError("install aan[musculo] (pip install -e '.[musculo]')")

    monkeypatch.setattr(geo, "_import_mujoco", no_mujoco)
    monkeypatch.setattr(geo, "_versions", lambda: None)
    np.testing.assert_array_equal(load_geometry().table, geometry.table)
    # ... and without a cache it says what to install
    monkeypatch.setenv("AAN_CACHE_DIR", os.path.join(musculo_cache, "empty"))
    with pytest.raises(ImportError, match=r"aan\[musculo\]"):
        load_geometry()
    monkeypatch.undo()

    # a corrupt file is rebuilt (with MuJoCo) and replaced by a valid one
    with open(path, "wb") as f:
        f.write(b"not an npz")
    rebuilt = load_geometry()
    assert rebuilt.meta["built"]
    np.testing.assert_array_equal(rebuilt.table, geometry.table)
    assert not load_geometry().meta["built"]


def test_real_import_error_message(monkeypatch):
    """The real _import_mujoco turns a missing module into the install hint."""
    import builtins

    real_import = builtins.__import__

    def fake_import(name, *args, **kwargs):
        if name in ("mujoco", "myo_sim"):
            raise ImportError(f"No module named {name!r}")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", fake_import)
    with pytest.raises(ImportError, match=r"pip install -e '\.\[musculo\]'"):
        geo._import_mujoco()
