"""
MRAC observer-based augmentation (MRAC-OBA), sampled, NED.

Continuous law (thesis 3.17, 3.18, 3.28)::

    xhat' = Ar xhat + Br u_b + L (y - C xhat)        (reference model)
    e     = y - xhat
    What' = Gamma f e^T P Bo,   f = [g, z, w, u_b, 1]
    u_a   = -What^T f

Discretisation, and why
-----------------------
*Observer.*  Between samples u_b is held by the plant (zero-order hold) and
the measurement y is known only at the samples.  The observer is advanced
with the exact solution of its linear ODE over the actual sample time dt,
u_b held and y taken linear between the two samples it lies between (a
first-order hold: at sample k both y[k-1] and y[k] are known)::

    xhat[k] = Phi xhat[k-1] + G_u u_b[k-1] + G_y0 y[k-1] + G_y1 (y[k] - y[k-1])
    Phi = expm((Ar - L C) dt)

It is stable for any dt because Phi's eigenvalues are exp(lambda dt) with
lambda the (Hurwitz) observer poles; forward Euler needs |1 + lambda dt| < 1,
which the printed L (-143.8) breaks below 72 Hz.  Holding y constant instead
(plain ZOH) lags the reference model by half a sample; at 50 Hz that lag
alone made the adaptive loop diverge for a vehicle lighter than nominal,
while the first-order hold stays stable there.

*Weights.*  The update law closes a fast loop: a weight change moves u_a,
which moves the plant, which moves e, which moves the weights.  Its per-sample
loop gain is::

    kappa = dt (f^T Gamma f) (P Bo)^T G_e,   G_e = int_0^dt expm((Ar - L C) s) ds Bo

(G_e is how much one newton of held mismatch moves e in one sample.)  With
u_b near 60 N at 1 m altitude, f^T Gamma f is about 3.7e7 for Gamma = 1e4 I;
forward Euler, which also waits one sample for e, then has complex loop poles
outside the unit circle at 250 Hz and diverges (THESIS-NOTES.md).  We use

    What[k] = What[k-1] + dt Gamma f[k] e[k]^T P Bo / (1 + kappa[k])

1. *Semi-implicit*: the update at sample k uses the newest error e[k] and
   regressor f[k] before u_a[k] is formed, which removes a sample of delay
   from the adaptive loop.
2. *Normalised*: dividing by (1 + kappa) bounds the effective per-sample loop
   gain to kappa / (1 + kappa) < 1 for any Gamma and any rate, the discrete
   counterpart of the normalised gradient law (Ioannou & Sun, 1996).  Since
   kappa = O(dt^2), the scheme converges to the thesis's continuous law as
   dt -> 0, and at 1 kHz with the default Gamma it is within a few percent.
   The Lyapunov argument is unchanged in direction (the step is the thesis's
   gradient scaled by a positive factor), only its length is limited.

Enable / disable
----------------
Disabled means u_a = 0.  The observer keeps running; the weights are either
frozen or reset to their initial values (``on_disable``).  The interval after
a re-enable is not integrated retroactively: the first enabled sample outputs
exactly -What_frozen^T f, so there is no jump beyond what the frozen weights
imply.
"""

from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np
from scipy.linalg import expm

from .design import Design, regressor

ON_DISABLE_MODES = ('freeze', 'reset')

DEFAULT_GAMMA = (1.0e4, 1.0e4, 1.0e4, 1.0e4, 1.0e4)
"""Default diagonal of Gamma (order g, z, w, u_b, 1); see README for the choice."""


@dataclass(frozen=True)
class AugmenterOutput:
    """One sample of the augmenter (all NED, SI)."""

    x_ref: np.ndarray
    """Observer / reference-model state xhat = [z, w] at this sample."""
    error: np.ndarray
    """State estimation error e = y - xhat."""
    weights: np.ndarray
    """What used for this sample's u_a (order g, z, w, u_b, 1)."""
    thrust_adaptive: float
    """u_a (N, NED); 0 when disabled."""
    matched_uncertainty: float
    """What^T f (N, NED): the estimated total matched uncertainty."""
    enabled: bool
    loop_gain: float
    """kappa of the normalised update at this sample (0 on the first sample)."""


@dataclass(frozen=True)
class _Discrete:
    dt: float
    phi: np.ndarray
    g_u: np.ndarray
    g_y0: np.ndarray
    g_y1: np.ndarray
    g_e: np.ndarray


def discretise_observer(design: Design, dt: float) -> tuple:
    """
    Exact sampled observer over dt (s): u_b held, y linear between samples.

    Returns (Phi, G_u, G_y0, G_y1, G_e) such that
    xhat[k] = Phi xhat[k-1] + G_u u_b[k-1] + G_y0 y[k-1] + G_y1 (y[k] - y[k-1]),
    and G_e, the response of e to one newton of held matched mismatch over dt.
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


class MracObaAugmenter:
    """Sampled MRAC-OBA augmenter: observer, update law and u_a (NED)."""

    def __init__(self, design: Design, gamma: Sequence[float] = DEFAULT_GAMMA,
                 on_disable: str = 'freeze', enabled: bool = True,
                 initial_weights: Optional[Sequence[float]] = None) -> None:
        """Build the augmenter; ``gamma`` is the diagonal of Gamma (5 positive values)."""
        self.design = design
        self.gamma = self._check_gamma(gamma)
        if on_disable not in ON_DISABLE_MODES:
            raise ValueError(f'on_disable must be one of {ON_DISABLE_MODES}, got {on_disable!r}')
        self.on_disable = on_disable
        w0 = np.zeros(5) if initial_weights is None else np.asarray(initial_weights, float)
        if w0.shape != (5,) or not np.all(np.isfinite(w0)):
            raise ValueError(f'initial_weights must be 5 finite values, got {initial_weights!r}')
        self.initial_weights = w0
        self.weights = w0.copy()
        self.enabled = bool(enabled)
        self._enabled_last_sample = self.enabled
        self._pbo = (design.P @ design.Bo).ravel()
        self._x_ref: Optional[np.ndarray] = None
        self._last_y: Optional[np.ndarray] = None
        self._last_u_b = 0.0
        self._cache: Optional[_Discrete] = None

    @staticmethod
    def _check_gamma(gamma: Sequence[float]) -> np.ndarray:
        g = np.asarray(gamma, dtype=float).ravel()
        if g.shape != (5,) or not np.all(np.isfinite(g)) or np.any(g < 0.0):
            raise ValueError(f'gamma must be 5 finite non-negative values, got {gamma!r}')
        return g

    def set_gamma(self, gamma: Sequence[float]) -> None:
        """Change the adaptation gains (diagonal of Gamma) from the next sample."""
        self.gamma = self._check_gamma(gamma)

    def set_design(self, design: Design) -> None:
        """Swap the design (gains, L, P) from the next sample; state and weights stay."""
        self.design = design
        self._pbo = (design.P @ design.Bo).ravel()
        self._cache = None

    def set_enabled(self, enabled: bool) -> None:
        """Switch the adaptive term; takes effect at the next sample."""
        enabled = bool(enabled)
        if self.enabled and not enabled and self.on_disable == 'reset':
            self.weights = self.initial_weights.copy()
        self.enabled = enabled

    def reset(self) -> None:
        """Forget the observer state (next sample restarts it); weights are kept."""
        self._x_ref = None
        self._last_y = None

    @property
    def initialised(self) -> bool:
        """Return True once a sample has started the observer."""
        return self._x_ref is not None

    def _discrete(self, dt: float) -> _Discrete:
        cached = self._cache
        if cached is None or abs(cached.dt - dt) > 1e-12 * max(1.0, dt):
            cached = _Discrete(dt, *discretise_observer(self.design, dt))
            self._cache = cached
        return cached

    def step(self, y_ned: np.ndarray, thrust_baseline_ned: float, dt: float) -> AugmenterOutput:
        """
        Process one sample: y = [z, w] measured, u_b at this sample, dt since last.

        On the first sample (or after ``reset``) the observer starts at y and dt
        is ignored.
        """
        y = np.asarray(y_ned, dtype=float).reshape(2)
        u_b = float(thrust_baseline_ned)
        if not (np.all(np.isfinite(y)) and np.isfinite(u_b)):
            raise ValueError('augmenter inputs must be finite')
        kappa = 0.0
        f = regressor(y, u_b)
        if self._x_ref is None:
            x_ref = y.copy()
        else:
            d = self._discrete(dt)
            x_ref = (d.phi @ self._x_ref + d.g_u.ravel() * self._last_u_b
                     + d.g_y0 @ self._last_y + d.g_y1 @ (y - self._last_y))
            error = y - x_ref
            if self.enabled and self._enabled_last_sample:
                gf = self.gamma * f
                kappa = float(dt * (f @ gf) * (self._pbo @ d.g_e.ravel()))
                step = dt * gf * float(error @ self._pbo) / (1.0 + kappa)
                self.weights = self.weights + step
        error = y - x_ref
        matched = float(self.weights @ f)
        u_a = -matched if self.enabled else 0.0
        self._x_ref = x_ref
        self._last_y = y
        self._last_u_b = u_b
        self._enabled_last_sample = self.enabled
        return AugmenterOutput(x_ref=x_ref, error=error, weights=self.weights.copy(),
                               thrust_adaptive=u_a, matched_uncertainty=matched,
                               enabled=self.enabled, loop_gain=kappa)
