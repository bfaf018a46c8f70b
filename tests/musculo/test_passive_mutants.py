"""Riener & Edrich 1999 passive joint moments: every coefficient of the published fit, the ankle term and
the hyperextension stop's tangent continuation, at postures where each term changes the answer.

Oracle: the fit as published (J Biomech 32:539-544, 1999), in the paper's own convention: angles in degrees,
ankle *plantarflexion* positive (the library takes dorsiflexion positive, so φ_A,paper = −ankle_deg)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from aan.musculo.passive import STOP_DEG, nb_riener_edrich_1999, riener_edrich_1999

D = math.pi / 180.0


def _paper(h, k, a_plantar, stop=None):
    """(M_H, M_K) [N m] of Riener & Edrich 1999 (degrees, plantarflexion positive); the last knee term is the
    published exponential stop unless ``stop`` (its value) is given."""
    mh = math.exp(1.4655 - 0.0750 * h - 0.0034 * k) - math.exp(1.3403 + 0.0305 * h - 0.0226 * k) + 8.072
    mk = (math.exp(1.800 - 0.0460 * a_plantar - 0.0352 * k + 0.0217 * h)
          - math.exp(-3.971 - 0.0004 * a_plantar + 0.0495 * k - 0.0128 * h)
          - 4.820 + (math.exp(2.220 - 1.50 * k) if stop is None else stop))
    return mh, mk


#: (hip deg, knee deg, ankle dorsiflexion deg): flexed, extended, coupled postures; the knee stays ≥ −2°
POSTURES = [(30.0, 40.0, 10.0), (-15.0, 70.0, -20.0), (75.0, 5.0, 0.0), (10.0, 110.0, 25.0), (45.0, -1.5, -5.0),
            (0.0, 0.0, 30.0)]


@pytest.mark.parametrize("h,k,a", POSTURES)
def test_numpy_fit_equals_the_published_formula(h, k, a):
    got = riener_edrich_1999(np.array([[h * D, k * D]]), ankle_deg=a)
    assert got.shape == (1, 2)
    ref = _paper(h, k, -a)
    np.testing.assert_allclose(got[0], ref, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("h,k,a", POSTURES)
def test_kernel_fit_equals_the_published_formula(h, k, a):
    got = nb_riener_edrich_1999(h * D, k * D, a)
    np.testing.assert_allclose(got, _paper(h, k, -a), rtol=1e-12, atol=1e-12)


def test_ankle_dorsiflexion_acts_on_the_knee_only():
    """Dorsiflexion stretches gastrocnemius: more knee flexion moment, slope from the two ankle coefficients."""
    q = np.array([[20 * D, 30 * D]])
    m0, m1 = riener_edrich_1999(q, 0.0)[0], riener_edrich_1999(q, 1e-4)[0]
    assert m1[0] == m0[0]
    e1 = math.exp(1.800 - 0.0352 * 30 + 0.0217 * 20)
    e2 = math.exp(-3.971 + 0.0495 * 30 - 0.0128 * 20)
    assert (m1[1] - m0[1]) / 1e-4 == pytest.approx(0.0460 * e1 - 0.0004 * e2, rel=1e-5)
    assert riener_edrich_1999(q)[0, 1] == m0[1]   # ankle default: neutral


def _stop(phi_k):
    """The stop e^{2.22 − 1.5 φ}, continued below −2° by its tangent at −2°."""
    s = math.exp(2.22 + 1.5 * 2.0)
    return s * (1.0 + 1.5 * (-2.0 - phi_k)) if phi_k < -2.0 else math.exp(2.22 - 1.5 * phi_k)


@pytest.mark.parametrize("k", [-2.5, -5.0, -30.0])
def test_hyperextension_continues_by_the_tangent(k):
    assert STOP_DEG == -2.0
    h = 12.0
    mh, mk = _paper(h, k, 0.0, _stop(k))
    np.testing.assert_allclose(riener_edrich_1999([h * D, k * D])[0], [mh, mk], rtol=1e-12)
    np.testing.assert_allclose(nb_riener_edrich_1999(h * D, k * D, 0.0), [mh, mk], rtol=1e-12)


def test_stop_numbers_of_the_docstring():
    """e^{2.22} = 9.2 N m at 0° (the stop alone); at −5° the tangent gives ~1.0 kN m (16.6 kN m exponential)."""
    assert 9.2 < _stop(0.0) < 9.21 and 1.0e3 < _stop(-5.0) < 1.03e3
    base = lambda k: riener_edrich_1999([0.0, k * D])[0, 1]  # noqa: E731
    assert 1.0e3 < base(-5.0) < 1.03e3 + 20.0


def test_many_samples_and_the_stop_boundary():
    k = np.array([-3.0, -2.0, -2.0 + 1e-9, 0.0, 60.0])
    h = np.array([10.0, 20.0, 30.0, -10.0, 50.0])
    got = riener_edrich_1999(np.column_stack([h * D, k * D]), ankle_deg=7.0)
    ref = []
    for hi, ki in zip(h, k):
        ref.append(_paper(hi, ki, -7.0, _stop(ki)))
    np.testing.assert_allclose(got, ref, rtol=1e-11)
