"""Mutation-driven tests of aan.musculo.geometry (issue 15), on a small synthetic table (no MuJoCo).

Oracles: the interpolation property of cubic convolution (exact at the nodes), the independent
numpy implementation (:meth:`MuscleGeometry.evaluate`) against the compiled kernel
(:func:`geometry_eval`), the closed form of Catmull-Rom on quadratics, and documented contracts.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from aan._validate import ConfigError
from aan.musculo import GridSpec, geometry_eval, load_geometry
from aan.musculo.geometry import MuscleGeometry

GRID = GridSpec(hip=(-0.4, 0.6), knee=(0.0, 0.8), step=0.2)
NAMES = ("m0", "m1", "m2")


def _table(f):
    qh, qk = np.meshgrid(GRID.hip_nodes(), GRID.knee_nodes(), indexing="ij")
    return np.stack([np.stack([f(qh, qk, m, field) for m in range(3)], axis=-1) for field in range(3)], axis=2)


def _rough(qh, qk, m, field):
    # not a polynomial: every cell's cubic differs from its neighbours'
    return np.sin(3.0 * qh + 2.0 * qk + m + field) + 0.3 * np.cos(7.0 * qh * qk - m)


@pytest.fixture(scope="module")
def geo():
    return MuscleGeometry(GRID, NAMES, _table(_rough))


def _kernel(g, qh, qk):
    packed = g.packed()
    l, r = np.empty(g.n_muscles), np.empty(2 * g.n_muscles)
    geometry_eval(packed, qh, qk, l, r)
    return l, r.reshape(g.n_muscles, 2)


def test_kernel_and_numpy_interpolate_the_nodes_exactly(geo):
    # at every node of the range, first and last cells included, cubic convolution returns the node
    tab = geo.table
    for i, qh in enumerate(GRID.hip_nodes()[1:-1], start=1):
        for j, qk in enumerate(GRID.knee_nodes()[1:-1], start=1):
            l, r = _kernel(geo, qh, qk)
            np.testing.assert_allclose(l, tab[i, j, 0], atol=1e-12)
            np.testing.assert_allclose(r, tab[i, j, 1:].T, atol=1e-12)
            ln, rn = geo.evaluate(qh, qk)
            np.testing.assert_allclose(ln, tab[i, j, 0], atol=1e-12)
            np.testing.assert_allclose(rn, tab[i, j, 1:].T, atol=1e-12)


def test_kernel_equals_the_numpy_evaluation_everywhere_including_the_edge_cells(geo):
    pts = [(-0.4, 0.0), (-0.37, 0.05), (-0.25, 0.79), (0.59, 0.01), (0.6, 0.8), (0.13, 0.41),
           (-0.9, 0.3), (0.1, 1.5), (2.0, -1.0)]           # the last three are clamped
    for qh, qk in pts:
        l, r = _kernel(geo, qh, qk)
        ln, rn = geo.evaluate(qh, qk)
        np.testing.assert_allclose(l, ln, rtol=0, atol=1e-13)
        np.testing.assert_allclose(r, rn, rtol=0, atol=1e-13)


def test_catmull_rom_is_exact_on_quadratics_in_the_first_and_last_cells():
    quad = lambda qh, qk, m, field: 0.3 + (m + 1) * qh - 0.5 * qk + 0.8 * qh * qk + (field + 1) * qh ** 2 - qk ** 2  # noqa: E731
    g = MuscleGeometry(GRID, NAMES, _table(quad))
    for qh, qk in [(-0.35, 0.03), (0.55, 0.77), (-0.31, 0.71), (0.2, 0.1)]:
        want = np.array([[quad(qh, qk, m, f) for m in range(3)] for f in range(3)])
        l, r = _kernel(g, qh, qk)
        np.testing.assert_allclose(l, want[0], atol=1e-12)
        np.testing.assert_allclose(r, want[1:].T, atol=1e-12)


def test_geometry_is_immutable(geo):
    with pytest.raises(dataclasses.FrozenInstanceError):
        geo.grid = GridSpec()
    with pytest.raises(ValueError):
        geo.table[0, 0, 0, 0] = 1.0


@pytest.mark.parametrize("muscles", [(), ("a", "b", "a")])
def test_load_geometry_rejects_empty_or_repeated_muscles(muscles):
    with pytest.raises(ConfigError, match="distinct"):
        load_geometry(muscles=muscles)


def _fake_cache_env(monkeypatch, tmp_path):
    """load_geometry with the MuJoCo steps replaced by the synthetic table (versions, import, tabulation)."""
    from aan.musculo import geometry as gm

    monkeypatch.setenv("AAN_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(gm, "_versions", lambda: ("0.0", "0.0"))
    monkeypatch.setattr(gm, "_import_mujoco", lambda: None)
    info = {"gainprm": np.ones((3, 9)), "lengthrange": np.ones((3, 2)), "acc0": np.ones(3)}
    monkeypatch.setattr(gm, "_tabulate", lambda grid, muscles: (_table(_rough), info, {"load_s": 0.0, "tabulate_s": 0.0}))
    return gm, info


def test_a_cache_save_failure_warns_at_the_callers_line(monkeypatch, tmp_path):
    gm, _ = _fake_cache_env(monkeypatch, tmp_path)

    def fail(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(gm, "_save", fail)
    with pytest.warns(UserWarning, match="could not save the muscle-geometry cache") as rec:
        g = load_geometry(GRID, muscles=NAMES)
    assert rec[0].filename == __file__                     # stacklevel: the user's call, not geometry.py
    np.testing.assert_array_equal(g.table, _table(_rough))
    assert g.meta["built"]


@pytest.mark.parametrize("field, shape", [("gainprm", (3, 8)), ("gainprm", (3, 10)), ("lengthrange", (3, 1)), ("lengthrange", (2, 2)),
                                          ("lengthrange", (3, 3)), ("acc0", (2,)), ("acc0", (4,)),
                                          ("acc0", (3, 1)), ("table", "smaller"),
                                          ("table", "larger")])
def test_a_cache_file_with_a_wrong_shape_is_rebuilt(monkeypatch, tmp_path, field, shape):
    gm, info = _fake_cache_env(monkeypatch, tmp_path)
    versions = ("0.0", "0.0")
    path = gm._cache_path(GRID, NAMES, versions)
    gm._save(path, _table(_rough), info, GRID, NAMES, versions, {})
    assert gm._load(path, GRID, NAMES) is not None                     # the good file is accepted
    bad = dict(info)
    tab = _table(_rough)
    if field == "table":
        tab = tab[:1, :1] if shape == "smaller" else np.concatenate([tab, tab[-1:]], axis=0)
    else:
        bad[field] = np.ones(shape)
    gm._save(path, tab, bad, GRID, NAMES, versions, {})
    assert gm._load(path, GRID, NAMES) is None
    # load_geometry rebuilds it (the fake tabulation) and says so
    assert load_geometry(GRID, muscles=NAMES).meta["built"]
    assert gm._load(path, GRID, NAMES) is not None


def test_kernel_at_the_lower_edge_where_the_cell_coordinate_rounds_below_one():
    # hip lo = −0.5, knee lo = −0.7, h = 0.1: (lo − (lo − h)) / h = 0.9999999999999998 in floating
    # point, so the cell index must be clamped up to 1 (t ≈ 0); the kernel must still return the
    # first node's values there, for a query below the range and for NaN (both read as lo)
    grid = GridSpec(hip=(-0.5, 0.5), knee=(-0.7, 0.3), step=0.1)
    qh, qk = np.meshgrid(grid.hip_nodes(), grid.knee_nodes(), indexing="ij")
    tab = np.stack([np.stack([_rough(qh, qk, m, f) for m in range(3)], axis=-1) for f in range(3)], axis=2)
    g = MuscleGeometry(grid, NAMES, tab)
    assert (-0.5 - (-0.5 - 0.1)) / 0.1 < 1.0
    for q in [(-0.5, -0.7), (-0.9, -0.7), (float("nan"), float("nan")), (-0.5, 0.0), (0.1, -0.7)]:
        l, r = _kernel(g, *q)
        ln, rn = g.evaluate(np.nan_to_num(q[0], nan=-0.5), np.nan_to_num(q[1], nan=-0.7))
        np.testing.assert_allclose(l, ln, atol=1e-12)
        np.testing.assert_allclose(r, rn, atol=1e-12)
    l, _ = _kernel(g, -0.5, -0.7)
    np.testing.assert_allclose(l, tab[1, 1, 0], atol=1e-12)


def _many(n_muscles):
    """A rough table of ``n_muscles`` muscles: muscle m's fields are ``_rough`` of m (the first 3 are NAMES')."""
    qh, qk = np.meshgrid(GRID.hip_nodes(), GRID.knee_nodes(), indexing="ij")
    tab = np.stack([np.stack([_rough(qh, qk, m, f) for m in range(n_muscles)], axis=-1) for f in range(3)], axis=2)
    return MuscleGeometry(GRID, tuple(f"m{m}" for m in range(n_muscles)), tab)


@pytest.mark.parametrize("n_muscles", [3, 16, 17, 20])
def test_packed_stride_pads_small_geometries_and_both_evaluations_agree_bit_for_bit(n_muscles):
    """Up to PAD_STRIDE muscles the table is packed with stride 16 (zeros after the last muscle) and evaluated by
    loops of a compile-time length; above it, stride M and loops of a runtime length. Oracle: the same muscles
    through the other path give the same bits (the sums are the same, in the same order), and both equal the
    numpy evaluation; the kernel writes M entries only (a guard entry past them stays untouched)."""
    from aan.musculo.geometry import G_STRIDE, GEOM_HEADER, PAD_STRIDE, packed_stride

    g = _many(n_muscles)
    S = packed_stride(n_muscles)
    assert S == (PAD_STRIDE if n_muscles <= PAD_STRIDE else n_muscles)
    packed = g.packed()
    assert packed[G_STRIDE] == S and packed.size == GEOM_HEADER + GRID.n_hip * GRID.n_knee * 3 * S
    table = packed[GEOM_HEADER:].reshape(GRID.n_hip, GRID.n_knee, 3, S)
    np.testing.assert_array_equal(table[..., :n_muscles], g.table)
    assert not table[..., n_muscles:].any()
    other = _many(PAD_STRIDE + 4 if n_muscles <= PAD_STRIDE else 3)  # the other path
    k = min(n_muscles, other.n_muscles)
    for qh, qk in [(-0.37, 0.05), (0.13, 0.41), (0.59, 0.79), (0.0, 0.4)]:
        l = np.full(n_muscles + 1, 7.0)
        r = np.full(2 * n_muscles + 1, 7.0)
        geometry_eval(packed, qh, qk, l, r)
        assert l[-1] == 7.0 and r[-1] == 7.0
        lo, ro = _kernel(other, qh, qk)
        np.testing.assert_array_equal(l[:k], lo[:k])
        np.testing.assert_array_equal(r[:2 * n_muscles].reshape(n_muscles, 2)[:k], ro[:k])
        ln, rn = g.evaluate(qh, qk)
        np.testing.assert_allclose(l[:n_muscles], ln, rtol=1e-13, atol=1e-14)
        np.testing.assert_allclose(r[:2 * n_muscles].reshape(n_muscles, 2), rn, rtol=1e-13, atol=1e-14)
