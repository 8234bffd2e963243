"""
PX4-style cascade altitude baseline (``baseline: cascade``), NED at the interface.

The loop of PX4's multicopter position controller (PositionControl.cpp,
v1.14), vertical axis only, in ENU inside (altitude h and speed v up)::

    v_sp   = clip(Kp_z (h_sp - h), -v_max_down, v_max_up)        altitude P
    e_v    = v_sp - v
    a_sp   = Kp_v e_v + I - Kd dv/dt                              vertical-speed PID
    T      = m_nom (g + a_sp)        hover-thrust feedforward m_nom g (MPC_THR_HOVER)
    u_b    = clip(T, thrust_min, thrust_max)

with I advanced after the output as I += Ki e_v dt, as PX4 does (not on the first
sample, which no interval precedes).  Anti-windup
as in PX4: no integration while the thrust is at a limit and the error would
push it further, and |I| <= g.  The derivative acts on the measured speed
(its difference over the sample).

Default gains are PX4's defaults: MPC_Z_P = 1.0, MPC_Z_VEL_P_ACC = 4.0,
MPC_Z_VEL_I_ACC = 2.0, MPC_Z_VEL_D_ACC = 0.0, MPC_Z_VEL_MAX_UP = 3.0 m/s,
MPC_Z_VEL_MAX_DN = 1.5 m/s.  The augmenter did not design this baseline (as in
the thesis's FlyART run, section 4.2): its reference model stays the thesis's.

``cascade_step`` takes floats or numpy arrays alike (the batch simulator runs
it for many runs at once); ``CascadeController`` is the per-run object with
the interface of ``BaselineController``.
"""

from dataclasses import dataclass
from typing import Optional, Tuple

import numpy as np

from .design import Design, GRAVITY
from .options import option

MAX_GAIN = 1.0e4
"""Largest cascade gain accepted (1/s, 1/s^2 or -)."""


@dataclass(frozen=True)
class CascadeGains:
    """Gains and limits of the cascade baseline (scenario key ``cascade``)."""

    altitude_p: float = option(1.0, '1/s', 'altitude P gain (MPC_Z_P)', minimum=0.0,
                               maximum=MAX_GAIN)
    speed_p: float = option(4.0, '1/s', 'vertical-speed P gain (MPC_Z_VEL_P_ACC)',
                            minimum=0.0, maximum=MAX_GAIN)
    speed_i: float = option(2.0, '1/s^2', 'vertical-speed I gain (MPC_Z_VEL_I_ACC)',
                            minimum=0.0, maximum=MAX_GAIN)
    speed_d: float = option(0.0, '-', 'vertical-speed D gain (MPC_Z_VEL_D_ACC)',
                            minimum=0.0, maximum=MAX_GAIN)
    speed_max_up: float = option(3.0, 'm/s', 'climb speed limit (MPC_Z_VEL_MAX_UP)',
                                 minimum=0.0, exclusive_minimum=True, maximum=100.0)
    speed_max_down: float = option(1.5, 'm/s', 'descent speed limit (MPC_Z_VEL_MAX_DN)',
                                   minimum=0.0, exclusive_minimum=True, maximum=100.0)
    integral_limit: float = option(GRAVITY, 'm/s^2', 'bound of |I| (PX4: g)', minimum=0.0,
                                   maximum=1000.0)


def cascade_step(integral, last_speed, altitude, speed, altitude_sp, dt: float,
                 gains: CascadeGains, hover_mass: float, thrust_min_up, thrust_max_up,
                 first) -> Tuple:
    """
    One sample of the cascade in ENU: returns (thrust_up, new_integral).

    ``integral`` is I (m/s^2), ``last_speed`` the previous sample's speed (m/s,
    unused where ``first`` is true).  No interval precedes the first sample, so
    there dt is ignored, as the thesis baseline ignores it: no derivative and no
    integration (a node knows no sample time before its second sample).  dt = 0
    (a gap the caller does not integrate) gives no derivative and no integration.
    """
    step = np.where(first, 0.0, dt)
    speed_sp = np.clip(gains.altitude_p * (altitude_sp - altitude),
                       -gains.speed_max_down, gains.speed_max_up)
    error = speed_sp - speed
    moving = step > 0.0
    speed_rate = np.where(moving, (speed - last_speed) / np.where(moving, step, 1.0), 0.0)
    accel_sp = gains.speed_p * error + integral - gains.speed_d * speed_rate
    raw = hover_mass * (GRAVITY + accel_sp)
    thrust = np.clip(raw, thrust_min_up, thrust_max_up)
    windup = ((raw <= thrust_min_up) & (error <= 0.0)) | ((raw >= thrust_max_up) & (error >= 0.0))
    new_integral = np.clip(integral + np.where(windup, 0.0, gains.speed_i * error * step),
                           -gains.integral_limit, gains.integral_limit)
    return thrust, new_integral


class CascadeController:
    """The cascade baseline with BaselineController's interface (NED in and out)."""

    def __init__(self, design: Design, gains: Optional[CascadeGains] = None,
                 thrust_min_up: Optional[float] = None,
                 thrust_max_up: Optional[float] = None) -> None:
        """Cascade for a design's nominal mass; limits are upward thrust (N) or None."""
        self.design = design
        self.gains = gains or CascadeGains()
        self.thrust_min_up = -np.inf if thrust_min_up is None else float(thrust_min_up)
        self.thrust_max_up = np.inf if thrust_max_up is None else float(thrust_max_up)
        self.integral = 0.0
        self.last_speed = 0.0
        self.initialised = False

    @property
    def state(self) -> Tuple[float, float, bool]:
        """(integral I in m/s^2, last speed in m/s up, initialised): what a rebuild keeps."""
        return (self.integral, self.last_speed, self.initialised)

    @state.setter
    def state(self, value: Tuple[float, float, bool]) -> None:
        self.integral, self.last_speed, self.initialised = (float(value[0]), float(value[1]),
                                                            bool(value[2]))

    def reset(self, x_ned: np.ndarray) -> None:
        """Restart: zero integral (hover feedforward only) and no derivative history."""
        self.integral = 0.0
        self.last_speed = -float(x_ned[1])
        self.initialised = False

    def step(self, x_ned: np.ndarray, setpoint_z_ned: float, dt: float) -> float:
        """Return u_b (N, NED) for measured x = [z, w] and the setpoint; dt (s) since last."""
        speed = -float(x_ned[1])
        thrust, integral = cascade_step(
            self.integral, self.last_speed, -float(x_ned[0]), speed, -float(setpoint_z_ned),
            dt, self.gains, self.design.nominal_mass, self.thrust_min_up, self.thrust_max_up,
            not self.initialised)
        self.integral = float(integral)
        self.last_speed = speed
        self.initialised = True
        return -float(thrust)
