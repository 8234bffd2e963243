"""
Vertical multirotor plant (thesis eqs. 3.1-3.2), NED.

    z' = w,   w' = g + (u1 + d) / m

with z positive down, u1 the NED thrust force (hover: u1 = -m g) and d the
NED disturbance force (N).  Mass and disturbance may vary in time; the input
u1 is held over a step (zero-order hold) while m(t) and d(t) are evaluated
inside the classic fixed-step RK4 substeps.
"""

import math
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


class HeldProfile:
    """
    ``constant_over`` of one profile, remembering the breakpoint segment it last looked up.

    For profiles with a ``constant_interval`` method (``core.scenario.Profile``,
    ``NedForce``): while an interval lies within the segment last found, the
    answer is that segment's, without a search (the answer ``constant_over``
    gives).  Any other profile is asked ``constant_over`` every time.
    """

    __slots__ = ('profile', '_interval', '_value', '_lo', '_hi')

    def __init__(self, profile: Profile) -> None:
        """Hold the segments of ``profile``."""
        self.profile = profile
        self._interval = getattr(profile, 'constant_interval', None)
        self._value: Optional[float] = None
        self._lo, self._hi = math.inf, -math.inf     # no segment yet

    def over(self, t_first: float, t_last: float) -> Optional[float]:
        """Return the profile's value if it holds still from t_first to t_last (s), else None."""
        if self._lo <= t_first and t_last < self._hi:
            return self._value
        if self._interval is None:
            return constant_over(self.profile, t_first, t_last)
        found = self._interval(t_first)
        if found is None:
            return constant_over(self.profile, t_first, t_last)
        self._value, self._lo, self._hi = found
        return self._value if t_last < self._hi else None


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

    def constant_interval(self, t: float) -> Optional[tuple]:
        """``Profile.constant_interval`` of the force in NED (None: the profile has none)."""
        method = getattr(self.profile_up, 'constant_interval', None)
        found = None if method is None else method(t)
        if found is None:
            return None
        value, lo, hi = found
        return (None if value is None else force_up_to_ned(value)), lo, hi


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
    half, sixth = 0.5 * h, h / 6.0
    last = None
    for stage in stage_accelerations:
        if stage is not last:
            # What depends on the accelerations alone (the same for a repeated stage).
            a1, a_mid, a4 = last = stage
            half_a1 = half * a1
            half_mid = half_a1 if a_mid is a1 else half * a_mid
            h_mid = h * a_mid
            dw = sixth * (a1 + 2.0 * a_mid + 2.0 * a_mid + a4)
        k2z = w + half_a1
        k3z = k2z if a_mid is a1 else w + half_mid
        k4z = w + h_mid
        z = z + sixth * (w + 2.0 * k2z + 2.0 * k3z + k4z)
        w = w + dw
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
    # Profiles that hold still over the interval give one acceleration for every stage.
    t_end = (t + (substeps - 1) * h) + h
    z, w = _substeps(float(x_ned[0]), float(x_ned[1]), t, h, substeps, float(thrust_ned),
                     mass, disturbance_ned, constant_over(mass, t, t_end),
                     constant_over(disturbance_ned, t, t_end))
    return np.array((z, w))


def _substeps(z: float, w: float, t: float, h: float, substeps: int, thrust_ned: float,
              mass: Profile, disturbance_ned: Profile, m_c: Optional[float],
              d_c: Optional[float]) -> tuple:
    """``step_plant`` from (z, w) with the profiles' values where they hold still (m_c, d_c)."""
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
    return linear_substeps(z, w, h, stages)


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
        self._held = (HeldProfile(mass), HeldProfile(disturbance_ned))

    def applied_thrust(self, thrust_baseline_ned: float, thrust_adaptive_ned: float) -> float:
        """Total NED thrust u1 = u_b + u_a after the thrust limits."""
        return float(clip(thrust_baseline_ned + thrust_adaptive_ned, -self.thrust_max_up,
                          -self.thrust_min_up))

    def step(self, thrust_ned: float, dt: float) -> np.ndarray:
        """Hold thrust (N, NED, already limited) for dt (s); return the new state."""
        if self.effectiveness is not None:
            thrust_ned = float(thrust_ned) * float(self.effectiveness(self.t))
        # step_plant, with the profiles' segments kept between steps.
        held_m, held_d = self._held
        if held_m.profile is not self.mass or held_d.profile is not self.disturbance_ned:
            held_m, held_d = self._held = (HeldProfile(self.mass),
                                           HeldProfile(self.disturbance_ned))
        x = self.x
        z, w = (x.tolist() if type(x) is np.ndarray and x.shape == (2,)
                else (float(x[0]), float(x[1])))
        substeps = self.substeps
        if substeps < 1:
            raise ValueError(f'substeps must be >= 1, got {substeps}')
        t = self.t
        h = dt / substeps
        t_end = (t + (substeps - 1) * h) + h
        m_c, d_c = held_m.over(t, t_end), held_d.over(t, t_end)
        if m_c is not None and d_c is not None:
            a = linear_acceleration(float(thrust_ned), m_c, d_c)      # as _substeps
            self.x = np.array(linear_substeps(z, w, h, [(a, a, a)] * substeps))
        else:
            self.x = np.array(_substeps(z, w, t, h, substeps, float(thrust_ned), self.mass,
                                        self.disturbance_ned, m_c, d_c))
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
        if std.tolist() == [0.0, 0.0]:
            return np.asarray(x_ned, dtype=float).copy()
        return np.asarray(x_ned, dtype=float) + self.std * self.rng.standard_normal(2)
