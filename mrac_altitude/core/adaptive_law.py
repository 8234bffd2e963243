"""
The MRAC-OBA update law, sampled, with its robust modifications (NED).

Continuous law (thesis 3.28): What' = Gamma f e^T P Bo, f = [g, z, w, u_b, 1].

Sampled step, and why
---------------------
The update law closes a fast loop: a weight change moves the observer's (or
the plant's) matched input, which moves e, which moves the weights.  Its
per-sample loop gain is::

    kappa = dt (f^T Gamma f) (P Bo)^T G_e,   G_e = int_0^dt expm((Ar - L C) s) ds Bo

(G_e is how much one newton of held mismatch moves e in one sample.)  With
u_b near 60 N at 1 m altitude, f^T Gamma f is about 3.7e7 for Gamma = 1e4 I;
forward Euler, which also waits one sample for e, then has complex loop poles
outside the unit circle at 250 Hz and diverges (docs/GAMMA_SWEEP.md).  We use::

    What[k] = What[k-1] + dt Gamma f[k] s[k] / (1 + kappa[k]),   s = e^T P Bo

1. *Semi-implicit*: the update at sample k uses the newest error e[k] and
   regressor f[k] before u_a[k] is formed, which removes a sample of delay
   from the adaptive loop.
2. *Normalised*: dividing by (1 + kappa) bounds the effective per-sample loop
   gain to kappa / (1 + kappa) < 1 for any Gamma and any rate, the discrete
   counterpart of the normalised gradient law (Ioannou & Sun, *Robust
   Adaptive Control*, 1996, ch. 4.3 and 8.5).  Since kappa = O(dt^2), the
   scheme converges to the thesis's continuous law as dt -> 0.

Robust modifications (``RobustConfig``), applied in this order
---------------------------------------------------------------
The thesis's Lyapunov proof bounds e and What only with exact matching, no
noise, no delay and unlimited thrust.  Without persistent excitation (a hover:
f nearly constant) noise makes What drift in the directions f does not see
(W_g against W_1: g and 1 are both constant), without bound (Ioannou & Sun,
ch. 8.3).  Each modification below restores boundedness under bounded
disturbances; each has a parameter.

* **Smooth projection** (on by default; Lavretsky & Wise, *Robust and Adaptive
  Control*, 2013, ch. 11.4).  With the convex function
  ``p(W) = ((1 + eps) |W|^2 - W_max^2) / (eps W_max^2)``, the step Delta is
  replaced by ``Delta - p Gamma grad_p (grad_p^T Delta) / (grad_p^T Gamma grad_p)``
  where ``p > 0`` (the outer boundary layer, W_max / sqrt(1 + eps) < |W|) and the
  step points outwards.  It leaves the step untouched inside the layer and
  removes its outward part at |W| = W_max, so |What| <= W_max always (a radial
  clamp catches the finite step's overshoot); it keeps the Lyapunov
  derivative non-positive, since W* is inside the set.  W_max comes from the
  stated uncertainty: the ideal weights W*(m, d) (design.ideal_weights) are
  bounded over the stated mass range and largest disturbance
  (design.ideal_weight_norm_bound), and a relative tolerance is added.  Costs
  nothing in the thesis scenario (|What| < 1 there, W_max ~ 177).
* **Leakage** (option, off): sigma-modification ``-sigma Gamma (What - W0)`` or
  e-modification ``-sigma |s| Gamma (What - W0)`` (Ioannou & Sun ch. 8.4.1;
  Narendra & Annaswamy 1987), integrated implicitly so any sigma is stable.
  Bounds the drift without a set, at the price of a bias: it pulls What back
  towards W0 (the initial weights) also when What is right.
* **Dead-zone** on s = e^T P Bo (option, off): no adaptation while |s| is below
  what the sensor noise alone produces, ``n_sigma`` standard deviations of
  (P Bo)^T noise (Ioannou & Sun ch. 8.4.4), applied continuously
  (s - width sign(s)) so the law does not chatter at the edge.
* **Saturation awareness**: when u_b + u_a would lie beyond the vehicle's total
  thrust limits, or u_a beyond ``adaptive_thrust_limit``, the part of the step
  that would push u_a deeper into that limit (its component along Gamma f,
  the only direction that moves u_a at this f) is removed: the weights do not
  wind up on an output the actuator cannot give (the "freeze" of
  Lavretsky & Wise ch. 12; the observer's applied-thrust input is the hedge,
  see core/augmenter.py).
"""

from dataclasses import dataclass
import math
from operator import mul, sub
from typing import NamedTuple, Optional, Tuple

import numpy as np

from .design import Design, DesignError, ideal_weight_norm_bound
from .elementwise import any_, dot, isfinite, maximum, minimum, sign, sqrt, where

LEAKAGE_MODES = ('none', 'sigma', 'e')
OBSERVER_INPUTS = ('applied', 'commanded')
DEFAULT_MASS_RANGE_RATIO = (0.7, 2.0)
"""Default stated mass range, as multiples of the nominal mass."""


@dataclass(frozen=True)
class RobustConfig:
    """
    Robust modifications of the MRAC-OBA and the limits they act on (SI).

    Thrust limits are total vehicle thrust in N, positive up (ENU, as the plant's
    ``thrust_min``/``thrust_max``); the core converts them to NED.
    """

    projection: bool = True
    """Smooth projection of What onto |What| <= weight_bound."""
    mass_range: Optional[Tuple[float, float]] = None
    """Stated mass range (kg) for the bound; None: DEFAULT_MASS_RANGE_RATIO x m_nom."""
    max_disturbance: float = 60.0
    """Largest external force |d| (N) the bound must cover."""
    projection_tolerance: float = 0.25
    """Relative margin added to max |W*| over the stated box."""
    projection_epsilon: float = 0.1
    """Width of the projection's boundary layer (Lavretsky & Wise's epsilon)."""
    leakage: str = 'none'
    """'none', 'sigma' (sigma-modification) or 'e' (e-modification)."""
    leakage_gain: float = 0.0
    """sigma (1/s for 'sigma', per unit of |e^T P Bo| for 'e'), >= 0."""
    dead_zone_noise: Optional[Tuple[float, float]] = None
    """Sensor noise std (m, m/s) that sizes the dead-zone on e; None: no dead-zone."""
    dead_zone_sigmas: float = 3.0
    """Dead-zone half-width in standard deviations of the noise's e^T P Bo."""
    thrust_limits: Tuple[float, float] = (0.0, float('inf'))
    """Total thrust limits [min, max] (N, up) of the vehicle."""
    saturation_margin: float = 1.0
    """u_a never takes u_b + u_a more than this (N) beyond thrust_limits, nor more than
    SATURATION_MARGIN_SHARE of their range (a 30 g vehicle's 0.56 N range has a 0.011 N one)."""
    adaptive_thrust_limit: float = 100.0
    """|u_a| <= this (N)."""
    observer_input: str = 'applied'
    """'applied': observer fed u_a,applied + What^T f; 'commanded': the thesis's observer."""
    applied_share: float = 1.0
    """Share (0..1) of the applied-input term fed to the observer (1: all, 0: thesis)."""
    error_limit: Tuple[float, float] = (2.0, 10.0)
    """|e| beyond this (m, m/s) is a fault (see MracObaAugmenter)."""
    fault_checks: bool = True
    """Apply the bound checks of the fault rule (non-finite values always fault)."""

    def __post_init__(self) -> None:
        """Refuse inconsistent values with a reason (ValueError)."""
        if self.leakage not in LEAKAGE_MODES:
            raise ValueError(f'leakage must be one of {LEAKAGE_MODES}, got {self.leakage!r}')
        if self.observer_input not in OBSERVER_INPUTS:
            raise ValueError(f'observer_input must be one of {OBSERVER_INPUTS}, got '
                             f'{self.observer_input!r}')
        for name in ('max_disturbance', 'projection_tolerance', 'leakage_gain',
                     'dead_zone_sigmas', 'saturation_margin'):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0.0):
                raise ValueError(f'{name} must be finite and >= 0, got {value!r}')
        if not (np.isfinite(self.projection_epsilon) and 0.0 < self.projection_epsilon):
            raise ValueError(f'projection_epsilon must be > 0, got {self.projection_epsilon!r}')
        if not self.adaptive_thrust_limit > 0.0:
            raise ValueError('adaptive_thrust_limit must be > 0, got '
                             f'{self.adaptive_thrust_limit!r}')
        lo, hi = (float(v) for v in self.thrust_limits)
        if np.isnan(lo) or np.isnan(hi) or not lo <= hi:
            raise ValueError(f'thrust_limits must be [min, max] with min <= max, got '
                             f'{self.thrust_limits!r}')
        for name in ('dead_zone_noise', 'error_limit'):
            value = getattr(self, name)
            if value is not None and (len(value) != 2 or not all(
                    np.isfinite(v) and v >= 0.0 for v in value)):
                raise ValueError(f'{name} must be two finite values >= 0, got {value!r}')

    @classmethod
    def thesis(cls) -> 'RobustConfig':
        """Return the thesis's law as printed: no projection, no limits, the commanded observer."""
        return cls(projection=False, thrust_limits=(-float('inf'), float('inf')),
                   adaptive_thrust_limit=float('inf'), observer_input='commanded',
                   fault_checks=False)

    def mass_range_for(self, design: Design) -> Tuple[float, float]:
        """Return the stated mass range (kg) for a design."""
        if self.mass_range is not None:
            return (float(self.mass_range[0]), float(self.mass_range[1]))
        lo, hi = DEFAULT_MASS_RANGE_RATIO
        return (lo * design.nominal_mass, hi * design.nominal_mass)

    def weight_bound(self, design: Design) -> float:
        """W_max = (1 + tolerance) max |W*| over the stated box (inf without projection)."""
        if not self.projection:
            return float('inf')
        try:
            w_star = ideal_weight_norm_bound(design, self.mass_range_for(design),
                                             self.max_disturbance)
        except DesignError as exc:
            raise ValueError(str(exc)) from exc
        return (1.0 + self.projection_tolerance) * w_star

    def dead_zone_width(self, design: Design) -> float:
        """Half-width of the dead-zone on s = e^T P Bo (0 when off)."""
        if self.dead_zone_noise is None:
            return 0.0
        pbo = (design.P @ design.Bo).ravel()
        return float(self.dead_zone_sigmas * np.hypot(pbo[0] * self.dead_zone_noise[0],
                                                      pbo[1] * self.dead_zone_noise[1]))


class LawParameters(NamedTuple):
    """What ``law_step`` needs besides the sample: floats, or arrays over runs."""

    gamma: tuple
    """Diagonal of Gamma, five components."""
    pbo: tuple
    """P Bo, two components."""
    pbo_g_e: object
    """(P Bo)^T G_e: the per-sample loop gain per unit of f^T Gamma f dt."""
    target: tuple
    """W0, the weights leakage pulls towards (five components)."""
    dead_zone: object = 0.0
    """Half-width of the dead-zone on s = e^T P Bo (0: none)."""
    leakage_sigma: object = 0.0
    """sigma of the sigma-modification (0: off)."""
    leakage_e: object = 0.0
    """sigma of the e-modification, per unit of |e^T P Bo| (0: off)."""
    weight_bound: object = math.inf
    """W_max of the projection (inf: no projection)."""
    projection_epsilon: object = 0.1
    plain: bool = False
    """No dead-zone and no leakage in any run: ``law_step`` skips their checks (False:
    checked, whatever the values)."""
    projected: bool = False
    """A finite ``weight_bound`` in every run: ``law_step`` projects without checking (False:
    checked)."""


def law_step(p: LawParameters, weights: tuple, f: tuple, error: tuple, dt: float, push=0.0,
             norm2=None) -> tuple:
    """
    One step of What from sample k-1 to k (module docstring), floats or arrays per run.

    ``weights`` and ``f`` are five components, ``error`` two; ``push`` the sign
    of a u_a change that drives a saturated output deeper (0: none); ``norm2``
    |What|^2 if the caller has it.  Every robust modification is applied here,
    in the order of the module docstring.  Returns (new weights, kappa, |new|^2).
    """
    # The five components written out (floats or arrays alike): no tuple building
    # per operation; the operations and their order are those of dot().
    w0, w1, w2, w3, w4 = weights
    f0, f1, f2, f3, f4 = f
    g0, g1, g2, g3, g4 = p.gamma
    gf0, gf1, gf2, gf3, gf4 = gf = (g0 * f0, g1 * f1, g2 * f2, g3 * f3, g4 * f4)
    fgf = f0 * gf0 + f1 * gf1 + f2 * gf2 + f3 * gf3 + f4 * gf4
    kappa = dt * fgf * p.pbo_g_e
    pbo = p.pbo
    s_raw = error[0] * pbo[0] + error[1] * pbo[1]
    s = s_raw
    plain = p.plain
    if not plain and any_(p.dead_zone > 0.0):
        s = sign(s) * maximum(abs(s) - p.dead_zone, 0.0)
    scale = dt / (1.0 + kappa)
    step = scale * s
    new = (w0 + step * gf0, w1 + step * gf1, w2 + step * gf2, w3 + step * gf3,
           w4 + step * gf4)
    if not plain and (any_(p.leakage_sigma > 0.0) or any_(p.leakage_e > 0.0)):
        sigma = p.leakage_sigma + p.leakage_e * abs(s_raw)
        new = tuple((n + c * t) / (1.0 + c) for n, t, c in
                    zip(new, p.target, (scale * sigma * g for g in p.gamma)))
    hedge = (push != 0.0) & (fgf > 0.0)
    if hedge is not False and any_(hedge):
        # No step that drives a saturated output deeper: remove its part along Gamma f.
        change = dot(f, tuple(map(sub, new, weights)))
        hedge = hedge & (-change * push > 0.0)
        if any_(hedge):
            ratio = change / where(hedge, fgf, 1.0)
            new = tuple(where(hedge, n - g * ratio, n) for n, g in zip(new, gf))
    w_max = p.weight_bound
    if not p.projected and not any_(isfinite(w_max)):
        return new, kappa, None
    # Smooth projection of the step (Lavretsky & Wise), then a radial clamp.
    n0, n1, n2, n3, n4 = new
    step = (n0 - w0, n1 - w1, n2 - w2, n3 - w3, n4 - w4)
    if norm2 is None:
        norm2 = w0 * w0 + w1 * w1 + w2 * w2 + w3 * w3 + w4 * w4
    eps = p.projection_epsilon
    w_max2 = w_max * w_max
    proj = ((1.0 + eps) * norm2 - w_max2) / (eps * w_max2)
    outer = proj > 0.0
    if outer is not False and any_(outer):
        outward = dot(weights, step)
        outer = outer & (outward > 0.0)
        if any_(outer):
            g_grad = tuple(map(mul, p.gamma, weights))
            share = minimum(proj, 1.0)
            ratio = outward / where(outer, dot(weights, g_grad), 1.0)
            step = tuple(where(outer, d - (share * g) * ratio, d) for d, g in zip(step, g_grad))
    d0, d1, d2, d3, d4 = step
    new = n0, n1, n2, n3, n4 = (w0 + d0, w1 + d1, w2 + d2, w3 + d3, w4 + d4)
    new_norm2 = n0 * n0 + n1 * n1 + n2 * n2 + n3 * n3 + n4 * n4
    norm = sqrt(new_norm2)
    clamp = norm > w_max
    if clamp is not False and any_(clamp):
        ratio = w_max / where(clamp, norm, 1.0)
        new = tuple(where(clamp, n * ratio, n) for n in new)
        new_norm2 = where(clamp, dot(new, new), new_norm2)
    return new, kappa, new_norm2


class NormalisedGradientLaw:
    """
    The package's update law: semi-implicit, normalised gradient with the robust terms.

    ``update`` returns the new weights and kappa (``law_step`` on one run).  ``push``
    is the sign of a change of u_a (NED) that would drive a saturated output
    deeper (0: not saturated).
    """

    def __init__(self, robust: RobustConfig = RobustConfig()) -> None:
        """Law with the modifications of ``robust`` (bounds computed in ``configure``)."""
        self.robust = robust
        self.weight_bound = float('inf')
        self.dead_zone = 0.0

    def configure(self, design: Design) -> None:
        """Compute the design-dependent bounds (projection radius, dead-zone width)."""
        self.weight_bound = self.robust.weight_bound(design)
        self.dead_zone = self.robust.dead_zone_width(design)

    def parameters(self, gamma, pbo, g_e, target) -> LawParameters:
        """``LawParameters`` of this law for Gamma, P Bo, G_e and W0 (arrays of one run)."""
        rb = self.robust
        pbo = np.asarray(pbo, dtype=float).ravel()
        gain = float(rb.leakage_gain)
        sigma = gain if rb.leakage == 'sigma' else 0.0
        sigma_e = gain if rb.leakage == 'e' else 0.0
        dead_zone = float(self.dead_zone)
        return LawParameters(tuple(float(g) for g in gamma), (float(pbo[0]), float(pbo[1])),
                             float(pbo @ np.asarray(g_e, dtype=float).ravel()),
                             tuple(float(t) for t in target), dead_zone, sigma, sigma_e,
                             float(self.weight_bound), float(rb.projection_epsilon),
                             plain=not (dead_zone > 0.0 or sigma > 0.0 or sigma_e > 0.0),
                             projected=math.isfinite(self.weight_bound))

    def update(self, weights: np.ndarray, f: np.ndarray, error: np.ndarray, dt: float,
               gamma: np.ndarray, pbo: np.ndarray, g_e: np.ndarray, target: np.ndarray,
               push: int = 0) -> Tuple[np.ndarray, float]:
        """One step of What from sample k-1 to k (see the module docstring)."""
        new, kappa, _ = law_step(self.parameters(gamma, pbo, g_e, target),
                                 tuple(np.asarray(weights, dtype=float).tolist()),
                                 tuple(np.asarray(f, dtype=float).tolist()),
                                 tuple(np.asarray(error, dtype=float).tolist()), float(dt),
                                 float(push))
        return np.array(new, dtype=float), float(kappa)
