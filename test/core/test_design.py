"""The design reproduces the thesis's matrices and refuses bad designs."""

from mrac_altitude.core.design import DesignError, ideal_weights, make_design, regressor
import numpy as np
import pytest


def test_thesis_reference_model_matches_eq_3_21():
    d = make_design()
    np.testing.assert_allclose(d.Ar, [[0.0, 1.0], [-40.0, -14.0]], atol=1e-12)
    np.testing.assert_allclose(d.Br.ravel(), [0.0, 1.0 / 1.510])
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(d.Ar).real), [-10.0, -4.0])


def test_baseline_gains_match_eq_4_8():
    np.testing.assert_allclose(make_design().Kt, [468.1, 31.71, 1510.0], atol=5e-3)


def test_printed_P_matches_eq_3_31_to_printed_digits():
    d = make_design()
    np.testing.assert_array_equal(np.round(d.P, 4), [[0.0109, 0.0015], [0.0015, 0.0035]])


def test_P_solves_the_lyapunov_equation():
    d = make_design()
    F = d.error_matrix
    np.testing.assert_allclose(F.T @ d.P + d.P @ F, -np.eye(2), atol=1e-12)
    assert np.all(np.linalg.eigvalsh(d.P) > 0.0)


def test_printed_L_poles_are_not_the_stated_ones():
    # THESIS-NOTES.md: the printed L gives -56.19 and -143.81, not -40 and -160.
    np.testing.assert_allclose(make_design().observer_poles.real, [-143.81, -56.19], atol=0.01)
    assert 'observer poles' in make_design().report()


def test_observer_poles_are_placed():
    # With C = I the placement is not unique; scipy decouples the two errors.
    d = make_design(observer_poles=[-40.0, -160.0])
    np.testing.assert_allclose(d.observer_poles.real, [-160.0, -40.0], atol=1e-9)
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(d.Ar - d.L).real), [-160.0, -40.0])
    np.testing.assert_allclose(np.sort(np.diag(d.P)), [0.003125, 0.0125], atol=1e-9)


def test_transposed_thesis_L_places_the_stated_poles():
    d = make_design(observer_gain=[[40.0, 1.0], [-40.0, 146.0]])
    np.testing.assert_allclose(d.error_matrix, [[-40.0, 0.0], [0.0, -160.0]], atol=1e-12)


@pytest.mark.parametrize('kwargs, words', [
    ({'nominal_mass': 0.0}, 'nominal_mass'),
    ({'nominal_mass': float('nan')}, 'nominal_mass'),
    ({'k1': [1.0]}, 'k1'),
    ({'observer_gain': [[-100.0, 0.0], [0.0, 0.0]]}, 'Hurwitz'),
    ({'observer_poles': [1.0, -3.0]}, 'negative real'),
    ({'observer_poles': [-1.0, -3.0], 'observer_gain': [[1, 0], [0, 1]]}, 'not both'),
    ({'lyapunov_q': [[1.0, 0.0], [0.0, -1.0]]}, 'positive definite'),
    ({'baseline_poles': [-5.0, -5.0, -5.0]}, 'distinct'),
    ({'baseline_poles': [-5.0, 2.0, -1.0]}, 'negative real'),
    ({'baseline_gains': [-1.0, 0.0, 0.0]}, 'stabilise'),
])
def test_bad_designs_are_refused_with_a_reason(kwargs, words):
    with pytest.raises(DesignError, match=words):
        make_design(**kwargs)


def test_ideal_weights_make_the_matched_uncertainty_of_eq_3_13():
    # x' = A x + Bo Lambda (u1 + d + m_nom g / Lambda) equals
    # Ar x + Br u_b + Bo Lambda (u_a + W^T f) for any x, u_b, u_a.
    d = make_design()
    mass, dist = 1.9, 12.0
    lam = d.nominal_mass / mass
    x = np.array([-0.7, 0.3])
    u_b, u_a = -20.0, 3.0
    lhs = d.A @ x + d.Bo.ravel() * lam * (u_a + u_b + dist + d.nominal_mass * 9.81 / lam)
    w = ideal_weights(d, mass, dist)
    rhs = d.Ar @ x + d.Br.ravel() * u_b + d.Bo.ravel() * lam * (u_a + w @ regressor(x, u_b))
    np.testing.assert_allclose(lhs, rhs, atol=1e-12)
