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
    # docs/THESIS.md: the printed L gives -56.19 and -143.81, not -40 and -160.
    np.testing.assert_allclose(make_design().observer_poles.real, [-143.81, -56.19], atol=0.01)
    assert 'observer poles' in make_design().report()


def test_observer_poles_are_placed():
    # With C = I the placement is not unique; scipy decouples the two errors.
    d = make_design(observer_poles=[-40.0, -160.0])
    np.testing.assert_allclose(d.L, [[160.0, 1.0], [-40.0, 26.0]], atol=1e-9)
    np.testing.assert_allclose(d.observer_poles.real, [-160.0, -40.0], atol=1e-9)
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(d.Ar - d.L).real), [-160.0, -40.0])
    np.testing.assert_allclose(np.sort(np.diag(d.P)), [0.003125, 0.0125], atol=1e-9)


def test_transposed_thesis_L_places_the_stated_poles():
    d = make_design(observer_gain=[[40.0, 1.0], [-40.0, 146.0]])
    np.testing.assert_allclose(d.error_matrix, [[-40.0, 0.0], [0.0, -160.0]], atol=1e-12)


@pytest.mark.parametrize('kwargs, reason', [
    ({'nominal_mass': 0.0}, 'nominal_mass must be positive and finite, got 0.0'),
    ({'nominal_mass': float('nan')}, 'nominal_mass must be positive and finite, got nan'),
    ({'nominal_mass': 'heavy'}, "nominal_mass must be a number, got 'heavy'"),
    ({'k1': [1.0]}, 'k1 must have shape (2,), got (1,)'),
    ({'k2': 0.0}, 'k2 must be finite and non-zero, got 0.0'),
    ({'observer_gain': [[-100.0, 0.0], [0.0, 0.0]]},
     'Ar - L C is not Hurwitz: observer poles'),
    ({'observer_poles': [1.0, -3.0]},
     'observer_poles must have negative real parts, got [1.0, -3.0]'),
    ({'observer_poles': [-1.0, -3.0, -4.0]}, 'observer_poles must be 2 finite values'),
    ({'observer_poles': [complex(-40, 1), -160.0]},
     'observer_poles: complex poles must come in conjugate pairs, got [(-40+1j), -160.0]'),
    ({'observer_poles': [-1.0, -3.0], 'observer_gain': [[1, 0], [0, 1]]},
     'give either observer_gain or observer_poles, not both'),
    ({'lyapunov_q': [[1.0, 0.0], [0.0, -1.0]]},
     'lyapunov_q must be symmetric positive definite'),
    ({'lyapunov_q': [[1.0, 0.5], [0.0, 1.0]]},
     'lyapunov_q must be symmetric positive definite'),
    ({'baseline_poles': [-5.0, -5.0, -5.0]},
     'baseline_poles must be distinct: [-5.0] repeated (placement with 1 input(s) puts '
     'a pole at most once)'),
    ({'baseline_poles': [-5.0, -10.0, -10.0]},
     'baseline_poles must be distinct: [-10.0] repeated'),
    ({'baseline_poles': [complex(-5, 1), -10.0, -20.0]},
     'baseline_poles: complex poles must come in conjugate pairs'),
    ({'baseline_poles': [-5.0, 2.0, -1.0]},
     'baseline_poles must have negative real parts, got [-5.0, 2.0, -1.0]'),
    ({'baseline_poles': [-5.0, -10.0]}, 'baseline_poles must be 3 finite values'),
    ({'baseline_gains': [-1.0, 0.0, 0.0]},
     'baseline gains do not stabilise the reference model: poles'),
])
def test_bad_designs_are_refused_with_the_reason(kwargs, reason):
    with pytest.raises(DesignError) as info:
        make_design(**kwargs)
    assert str(info.value).startswith(reason)


def test_complex_conjugate_and_repeated_observer_poles_are_placed():
    pair = make_design(baseline_poles=[complex(-5, 2), complex(-5, -2), -20.0])
    np.testing.assert_allclose(sorted(pair.baseline_poles, key=lambda p: p.imag),
                               [complex(-5, -2), -20.0, complex(-5, 2)], atol=1e-9)
    # C = I gives the observer two inputs: a double pole is placeable.
    double = make_design(observer_poles=[-40.0, -40.0])
    np.testing.assert_allclose(double.error_matrix, -40.0 * np.eye(2), atol=1e-9)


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
