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
from typing import Optional

import numpy as np
from scipy.linalg import expm

from .design import Design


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
        if self.x_ref is None:
            self.x_ref = y.copy()
            return self.x_ref
        d = self.discrete(dt)
        last_y = self._last_y
        x_ref = (d.phi @ self.x_ref + d.g_u * self._last_u_b + d.g_y0 @ last_y
                 + d.g_y1 @ (y - last_y))
        if matched_input != 0.0:
            x_ref = x_ref + d.g_e * matched_input
        self.x_ref = x_ref
        return x_ref

    def hold(self, y: np.ndarray, thrust_baseline_ned: float) -> None:
        """Store this sample's y and u_b, held (u_b) or ramped from (y) next interval."""
        self._last_y = y
        self._last_u_b = thrust_baseline_ned
