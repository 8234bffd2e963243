"""
MRAC-OBA design: the thesis's matrices computed and checked (NED).

Vertical plant (thesis eqs. 3.1-3.5, NED, z down)::

    x = [z, w],  x' = A x + B (u1 + d) + B1 g,  A = [[0, 1], [0, 0]]
    B = Bo Lambda,  Bo = [0, 1/m_nom]^T,  1/m = Lambda / m_nom

Reference model / observer (3.14-3.23)::

    Ar = A - Bo K1,  Br = Bo K2,  C = I
    xhat' = Ar xhat + Br u_b + L (y - C xhat)

Lyapunov matrix (3.30): (Ar - L C)^T P + P (Ar - L C) = -Q.
Baseline (4.2-4.8): u_b = -Kt [z, w, r], r' = z - z_ref, Kt placing the
poles of [[Ar, 0], [C_r, 0]] with input [Br; 0].

The defaults reproduce the thesis: m_nom = 1.510 kg, K1 = [60.4, 21.14],
K2 = 1, L as printed (3.23), Q = I, baseline poles (-5, -10, -20).  Note
(docs/THESIS.md) that the printed L puts the observer poles at -56.19 and
-143.81, not at the stated (-40, -160); pass ``observer_poles`` to place them.
"""

from dataclasses import dataclass, field
from typing import Optional, Sequence

import numpy as np
from scipy.linalg import expm, solve_continuous_lyapunov
from scipy.signal import place_poles

GRAVITY = 9.81
"""Gravity acceleration (m/s^2) as used in the thesis's regressor."""

THESIS_NOMINAL_MASS = 1.510
"""m_nom (kg), eq. 3.21."""
THESIS_K1 = (60.4, 21.14)
"""K1 = [k_z, k_w] (N/m, N s/m), eq. 3.20."""
THESIS_K2 = 1.0
"""K2, stated below eq. 3.23."""
THESIS_OBSERVER_GAIN = ((40.0, -40.0), (1.0, 146.0))
"""L as printed, eq. 3.23 (its poles are -56.19 and -143.81: docs/THESIS.md)."""
THESIS_OBSERVER_POLES = (-40.0, -160.0)
"""The observer poles the thesis states (eq. 3.22); used only when asked to place them."""
THESIS_LYAPUNOV_Q = ((1.0, 0.0), (0.0, 1.0))
"""Q = I, the thesis's choice for eq. 3.30."""
THESIS_BASELINE_POLES = (-5.0, -10.0, -20.0)
"""Closed-loop poles of the baseline on the reference model (section 4.1)."""
THESIS_BASELINE_GAINS = (468.1, 31.71, 1510.0)
"""Kt that THESIS_BASELINE_POLES give (eq. 4.8 prints 31.7), to 4 significant digits."""

GAMMA_MAX = 1.0e10
"""Largest diagonal entry of Gamma accepted: the largest value bench/gamma_sweep.py shows
stable (50 and 250 Hz, mass 34 % below nominal); beyond it f^T Gamma f heads for float
overflow (Gamma = 1e308 I turns the weights NaN) while buying no rejection."""
OBSERVER_POLE_DT_LIMIT = 10.0
"""Largest |pole| dt of the observer at the running sample time: the observer is sampled
exactly (expm), so it is stable at any rate, but beyond this the estimation error dies
within one sample (e^-10) and a larger gain only feeds sensor noise into the update law."""
BASELINE_POLE_DT_LIMIT = 1.0
"""Largest |pole| dt of the baseline's closed-loop poles: a controller cannot shape
dynamics faster than it samples (the thesis's -20 1/s passes from 20 Hz up)."""

MAX_SAMPLE_RATE_HZ = 10000.0
"""Fastest sample rate the package flies (a scenario's limit): a node that has not yet
measured its rate checks a design against this one, so poles no rate could handle are
refused at once."""

REGRESSOR_LABELS = ('g', 'z', 'w', 'u_b', '1')
"""Order of the regressor f = [g, z, w, u_b, 1] and of the weights (3.16)."""
WEIGHT_COLUMNS = ('w_g', 'w_z', 'w_w', 'w_ub', 'w_1')
"""Column names of What in CSVs and flight tables, in REGRESSOR_LABELS order."""


class DesignError(ValueError):
    """A design that the MRAC-OBA checks refuse; the message names the check."""


@dataclass(frozen=True)
class Design:
    """All matrices of one MRAC-OBA design (NED, SI units)."""

    nominal_mass: float
    k1: np.ndarray
    k2: float
    A: np.ndarray
    Bo: np.ndarray
    C: np.ndarray
    Ar: np.ndarray
    Br: np.ndarray
    L: np.ndarray
    Q: np.ndarray
    P: np.ndarray
    Kt: np.ndarray
    observer_poles: np.ndarray = field(default_factory=lambda: np.zeros(2))
    baseline_poles: np.ndarray = field(default_factory=lambda: np.zeros(3))

    @property
    def error_matrix(self) -> np.ndarray:
        """Ar - L C, the observer-error dynamics matrix."""
        return self.Ar - self.L @ self.C

    def report(self) -> str:
        """Return a human-readable summary, including the observer's actual poles."""
        def fmt(a: np.ndarray) -> str:
            return np.array2string(np.asarray(a), precision=6, suppress_small=True)

        return '\n'.join([
            'MRAC-OBA design (NED)',
            f'  nominal mass      m_nom = {self.nominal_mass:.4f} kg',
            f'  K1 = {fmt(self.k1)}   K2 = {self.k2:g}',
            f'  Ar = {fmt(self.Ar).replace(chr(10), " ")}',
            f'  Br = {fmt(self.Br.ravel())}',
            f'  L  = {fmt(self.L).replace(chr(10), " ")}',
            f'  observer poles (eig of Ar - L C) = {fmt(self.observer_poles)}',
            f'  P  = {fmt(self.P).replace(chr(10), " ")}',
            f'  Kt = {fmt(self.Kt)}',
            f'  baseline closed-loop poles = {fmt(self.baseline_poles)}',
        ])


def _finite_array(name: str, value, shape: tuple) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise DesignError(f'{name} must be numeric, got {value!r}') from exc
    if arr.shape != shape:
        raise DesignError(f'{name} must have shape {shape}, got {arr.shape}')
    if not np.all(np.isfinite(arr)):
        raise DesignError(f'{name} must be finite, got {arr.tolist()}')
    return arr


def _pole_list(poles: np.ndarray) -> list:
    """Poles as plain numbers for messages: floats when real, complex otherwise."""
    return [float(p.real) if p.imag == 0.0 else complex(p) for p in poles]


def _desired_poles(name: str, value, count: int, max_repeat: int) -> np.ndarray:
    """Check poles to be placed; DesignError saying which rule they break."""
    try:
        poles = np.asarray(value, dtype=complex).ravel()
    except (TypeError, ValueError) as exc:
        raise DesignError(f'{name} must be numeric, got {value!r}') from exc
    if poles.shape != (count,) or not np.all(np.isfinite(poles)):
        raise DesignError(f'{name} must be {count} finite values, got {value!r}')
    if np.any(poles.real >= 0.0):
        raise DesignError(f'{name} must have negative real parts, got {_pole_list(poles)}')
    if any(np.count_nonzero(poles == p) != np.count_nonzero(poles == p.conjugate())
           for p in poles):
        raise DesignError(f'{name}: complex poles must come in conjugate pairs, got '
                          f'{_pole_list(poles)}')
    repeated = [p for p in _pole_list(np.unique(poles))
                if np.count_nonzero(poles == p) > max_repeat]
    if repeated:
        times = 'once' if max_repeat == 1 else f'{max_repeat} times'
        raise DesignError(f'{name} must be distinct: {repeated} repeated (placement with '
                          f'{max_repeat} input(s) puts a pole at most {times})')
    return poles


def _sorted_poles(poles: np.ndarray) -> np.ndarray:
    return np.array(sorted(np.asarray(poles), key=lambda p: (p.real, p.imag)))


def make_design(nominal_mass: float = THESIS_NOMINAL_MASS,
                k1: Sequence[float] = THESIS_K1,
                k2: float = THESIS_K2,
                observer_gain: Optional[Sequence[Sequence[float]]] = None,
                observer_poles: Optional[Sequence[float]] = None,
                lyapunov_q: Optional[Sequence[Sequence[float]]] = None,
                baseline_poles: Optional[Sequence[float]] = THESIS_BASELINE_POLES,
                baseline_gains: Optional[Sequence[float]] = None) -> Design:
    """
    Compute and validate an MRAC-OBA design.

    Give at most one of ``observer_gain`` (2x2 L) and ``observer_poles`` (two
    poles for Ar - L C, placed with scipy); with neither, the thesis's printed L
    is used.  Give ``baseline_gains`` (Kt, 3 values) to bypass pole placement of
    the baseline.  ``lyapunov_q`` defaults to the identity.

    Raises DesignError naming the failed check: non-positive mass, (A, Bo) not
    controllable, (Ar, C) not observable, Ar - L C not Hurwitz, P not symmetric
    positive definite, a baseline that does not fly the nominal vehicle
    (``check_baseline``: a gain of the wrong sign, an unstable loop), or poles
    to place that are not the right number of
    finite values, not in the left half-plane, complex without their conjugate,
    or repeated where the single-input baseline can place each pole only once.
    """
    try:
        m_nom = float(nominal_mass)
    except (TypeError, ValueError) as exc:
        raise DesignError(f'nominal_mass must be a number, got {nominal_mass!r}') from exc
    if not np.isfinite(m_nom) or m_nom <= 0.0:
        raise DesignError(f'nominal_mass must be positive and finite, got {nominal_mass!r}')
    k1_arr = _finite_array('k1', k1, (2,))
    try:
        k2_f = float(k2)
    except (TypeError, ValueError) as exc:
        raise DesignError(f'k2 must be a number, got {k2!r}') from exc
    if not np.isfinite(k2_f) or k2_f == 0.0:
        raise DesignError(f'k2 must be finite and non-zero, got {k2!r}')

    A = np.array([[0.0, 1.0], [0.0, 0.0]])
    Bo = np.array([[0.0], [1.0 / m_nom]])
    C = np.eye(2)
    ctrb = np.hstack([Bo, A @ Bo])
    if np.linalg.matrix_rank(ctrb) < 2:
        raise DesignError('(A, Bo) is not controllable')
    Ar = A - Bo @ k1_arr.reshape(1, 2)
    Br = Bo * k2_f
    obsv = np.vstack([C, C @ Ar])
    if np.linalg.matrix_rank(obsv) < 2:
        raise DesignError('(Ar, C) is not observable')

    if observer_gain is not None and observer_poles is not None:
        raise DesignError('give either observer_gain or observer_poles, not both')
    if observer_poles is not None:
        poles = _desired_poles('observer_poles', observer_poles, 2, max_repeat=C.shape[0])
        try:
            L = place_poles(Ar.T, C.T, poles).gain_matrix.T
        except (ValueError, np.linalg.LinAlgError) as exc:
            raise DesignError(f'observer_poles cannot be placed: {exc}') from exc
    else:
        L = _finite_array('observer_gain', THESIS_OBSERVER_GAIN if observer_gain is None
                          else observer_gain, (2, 2))

    F = Ar - L @ C
    obs_poles = _sorted_poles(np.linalg.eigvals(F))
    if np.any(obs_poles.real >= 0.0):
        raise DesignError('Ar - L C is not Hurwitz: observer poles '
                          f'{np.round(obs_poles, 4).tolist()}')

    Q = _finite_array('lyapunov_q', THESIS_LYAPUNOV_Q if lyapunov_q is None else lyapunov_q,
                      (2, 2))
    if not np.allclose(Q, Q.T) or np.any(np.linalg.eigvalsh(0.5 * (Q + Q.T)) <= 0.0):
        raise DesignError(f'lyapunov_q must be symmetric positive definite, got {Q.tolist()}')
    P = solve_continuous_lyapunov(F.T, -Q)
    P_sym = 0.5 * (P + P.T)
    if not np.allclose(P, P.T, atol=1e-12 * max(1.0, np.abs(P).max())):
        raise DesignError('the Lyapunov solution P is not symmetric')
    if np.any(np.linalg.eigvalsh(P_sym) <= 0.0):
        raise DesignError('the Lyapunov solution P is not positive definite')

    A1 = np.block([[Ar, np.zeros((2, 1))], [np.array([[1.0, 0.0, 0.0]])]])
    B1 = np.vstack([Br, [[0.0]]])
    if baseline_gains is not None:
        Kt = _finite_array('baseline_gains', baseline_gains, (3,))
    else:
        bp = _desired_poles('baseline_poles', baseline_poles, 3, max_repeat=B1.shape[1])
        try:
            Kt = place_poles(A1, B1, bp).gain_matrix.ravel()
        except (ValueError, np.linalg.LinAlgError) as exc:
            raise DesignError(f'baseline_poles cannot be placed: {exc}') from exc
    closed = _sorted_poles(np.linalg.eigvals(A1 - B1 @ Kt.reshape(1, 3)))
    if np.any(closed.real >= 0.0):
        raise DesignError('baseline gains do not stabilise the reference model: poles '
                          f'{np.round(closed, 4).tolist()}')

    design = Design(nominal_mass=m_nom, k1=k1_arr, k2=k2_f, A=A, Bo=Bo, C=C, Ar=Ar, Br=Br,
                    L=L, Q=Q, P=P_sym, Kt=Kt, observer_poles=obs_poles, baseline_poles=closed)
    check_baseline(design)
    return design


CHECK_GAIN_SIGN = 'baseline gain sign'
"""Name of the check: every baseline gain positive (thrust opposes a drop, a sink, a lag)."""
CHECK_NOMINAL_PLANT = 'baseline on the nominal plant'
"""Name of the check: the baseline alone stabilises the nominal vehicle (continuous, sampled)."""


def nominal_baseline_matrices(design: Design) -> tuple:
    """Return (A1, B1) of the baseline's loop on the nominal vehicle, state [z, w, r] (NED)."""
    A1 = np.block([[design.A, np.zeros((2, 1))], [np.array([[1.0, 0.0, 0.0]])]])
    return A1, np.vstack([design.Bo, [[0.0]]])


def check_baseline(design: Design, rate_hz: Optional[float] = None) -> None:
    """
    Refuse a baseline that would not fly the nominal vehicle alone; DesignError naming the check.

    The baseline u_b = -Kt [z, w, r] is placed on the reference model, but it
    flies the vehicle, A = [[0, 1], [0, 0]] with input Bo (gravity is a
    constant it integrates away).  ``baseline gain sign``: every gain of Kt
    positive (with a negative k_w more thrust follows a climb); ``baseline on
    the nominal plant``: the continuous loop Hurwitz and, with ``rate_hz``
    (Hz), the loop sampled at that rate (``baseline_discrete_matrix`` on the
    nominal vehicle) with spectral radius below 1.  A typical cause: K1 not
    scaled to the nominal mass (K1 = m_nom [40, 14] for the thesis's Ar).
    """
    kt = np.asarray(design.Kt, dtype=float)
    if np.any(kt <= 0.0):
        names = [n for n, k in zip(('k_z', 'k_w', 'k_r'), kt) if k <= 0.0]
        raise DesignError(f"check '{CHECK_GAIN_SIGN}': Kt = {np.round(kt, 4).tolist()} has "
                          f"{', '.join(names)} <= 0 on the nominal {design.nominal_mass:g} kg "
                          f'vehicle (is K1 = {np.round(design.k1, 4).tolist()} scaled to the '
                          'mass, m_nom [40, 14]?)')
    A1, B1 = nominal_baseline_matrices(design)
    poles = np.linalg.eigvals(A1 - B1 @ kt.reshape(1, 3))
    if np.any(poles.real >= 0.0):
        raise DesignError(f"check '{CHECK_NOMINAL_PLANT}': the baseline alone does not "
                          f'stabilise the nominal vehicle: poles '
                          f'{np.round(_sorted_poles(poles), 4).tolist()}')
    if rate_hz is not None:
        dt = 1.0 / float(rate_hz)
        radius = float(np.max(np.abs(np.linalg.eigvals(
            baseline_discrete_matrix(design, dt, plant='nominal')))))
        if not radius < 1.0:
            raise DesignError(f"check '{CHECK_NOMINAL_PLANT}': the baseline alone, sampled "
                              f'at {float(rate_hz):g} Hz, does not stabilise the nominal '
                              f'vehicle (spectral radius {radius:.4g})')


def check_values(name: str, values, count: int) -> np.ndarray:
    """Return ``values`` as ``count`` finite floats; DesignError naming ``name`` otherwise."""
    try:
        arr = np.asarray(values, dtype=float).ravel()
    except (TypeError, ValueError) as exc:
        raise DesignError(f'{name} must be {count} numbers, got {values!r}') from exc
    if arr.shape != (count,):
        raise DesignError(f'{name} must have {count} values, got {arr.size}')
    if not np.all(np.isfinite(arr)):
        raise DesignError(f'{name} must be finite, got {arr.tolist()}')
    return arr


def check_poles(name: str, poles, count: int) -> np.ndarray:
    """Return ``count`` finite poles with negative real parts; DesignError otherwise."""
    arr = check_values(name, poles, count)
    if np.any(arr >= 0.0):
        raise DesignError(f'{name} must be negative, got {arr.tolist()}')
    return arr


def check_gamma(gamma) -> np.ndarray:
    """Return the diagonal of Gamma: 5 finite values in [0, GAMMA_MAX]; DesignError otherwise."""
    g = check_values('gamma', gamma, 5)
    if np.any(g < 0.0) or np.any(g > GAMMA_MAX):
        raise DesignError(f'gamma values must lie in [0, {GAMMA_MAX:g}], got {g.tolist()}')
    return g


def baseline_discrete_matrix(design: Design, dt: float,
                             plant: str = 'reference') -> np.ndarray:
    """
    Return the sampled baseline loop over dt (s), state [z, w, r].

    On the reference model (``plant='reference'``) x' = Ar x + Br u, or on the
    nominal vehicle (``'nominal'``) x' = A x + Bo u, held over dt (zero-order
    hold); the integral is r[k] = r[k-1] + dt z[k] and u[k] = -Kt [z[k], w[k],
    r[k]], as core.baseline does; returns the 3x3 map of [x[k], r[k-1]].
    """
    if plant not in ('reference', 'nominal'):
        raise ValueError(f"plant must be 'reference' or 'nominal', got {plant!r}")
    a, b = (design.Ar, design.Br) if plant == 'reference' else (design.A, design.Bo)
    n = a.shape[0]
    M = np.zeros((n + 1, n + 1))
    M[:n, :n] = a
    M[:n, n:] = b
    E = expm(M * dt)
    ad, bd = E[:n, :n], E[:n, n:]
    kx, kr = design.Kt[:2].reshape(1, 2), float(design.Kt[2])
    cz = np.array([[1.0, 0.0]])
    top = np.hstack([ad - bd @ (kx + kr * dt * cz), -bd * kr])
    return np.vstack([top, np.hstack([dt * cz, [[1.0]]])])


def check_rate(design: Design, rate_hz: float) -> None:
    """
    Check a design against the sample rate (Hz); DesignError naming the failed check.

    Every observer pole within OBSERVER_POLE_DT_LIMIT and every baseline pole
    within BASELINE_POLE_DT_LIMIT in |pole| dt, and the sampled baseline loop
    (baseline_discrete_matrix) stable: spectral radius below 1, on the reference
    model and on the nominal vehicle (``check_baseline``).
    """
    rate = float(rate_hz)
    if not np.isfinite(rate) or rate <= 0.0:
        raise DesignError(f'sample rate must be positive and finite, got {rate_hz!r}')
    dt = 1.0 / rate
    for what, poles, limit in (('observer', design.observer_poles, OBSERVER_POLE_DT_LIMIT),
                               ('baseline', design.baseline_poles, BASELINE_POLE_DT_LIMIT)):
        fastest = float(np.max(np.abs(poles)))
        if fastest * dt > limit * (1.0 + 1e-9):
            raise DesignError(f'{what} pole {fastest:.4g} 1/s is too fast for {rate:g} Hz: '
                              f'|pole| dt = {fastest * dt:.3g} > {limit:g} (at most '
                              f'{limit * rate:.4g} 1/s at this rate)')
    radius = float(np.max(np.abs(np.linalg.eigvals(baseline_discrete_matrix(design, dt)))))
    if not radius < 1.0:
        raise DesignError(f'the sampled baseline loop is unstable at {rate:g} Hz '
                          f'(spectral radius {radius:.4g})')
    check_baseline(design, rate)


def ideal_weights(design: Design, mass: float, disturbance_ned: float) -> np.ndarray:
    """
    Ideal weights W (3.16) for a true mass (kg) and NED disturbance force (N).

    W = [m, (m/m_nom) K1, 1 - (m/m_nom) K2, d] in the regressor order g, z, w, u_b, 1.
    """
    ratio = mass / design.nominal_mass
    return np.array([mass, ratio * design.k1[0], ratio * design.k1[1],
                     1.0 - ratio * design.k2, disturbance_ned])


def true_matched_uncertainty(design: Design, mass, disturbance_ned, x_ned,
                             thrust_baseline_ned):
    """
    Return the true matched uncertainty W^T f (N, NED) for the true mass and disturbance.

    W = ``ideal_weights(design, mass, disturbance_ned)`` and f =
    ``regressor(x_ned, thrust_baseline_ned)``, vectorised: ``mass`` (kg),
    ``disturbance_ned`` (N) and ``thrust_baseline_ned`` (N) are scalars or
    arrays of N samples, ``x_ned`` is [z, w] or an N x 2 array.  NaN inputs
    give NaN.
    """
    x = np.asarray(x_ned, dtype=float)
    ratio = np.asarray(mass, dtype=float) / design.nominal_mass
    shaped = ratio * (design.k1[0] * x[..., 0] + design.k1[1] * x[..., 1])
    out = (np.asarray(mass, dtype=float) * GRAVITY + shaped
           + (1.0 - ratio * design.k2) * np.asarray(thrust_baseline_ned, dtype=float)
           + np.asarray(disturbance_ned, dtype=float))
    return float(out) if np.ndim(out) == 0 else out


def regressor(x_ned: np.ndarray, thrust_baseline_ned: float) -> np.ndarray:
    """Regressor f = [g, z, w, u_b, 1] (3.16), NED."""
    return np.array([GRAVITY, x_ned[0], x_ned[1], thrust_baseline_ned, 1.0])


def ideal_weight_norm_bound(design: Design, mass_range: Sequence[float],
                            max_disturbance: float) -> float:
    """
    Largest |W| (3.16) over a stated box of uncertainty: m in mass_range (kg), |d| <= max.

    W(m, d) = [m, (m/m_nom) K1, 1 - (m/m_nom) K2, d] is affine in m and d, so |W|^2
    is convex in (m, d) and its maximum over the box is at one of the four corners.
    Raises DesignError for a mass range that is not 0 < m_min <= m_max or a negative
    disturbance bound.
    """
    try:
        m_lo, m_hi = (float(v) for v in mass_range)
        d_max = float(max_disturbance)
    except (TypeError, ValueError) as exc:
        raise DesignError(f'mass_range must be two numbers and max_disturbance one, got '
                          f'{mass_range!r}, {max_disturbance!r}') from exc
    if not (np.isfinite(m_lo) and np.isfinite(m_hi) and 0.0 < m_lo <= m_hi):
        raise DesignError(f'mass_range must satisfy 0 < m_min <= m_max, got {mass_range!r}')
    if not np.isfinite(d_max) or d_max < 0.0:
        raise DesignError(f'max_disturbance must be finite and >= 0, got {max_disturbance!r}')
    return float(max(np.linalg.norm(ideal_weights(design, m, d))
                     for m in (m_lo, m_hi) for d in (-d_max, d_max)))
