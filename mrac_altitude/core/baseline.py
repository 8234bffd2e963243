"""
Baseline altitude controller: integral state feedback (thesis 4.2-4.8), NED.

    u_b = -Kt [z, w, r],   r' = z - z_ref

The integral state r is advanced with forward Euler over the sample time.  With
thrust limits set, clamping anti-windup stops integrating while u_b is saturated
and the error would drive it further into saturation.  The integrator starts at
the hover trim of the nominal mass (u_b = -m_nom g at rest at the setpoint), so
the loop starts without a drop.
"""

from dataclasses import dataclass
import math
from typing import Optional

import numpy as np

from .design import Design, GRAVITY
from .elementwise import any_, clip, maximum, minimum, where


@dataclass
class BaselineState:
    """Integral state r (m s) of the baseline controller."""

    integral: float
    initialised: bool = False


def thesis_baseline_step(integral, z, w, setpoint_z, dt: float, gains, hover_thrust_up,
                         lo_ned, hi_ned, first: bool):
    """
    One sample of the thesis baseline (NED); floats or arrays.  Returns (u_b, integral).

    ``gains`` is Kt = (k_z, k_w, k_r); ``lo_ned``/``hi_ned`` the NED thrust limits
    (-inf/inf: unclamped).  On the first sample the integral starts at the hover
    trim (u_b = -m_nom g at rest at the setpoint; dt ignored); afterwards it is
    advanced by forward Euler with clamping anti-windup: when the new output
    would pass a limit, it integrates only up to the value that puts u_b on
    that limit, and never deeper.
    """
    kz, kw, kr = gains
    if first:
        # -kz z - kw w - kr r = -m_nom g  ->  r = (m_nom g - kz z - kw w) / kr
        integral = (hover_thrust_up - kz * z - kw * w) / kr
    else:
        candidate = integral + dt * (z - setpoint_z)
        raw = -(kz * z + kw * w + kr * candidate)
        for limit, beyond in ((lo_ned, raw < lo_ned), (hi_ned, raw > hi_ned)):
            if beyond is not False and any_(beyond):
                at_limit = (-limit - kz * z - kw * w) / kr
                clipped = clip(at_limit, minimum(integral, candidate),
                               maximum(integral, candidate))
                candidate = where(beyond, clipped, candidate)
        integral = candidate
    return clip(-(kz * z + kw * w + kr * integral), lo_ned, hi_ned), integral


class BaselineController:
    """Discrete-time integral state-feedback controller (NED): ``thesis_baseline_step``."""

    def __init__(self, design: Design, thrust_min_up: Optional[float] = None,
                 thrust_max_up: Optional[float] = None) -> None:
        """Build the controller for a design; limits are upward thrust (N) or None."""
        self.design = design
        self.thrust_min_up = thrust_min_up
        self.thrust_max_up = thrust_max_up
        self.state = BaselineState(integral=0.0)
        self._cache: Optional[tuple] = None
        self._limits: Optional[tuple] = None        # (limits given, NED limits)
        self._kept: Optional[tuple] = None          # (design, limits, gains, hover, NED limits)

    @property
    def gains(self) -> np.ndarray:
        """Kt = [k_z, k_w, k_r]."""
        return self.design.Kt

    def _gains(self) -> tuple:
        cached = self._cache
        if cached is None or cached[0] is not self.design:
            design = self.design
            cached = (design, tuple(float(k) for k in design.Kt),
                      float(design.nominal_mass * GRAVITY))
            self._cache = cached
        return cached[1]

    def _hover_up(self) -> float:
        self._gains()
        return self._cache[2]

    def reset(self, x_ned: np.ndarray) -> None:
        """Set the integrator so that u_b equals the nominal hover trim at x."""
        lo, hi = self._limits_ned()
        _, integral = thesis_baseline_step(0.0, float(x_ned[0]), float(x_ned[1]), 0.0, 0.0,
                                           self._gains(), self._hover_up(), lo, hi, True)
        self.state = BaselineState(integral=float(integral), initialised=True)

    def _limits_ned(self) -> tuple:
        given = (self.thrust_min_up, self.thrust_max_up)
        cached = self._limits
        if cached is None or cached[0] != given:
            lo = -math.inf if self.thrust_max_up is None else -float(self.thrust_max_up)
            hi = math.inf if self.thrust_min_up is None else -float(self.thrust_min_up)
            cached = self._limits = (given, (lo, hi))
        return cached[1]

    def output(self, x_ned: np.ndarray) -> float:
        """u_b (N, NED) for state x with the current integral, limits applied."""
        if not self.state.initialised:
            raise RuntimeError('BaselineController.output before reset/step')
        kz, kw, kr = self._gains()
        lo, hi = self._limits_ned()
        return float(clip(-(kz * float(x_ned[0]) + kw * float(x_ned[1])
                            + kr * self.state.integral), lo, hi))

    def step(self, x_ned: np.ndarray, setpoint_z_ned: float, dt: float) -> float:
        """
        Advance the integral over dt (s) since the previous sample; return u_b (N, NED).

        On the first call the integrator is initialised to hover trim and dt is ignored.
        """
        # What _gains and _limits_ned give, kept while the design and the limits stay.
        kept = self._kept
        if (kept is None or kept[0] is not self.design or kept[1] is not self.thrust_min_up
                or kept[2] is not self.thrust_max_up):
            gains = self._gains()
            kept = self._kept = (self.design, self.thrust_min_up, self.thrust_max_up, gains,
                                 self._cache[2]) + self._limits_ned()
        state = self.state
        if type(x_ned) is np.ndarray and x_ned.shape == (2,):
            z, w = x_ned.tolist()
        else:
            z, w = float(x_ned[0]), float(x_ned[1])
        u_b, integral = thesis_baseline_step(
            state.integral, z, w, float(setpoint_z_ned), float(dt), kept[3], kept[4], kept[5],
            kept[6], not state.initialised)
        state.integral = float(integral)
        state.initialised = True
        return float(u_b)
