"""
Vertical multirotor plant (thesis eqs. 3.1-3.2), NED.

    z' = w,   w' = g + (u1 + d) / m

with z positive down, u1 the NED thrust force (hover: u1 = -m g) and d the
NED disturbance force (N).  Mass and disturbance may vary in time; the input
u1 is held over a step (zero-order hold) while m(t) and d(t) are evaluated
inside the classic fixed-step RK4 substeps.
"""

from typing import Callable, Optional

import numpy as np

from .design import GRAVITY
from .elementwise import clip
from .frames import force_up_to_ned

Profile = Callable[[float], float]

DEFAULT_THRUST_LIMITS = (0.0, 1000.0)
"""Total thrust limits [min, max] (N, up) of the simulator and the plant node by default."""


def constant_over(profile: Profile, t_first: float, t_last: float) -> Optional[float]:
    """
    Return a profile's value if it holds still from t_first to t_last (s), else None.

    For profiles with a ``constant_over`` method (``core.scenario.Profile``,
    ``NedForce``); any other callable is evaluated at every stage time.
    """
    method = getattr(profile, 'constant_over', None)
    return None if method is None else method(t_first, t_last)


class NedForce:
    """An upward (ENU) force profile seen in NED: ``-profile(t)``."""

    def __init__(self, profile_up: Profile) -> None:
        """Wrap a profile of the force up (N)."""
        self.profile_up = profile_up

    def __call__(self, t):
        """Return the NED force (N) at t (s)."""
        return force_up_to_ned(self.profile_up(t))

    def constant_over(self, t_first: float, t_last: float) -> Optional[float]:
        """Return the NED force if it holds still over the interval, else None."""
        value = constant_over(self.profile_up, t_first, t_last)
        return None if value is None else force_up_to_ned(value)


def linear_acceleration(thrust_ned, mass, disturbance_ned):
    """Return the point mass's w' (m/s^2, NED) for thrust, mass and disturbance (any shape)."""
    return GRAVITY + (thrust_ned + disturbance_ned) / mass


def linear_substeps(z, w, h: float, stage_accelerations):
    """
    RK4 substeps of z' = w, w' = a(t) (NED); floats or arrays per run.

    ``stage_accelerations`` gives, per substep of length h (s), the acceleration
    at its start, middle and end (the acceleration does not depend on the state).
    Returns the new (z, w).
    """
    for a1, a_mid, a4 in stage_accelerations:
        k2z = w + 0.5 * h * a1
        k3z = k2z if a_mid is a1 else w + 0.5 * h * a_mid
        k4z = w + h * a_mid
        z = z + (h / 6.0) * (w + 2.0 * k2z + 2.0 * k3z + k4z)
        w = w + (h / 6.0) * (a1 + 2.0 * a_mid + 2.0 * a_mid + a4)
    return z, w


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
    thrust_ned = float(thrust_ned)
    # Profiles that hold still over the interval give one acceleration for every stage.
    t_end = (t + (substeps - 1) * h) + h
    m_c = constant_over(mass, t, t_end)
    d_c = constant_over(disturbance_ned, t, t_end)
    if m_c is not None and d_c is not None:
        a = linear_acceleration(thrust_ned, m_c, d_c)
        stages = [(a, a, a)] * substeps
    else:
        # A profile that holds still gives its value at every stage time: not evaluated.
        def accel(ts: float) -> float:
            return linear_acceleration(thrust_ned, mass(ts) if m_c is None else m_c,
                                       disturbance_ned(ts) if d_c is None else d_c)

        stages = []
        for i in range(substeps):
            ts = t + i * h
            stages.append((accel(ts), accel(ts + 0.5 * h), accel(ts + h)))
    z, w = linear_substeps(float(x_ned[0]), float(x_ned[1]), h, stages)
    return np.array((z, w))


def clip_thrust_ned(thrust_ned: float, thrust_min_up: float, thrust_max_up: float) -> float:
    """Clip a NED thrust force to the upward-thrust limits [min, max] (N, ENU up)."""
    return float(clip(thrust_ned, -thrust_max_up, -thrust_min_up))


class VerticalPlant:
    """The plant with its time-varying mass and disturbance, stepped per sample (NED)."""

    delivered_thrust_up = None
    """No rotors: the thrust applied is the command within the limits (``models.plant_step``)."""
    sensed = None
    """No sensors of its own: measured is the true state (``models.measure``)."""
    accelerometer_ned = None
    """No IMU of its own (``models.SensorChain``)."""

    def __init__(self, mass: Profile, disturbance_ned: Profile, x0_ned=(0.0, 0.0),
                 t0: float = 0.0, substeps: int = 4,
                 thrust_min_up: float = 0.0, thrust_max_up: float = float('inf'),
                 effectiveness: Optional[Profile] = None) -> None:
        """
        Plant starting at x0 (NED) at time t0 (s); thrust limits are upward N.

        ``effectiveness(t)`` (default 1) scales the force the thrust makes (battery sag,
        a thrust curve's error), held over each interval from its start.
        """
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
        self.effectiveness = effectiveness

    def applied_thrust(self, thrust_baseline_ned: float, thrust_adaptive_ned: float) -> float:
        """Total NED thrust u1 = u_b + u_a after the thrust limits."""
        return clip_thrust_ned(thrust_baseline_ned + thrust_adaptive_ned,
                               self.thrust_min_up, self.thrust_max_up)

    def step(self, thrust_ned: float, dt: float) -> np.ndarray:
        """Hold thrust (N, NED, already limited) for dt (s); return the new state."""
        if self.effectiveness is not None:
            thrust_ned = float(thrust_ned) * float(self.effectiveness(self.t))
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
        std = self.std
        if std[0] == 0.0 and std[1] == 0.0:
            return np.asarray(x_ned, dtype=float).copy()
        return np.asarray(x_ned, dtype=float) + self.std * self.rng.standard_normal(2)
