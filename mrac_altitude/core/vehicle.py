"""
Nonlinear vertical model of a multirotor (``model: nonlinear``), NED inside.

The linear point mass of ``core.plant`` (thesis 3.1-3.2) stays the default.
This model adds what a real vehicle has on the vertical axis::

    omega' = (omega_cmd - omega) / tau                     rotor speed, first-order lag
    omega_cmd = sqrt(clip(T_cmd / (n k), omega_min^2, omega_max^2))
    T = n k omega^2 * ge(h)                                 thrust of n rotors (N, up)
    ge(h) = 1 / (1 - (R / (4 h))^2),  h = altitude + rotor_height  (ground effect)
    z' = w,  w' = g + (-T + d - c_d w |w|) / m              NED, vertical drag
    ground: z <= 0 always; at z = 0 the ground reaction cancels any downward
    acceleration, and touching down stops the downward speed (inelastic).

The ground effect is Cheeseman & Bennett's image-rotor result, T_IGE / T_OGE =
1 / (1 - (R / 4h)^2) (I. C. Cheeseman and W. E. Bennett, "The effect of the
ground on a helicopter rotor in forward flight", ARC R&M 3021, 1955), valid
for h above about R / 2; below that h is held at R / 2 (ratio 4 / 3).  All
rotors are identical and see the same command, so the per-rotor speed limits
are the per-rotor thrust limits k omega_min^2 .. k omega_max^2.

The vehicle starts landed: altitude 0, at rest, rotors at idle (omega_min).

The functions take floats or numpy arrays (one element per run) alike, so the
batch simulator integrates exactly these equations for many runs at once.

Defaults: a 1.5 kg quadrotor with 10-inch propellers (R = 0.127 m) on motors
strong enough for the thesis's 50 N test: k = 1.5e-5 N s^2/rad^2, omega from
100 (idle) to 1150 rad/s, i.e. 0.15 .. 19.8 N per rotor and 79 N in total
(thrust-to-weight 5.4 at 1.51 kg, hover at 497 rad/s); tau = 30 ms (typical of
ESC + motor + propeller); rotor plane 0.10 m above the skids; drag
c_d = 0.5 rho C_D A = 0.5 * 1.225 * 1.0 * 0.1 m^2 = 0.06 N s^2/m^2.
"""

from dataclasses import dataclass
from typing import Callable, Optional, Sequence, Tuple

import numpy as np
from scipy.integrate import trapezoid

from .design import GRAVITY
from .options import option
from .plant import constant_over

Profile = Callable[[float], float]

MAX_ROTORS = 16
"""Most rotors of one vehicle (an octocopter with coaxial pairs has 16)."""
MAX_ROTOR_SPEED = 1.0e4
"""Highest rotor speed accepted (rad/s, about 95,000 rpm)."""
MAX_THRUST_N = 1.0e5
"""Largest total thrust (N): rotor_count x thrust_coefficient x rotor_speed_max^2."""
STIFF_ROTOR_RATIO = 1.0
"""Substep over rotor time constant above which the rotor lag is solved exactly."""


@dataclass(frozen=True)
class VehicleParams:
    """Parameters of the nonlinear vehicle (scenario key ``vehicle``), SI."""

    rotor_count: int = option(4, '-', 'number of identical rotors', minimum=1,
                              maximum=MAX_ROTORS, integer=True)
    thrust_coefficient: float = option(1.5e-5, 'N s^2/rad^2', 'k in T = k omega^2 per rotor',
                                       minimum=1.0e-12, maximum=1.0)
    rotor_speed_min: float = option(100.0, 'rad/s', 'idle rotor speed (lowest)', minimum=0.0,
                                    maximum=MAX_ROTOR_SPEED)
    rotor_speed_max: float = option(1150.0, 'rad/s', 'highest rotor speed', minimum=0.0,
                                    exclusive_minimum=True, maximum=MAX_ROTOR_SPEED)
    rotor_time_constant: float = option(0.03, 's', 'first-order lag of the rotor speed',
                                        minimum=1.0e-6, maximum=10.0)
    rotor_radius: float = option(0.127, 'm', 'propeller radius R (ground effect)',
                                 minimum=1.0e-3, maximum=10.0)
    rotor_height: float = option(0.10, 'm', 'rotor plane above the ground when landed',
                                 minimum=0.0, maximum=100.0)
    ground_effect: float = option(1.0, '-', 'scale of the Cheeseman-Bennett term '
                                  '(1: as published, 0: off)', minimum=0.0, maximum=1.0)
    drag_coefficient: float = option(0.06, 'N s^2/m^2', 'vertical drag F = -c_d v |v|',
                                     minimum=0.0, maximum=100.0)

    def check(self) -> str:
        """Cross-field rules; '' when fine."""
        if self.rotor_speed_min >= self.rotor_speed_max:
            return (f'rotor_speed_min ({self.rotor_speed_min:g}) must be below '
                    f'rotor_speed_max ({self.rotor_speed_max:g})')
        if self.thrust_max_up > MAX_THRUST_N:
            return (f'thrust_coefficient: rotor_count x thrust_coefficient x '
                    f'rotor_speed_max^2 = {self.thrust_max_up:.3g} N, more than '
                    f'{MAX_THRUST_N:g} N')
        return ''

    @property
    def thrust_min_up(self) -> float:
        """Lowest total thrust out of ground effect (N, up): every rotor at idle."""
        return self.rotor_count * self.thrust_coefficient * self.rotor_speed_min ** 2

    @property
    def thrust_max_up(self) -> float:
        """Highest total thrust out of ground effect (N, up)."""
        return self.rotor_count * self.thrust_coefficient * self.rotor_speed_max ** 2


def rotor_speed_command(thrust_up, p: VehicleParams):
    """Rotor speed (rad/s) that makes the total thrust command (N, up) out of ground effect."""
    per_rotor = thrust_up / (p.rotor_count * p.thrust_coefficient)
    return np.sqrt(np.clip(per_rotor, p.rotor_speed_min ** 2, p.rotor_speed_max ** 2))


def ground_effect_ratio(altitude, p: VehicleParams):
    """Cheeseman-Bennett thrust ratio in / out of ground effect at an altitude (m, up)."""
    h = np.maximum(altitude + p.rotor_height, 0.5 * p.rotor_radius)
    return 1.0 / (1.0 - p.ground_effect * (p.rotor_radius / (4.0 * h)) ** 2)


def rotor_thrust(omega, altitude, p: VehicleParams):
    """Total thrust (N, up) of all rotors at speed omega (rad/s) and an altitude (m, up)."""
    return p.rotor_count * p.thrust_coefficient * omega * omega * ground_effect_ratio(
        altitude, p)


def vehicle_derivative(z, w, omega, omega_cmd, mass, disturbance_ned, p: VehicleParams):
    """Return (z', w', omega') of the NED state for a held rotor command, with ground reaction."""
    thrust = rotor_thrust(omega, -z, p)
    drag_ned = -p.drag_coefficient * w * np.abs(w)
    accel = GRAVITY + (disturbance_ned + drag_ned - thrust) / mass
    # Ground reaction: resting on (or pressed into) the ground, nothing pushes it down.
    accel = np.where((z >= 0.0) & (w >= 0.0), np.minimum(accel, 0.0), accel)
    return w, accel, (omega_cmd - omega) / p.rotor_time_constant


def interval_mean(values: Sequence):
    """
    Mean over an interval of values sampled at its n + 1 evenly spaced points (trapezoid).

    Scalars or arrays (element-wise): the mean thrust the rotors delivered over
    a sample interval, from their thrust at the substep boundaries.
    """
    if len(values) < 2:
        raise ValueError('interval_mean needs the values at both ends at least')
    return trapezoid(np.asarray(values, dtype=float), axis=0) / (len(values) - 1)


def vehicle_substep(z, w, omega, omega_cmd, h: float, masses: Tuple, disturbances: Tuple,
                    p: VehicleParams):
    """
    One RK4 substep of length h (s), then the ground constraint.

    ``masses`` and ``disturbances`` (N, NED) are the values at the start, middle
    and end of the substep.  Returns the new (z, w, omega).
    """
    m0, m_mid, m1 = masses
    d0, d_mid, d1 = disturbances
    stiff = h / p.rotor_time_constant > STIFF_ROTOR_RATIO
    with np.errstate(over='ignore', invalid='ignore'):
        k1 = vehicle_derivative(z, w, omega, omega_cmd, m0, d0, p)
        k2 = vehicle_derivative(z + 0.5 * h * k1[0], w + 0.5 * h * k1[1],
                                omega + 0.5 * h * k1[2], omega_cmd, m_mid, d_mid, p)
        k3 = vehicle_derivative(z + 0.5 * h * k2[0], w + 0.5 * h * k2[1],
                                omega + 0.5 * h * k2[2], omega_cmd, m_mid, d_mid, p)
        k4 = vehicle_derivative(z + h * k3[0], w + h * k3[1], omega + h * k3[2],
                                omega_cmd, m1, d1, p)
        z_new = z + (h / 6.0) * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0])
        w_new = w + (h / 6.0) * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1])
        omega_new = omega + (h / 6.0) * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2])
    if np.any(stiff):
        # RK4 is unstable for the rotor lag when h >> tau: solve omega exactly (held
        # command) and use its values at the stage times in the vertical dynamics.
        lag = omega - omega_cmd
        o_mid = omega_cmd + lag * np.exp(-0.5 * h / p.rotor_time_constant)
        o_end = omega_cmd + lag * np.exp(-h / p.rotor_time_constant)
        s1 = vehicle_derivative(z, w, omega, omega_cmd, m0, d0, p)
        s2 = vehicle_derivative(z + 0.5 * h * s1[0], w + 0.5 * h * s1[1], o_mid,
                                omega_cmd, m_mid, d_mid, p)
        s3 = vehicle_derivative(z + 0.5 * h * s2[0], w + 0.5 * h * s2[1], o_mid,
                                omega_cmd, m_mid, d_mid, p)
        s4 = vehicle_derivative(z + h * s3[0], w + h * s3[1], o_end, omega_cmd, m1, d1, p)
        z_new = np.where(stiff, z + (h / 6.0) * (s1[0] + 2.0 * s2[0] + 2.0 * s3[0] + s4[0]),
                         z_new)
        w_new = np.where(stiff, w + (h / 6.0) * (s1[1] + 2.0 * s2[1] + 2.0 * s3[1] + s4[1]),
                         w_new)
        omega_new = np.where(stiff, o_end, omega_new)
    z, w, omega = z_new, w_new, omega_new
    below = z > 0.0
    return np.where(below, 0.0, z), np.where(below, np.minimum(w, 0.0), w), omega


def vehicle_interval(z, w, omega, thrust_command_up, h: float, masses: Sequence,
                     disturbances: Sequence, p: VehicleParams):
    """
    One sample interval of the vehicle: the rotor command held, RK4 substeps of h (s).

    ``masses`` and ``disturbances`` (N, NED) hold, per substep, the values at its
    start, middle and end.  Floats or arrays per run.  Returns the new (z, w,
    omega) and the mean thrust (N, up) the rotors delivered over the interval.
    """
    omega_cmd = rotor_speed_command(thrust_command_up, p)
    thrusts = [rotor_thrust(omega, -z, p)]
    for stage_masses, stage_forces in zip(masses, disturbances):
        z, w, omega = vehicle_substep(z, w, omega, omega_cmd, h, stage_masses, stage_forces, p)
        thrusts.append(rotor_thrust(omega, -z, p))
    return z, w, omega, interval_mean(thrusts)


class _Shifted:
    """A force profile (N, NED) plus a constant (N): the thrust lost to effectiveness."""

    def __init__(self, profile: Profile, offset: float) -> None:
        self.profile, self.offset = profile, float(offset)

    def __call__(self, t):
        return self.profile(t) + self.offset

    def constant_over(self, t_first: float, t_last: float) -> Optional[float]:
        value = constant_over(self.profile, t_first, t_last)
        return None if value is None else value + self.offset


class NonlinearVehicle:
    """
    The nonlinear vehicle stepped per sample, with VerticalPlant's interface (NED).

    ``mass(t)`` (kg) and ``disturbance_ned(t)`` (N, NED) are evaluated at the RK4
    stage times.  ``x`` is [z, w]; ``rotor_speed`` the common rotor speed.
    """

    def __init__(self, mass: Profile, disturbance_ned: Profile,
                 params: Optional[VehicleParams] = None, t0: float = 0.0,
                 substeps: int = 4, effectiveness: Optional[Profile] = None) -> None:
        """
        Vehicle landed at altitude 0 at time t0 (s), rotors at idle.

        ``effectiveness(t)`` (default 1) scales the rotors' force (battery sag, a thrust
        curve's error): the lost share of the thrust at the start of each interval acts
        as a downward force held over it.  ``delivered_thrust_up`` stays the rotors'
        nominal thrust, what an autopilot's model of them reports.
        """
        if substeps < 1:
            raise ValueError(f'substeps must be >= 1, got {substeps}')
        self.params = params or VehicleParams()
        self.mass = mass
        self.disturbance_ned = disturbance_ned
        self.x = np.zeros(2)
        self.rotor_speed = float(self.params.rotor_speed_min)
        self.delivered_thrust_up = self.thrust_up()
        self.t = float(t0)
        self.substeps = int(substeps)
        self.thrust_min_up = self.params.thrust_min_up
        self.thrust_max_up = self.params.thrust_max_up
        self.effectiveness = effectiveness

    def applied_thrust(self, thrust_baseline_ned: float, thrust_adaptive_ned: float) -> float:
        """Total NED thrust command u_b + u_a within the rotors' steady-state range."""
        return float(np.clip(thrust_baseline_ned + thrust_adaptive_ned,
                             -self.thrust_max_up, -self.thrust_min_up))

    def thrust_up(self) -> float:
        """Thrust (N, up) the rotors make now, ground effect included."""
        return float(rotor_thrust(self.rotor_speed, -self.x[0], self.params))

    def step(self, thrust_ned: float, dt: float) -> np.ndarray:
        """
        Command a total NED thrust for dt (s); return the new [z, w].

        ``delivered_thrust_up`` is then the mean thrust (N, up) the rotors made over
        the interval: they lag the command (``rotor_time_constant``).
        """
        h = dt / self.substeps
        # Profiles that hold still over the interval: one value for every stage.
        t_end = (self.t + (self.substeps - 1) * h) + h
        disturbance = self.disturbance_ned
        if self.effectiveness is not None:
            lost = (1.0 - float(self.effectiveness(self.t))) * self.thrust_up()
            disturbance = _Shifted(self.disturbance_ned, lost)
        m_c = constant_over(self.mass, self.t, t_end)
        d_c = constant_over(disturbance, self.t, t_end) if m_c is not None else None
        if d_c is not None:
            masses = [(m_c, m_c, m_c)] * self.substeps
            forces = [(d_c, d_c, d_c)] * self.substeps
        else:
            stages = [(ts, ts + 0.5 * h, ts + h)
                      for ts in (self.t + i * h for i in range(self.substeps))]
            masses = [tuple(self.mass(s) for s in st) for st in stages]
            forces = [tuple(disturbance(s) for s in st) for st in stages]
        z, w, omega, delivered = vehicle_interval(float(self.x[0]), float(self.x[1]),
                                                  self.rotor_speed, -thrust_ned, h, masses,
                                                  forces, self.params)
        self.x = np.array([float(z), float(w)])
        self.rotor_speed = float(omega)
        self.delivered_thrust_up = float(delivered)
        self.t += dt
        return self.x
