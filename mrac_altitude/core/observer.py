"""
Reference model / observer of the MRAC-OBA, sampled exactly (NED).

Continuous observer (thesis 3.17-3.18), with the optional applied-input term::

    xhat' = Ar xhat + Br u_b + Bo v + L (y - C xhat)
    v     = u_a,applied + What^T f       (0 in the thesis: u_a = -What^T f at once)

*Discretisation.*  Between samples u_b and v are held (the plant holds its
thrust, zero-order hold) and the measurement y is known only at the samples.
The observer is advanced with the exact solution of its linear ODE over the
actual sample time dt, u_b and v held and y taken linear between the two
samples it lies between (a first-order hold: at sample k both y[k-1] and y[k]
are known)::

    xhat[k] = Phi xhat[k-1] + G_u u_b[k-1] + G_e v[k-1]
              + G_y0 y[k-1] + G_y1 (y[k] - y[k-1]),     Phi = expm((Ar - L C) dt)

It is stable for any dt because Phi's eigenvalues are exp(lambda dt) with
lambda the (Hurwitz) observer poles; forward Euler needs |1 + lambda dt| < 1,
which the printed L (-143.8) breaks below 72 Hz.  Holding y constant instead
(plain ZOH) lags the reference model by half a sample; at 50 Hz that lag
alone made the adaptive loop diverge for a vehicle lighter than nominal,
while the first-order hold stays stable there (docs/GAMMA_SWEEP.md).
G_e, the response of xhat to one newton of held matched input over dt, is
also the gain of the adaptive loop per sample (core/adaptive_law.py).
"""

from dataclasses import dataclass
from typing import NamedTuple, Optional

import numpy as np
from scipy.linalg import expm

from .design import Design
from .elementwise import any_, per_run


def discretise_observer(design: Design, dt: float) -> tuple:
    """
    Exact sampled observer over dt (s): u_b and v held, y linear between samples.

    Returns (Phi, G_u, G_y0, G_y1, G_e) such that
    xhat[k] = Phi xhat[k-1] + G_u u_b[k-1] + G_e v[k-1] + G_y0 y[k-1] + G_y1 (y[k] - y[k-1]);
    G_e is also the response of e to one newton of held matched mismatch over dt.
    """
    if not np.isfinite(dt) or dt <= 0.0:
        raise ValueError(f'sample time must be positive and finite, got {dt!r}')
    F = design.error_matrix
    held = np.hstack([design.Br, design.Bo, design.L])     # 2 x 4: u_b, mismatch, y
    n, m, p = F.shape[0], held.shape[1], design.L.shape[1]
    # [x; v; a] with x' = F x + [Br Bo L] v, v_y' = a / dt, a' = 0 gives the
    # zero-order hold (v) and the first-order ramp (a) responses in one expm.
    M = np.zeros((n + m + p, n + m + p))
    M[:n, :n] = F
    M[:n, n:n + m] = held
    M[n + 2:n + m, n + m:] = np.eye(p) / dt
    E = expm(M * dt)
    phi = E[:n, :n]
    g_held = E[:n, n:n + m]
    g_y1 = E[:n, n + m:]
    return phi, g_held[:, 0:1], g_held[:, 2:4], g_y1, g_held[:, 1:2]


@dataclass(frozen=True)
class DiscreteObserver:
    """The sampled observer matrices for one dt (see ``discretise_observer``)."""

    dt: float
    phi: np.ndarray
    g_u: np.ndarray
    """(2,) response to held u_b."""
    g_y0: np.ndarray
    g_y1: np.ndarray
    g_e: np.ndarray
    """(2,) response to one newton of held matched input v."""

    @property
    def coefficients(self) -> 'ObserverCoefficients':
        """Return the matrices as floats, for ``observer_advance``."""
        return observer_coefficients(self.phi, self.g_u, self.g_y0, self.g_y1, self.g_e)


class ObserverCoefficients(NamedTuple):
    """Phi, G_u, G_y0, G_y1, G_e as nested tuples: floats, or arrays over runs."""

    phi: tuple
    g_u: tuple
    g_y0: tuple
    g_y1: tuple
    g_e: tuple


def observer_coefficients(phi, g_u, g_y0, g_y1, g_e) -> ObserverCoefficients:
    """
    Return the observer's matrices as ``ObserverCoefficients``.

    Each argument is one run's matrix (2 x 2, or 2 for G_u and G_e) or a stack
    over runs (runs x 2 x 2, runs x 2); an entry shared by all runs becomes a float.
    """
    def entries(a, vector: bool):
        a = np.asarray(a, dtype=float)
        if vector:
            a = a.reshape(a.shape[:-2] + (2,)) if a.ndim >= 2 and a.shape[-1] == 1 else a
            return tuple(per_run(a[..., r].ravel()) for r in range(2))
        return tuple(tuple(per_run(a[..., r, c].ravel()) for c in range(2)) for r in range(2))

    return ObserverCoefficients(entries(phi, False), entries(g_u, True), entries(g_y0, False),
                                entries(g_y1, False), entries(g_e, True))


def observer_advance(c: ObserverCoefficients, x_ref: tuple, last_y: tuple, last_u_b,
                     y: tuple, matched_input):
    """
    Advance xhat from the previous sample to this one (NED); floats or arrays per run.

    xhat[k] = Phi xhat[k-1] + G_u u_b[k-1] + G_y0 y[k-1] + G_y1 (y[k] - y[k-1])
    + G_e v[k-1], with v = ``matched_input`` (N) held over the interval.  Returns
    the new (z, w).
    """
    x0, x1 = x_ref
    l0, l1 = last_y
    d0, d1 = y[0] - l0, y[1] - l1
    (p00, p01), (p10, p11) = c.phi
    (a00, a01), (a10, a11) = c.g_y0
    (b00, b01), (b10, b11) = c.g_y1
    z = (((p00 * x0 + p01 * x1) + c.g_u[0] * last_u_b) + (a00 * l0 + a01 * l1)) \
        + (b00 * d0 + b01 * d1)
    w = (((p10 * x0 + p11 * x1) + c.g_u[1] * last_u_b) + (a10 * l0 + a11 * l1)) \
        + (b10 * d0 + b11 * d1)
    held = matched_input != 0.0
    if held is True or (held is not False and any_(held)):
        z = z + c.g_e[0] * matched_input
        w = w + c.g_e[1] * matched_input
    return z, w


def _floats(v) -> tuple:
    """Return the two components of a state vector (z, w) as floats."""
    if type(v) is np.ndarray and v.shape == (2,):
        return v.tolist()
    return float(v[0]), float(v[1])


class ReferenceObserver:
    """
    The sampled observer: state xhat and the inputs it holds over the next interval.

    ``advance(y, dt, v)`` moves xhat from the previous sample to this one, with
    v the matched input held over that interval; ``hold(y, u_b)`` stores this
    sample's y and u_b for the next interval.  The first ``advance`` (or the
    first after ``reset``) starts xhat at y and ignores dt.
    """

    def __init__(self, design: Design) -> None:
        """Observer of one design (Ar, Br, Bo, L)."""
        self.design = design
        self.x_ref: Optional[np.ndarray] = None
        self._last_y: Optional[np.ndarray] = None
        self._last_u_b = 0.0
        self._cache: Optional[DiscreteObserver] = None
        self._coefficients: Optional[tuple] = None
        # The shortcuts to the cached matrices hold only for this class's own discrete().
        self._plain_discrete = type(self).discrete is ReferenceObserver.discrete

    def set_design(self, design: Design) -> None:
        """Swap the design from the next sample; the state stays."""
        self.design = design
        self._cache = None

    def reset(self) -> None:
        """Forget the state: the next ``advance`` restarts xhat at y."""
        self.x_ref = None
        self._last_y = None

    @property
    def started(self) -> bool:
        """Return True once a sample has started the observer."""
        return self.x_ref is not None

    def discrete(self, dt: float) -> DiscreteObserver:
        """Matrices for sample time dt (s), cached while dt stays the same."""
        cached = self._cache
        if cached is None or abs(cached.dt - dt) > 1e-12 * max(1.0, dt):
            phi, g_u, g_y0, g_y1, g_e = discretise_observer(self.design, dt)
            cached = DiscreteObserver(dt, phi, g_u.ravel(), g_y0, g_y1, g_e.ravel())
            self._cache = cached
        return cached

    def advance(self, y: np.ndarray, dt: float, matched_input: float = 0.0) -> np.ndarray:
        """Advance xhat to this sample (NED); v = ``matched_input`` (N) held over the interval."""
        return self.advance_values(y, (float(y[0]), float(y[1])), dt, matched_input)[0]

    def advance_values(self, y: np.ndarray, y_values: tuple, dt: float,
                       matched_input: float = 0.0) -> tuple:
        """``advance`` given y's floats too; returns xhat as an array and as its floats."""
        x_ref = self.x_ref
        if x_ref is None:
            self.x_ref = x_ref = y.copy()
            return x_ref, y_values
        cached = self._coefficients
        if (cached is not None and cached[0] is self._cache and cached[0].dt == dt
                and self._plain_discrete):
            c = cached[1]           # coefficients(dt), without the call
        else:
            c = self.coefficients(dt)
        last_y = self._last_y
        x = observer_advance(
            c, x_ref.tolist() if type(x_ref) is np.ndarray and x_ref.shape == (2,)
            else _floats(x_ref),
            last_y.tolist() if type(last_y) is np.ndarray and last_y.shape == (2,)
            else _floats(last_y), float(self._last_u_b), y_values, float(matched_input))
        self.x_ref = x_ref = np.array(x)
        return x_ref, x

    def coefficients(self, dt: float) -> ObserverCoefficients:
        """``discrete(dt)`` as floats for ``observer_advance``, cached with it."""
        cached = self._coefficients
        if (cached is not None and cached[0] is self._cache and cached[0].dt == dt
                and self._plain_discrete):
            return cached[1]        # what discrete(dt) gives: the same dt, the same design
        d = self.discrete(dt)
        if self._coefficients is None or self._coefficients[0] is not d:
            self._coefficients = (d, d.coefficients)
        return self._coefficients[1]

    def hold(self, y: np.ndarray, thrust_baseline_ned: float) -> None:
        """Store this sample's y and u_b, held (u_b) or ramped from (y) next interval."""
        self._last_y = y
        self._last_u_b = thrust_baseline_ned
