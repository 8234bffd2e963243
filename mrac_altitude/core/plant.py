"""
Vertical multirotor plant (thesis eqs. 3.1-3.2), NED.

    z' = w,   w' = g + (u1 + d) / m

with z positive down, u1 the NED thrust force (hover: u1 = -m g) and d the
NED disturbance force (N).  Mass and disturbance may vary in time; the input
u1 is held over a step (zero-order hold) while m(t) and d(t) are evaluated
inside the classic fixed-step RK4 substeps.
"""

from typing import Callable

import numpy as np

from .design import GRAVITY

Profile = Callable[[float], float]

DEFAULT_THRUST_LIMITS = (0.0, 1000.0)
"""Total thrust limits [min, max] (N, up) of the simulator and the plant node by default."""


def step_plant(x_ned: np.ndarray, t: float, dt: float, thrust_ned: float,
               mass: Profile, disturbance_ned: Profile, substeps: int = 4) -> np.ndarray:
    """
    Integrate the plant from t to t + dt with held thrust; RK4 with substeps.

    ``mass(t)`` (kg) and ``disturbance_ned(t)`` (N, NED) are evaluated at the RK4
    stage times.  Returns the NED state at t + dt.
    """
    if substeps < 1:
        raise ValueError(f'substeps must be >= 1, got {substeps}')
    h = dt / substeps
    z, w = float(x_ned[0]), float(x_ned[1])

    def accel(ts: float) -> float:
        return GRAVITY + (thrust_ned + disturbance_ned(ts)) / mass(ts)

    for i in range(substeps):
        ts = t + i * h
        a1 = accel(ts)
        a_mid = accel(ts + 0.5 * h)
        a4 = accel(ts + h)
        # RK4 on z' = w, w' = a(t): the acceleration does not depend on the state.
        k1z, k1w = w, a1
        k2z, k2w = w + 0.5 * h * k1w, a_mid
        k3z, k3w = w + 0.5 * h * k2w, a_mid
        k4z, k4w = w + h * k3w, a4
        z += (h / 6.0) * (k1z + 2.0 * k2z + 2.0 * k3z + k4z)
        w += (h / 6.0) * (k1w + 2.0 * k2w + 2.0 * k3w + k4w)
    return np.array([z, w])


def clip_thrust_ned(thrust_ned: float, thrust_min_up: float, thrust_max_up: float) -> float:
    """Clip a NED thrust force to the upward-thrust limits [min, max] (N, ENU up)."""
    return float(np.clip(thrust_ned, -thrust_max_up, -thrust_min_up))


class VerticalPlant:
    """The plant with its time-varying mass and disturbance, stepped per sample (NED)."""

    def __init__(self, mass: Profile, disturbance_ned: Profile, x0_ned=(0.0, 0.0),
                 t0: float = 0.0, substeps: int = 4,
                 thrust_min_up: float = 0.0, thrust_max_up: float = float('inf')) -> None:
        """Plant starting at x0 (NED) at time t0 (s); thrust limits are upward N."""
        if substeps < 1:
            raise ValueError(f'substeps must be >= 1, got {substeps}')
        if not thrust_min_up <= thrust_max_up:
            raise ValueError('thrust_min_up must not exceed thrust_max_up')
        self.mass = mass
        self.disturbance_ned = disturbance_ned
        self.x = np.asarray(x0_ned, dtype=float).copy()
        self.t = float(t0)
        self.substeps = int(substeps)
        self.thrust_min_up = float(thrust_min_up)
        self.thrust_max_up = float(thrust_max_up)

    def applied_thrust(self, thrust_baseline_ned: float, thrust_adaptive_ned: float) -> float:
        """Total NED thrust u1 = u_b + u_a after the thrust limits."""
        return clip_thrust_ned(thrust_baseline_ned + thrust_adaptive_ned,
                               self.thrust_min_up, self.thrust_max_up)

    def step(self, thrust_ned: float, dt: float) -> np.ndarray:
        """Hold thrust (N, NED, already limited) for dt (s); return the new state."""
        self.x = step_plant(self.x, self.t, dt, thrust_ned, self.mass,
                            self.disturbance_ned, self.substeps)
        self.t += dt
        return self.x


class SensorNoise:
    """Additive white Gaussian measurement noise on [z, w] (NED), seeded."""

    def __init__(self, altitude_std: float = 0.0, vertical_speed_std: float = 0.0,
                 seed: int = 0) -> None:
        """Noise standard deviations in m and m/s; a fixed seed makes runs repeatable."""
        if altitude_std < 0.0 or vertical_speed_std < 0.0:
            raise ValueError('noise standard deviations must be >= 0')
        self.std = np.array([altitude_std, vertical_speed_std], dtype=float)
        self.rng = np.random.default_rng(seed)

    def measure(self, x_ned: np.ndarray) -> np.ndarray:
        """Measured state y = x + noise (NED); exact when both deviations are 0."""
        if not np.any(self.std):
            return np.asarray(x_ned, dtype=float).copy()
        return np.asarray(x_ned, dtype=float) + self.std * self.rng.standard_normal(2)
