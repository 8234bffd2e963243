"""
Delay margin of the sampled loop, computed from its linearisation at hover (NED).

The loop of one sample, exactly as the simulator runs it: measure x[k], the
baseline gives u_b[k], the augmenter u_a[k] (told the thrust applied over the
last interval), and the plant applies u_b + u_a computed ``delay`` samples
earlier, held over the sample (RK4).  Its state is the plant's x, the
baseline's integral, the observer's xhat and held inputs, What, and the
``delay`` commands in flight.  ``loop_jacobian`` linearises that map by central
differences about the hover equilibrium (What = W*(m, d), e = 0); the loop is
locally stable when every eigenvalue lies inside the unit circle, except the
four at exactly 1 that belong to the weights' directions the hover regressor f*
does not see (What^T f* unchanged: a continuum of equilibria, neither stable
nor unstable).  The delay margin is the largest number of samples for which
the loop, and every shorter delay, is stable.  The same code paths as
the real loop are stepped (core objects, not a re-derivation), so the number
follows any change of the law.
"""

from dataclasses import dataclass
from typing import Optional, Sequence, Tuple

import numpy as np

from .adaptive_law import RobustConfig
from .augmenter import DEFAULT_GAMMA, effective_margin, MracObaAugmenter
from .baseline import BaselineController
from .design import Design, GRAVITY, ideal_weight_norm_bound, ideal_weights, regressor
from .plant import step_plant

UNSEEN_DIRECTIONS = 4
"""Eigenvalues at 1 from the weights' directions orthogonal to f* at hover."""


@dataclass(frozen=True)
class DelayMargin:
    """Delay margin of one operating point."""

    samples: int
    """Largest delay (samples) with this and every shorter delay stable."""
    seconds: float
    spectral_radius: Tuple[float, ...]
    """Largest |eigenvalue| (unseen directions excluded) per delay 0, 1, ..."""


def _hover(design: Design, mass: float, disturbance_ned: float, altitude: float,
           adaptation: bool) -> dict:
    """Return the hover equilibrium of the loop at this mass and disturbance."""
    z0 = -altitude
    kz, kw, kr = design.Kt
    if adaptation:
        # u_b - W*^T f* = -m g - d  <=>  (m/m_nom)(u_b - k1z z0) = 0  <=>  u_b = k1z z0
        u_b = float(design.k1[0] * z0 / design.k2)
        weights = ideal_weights(design, mass, disturbance_ned)
    else:
        u_b = -mass * GRAVITY - disturbance_ned
        weights = np.zeros(5)
    matched = float(weights @ regressor(np.array([z0, 0.0]), u_b))
    u_a = -matched if adaptation else 0.0
    return {'x': np.array([z0, 0.0]), 'integral': (-u_b - kz * z0) / kr, 'u_b': u_b,
            'weights': weights, 'matched': matched, 'u_a': u_a, 'total': u_b + u_a}


class _Loop:
    """The one-sample map of the delayed loop on a flat state vector."""

    def __init__(self, design, gamma, robust, rate_hz, mass, disturbance_ned, delay,
                 adaptation, substeps):
        self.design, self.gamma, self.robust = design, gamma, robust
        self.dt = 1.0 / rate_hz
        self.mass, self.d, self.delay = mass, disturbance_ned, delay
        self.adaptation, self.substeps = adaptation, substeps
        self.baseline = BaselineController(design)
        self.aug = MracObaAugmenter(design, gamma=gamma, robust=robust, enabled=adaptation,
                                    transition_time=0.0)

    def pack(self, eq: dict) -> np.ndarray:
        x = eq['x']
        return np.concatenate([x, [eq['integral']], x, x, [eq['u_b'], eq['u_a'],
                                                           eq['matched']],
                               eq['weights'], [eq['total']] * (self.delay + 1)])

    def __call__(self, s: np.ndarray) -> np.ndarray:
        x, integral, x_ref, last_y = s[0:2], s[2], s[3:5], s[5:7]
        last_u_b, last_u_a, last_matched, weights = s[7], s[8], s[9], s[10:15]
        line, applied = list(s[15:15 + self.delay]), s[15 + self.delay]
        baseline, aug = self.baseline, self.aug
        baseline.reset(x)
        baseline.state.integral = float(integral)
        aug.observer.x_ref = x_ref.copy()
        aug.observer.hold(last_y.copy(), float(last_u_b))
        aug._last_u_b, aug._last_u_a, aug._last_matched = last_u_b, last_u_a, last_matched
        aug.weights = weights.copy()
        u_b = baseline.step(x, self._z_ref, self.dt)
        out = aug.step(x, u_b, self.dt, thrust_applied_ned=float(applied))
        line.append(u_b + out.thrust_adaptive)
        u = line.pop(0)
        x_next = step_plant(x, 0.0, self.dt, u, lambda t: self.mass, lambda t: self.d,
                            self.substeps)
        return np.concatenate([x_next, [baseline.state.integral], out.x_ref, x,
                               [u_b, aug._last_u_a, aug._last_matched], aug.weights,
                               line, [u]])


def loop_jacobian(design: Design, rate_hz: float, delay: int,
                  gamma: Sequence[float] = DEFAULT_GAMMA,
                  robust: RobustConfig = RobustConfig(), mass: Optional[float] = None,
                  disturbance_ned: float = 0.0, altitude: float = 1.0,
                  adaptation: bool = True, substeps: int = 4) -> np.ndarray:
    """Jacobian of the one-sample map of the loop at hover, answers ``delay`` samples late."""
    m = design.nominal_mass if mass is None else float(mass)
    loop = _Loop(design, np.asarray(gamma, float), robust, rate_hz, m, disturbance_ned,
                 int(delay), adaptation, substeps)
    loop._z_ref = -altitude
    eq = _hover(design, m, disturbance_ned, altitude, adaptation)
    s0 = loop.pack(eq)
    J = np.empty((s0.size, s0.size))
    for i in range(s0.size):
        h = 1e-6 * max(1.0, abs(s0[i]))
        sp, sm = s0.copy(), s0.copy()
        sp[i] += h
        sm[i] -= h
        J[:, i] = (loop(sp) - loop(sm)) / (2.0 * h)
    return J


def spectral_radius(J: np.ndarray, adaptation: bool = True) -> float:
    """Largest |eigenvalue| of the loop Jacobian, the unseen weight directions excluded."""
    lam = np.linalg.eigvals(J)
    # Without adaptation the five weights are constants: five eigenvalues at 1.
    unseen = np.argsort(np.abs(lam - 1.0))[:UNSEEN_DIRECTIONS if adaptation else 5]
    lam = np.delete(lam, unseen)
    return float(np.max(np.abs(lam)))


def delay_margin(design: Design, rate_hz: float, gamma: Sequence[float] = DEFAULT_GAMMA,
                 robust: RobustConfig = RobustConfig(), mass: Optional[float] = None,
                 disturbance_ned: float = 0.0, altitude: float = 1.0,
                 adaptation: bool = True, max_delay: int = 30) -> DelayMargin:
    """
    Largest delay (samples of 1/rate_hz) of both answers for which the loop is stable.

    Linearised at hover at ``altitude`` (m, up) with this mass (kg, default m_nom) and
    NED disturbance (N); ``adaptation=False`` gives the baseline alone.  -1 samples
    means the loop is unstable even without delay.
    """
    radii = []
    margin = -1
    for delay in range(max_delay + 1):
        r = spectral_radius(loop_jacobian(design, rate_hz, delay, gamma, robust, mass,
                                          disturbance_ned, altitude, adaptation), adaptation)
        radii.append(r)
        if r >= 1.0:
            break
        margin = delay
    return DelayMargin(samples=margin, seconds=max(margin, 0) / rate_hz,
                       spectral_radius=tuple(radii))


def robust_report(design: Design, rate_hz: float, gamma: Sequence[float] = DEFAULT_GAMMA,
                  robust: RobustConfig = RobustConfig(), with_margins: bool = True) -> str:
    """
    Return the robust-law part of the design report: bounds, limits and delay margins.

    The delay margins (both answers late, linearised at hover at 1 m) are given at the
    stated mass range's ends and at m_nom, beside the baseline alone's; computing
    them takes about a second each (``with_margins=False`` skips them).
    """
    m_lo, m_hi = robust.mass_range_for(design)
    lines = ['MRAC-OBA robust law',
             f'  observer input = {robust.observer_input!r}'
             + (f' (share {robust.applied_share:g})' if robust.observer_input == 'applied'
                else ''),
             f'  stated uncertainty: mass {m_lo:.3f} .. {m_hi:.3f} kg, '
             f'|d| <= {robust.max_disturbance:g} N']
    if robust.projection:
        w_star = ideal_weight_norm_bound(design, (m_lo, m_hi), robust.max_disturbance)
        lines.append(f'  projection: |What| <= W_max = {robust.weight_bound(design):.4g} '
                     f'(max |W*| = {w_star:.4g} + {100 * robust.projection_tolerance:g} %, '
                     f'boundary layer eps = {robust.projection_epsilon:g})')
    else:
        lines.append('  projection: off')
    lines.append(f'  leakage: {robust.leakage}'
                 + (f' (sigma = {robust.leakage_gain:g})' if robust.leakage != 'none' else ''))
    width = robust.dead_zone_width(design)
    lines.append('  dead-zone: off' if width == 0.0 else
                 f'  dead-zone: |e^T P Bo| <= {width:.3g} ({robust.dead_zone_sigmas:g} sigma of '
                 f'noise {robust.dead_zone_noise})')
    lo, hi = robust.thrust_limits
    lines.append(f'  thrust limits {lo:g} .. {hi:g} N up, margin {effective_margin(robust):g} N, '
                 f'|u_a| <= {robust.adaptive_thrust_limit:g} N')
    if with_margins:
        g = np.asarray(gamma, float)
        lines.append(f'  delay margin at {rate_hz:g} Hz, Gamma = {np.array2string(g)} '
                     '(both answers late, linearised at hover):')
        for m in (m_lo, design.nominal_mass, m_hi):
            new = delay_margin(design, rate_hz, g, robust, mass=m)
            base = delay_margin(design, rate_hz, g, robust, mass=m, adaptation=False)
            lines.append(f'    mass {m:.3f} kg: {new.samples} samples '
                         f'({1e3 * new.seconds:.1f} ms); baseline alone {base.samples} '
                         f'({1e3 * base.seconds:.1f} ms)')
    return '\n'.join(lines)
