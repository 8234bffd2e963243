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
from typing import Optional

import numpy as np

from .design import Design, GRAVITY


@dataclass
class BaselineState:
    """Integral state r (m s) of the baseline controller."""

    integral: float
    initialised: bool = False


class BaselineController:
    """Discrete-time integral state-feedback controller (NED)."""

    def __init__(self, design: Design, thrust_min_up: Optional[float] = None,
                 thrust_max_up: Optional[float] = None) -> None:
        """Build the controller for a design; limits are upward thrust (N) or None."""
        self.design = design
        self.thrust_min_up = thrust_min_up
        self.thrust_max_up = thrust_max_up
        self.state = BaselineState(integral=0.0)

    @property
    def gains(self) -> np.ndarray:
        """Kt = [k_z, k_w, k_r]."""
        return self.design.Kt

    def reset(self, x_ned: np.ndarray) -> None:
        """Set the integrator so that u_b equals the nominal hover trim at x."""
        kz, kw, kr = self.design.Kt
        hover_ned = -self.design.nominal_mass * GRAVITY
        # -kz z - kw w - kr r = hover  ->  r = (-hover - kz z - kw w) / kr
        self.state = BaselineState(
            integral=float((-hover_ned - kz * x_ned[0] - kw * x_ned[1]) / kr),
            initialised=True)

    def _limits_ned(self) -> tuple:
        lo = -np.inf if self.thrust_max_up is None else -self.thrust_max_up
        hi = np.inf if self.thrust_min_up is None else -self.thrust_min_up
        return lo, hi

    def output(self, x_ned: np.ndarray) -> float:
        """u_b (N, NED) for state x with the current integral, limits applied."""
        if not self.state.initialised:
            raise RuntimeError('BaselineController.output before reset/step')
        raw = float(-self.design.Kt @ np.array([x_ned[0], x_ned[1], self.state.integral]))
        lo, hi = self._limits_ned()
        return float(np.clip(raw, lo, hi))

    def step(self, x_ned: np.ndarray, setpoint_z_ned: float, dt: float) -> float:
        """
        Advance the integral over dt (s) since the previous sample; return u_b (N, NED).

        On the first call the integrator is initialised to hover trim and dt is ignored.
        """
        if not self.state.initialised:
            self.reset(x_ned)
            return self.output(x_ned)
        error = float(x_ned[0] - setpoint_z_ned)
        candidate = self.state.integral + dt * error
        kz, kw, kr = self.design.Kt
        raw = -(kz * x_ned[0] + kw * x_ned[1] + kr * candidate)
        lo, hi = self._limits_ned()
        # Clamping anti-windup: when the new output would pass a limit, integrate
        # only up to the value that puts u_b on that limit, and never deeper.
        for limit, beyond in ((lo, raw < lo), (hi, raw > hi)):
            if beyond:
                at_limit = (-limit - kz * x_ned[0] - kw * x_ned[1]) / kr
                old = self.state.integral
                candidate = float(np.clip(at_limit, min(old, candidate), max(old, candidate)))
        self.state.integral = float(candidate)
        return self.output(x_ned)
